# gridnav_sim's `sim` node: the arena, its overhead camera and the robot in
# one process, standing in for the real arena (docs/sim.md). A ROS 2
# parameter file; override with --ros-args -p name:=value.
/sim:
  ros__parameters:
    # Scenario of the paper's Tables II-IV: fixed-fixed, fixed-dynamic or
    # dynamic-dynamic (what stays the same from one episode to the next).
    scenario: dynamic-dynamic
    # Obstacles per layout: an integer (0..69) or "random" (a count drawn
    # uniformly from config/gridnav.yaml's random_obstacles range).
    obstacles: random
    # Seed of what a fixed-* scenario keeps fixed (its obstacles, and in
    # fixed-fixed its start).
    layout_seed: 0
    # Seed of everything drawn while running: the layouts of each episode,
    # the physical robot's and camera's noise. -1: a fresh seed every run.
    seed: 0
    # direct: the sim takes /action itself and moves the robot one grid step
    # (GridSpec.transition), publishing /move_done. serial: it opens a
    # pseudo-terminal that behaves like the Firebird V's serial firmware and
    # moves the robot only by the motor bytes arriving there (the bridge's).
    mode: serial
    # grid: the ideal motion model and a perfect camera (the grid world in
    # continuous form). physical: the noisy robot and camera of
    # config/arena.yaml, collisions by the robot's footprint. In direct mode
    # only the camera differs.
    world: grid
    # Camera frames per second of wall time (/camera/image_raw).
    camera_rate: 15.0
    # overhead: the arena's overhead camera on camera/image_raw (the paper's).
    # onboard: the robot's own forward camera (config/onboard.yaml) on
    # onboard/image_raw and onboard/camera_info instead, rendered off the
    # executor's thread (a frame costs about 80 ms); turns count as moves
    # (turn, look, drive) and each episode's start goes out on initial_pose.
    # Serial mode only.
    camera: overhead
    # Speed-up of the world against the wall clock (1 = real time): robot
    # speeds are multiplied by it, latencies, lag, the direct mode's
    # move_duration and the reset pause divided by it. The bridge's durations
    # must be divided by the same factor (bringup --time-scale does both).
    time_scale: 1.0
    # Start the next episode by itself once one has ended, after reset_pause.
    auto_reset: true
    # Seconds (at time_scale 1) the final state of an episode stays in view
    # before the next starts, so the agent sees how it ended; at least three
    # camera frames.
    reset_pause: 2.0
    # Episodes after which auto_reset stops starting new ones (0: no limit);
    # /reset still starts one.
    max_episodes: 0
    # Direct mode: seconds (at time_scale 1) a move is animated over, turn
    # then drive, before /move_done; 0 jumps at once.
    move_duration: 0.3
    # Serial mode: how often (Hz) the pseudo-terminal is read; every command
    # byte is stamped with the time of the read that found it.
    poll_rate: 100.0
    # Serial mode: the emulated firmware's command timeout (s, wall clock): the motors
    # stop by themselves once no byte has come for this long while they run. 0: none,
    # as the stock firmware (a motion byte stays in force). docs/firebird.md, "Safety".
    firmware_command_timeout_s: 0.0
    # Seconds between two log lines about the same kind of refused input.
    log_throttle_s: 1.0
    # Seconds between two /diagnostics reports (mode, world, episode, moves);
    # 0 = none.
    diagnostics_period_s: 1.0
