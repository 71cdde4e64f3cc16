# How moves end on the physical robot, per Firebird bridge (config/firebird.yaml's aim), as the
# physical arena model (config/arena.yaml) shows them: the numbers of the grid world's cheap
# abstraction of that model (gridnav_sim.robot_moves.MoveModel, docs/sim.md "Robot moves in the
# grid world"), which the `fast` preset trains in (config/agent.yaml's robot_moves).
#
# Written by `ros2 run gridnav_bringup measure_moves --bridge-aim AIM --write` (the command and
# its date are in each entry): it plays episodes of the physical model in one process (robot,
# footprint collisions, camera, perception, the bridge's move planning, at the time scale of the
# transfer experiment), fits the model from every move, and compares how moves ended there and in
# the abstraction with the same driver (share of moves; `episodes_success`: share of episodes).
#
# model: perception's error on the pose the bridge reads (seen_*); the bridge's turn and drive
# resolution (its 10 ms timer at that time scale: turn_step_deg, drive_step_cells) and its
# shortest turn (min_turn_deg); a commanded turn of A degrees turns turn_gain * A - turn_loss_deg
# plus noise of turn_sd_deg, a drive of D cells covers drive_gain * D - drive_loss_cells plus
# noise of drive_sd_cells and curves at a rate drawn per episode with sd
# curvature_sd_deg_per_cell (the motors' mismatch); a person's placement error at the start;
# the footprint and the blocks of config/arena.yaml.

bridges:
  cell_centre:
    measured_by: ros2 run gridnav_bringup measure_moves --bridge-aim cell_centre --episodes 2000 --moves-file runs/moves/cell_centre.json
      --write
    measured_on: '2026-12-21: 2000 episodes, 8710 moves of the physical model at time scale 4, 581 s'
    model:
      aim: cell_centre
      seen_position_sd_cells: 0.00323
      seen_heading_sd_deg: 0.9966
      turn_step_deg: 6.143
      min_turn_deg: 7.679
      turn_gain: 0.9717
      turn_loss_deg: 2.428
      turn_sd_deg: 6.143
      drive_step_cells: 0.03205
      drive_gain: 0.9539
      drive_loss_cells: 0.0
      drive_sd_cells: 0.04037
      curvature_sd_deg_per_cell: 2.847
      placement_sd_cells: 0.03918
      placement_heading_sd_deg: 1.978
      footprint_radius_cells: 0.32
      obstacle_side_cells: 0.84
    moves:
      driver: the optimal planner (no diagonal past a corner), 10% random moves
      physical:
        bump: 0.00896
        collision: 0.0124
        intended cell: 0.9775
        one cell aside: 0.00115
        collision given straight beside a block: 0.00728
        collision given diagonal past a corner: 0.96078
        collision given neither: 0.00667
        moves: 8710
        episodes_success: 0.946
      abstraction:
        bump: 0.00867
        collision: 0.01017
        intended cell: 0.9807
        one cell aside: 0.00046
        collision given straight beside a block: 0.00777
        collision given diagonal past a corner: 1.0
        collision given neither: 0.00624
        moves: 8655
        episodes_success: 0.956
  heading:
    measured_by: ros2 run gridnav_bringup measure_moves --bridge-aim heading --episodes 2000 --moves-file runs/moves/heading.json
      --write
    measured_on: '2026-12-21: 2000 episodes, 8569 moves of the physical model at time scale 4, 315 s'
    model:
      aim: heading
      seen_position_sd_cells: 0.003205
      seen_heading_sd_deg: 1.016
      turn_step_deg: 6.143
      min_turn_deg: 7.679
      turn_gain: 0.9697
      turn_loss_deg: 2.237
      turn_sd_deg: 6.428
      drive_step_cells: 0.03205
      drive_gain: 0.9858
      drive_loss_cells: 0.02296
      drive_sd_cells: 0.04011
      curvature_sd_deg_per_cell: 2.824
      placement_sd_cells: 0.03918
      placement_heading_sd_deg: 1.978
      footprint_radius_cells: 0.32
      obstacle_side_cells: 0.84
    moves:
      driver: the optimal planner (no diagonal past a corner), 10% random moves
      physical:
        bump: 0.0084
        collision: 0.02322
        intended cell: 0.94317
        one cell aside: 0.01692
        'short: stayed in its cell': 0.00829
        collision given straight beside a block: 0.0593
        collision given diagonal past a corner: 0.925
        collision given neither: 0.00686
        moves: 8569
        episodes_success: 0.9005
      abstraction:
        bump: 0.00903
        collision: 0.02316
        intended cell: 0.94715
        one cell aside: 0.0158
        'short: stayed in its cell': 0.00487
        collision given straight beside a block: 0.06353
        collision given diagonal past a corner: 0.96154
        collision given neither: 0.00728
        moves: 8420
        episodes_success: 0.9025
