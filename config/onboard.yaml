# The on-board camera: gridnav's second way to run, a forward camera on the robot
# instead of the overhead one (the paper's future work, section V). Read by
# gridnav_sim.visibility (which cells a pose reveals) and by any renderer of the
# robot's own view: one geometry for both. Units in every name, as in arena.yaml.
#
# Metric scale: the cell size and the obstacle blocks' side are the physical
# arena's: config/gridnav.yaml's arena.cell_size_m and config/arena.yaml's
# obstacle_side_m; they are not
# repeated here. docs/sim.md, "The on-board camera", states the visibility rule
# these numbers feed.
#
# Fixed before any figure was made (issue 22) and not tuned after.

camera:
  # The lens's height above the floor.
  height_m: 0.12
  # How far ahead of the robot's centre, along its heading, the lens sits.
  ahead_m: 0.05
  # The optical axis points this far below the horizontal (the robot's heading).
  tilt_deg: 20.0
  # Horizontal field of view of the pinhole image; the vertical one follows
  # from the image's shape (square pixels): 2 atan(tan(30 deg) * 480 / 640) = 46.8 deg.
  hfov_deg: 60.0
  # The image, in pixels (the principal point is its centre, no distortion).
  width_px: 640
  height_px: 480
  # The visible range: a cell's centre farther than this from the robot's
  # centre is not seen, even inside the field of view. Cells (centre to centre).
  range_cells: 3.0

scene:
  # Height of the obstacle blocks as the on-board camera sees them. Not in the
  # paper; an assumption: 15 cm stands above the lens (12 cm), so a block hides
  # the floor behind it. The overhead view's scene (arena.yaml scene.
  # obstacle_height_m) stays flat by default, to keep the sim's plan picture; a
  # renderer of the robot's view (gridnav_sim.scene) draws the boxes this tall.
  obstacle_height_m: 0.15

turn_look_drive:
  # The heading the robot is put down with at the start of an episode, facing
  # the end line (one of config/gridnav.yaml's headings).
  start_heading: N
