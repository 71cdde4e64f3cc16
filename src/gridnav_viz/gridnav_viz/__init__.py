"""gridnav_viz: eyes on the running graph. ``geometry`` (the fixed frame 'arena'), ``scene``
(grid states, poses, actions and episodes to an occupancy grid, a path, markers and a small
picture; no ROS), ``channels`` and ``layout`` (the Foxglove channels and a layout that opens
them), ``foxglove_view`` (the Foxglove WebSocket server), ``viz_node`` (the node)."""
