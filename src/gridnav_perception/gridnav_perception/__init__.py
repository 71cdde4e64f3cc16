"""gridnav_perception: overhead camera image to the grid state and the robot pose, by OpenCV
colour segmentation. ``settings`` (the parameters and their checks), ``extractor`` (the
algorithm), ``perception_node`` (the node), ``calibrate`` (a command to check a camera)."""
