"""The physical arena model: the robot (``robot``), the arena's rules in continuous space
(``arena``) and the overhead camera's imperfections (``camera``). Pure Python, numpy and
OpenCV; ``config/arena.yaml`` holds its numbers, in two worlds: ``grid`` (the ideal robot and
camera, the grid world in continuous form) and ``physical`` (deliberately unlike it)."""
