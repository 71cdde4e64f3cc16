# bringup: the whole graph, one process per node, from this one file.
#
#   ros2 run gridnav_bringup bringup [--episodes N] [--world grid|physical]
#        [--mode serial|direct] [--policy PATH] [--time-scale K] [--domain-id D]
#
# Options on the command line win over this file. See docs/sim.md.

# ROS_DOMAIN_ID of every process; null: the environment's (else 0).
domain_id: null
# The agent's policy file; null: the newest runs/*/policy.pt under the
# current folder (what `ros2 run gridnav_agent trainer` writes).
policy: null
# Seconds to wait for the sim to print its serial port.
startup_timeout: 30.0
# Seconds a process gets to exit after SIGINT before it is killed.
shutdown_timeout: 10.0

# Started in this order, each with the parameters below (written to a
# temporary ROS parameter file, passed with --ros-args --params-file).
# Per node: name (the output prefix), executable (in the same folder as
# bringup, or on PATH) or command (a list: program and arguments), and
# optionally parameters, modes (the sim modes it runs in), enabled, and
# time_scaled (parameters that are durations, divided by --time-scale, with
# their defaults read from the node's own parameter file, defaults_file).
# Placeholders: "{policy}" (the policy file), "{serial_port}" (the sim's
# pseudo-terminal). On shutdown everything but the sim stops first, so the
# bridge can still send its stop byte down the sim's serial line.
nodes:
  - name: sim
    executable: sim
    parameters:
      mode: serial          # --mode
      world: grid           # --world
      time_scale: 1.0       # --time-scale
  - name: perception
    executable: perception
  - name: agent
    executable: agent
    parameters:
      mode: infer
      policy: "{policy}"    # --policy
  - name: firebird_bridge
    executable: firebird_bridge
    modes: [serial]
    parameters:
      port: "{serial_port}"
    time_scaled: [turn_time_per_45deg, drive_time_per_cell, pause_after_turn, min_turn_time]
    defaults_file: firebird.yaml
