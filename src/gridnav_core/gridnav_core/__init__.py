"""gridnav_core: the contract every gridnav node shares, and the plumbing they all use.

- :mod:`gridnav_core.gridworld`: the grid world's rules and state encoding (the
  ``/grid_state`` wire format), actions and their costs, rewards, episode outcome.
- :mod:`gridnav_core.interfaces`: every topic and service name, its type and its QoS.
- :mod:`gridnav_core.node`: parameters, the discovery default, every node's ``main``.
- :mod:`gridnav_core.config`: finding and reading the YAML configuration.
- :mod:`gridnav_core.image`: ``sensor_msgs/Image`` to numpy and back.

It imports no torch, OpenCV, gymnasium or simulator; only ``node`` imports rclpy.
"""
