# Firebird V 2560 serial bridge (gridnav_firebird, node firebird_bridge).
#
# The robot runs NEX Robotics' stock serial firmware: 9600 baud 8N1, one ASCII
# byte per motor command, every byte echoed back. See docs/firebird.md.
#
# The byte_* entries are also read by the robot-side firmware emulator
# (gridnav_firebird.emulator, which the sim runs), so the bridge and the emulated
# robot always agree: this file is the one source of truth for the byte map.
#
# On the command line, quote the bytes so ROS reads a string, not a number:
#   firebird_bridge --ros-args -p port:=/dev/ttyUSB1 -p "byte_stop:='5'"
/firebird_bridge:
  ros__parameters:
    # Serial device of the robot: the USB cable (FTDI, usually /dev/ttyUSB0) or
    # an XBee/ZigBee adapter on the PC side. A /dev/serial/by-id/... path survives
    # re-plugging into another USB socket. May not exist yet: the bridge retries.
    port: /dev/ttyUSB0
    # Baud rate (bit/s) of the firmware's UART; 8 data bits, no parity, 1 stop bit.
    baud: 9600

    # Motor command bytes, each a string of exactly one character (its code,
    # 0..255, is the byte; "\x05" writes a control byte). Stock firmware: the
    # numeric keypad layout below. Spin left/right turn in place.
    byte_forward: "8"
    byte_back: "2"
    byte_left: "4"     # spin anticlockwise
    byte_right: "6"    # spin clockwise
    byte_stop: "5"

    # Calibration (seconds). Open loop: the firmware has no odometry, so the
    # bridge turns and drives for a time. Measure on the arena floor, with the
    # batteries charged (speed drops as they run down), see docs/firebird.md:
    #  turn_time_per_45deg: send "6", wait T, send "5" for several T; the angle
    #    turned (protractor, or the overhead camera's heading) is A degrees;
    #    turn_time_per_45deg = 45 * T / A. Repeat with "4"; use the mean.
    #  drive_time_per_cell: send "8", wait T, send "5"; the distance driven
    #    (ruler or tape) is D cm and a cell is C cm wide;
    #    drive_time_per_cell = T * C / D.
    # The defaults are the ideal robot of config/arena.yaml (75 RPM motors at
    # full PWM, 51 mm wheels 149.5 mm apart, 25 cm cells): 45 degrees of spin
    # take (pi/4) / (2 * 0.2003 m/s / 0.1495 m) = 0.293 s and one cell of
    # driving 0.25 m / 0.2003 m/s = 1.248 s (test_sim_robot checks that the
    # two files agree). A real robot must be calibrated.
    turn_time_per_45deg: 0.293
    drive_time_per_cell: 1.248
    # Pause (s, stopped) between the turn and the drive, so the drive starts from
    # rest and the spin's momentum does not bend it. 0 drives straight on.
    pause_after_turn: 0.2
    # Turns shorter than this (s) are skipped: the geared motors hardly move on a
    # shorter pulse, so the small heading error is left as it is.
    min_turn_time: 0.05
    # Heading (radians, clockwise from north = towards row 0) the robot is placed
    # with at start-up; dead reckoning starts from it until a /robot_pose arrives.
    initial_heading: 0.0

    # Safety.
    # Watchdog (s): once no action has come for this long and no move is being
    # played, a stop byte is sent, and again every cmd_timeout while idle (a
    # lost or garbled stop must not leave the robot driving). A move still
    # unfinished cmd_timeout after its planned end is stopped too.
    cmd_timeout: 1.0
    # Seconds between attempts to open a missing or dropped port (one error
    # line per attempt).
    reconnect_period: 1.0
    # Age (s) up to which a /robot_pose is trusted for the heading of the next
    # move; an older pose, or none, and the dead-reckoned heading is used.
    pose_timeout: 0.5
    # heading: turn to the action's heading, drive one cell (1.41 on diagonals), as the
    # paper's robot does. cell_centre: turn and drive to the centre of the action's cell
    # from the position in /robot_pose, which takes out the sideways drift of earlier moves
    # (without a fresh pose, the move is planned as for heading).
    aim: heading
    # Seconds between two writes of the motion byte in force during a move (0: each
    # byte once, as the stock firmware needs). For a firmware with a command timeout
    # (it stops the motors after a silence; docs/firebird.md, "Safety"): keep this at
    # most half that timeout, so a healthy move is never cut and a frozen PC stops it.
    resend_period: 0.2
    # The drive check (cells; 0 = off): after a drive that moved the measured position
    # at least this far, a displacement more than 90 degrees from the heading the bridge
    # drove on engages the emergency stop. The heading is wrong then: a camera whose
    # frames are bgr8 labelled rgb8, a marker mounted backwards, or motors wired in reverse.
    heading_check_min_cells: 0.3
    # Turn, look, drive (bringup --onboard): an action whose heading the robot
    # does not face only turns it there (then the agent looks and confirms); one
    # it faces drives. false: every action turns and drives (the overhead graph).
    turn_look_drive: false

    # Seconds between two /diagnostics reports (port, connected, moves,
    # errors, last byte, emergency stop); 0 = none.
    diagnostics_period_s: 1.0

    # Lifecycle (docs/firebird.md, "States"): true configures and activates the bridge
    # at start, as `ros2 run` users expect; bringup gives false and drives the
    # transitions itself (configure, activate; deactivate before the shutdown).
    autostart: true
