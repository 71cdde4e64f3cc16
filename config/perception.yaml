# gridnav_perception: overhead camera frame -> 240-bit grid state and robot pose.
#
# Defaults fit the renderer's frames (gridnav_sim.render, config/gridnav.yaml
# "render"): 640x512 pixels, the arena filling the frame. For a real camera,
# set image_width/height and arena_corners from one picture of the arena and
# check the thresholds with `python -m gridnav_perception.calibrate`, which
# also estimates the colour thresholds from a picture of a known layout
# (--robot, --obstacles, --write; docs/perception.md). The grid's size (8x10)
# is not repeated here: it comes from config/gridnav.yaml.
#
# Hues are OpenCV's: 0..179, i.e. degrees / 2 (red 0, green 60, blue 120).
# Saturation and value are 0..255.
/perception:
  ros__parameters:
    # --- calibration -------------------------------------------------------
    # Width, in pixels, of the frames this calibration belongs to; frames of
    # another size are rejected (a calibration does not transfer).
    image_width: 640
    # Height, in pixels, of the frames this calibration belongs to.
    image_height: 512
    # Image pixel coordinates of the arena's four corners, as x, y pairs in
    # the order top-left, top-right, bottom-right, bottom-left; the top edge
    # is the goal line side (row 0). Pixels; a homography maps between these
    # and the cell grid, so a tilted camera works.
    arena_corners: [0.0, 0.0, 640.0, 0.0, 640.0, 512.0, 0.0, 512.0]
    # --- sampling ----------------------------------------------------------
    # Pixels per cell of the canonical top-down image the whole arena is
    # warped to (obstacles, coarse robot search). 16 -> 160x128 pixels.
    grid_pixels_per_cell: 16
    # Pixels per cell of the small patch around the robot in which the marker
    # centroids (the pose) are measured. 48 -> a 46x46-pixel patch.
    pose_pixels_per_cell: 48
    # --- obstacles (green blocks) ------------------------------------------
    # Hue range [low, high] of obstacle green (OpenCV hue, degrees / 2).
    obstacle_hue: [40, 85]
    # Least saturation (0..255) of an obstacle pixel.
    obstacle_min_saturation: 90
    # Least value (brightness, 0..255) of an obstacle pixel.
    obstacle_min_value: 40
    # Fraction (0..1) of a cell's visible pixels (those the robot does not
    # cover) that must be obstacle green to set the cell's obstacle bit. A
    # rendered obstacle fills about 0.75 of its cell.
    obstacle_min_fraction: 0.35
    # --- robot markers -----------------------------------------------------
    # Hue range of the front (red) marker; low > high wraps through hue 0.
    front_marker_hue: [165, 12]
    # Least saturation (0..255) of a front marker pixel.
    front_marker_min_saturation: 110
    # Least value (0..255) of a front marker pixel.
    front_marker_min_value: 60
    # Hue range of the rear (blue) marker.
    rear_marker_hue: [100, 130]
    # Least saturation (0..255) of a rear marker pixel.
    rear_marker_min_saturation: 110
    # Least value (0..255) of a rear marker pixel.
    rear_marker_min_value: 60
    # Least area of a marker blob, in square cells; smaller blobs are noise.
    # A rendered marker covers about 0.053 square cells.
    marker_min_area_cells: 0.015
    # Range [min, max] of the distance between the two markers' centres, in
    # cells; outside it the robot counts as not found. Rendered: 0.38.
    marker_separation_cells: [0.2, 0.6]
    # --- robot body --------------------------------------------------------
    # Radius of the robot's dark body disc, in cells (rendered: 0.38). Used
    # to check the body is there and to ignore the floor it hides.
    body_radius_cells: 0.38
    # A pixel is body-dark when its value is at most this fraction of the
    # floor's brightness beside the robot (the 90th percentile of the pose
    # patch outside the body: relative and local, so it follows the light, a
    # gradient or a glare spot on the robot and the floor around it).
    body_max_value_ratio: 0.65
    # Fraction (0..1) of the body disc (markers included in the disc, so at
    # most about 0.7) that must be dark for the robot to count as found.
    body_min_fraction: 0.3
    # --- robot search ------------------------------------------------------
    # Cells beyond the arena's four corners in which the robot's markers are
    # searched too: a robot at the border overhangs it, and seen by a tilted
    # camera its raised marker plate leans outwards. A pose found out there is
    # put in the nearest border cell. 0: the arena only. Costs little (the
    # canonical image grows by the margin).
    robot_search_margin_cells: 0.75
    # How many of the largest red and of the largest blue blobs are tried as
    # the robot's marker pair: the pair kept is the one that passes the
    # separation and body checks (the darkest body if several do), so a red or
    # blue object in view (a shoe) does not hide the robot. 1: only the
    # largest of each colour is tried.
    marker_candidates: 4
    # --- camera geometry ---------------------------------------------------
    # The camera_info YAML file (camera_info_manager's format: K and D) of the
    # camera whose picture the arena_corners were clicked on, written by
    # `python -m gridnav_perception.calibrate_lens` from checkerboard
    # pictures; the camera node publishes the same file on
    # /camera/camera_info. With it, the camera's pose is solved from the four
    # corners, the grid follows the lens, and the robot's pose is read on its
    # marker plate's plane (marker_height_m) and put on the floor under it.
    # A path, or file:///path. "": uncalibrated, the four corners' homography
    # alone (lens distortion and the marker's height are not corrected; the
    # node says so once at start-up).
    camera_info_file: ""
    # Height of the marker plate (the red and blue markers' plane) above the
    # floor, metres; used only with a camera_info_file. A Fire Bird V's plate
    # is about 0.10 m up: measure yours from the floor to the markers' top.
    # The sim's default picture is flat (config/arena.yaml scene
    # plate_height_m: 0).
    marker_height_m: 0.10
    # --- node --------------------------------------------------------------
    # Seconds between two error (or "robot not found") log lines of the same
    # kind; a bad camera stream must not flood the log.
    log_throttle_s: 2.0
    # Pixels per cell of /perception/debug_image, the frame warped top-down
    # with the grid, the obstacle cells read and the pose found drawn on it
    # (48 -> 480x384). Drawn and published only while someone subscribes.
    debug_pixels_per_cell: 48
    # Seconds between two /diagnostics reports (frames per second, frames
    # rejected by kind, robot not found); 0 = none.
    diagnostics_period_s: 1.0
    # --- colour margins (diagnostics) --------------------------------------
    # A colour pixel this close (HSV units: hue, saturation, value; the body:
    # value) to one of its class's thresholds counts as near it. Perception
    # checks the newest frame with a state once per diagnostics report.
    colour_margin_distance: 10.0
    # /diagnostics warns (with the colour, the share and the threshold) when
    # more than this share (0..1) of a class's pixels (obstacle green, the red
    # and the blue marker, the robot's body) lie near a threshold: the light
    # has drifted towards it, or the thresholds were never set for this
    # camera. Calibrate again (docs/perception.md). 1: never warns.
    colour_margin_share: 0.10
