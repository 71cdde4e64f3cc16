# Parameters of the lab console (`ros2 run gridnav_viz console`, or `bringup --console`):
# one page in a browser that shows the running graph and stops, releases, pauses, resumes
# and resets it (docs/console.md). Who may use it: a token printed at start in the URL,
# then a session cookie; Host and Origin checked (docs/security.md). The arena's size comes
# from config/gridnav.yaml, the path's rules (jump_cells, min_step_cells, pose_timeout_s)
# from config/viz.yaml; neither is repeated here.
/console:
  ros__parameters:
    # --- the server --------------------------------------------------------
    # TCP port of the page and its WebSocket. -1: any free port (the URL
    # logged at start says which).
    port: 8766
    # Address the server listens on. 127.0.0.1: this machine only (the
    # default). An address of the lab's network, or 0.0.0.0 (every
    # interface), opens it to that network: the token is then all that keeps
    # a stranger from stopping and starting the robot (docs/security.md).
    bind: "127.0.0.1"
    # Further names the page may be opened by (comma-separated: a DNS name of
    # this machine that it does not know itself, a proxy's). The loopback
    # names, the bind address and, with 0.0.0.0, this machine's host names
    # and addresses are always accepted; any other Host header gets 403.
    allowed_hosts: ""
    # --- what goes to the page ---------------------------------------------
    # Times per second the node sends what changed (grid, robot, path,
    # charts, reports); each change redraws part of the page.
    rate_hz: 10.0
    # Times per second it looks for a new camera frame and sends it: above
    # the camera's rate, so each frame goes out soon after it came.
    camera_check_hz: 30.0
    # Width in pixels of the camera picture sent to the page (scaled down,
    # aspect kept; a narrower frame is sent as it is). 0: no camera.
    camera_width: 480
    # JPEG quality 1..100 of the camera picture.
    jpeg_quality: 70
    # Points of each chart: episodes and training evaluations kept (the
    # oldest go), and the path's newest points drawn.
    episode_history: 500
    training_history: 500
    path_points: 500
    # --- the controls ------------------------------------------------------
    # Seconds a control waits for its service's answer before the page is
    # told that none came.
    service_timeout_s: 5.0
    # --- node --------------------------------------------------------------
    # Seconds between two log lines about the same kind of bad message.
    log_throttle_s: 2.0
    # Seconds between two /diagnostics reports of the console; 0: none.
    diagnostics_period_s: 1.0
