# gridnav: the paper's model, one source of truth.
#
# Every number of "Model based path planning using Q-Learning" (Sharma et al.)
# that the code uses is read from this file (gridnav_core.gridworld.GridSpec and
# gridnav_sim.render.RenderStyle read it); the section of the paper each value
# comes from is given beside it. What the names mean (a heading's direction,
# what each scenario keeps fixed, that row 0 is the end line) is defined once,
# in gridnav_core/gridworld.py; docs/gridworld.md explains it.

arena:
  # Section III.B: the overhead image is divided into 80 cells (Fig. 1).
  rows: 8
  cols: 10
  # Section III.B: 3 bits per cell, "bit 1 agent, bit 2 goal, bit 3 obstacle".
  # Feature 3*i + b of the 240-long state, with i = r*cols + c, b the position
  # of the bit in this list. Every cell of row 0, the end line (section III.A,
  # "Goal"), carries the goal bit.
  bits: [agent, goal, obstacle]
  # Not in the paper: the width of one cell on the floor, metres. The paper
  # gives none; 25 cm fits the Fire Bird V (16 cm across) with room to pass
  # between obstacle blocks. The one cell size every package shares: the
  # physical arena model (config/arena.yaml), perception's camera geometry
  # (the marker's height and the camera's pose are metres) and the live view.
  cell_size_m: 0.25

actions:
  # Section III.D: eight headings, straight and diagonal. Absolute headings,
  # clockwise from "towards the goal line" (row - 1). Action k is heading k.
  headings: [N, NE, E, SE, S, SW, W, NW]
  # Not in the paper. pass: a move is decided by its destination cell only, so a
  # diagonal may pass beside or between obstacles (the grid world of Tables II-IV).
  # collide: a diagonal move that passes an obstacle's corner (either of the two
  # cells beside its path is an obstacle) is a collision with that obstacle, as it
  # is for the round robot of the physical arena model (docs/results/transfer).
  diagonal_past_obstacle: pass

rewards:
  # Eq. 6 and section III.D.
  straight: -1.0     # one cell N, E, S or W
  diagonal: -1.41    # one cell diagonally (sqrt 2 times a straight move)
  obstacle: -25.0    # entering an obstacle cell; the episode terminates
  goal: 25.0         # entering a goal cell; the episode terminates (success)
  boundary: -5.0     # a move that would leave the arena; the agent stays put

episode:
  # Not in the paper: a game that has not ended after this many steps is
  # truncated (it counts as a timeout in the test accuracy).
  max_steps: 50

scenarios:
  # Tables II-IV: fixed-fixed, fixed-dynamic, dynamic-dynamic (obstacles-start:
  # what stays the same from one episode to the next), each with a fixed
  # obstacle count (the tables' columns, config/paper_tables.yaml) or "random",
  # the last column of Table IV: a count drawn uniformly from [min, max] for
  # every layout.
  random_obstacles: {min: 1, max: 8}
  # Layouts are drawn ahead of time in chunks of this many (speed only: each
  # episode still gets a fresh, independently drawn layout).
  layout_chunk: 4096

render:
  # Overhead camera picture of the arena (section III.A): board, green
  # obstacles, the goal end line, and the robot with a blue (rear) and a red
  # (front) marker showing its heading. Colours are RGB.
  width: 640
  height: 512
  margin_px: 0
  board_rgb: [200, 200, 200]
  grid_line_rgb: [150, 150, 150]
  goal_rgb: [245, 245, 245]
  goal_line_rgb: [20, 20, 20]
  obstacle_rgb: [30, 170, 40]
  robot_body_rgb: [60, 60, 60]
  marker_front_rgb: [220, 30, 30]
  marker_rear_rgb: [30, 60, 220]
  robot_radius_cells: 0.38
  marker_radius_cells: 0.13
  marker_offset_cells: 0.19
