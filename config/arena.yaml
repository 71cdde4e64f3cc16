# gridnav_sim's physical arena model (gridnav_sim/physical/): the robot
# (robot.py), the arena's geometry and episode rules (arena.py) and the
# overhead camera (camera.py).
#
# Two worlds. `grid` is the grid world in continuous form: no noise, a drive
# of the bridge's drive_time_per_cell moves exactly one cell, a spin of
# turn_time_per_45deg turns exactly 45 degrees, and the camera adds nothing.
# `physical` is deliberately unlike the grid world: the robot's motors differ,
# its wheels slip, its turns over- and undershoot, commands arrive late, the
# motors take time to spin up, its round footprint scrapes obstacle corners,
# and the camera is noisy. The sim node's `world` parameter picks one. See
# docs/sim.md.
#
# Units are in every name: _m metres, _s seconds, _deg degrees, _px pixels,
# _cells cell widths; plain fractions are dimensionless (1 = 100 %).

robot:
  # Fire Bird V 2560 (NEX Robotics), the paper's robot (section III.A).
  # Wheel diameter 51 mm: NEX Robotics' Fire Bird V hardware manual; it agrees
  # with the stock example code's 5.338 mm of travel per position-encoder count
  # at 30 counts per wheel revolution (5.338 * 30 = 160.1 mm = pi * 51.0 mm).
  wheel_diameter_m: 0.051
  # Distance between the wheels' contact points. Not printed in the manual;
  # derived from the same example code's "88 pulses for 360 degrees rotation"
  # in a spin: 88 * 5.338 mm = pi * wheel_base, so 149.5 mm. Measure yours.
  wheel_base_m: 0.1495
  # Two 75 RPM geared DC motors at full PWM (paper, section III.A; manual
  # 3.8). 75 RPM * pi * 51 mm = 0.200 m/s; the manual's "about 24 cm/s" top
  # speed implies faster motors than the paper names, so the paper wins here.
  motor_rpm: 75.0
  # Radius of the round chassis, which is what touches obstacles. The chassis
  # is about 16 cm across (an assumption from the robot's photos and the
  # manual's drawings; measure yours). The renderer draws the body disc with
  # config/gridnav.yaml's robot_radius_cells (0.38 cells = 9.5 cm here), a
  # little larger, as the marker plate overhangs in the picture.
  footprint_radius_m: 0.08

arena:
  # The width of one cell (0.25 m) is config/gridnav.yaml's arena.cell_size_m,
  # shared with perception and the live view; it is not repeated here. With
  # the robot above, the ideal drive_time_per_cell is 0.25 / 0.2003 = 1.248 s
  # and turn_time_per_45deg is (pi/4) / (2 * 0.2003 / 0.1495) = 0.293 s:
  # config/firebird.yaml's defaults (test_sim_robot checks it).
  # Side of an obstacle block, centred in its cell. 21 cm = 0.84 cells, the
  # green square the renderer draws (render.py insets blocks 0.08 cells).
  obstacle_side_m: 0.21
  # After a collision the robot is drawn pushed into the obstacle cell it
  # hit, its centre at least this far inside the cell's edges, so that the
  # camera (and so the agent) sees the collision the way the grid world
  # shows one: the agent bit on an obstacle cell. Cells.
  contact_nudge_cells: 0.3

  # Episode rules of each world.
  grid:
    # How obstacles are hit. cell: the robot's centre enters an obstacle
    # cell (the grid world's rule: only the destination cell of a move
    # matters). footprint: the robot's disc touches an obstacle block.
    contact: cell
    # Where the border (the arena's wall) stops the robot. centre: its
    # centre cannot pass the border cells' centres (half a cell from the
    # border), so a robot on a border cell cannot move outwards at all: the
    # grid world's "stay put" bump. footprint: when its disc touches it.
    wall: centre
    # After every stop, put the robot back on the nearest cell centre and
    # 45-degree heading: the grid world's abstraction. It absorbs the
    # bridge's 10 ms timing steps and its 1.41-cell (not sqrt 2) diagonal.
    snap_to_grid: true
    # Error of a person putting the robot on its start cell: sd of the
    # position (m) and of the heading (degrees).
    placement_sd_m: 0.0
    placement_heading_sd_deg: 0.0
  physical:
    contact: footprint
    wall: footprint
    snap_to_grid: false
    placement_sd_m: 0.01
    placement_heading_sd_deg: 2.0

motion:
  # How the robot's motion departs from the data sheet (robot.MotionNoise).
  grid:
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
    # Per run (one robot, one charge): a common speed factor around 1 with
    # this sd (battery charge, gear wear), and a left-minus-right relative
    # speed difference with this sd (two cheap geared motors are rarely
    # within 3 % of each other): a "straight" drive curves.
    battery_speed_sd: 0.03
    speed_mismatch_sd: 0.03
    # Per command: the fraction of wheel travel lost to slip on the floor,
    # mean and sd (clipped to 0..0.5). Both drives and turns fall short.
    slip_mean: 0.02
    slip_sd: 0.01
    # Per spin: sd of a factor around 1 on the turn rate (the caster wheel
    # drags, the floor is uneven): a 45-degree turn over- or undershoots.
    turn_gain_sd: 0.05
    # Per command: delay from the byte on the serial line to the motors
    # (radio, the firmware's loop), mean and sd (clipped at 0); commands
    # still take effect in order.
    latency_mean_s: 0.015
    latency_sd_s: 0.008
    # First-order time constants of a wheel's speed: reaching a commanded
    # speed (gear train and rotor inertia) and stopping on "stop" (the
    # L293D brakes the motor, so quicker). The difference makes every drive
    # and turn a little shorter than its duration says.
    spin_up_time_s: 0.06
    brake_time_s: 0.04

camera:
  # The overhead camera's departures from a rendered frame (camera.CameraNoise).
  grid:
    noise_sigma: 0.0
    blur_sigma_px: 0.0
    brightness_sd: 0.0
    contrast_sd: 0.0
    drift_time_s: 10.0
    marker_miss_prob: 0.0
  physical:
    # Sd of Gaussian sensor noise per pixel and channel, grey levels (0..255).
    noise_sigma: 6.0
    # Sd of the Gaussian blur (focus, motion), pixels.
    blur_sigma_px: 1.0
    # Lighting drift: brightness offset (grey levels) and contrast gain
    # (around 1) wander slowly, each with this stationary sd and
    # correlation time drift_time_s (clouds, people walking past).
    brightness_sd: 15.0
    contrast_sd: 0.08
    drift_time_s: 20.0
    # Probability per frame that one of the robot's two markers is not seen
    # (glare, a hand in the way): perception finds no robot in that frame.
    marker_miss_prob: 0.02

# The overhead camera's geometry (gridnav_sim.scene.OverheadView): where the
# lens is and how it bends the picture. These defaults are the picture the sim
# has always drawn: a camera straight above the arena's centre, no distortion,
# the arena filling the frame (config/gridnav.yaml render: width, height,
# margin_px). With a flat scene (below) that view is drawn as the arena's plan,
# pixel for pixel. bench/perception_robustness.py draws webcam views instead.
# A camera of other geometry needs perception's arena_corners to match: the
# sim's renderer gives them (SceneRenderer.arena_corners).
overhead_camera:
  # Height of the lens above the floor, metres. It sets the parallax of what
  # stands on the floor (a box's top, the robot's marker plate).
  height_m: 3.0
  # Angle between the optical axis and the vertical, degrees (0..60); the axis
  # passes through the arena's centre.
  tilt_deg: 0.0
  # Direction in which the camera stands off the arena's centre (it looks back
  # at the centre), degrees clockwise from north (the goal line's side).
  tilt_azimuth_deg: 180.0
  # Rotation of the picture about the optical axis, degrees.
  roll_deg: 0.0
  # Radial lens distortion, OpenCV's plumb_bob model: camera_info's
  # D = [k1, k2, 0, 0, 0] on normalized image coordinates; k1 < 0 is barrel
  # (lines bow outwards), k1 > 0 pincushion.
  k1: 0.0
  k2: 0.0
  # false: each image axis is scaled so the arena fills the frame less
  # render.margin_px (the sim's picture); true: one focal length (square
  # pixels, as a real camera has), fitted so that the whole arena is in the
  # frame less the margin.
  square_pixels: false

# The scene in 3-D (gridnav_sim.scene.SceneStyle), beyond the plan's colours of
# config/gridnav.yaml's render section.
scene:
  # Height of the obstacle boxes and of the robot's marker plate, metres. 0:
  # a flat scene (the sim's picture). A Fire Bird V's plate is about 0.10 m up.
  obstacle_height_m: 0.0
  plate_height_m: 0.0
  # Resolution of the floor's texture, pixels per cell (the 640x512 plan has 64).
  floor_pixels_per_cell: 64
  # The room's floor around the arena, and a band of tape along the arena's
  # border (outside it) border_width_cells wide (0: none). RGB.
  surround_rgb: [165, 160, 150]
  border_rgb: [70, 70, 70]
  border_width_cells: 0.1
  # What a camera sees above the horizon (a camera on the robot): a wall. RGB.
  wall_rgb: [120, 125, 135]
  # Brightness of a box's side faces, facing away from and towards the light
  # (its top is 1): what makes a box look like a box.
  side_shade: [0.55, 0.85]
