# bringup: the whole graph, one process per node, from this one file.
#
#   ros2 run gridnav_bringup bringup [--episodes N] [--world grid|physical]
#        [--mode serial|direct] [--policy PATH] [--time-scale K] [--domain-id D]
#        [--namespace /robot1] [--record DIR] [--foxglove [PORT]]
#        [--console [PORT] [--console-bind ADDRESS]]
#        [--camera SOURCE --port /dev/ttyUSB0]
#
#   --record DIR        enables `recorder` below: the session as a rosbag2 bag
#                       (MCAP) in the new folder DIR; started first, stopped last
#   --foxglove [PORT]   enables `viz`: RViz topics and a Foxglove WebSocket
#                       server on PORT (default: config/viz.yaml's, 8765)
#   --console [PORT]    enables `console`: the lab console, a page in a browser
#                       on PORT (default: config/console.yaml's, 8766) that
#                       shows the graph and stops it; its URL, with the token,
#                       is printed at start. --console-bind ADDRESS: where it
#                       listens (default 127.0.0.1, docs/security.md)
#   --onboard           the robot's own camera: the sim renders it, and
#                       `onboard_perception` and `mapper` take perception's place
#   --camera SOURCE --port PORT   the real robot: `camera` on SOURCE (a V4L2
#                       device, a video file or a stream URL) in the sim's
#                       place, the bridge on the robot's serial port PORT; the
#                       episodes come from the agent (/agent/episode)
#
# Options on the command line win over this file. These five and --compose
# are modes, each declared in gridnav_bringup/modes.py. See docs/bringup.md.

# ROS_DOMAIN_ID of every process; null: the environment's (else 0).
domain_id: null
# The agent's policy file; null: the newest runs/*/policy.pt under the
# current folder (what `ros2 run gridnav_agent trainer` writes).
policy: null
# Seconds to wait for the sim to print its serial port (and, with --record,
# for the recorder to record what the bridge waits for).
startup_timeout: 30.0
# Seconds a process gets to exit after SIGINT before it is killed.
shutdown_timeout: 10.0
# The bridge's heartbeat (nodes with `heartbeat: true`): it writes a byte to a pipe of
# bringup's every heartbeat_period seconds from its executor. After heartbeat_timeout
# seconds without one while the bridge is stopped (SIGSTOP: state T), or
# heartbeat_hang_timeout seconds while it runs but does not beat (a hang in a callback;
# a loaded machine alone can keep a healthy process off the CPU for a few tenths of a
# second), bringup sends the stop byte to the robot itself, reports the episode aborted,
# kills the bridge and stops the graph (exit 1). A dead bridge is seen at once.
# Wall-clock seconds, not time-scaled.
heartbeat_period: 0.05
heartbeat_timeout: 0.3
heartbeat_hang_timeout: 1.0

# Started in this order, each with the parameters below (written to a
# temporary ROS parameter file, passed with --ros-args --params-file).
# Per node: name (the output prefix), executable (in the same folder as
# bringup, or on PATH) or command (a list: program and arguments), and
# optionally arguments (a list, after the executable), parameters, modes (the
# sim modes it runs in), enabled, time_scaled (parameters that are durations,
# divided by --time-scale, with their defaults read from the node's own
# parameter file, defaults_file), ros_args (false: a tool, not a node; no
# parameter file), pause_service and record_first (see the agent), heartbeat (see
# the bridge), lifecycle (true: a managed node named as the entry; bringup starts it with
# autostart false, configures it once every node is started, then activates every one,
# and deactivates it before the shutdown's SIGINT; a failed transition stops the graph).
# Placeholders: "{policy}" (the policy file), "{serial_port}" (the sim's
# pseudo-terminal, or --port), "{camera}" (--camera's SOURCE), "{record_dir}"
# (--record's DIR). On shutdown everything but the sim and the recorder stops
# first, so the bridge can still send its stop byte down the sim's serial
# line, then the sim, then the recorder, so the bag keeps it all.
nodes:
  - name: recorder          # --record DIR
    executable: ros2        # ros2_lite's `ros2 bag record`, or a real ros2cli's
    arguments: [bag, record, -o, "{record_dir}", -a]
    ros_args: false
    enabled: false
  - name: sim
    executable: sim
    parameters:
      mode: serial          # --mode
      world: grid           # --world
      time_scale: 1.0       # --time-scale
  - name: camera            # --camera SOURCE (the sim is not started then)
    executable: camera
    enabled: false
    lifecycle: true         # a managed node: see lifecycle above
    parameters:
      source: "{camera}"
  - name: perception
    executable: perception
  - name: onboard_perception  # --onboard (in perception's place)
    executable: onboard_perception
    enabled: false
  - name: mapper            # --onboard: the map and the pose, no overhead view
    executable: mapper
    enabled: false
  - name: agent
    executable: agent
    parameters:
      mode: infer
      policy: "{policy}"    # --policy
    # With --record: held (this std_srvs/SetBool service, true) from its start
    # until the recorder records these topics, then let go, so the bag holds
    # every move (it cannot move before the bridge, started after it, is there).
    pause_service: agent/pause
    record_first: [action, move_done, grid_state, camera/image_raw]
  - name: firebird_bridge
    executable: firebird_bridge
    modes: [serial]
    heartbeat: true         # watched by bringup: see heartbeat_timeout
    lifecycle: true         # a managed node: see lifecycle above
    parameters:
      port: "{serial_port}" # the sim's pseudo-terminal, or --port
    time_scaled: [turn_time_per_45deg, drive_time_per_cell, pause_after_turn, min_turn_time]
    defaults_file: firebird.yaml
  - name: viz               # --foxglove [PORT]
    executable: viz
    enabled: false
  - name: console           # --console [PORT] [--console-bind ADDRESS]
    executable: console
    enabled: false
