"""The fixed frame 'arena' in which every view of the grid is drawn (no ROS import).

tf2 is not on PyPI, so there is one frame and no transforms. The frame is right-handed with
z up, so RViz and Foxglove draw the arena as seen from above without any setting:

- origin at the arena's corner of column 0 on the start side (the far side from the end
  line): the bottom-left corner of the picture the camera sees;
- x east, along the columns: column c spans x in [c, c + 1) cells;
- y north, towards the end line (row 0): row r spans y in [rows - r - 1, rows - r) cells;
- one cell is ``cell_size_m`` metres (config/gridnav.yaml, 0.25 m).

So cell (r, c)'s centre is at ((c + 0.5) * cell, (rows - r - 0.5) * cell), the goal row (row 0,
along the end line) spans y in [(rows - 1) * cell, rows * cell], and a pose of ``robot_pose`` (x column,
y row, in cells; theta clockwise from north) is at (x * cell, (rows - y) * cell) with yaw
(counter-clockwise from x, as ROS has it) pi / 2 - theta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gridnav_core import config
from gridnav_core.gridworld import GridSpec, cell_size_m

FRAME_ID = "arena"


@dataclass(frozen=True)
class ArenaFrame:
    rows: int
    cols: int
    cell: float               # metres per cell
    robot_radius_m: float     # the round chassis (what the markers draw)
    obstacle_side_m: float    # the side of an obstacle block, centred in its cell
    frame_id: str = FRAME_ID

    @classmethod
    def from_config(cls, spec: GridSpec | None = None) -> "ArenaFrame":
        """The frame of the configured arena: rows, columns and the cell size from config/gridnav.yaml,
        the robot and the blocks from config/arena.yaml (ConfigError when one is missing or not a
        positive number)."""
        spec = spec or GridSpec.from_config()
        data = config.load("arena.yaml")
        cell = cell_size_m()
        return cls(spec.rows, spec.cols, cell, robot_radius_m=_metres(data, "robot", "footprint_radius_m"),
                   obstacle_side_m=_metres(data, "arena", "obstacle_side_m"))

    @property
    def width_m(self) -> float:
        return self.cols * self.cell

    @property
    def height_m(self) -> float:
        return self.rows * self.cell

    def point(self, x_cells: float, y_cells: float) -> tuple[float, float]:
        """A point given as ``robot_pose`` gives it (x column, y row, in cells), in metres."""
        return x_cells * self.cell, (self.rows - y_cells) * self.cell

    def cell_centre(self, cell: tuple[int, int]) -> tuple[float, float]:
        """The centre of cell (r, c), in metres."""
        r, c = cell
        return self.point(c + 0.5, r + 0.5)


def _metres(data, section: str, key: str) -> float:
    try:
        value = data[section][key]
    except (KeyError, TypeError):
        raise config.ConfigError(f"config/arena.yaml must give {section}.{key} (metres)") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise config.ConfigError(f"{section}.{key} in config/arena.yaml must be a positive number of metres, "
                                 f"got {value!r}")
    return float(value)


def yaw_of_heading(theta: float) -> float:
    """A heading clockwise from north (towards row 0), as ``robot_pose`` and ``spec.heading_radians``
    give it, as a yaw in the arena frame (counter-clockwise from x), in (-pi, pi]."""
    yaw = math.pi / 2 - theta
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    return math.pi if yaw == -math.pi else yaw


def quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The yaw of a rotation about z (the inverse of :func:`quaternion`)."""
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
