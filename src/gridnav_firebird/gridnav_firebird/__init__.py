"""gridnav_firebird: the Firebird V 2560's stock serial firmware, both ends of the line.

``protocol`` (which byte means what; the echo), ``motion`` (an action as timed bytes),
``link`` (the serial port), ``bridge_node`` (the ``firebird_bridge`` node) and ``emulator``
(the robot's end of the line on a pseudo-terminal, which the sim runs). Only
``bridge_node`` imports rclpy."""
