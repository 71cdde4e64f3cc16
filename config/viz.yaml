# Parameters of the viz node (`ros2 run gridnav_viz viz`): the live view of the graph.
# It publishes viz/occupancy, viz/path and viz/markers in the fixed frame 'arena' for RViz
# and serves a Foxglove WebSocket (docs/live_view.md). The arena's size comes from
# config/gridnav.yaml and its cell size in metres from config/arena.yaml; neither is
# repeated here.
/viz:
  ros__parameters:
    # --- the RViz topics ---------------------------------------------------
    # Times per second the node publishes what changed (occupancy, path,
    # markers; the Foxglove channels too). Messages are stored as they come
    # and shown at the next tick, so a 30 Hz pose stream costs at most this.
    rate_hz: 10.0
    # Draw the obstacles as green cubes in viz/markers too (the occupancy
    # grid shows them flat).
    show_obstacles: true
    # --- the path ----------------------------------------------------------
    # A step longer than this, in cells, in x or in y, between two points of
    # the path means the robot was put somewhere else: a new path begins. A
    # move is at most one cell.
    jump_cells: 1.5
    # Points closer than this to the last one, in cells, are not added (a
    # robot at rest is seen again in every camera frame).
    min_step_cells: 0.05
    # The most points one path keeps; the oldest go first.
    max_path_points: 2000
    # A grid state with no robot_pose at most this many seconds before it is
    # drawn at the agent cell's centre instead of the pose.
    pose_timeout_s: 1.0
    # --- Foxglove ----------------------------------------------------------
    # TCP port of the Foxglove WebSocket server. 0: no server; -1: any free
    # port (the node logs the one it got).
    foxglove_port: 8765
    # Address the server listens on. 127.0.0.1: this machine only (the
    # default, as the ROS graph is; docs/security.md). 0.0.0.0: every
    # interface, so anyone on the network can watch.
    foxglove_host: "127.0.0.1"
    # Camera frames (camera/image_raw) sent to Foxglove per second at most;
    # the newest frame goes, the rest are dropped. 0: no camera channel. The
    # node reads the camera only while a Foxglove client watches it.
    foxglove_image_hz: 10.0
    # 0: camera frames go as they are (raw bgr8/rgb8, about 1 MB each at
    # 640x512); 1..100: as JPEG of this quality (about 30 kB at 80), for a
    # Foxglove that watches over a network.
    foxglove_jpeg_quality: 0
    # Pixels per cell of the grid state's picture (/grid_state/image).
    grid_pixels_per_cell: 24
    # --- node --------------------------------------------------------------
    # Seconds between two log lines about the same kind of bad message.
    log_throttle_s: 2.0
    # --- the on-board graph -----------------------------------------------
    # true: show the on-board graph (bringup --onboard sets it): what the robot
    # knows (onboard/grid_state, its unseen cells darker), the mapper's map as
    # viz/occupancy (unknown cells included), the sim's true pose (sim/pose)
    # beside the estimate, and onboard/image_raw as the camera.
    onboard: false
