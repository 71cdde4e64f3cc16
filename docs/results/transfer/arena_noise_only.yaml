# A variant of config/arena.yaml for the zero-shot analysis in docs/results/transfer: the physical world's motion and camera noise, placement error and walls, with obstacle collisions decided by the cell of the robot's centre as in the grid world (so a diagonal may pass an obstacle's corner).
robot:
  wheel_diameter_m: 0.051
  wheel_base_m: 0.1495
  motor_rpm: 75.0
  footprint_radius_m: 0.08
arena:
  cell_size_m: 0.25
  obstacle_side_m: 0.21
  contact_nudge_cells: 0.3
  ideal:
    contact: cell
    wall: centre
    snap_to_grid: true
    placement_sd_m: 0.0
    placement_heading_sd_deg: 0.0
  physical:
    contact: cell
    wall: footprint
    snap_to_grid: false
    placement_sd_m: 0.01
    placement_heading_sd_deg: 2.0
motion:
  ideal:
    battery_speed_sd: 0.0
    speed_mismatch_sd: 0.0
    slip_mean: 0.0
    slip_sd: 0.0
    turn_gain_sd: 0.0
    latency_mean_s: 0.0
    latency_sd_s: 0.0
    spin_up_time_s: 0.0
    brake_time_s: 0.0
  physical:
    battery_speed_sd: 0.03
    speed_mismatch_sd: 0.03
    slip_mean: 0.02
    slip_sd: 0.01
    turn_gain_sd: 0.05
    latency_mean_s: 0.015
    latency_sd_s: 0.008
    spin_up_time_s: 0.06
    brake_time_s: 0.04
camera:
  ideal:
    noise_sigma: 0.0
    blur_sigma_px: 0.0
    brightness_sd: 0.0
    contrast_sd: 0.0
    drift_time_s: 10.0
    marker_miss_prob: 0.0
  physical:
    noise_sigma: 6.0
    blur_sigma_px: 1.0
    brightness_sd: 15.0
    contrast_sd: 0.08
    drift_time_s: 20.0
    marker_miss_prob: 0.02
