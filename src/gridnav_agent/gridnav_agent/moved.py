"""Where the commands that used to live in gridnav_agent went (the old names still answer)."""

import sys


def transfer() -> int:
    print("transfer moved to the bringup package, which starts whole graphs: "
          "ros2 run gridnav_bringup transfer [options]", file=sys.stderr)
    return 2
