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

# The on-board perception node (gridnav_perception.onboard, issue 23): a frame of
# the forward camera to a local observation in the robot's frame, through the
# ground-plane homography of camera_info's intrinsics and the mount above
# (camera.height_m, ahead_m, tilt_deg: the robot's real mount goes there).
perception:
  # The local observation's grid in the robot's frame (x ahead, y left, from the
  # robot's centre), metres: sample points every resolution_m, ahead from 0 to
  # ahead_m, across from -side_m to side_m. Cells farther than
  # camera.range_cells from the robot's centre are left unseen, as the
  # visibility rule has it.
  resolution_m: 0.025
  ahead_m: 1.0
  side_m: 0.8
  # Pixel classes (RGB). A block: green stands out over red and blue by at least
  # block_green_margin (the shaded sides of config/gridnav.yaml's obstacle_rgb
  # included). Off the board (the border tape, the room's floor): a grey between
  # border_grey_min and border_grey_max, or red over blue by at least
  # surround_warm_margin; anything else on the floor is the board (free).
  block_green_margin: 40
  border_grey_min: 45
  border_grey_max: 110
  surround_warm_margin: 8
  # The end line's tape (config/gridnav.yaml render.goal_line_rgb, 20 grey): a
  # grey no brighter than this, darker than the border's. Labelled TAPE (50) in
  # the observation, for the mapper's fix of the pose near the goal.
  tape_grey_max: 40
  # A sample on a block's pixels is that block's when the block's foot (where its
  # image meets the floor below it, in the same image column) lies within this
  # many metres of the sample; farther, the block stands in front and hides it
  # (unseen). Between a block's half diagonal (0.148 m for 0.21 m blocks) and the
  # nearest a hiding neighbour's foot can be (0.25 + 0.105 m straight ahead).
  foot_tolerance_m: 0.2
  # No frame for this long (wall clock) after the last one: the camera has
  # stopped; one line, and no observation until frames come again.
  frame_timeout_s: 2.0
  diagnostics_period_s: 1.0
  log_throttle_s: 5.0

# The mapper node (gridnav_perception.mapping): the map and the pose from the
# observations and the bridge's executed moves (firebird/move), no overhead view.
mapper:
  # The pose correction after each look: the offsets tried around the dead
  # reckoned pose (cells, degrees), the one that best fits what the camera sees
  # (the border, obstacles seen again, free floor seen again) is taken when it
  # beats the uncorrected pose by at least min_gain samples.
  search_cells: 0.3
  search_step_cells: 0.05
  search_deg: 8.0
  search_step_deg: 2.0
  min_gain: 20
  # A sample labelled TAPE fits a pose that lays it this close (cells) to the end
  # line (the goal row's lower edge): the tape's half width (its pixels' floor
  # points lie within 0.034 of the line in the sim's frames), a sample's half
  # square (0.05), and a margin.
  tape_tolerance_cells: 0.1
  # A tape sample off the line counts as this many contradictions: the tape is a
  # line of known place but narrow (15 to 30 samples where it is in view), so
  # one of its samples says more than one of the floor's.
  tape_weight: 4
  # Samples this close to the arena's edge (cells) are not scored: the end
  # line's dark tape and the edge's blended pixels are neither board nor border.
  edge_margin_cells: 0.12
  # A look is the first observation whose frame was taken at least this long
  # after the last move ended (the frame then shows the robot at rest).
  settle_s: 0.05
  diagnostics_period_s: 1.0
  log_throttle_s: 5.0
