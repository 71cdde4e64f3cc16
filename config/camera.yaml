# gridnav_perception's `camera` node: a real overhead camera (or a recorded
# video) on /camera/image_raw and /camera/camera_info, standing in for the
# sim's rendered frames (docs/perception.md, "A real camera"). A ROS 2
# parameter file; override with --ros-args -p name:=value.
/camera:
  ros__parameters:
    # What to read: a V4L2 camera (/dev/video0, or its index: 0), a video
    # file (any format OpenCV's FFmpeg reads: .avi, .mp4, ...; file:// too)
    # or a stream URL (rtsp://, http://...). A camera or stream that is not
    # there yet is retried every retry_period_s; a file that does not exist
    # is an error at start-up (exit status 2).
    source: /dev/video0
    # Frames per second published (at most; a slower camera gives fewer).
    # A file is played at this rate; a camera is asked for it, and frames it
    # delivers between two slots are skipped.
    rate_hz: 15.0
    # Width and height in pixels of the published frames; 0 = as the source
    # gives them (one of them 0: keep the aspect ratio). A camera is asked
    # for this size and resized to it if it delivers another. Must match
    # perception's image_width/image_height.
    width: 0
    # Height in pixels; 0 = as the source gives it (see width).
    height: 0
    # Four-character pixel format asked of a camera, e.g. MJPG (USB 2
    # cameras need it for 1280x720 at 30 fps) or YUYV; "" = its default.
    fourcc: ""
    # A file that ends: true plays it again from the start; false publishes
    # nothing more (the node says so and keeps running).
    loop: true
    # frame_id of the published frames and camera info.
    frame_id: arena_camera
    # Seconds between two attempts to open a camera or stream that is missing
    # or stopped delivering (a file is not retried).
    retry_period_s: 1.0
    # Seconds between two log lines about a source that still cannot be
    # opened for the same reason (the first failure is logged at once).
    log_repeat_s: 30.0
    # The camera_info YAML file (camera_info_manager's format: K and D) that
    # `python -m gridnav_perception.calibrate_lens` wrote for this camera at
    # the published size; published on /camera/camera_info with every frame.
    # The same file is perception's camera_info_file: one file, one source of
    # K and D. A path or file:///path. "": uncalibrated, and
    # /camera/camera_info carries zeros (REP 104).
    camera_info_file: ""
    # Seconds between two /diagnostics reports (source, connected, fps,
    # reconnects); 0 = none.
    diagnostics_period_s: 1.0
    # Lifecycle (docs/perception.md, "A real camera"): true configures and activates
    # the camera at start; bringup gives false and drives the transitions itself.
    autostart: true
