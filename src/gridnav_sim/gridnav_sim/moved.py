"""Where the commands that used to live in gridnav_sim went (the old names still answer)."""

import sys


def bringup() -> int:
    print("bringup moved to its own package: ros2 run gridnav_bringup bringup [options] "
          "(this package depends on nothing above it)", file=sys.stderr)
    return 2
