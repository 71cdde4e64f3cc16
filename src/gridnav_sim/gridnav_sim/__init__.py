"""gridnav_sim: the simulator. The paper's grid world (``world``, ``vector``: one and N
environments; ``layouts``: the scenarios; ``planner``: the optimal path), its gymnasium
environment ``GridNav-v0`` (``env``), the overhead picture (``render``), the physical arena
model (``physical``), the arenas of the sim node (``arena``) and the node itself
(``sim_node``, the only module that imports rclpy). The rules themselves are the grid-world
contract of ``gridnav_core.gridworld``. Importing the package registers ``GridNav-v0``."""

import gymnasium as _gym

from gridnav_core.gridworld import GridSpec, Layout, LayoutError

from .planner import UnsolvableLayout, plan

ENV_ID = "GridNav-v0"
if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="gridnav_sim.env:GridNavEnv")

__all__ = ["ENV_ID", "GridSpec", "Layout", "LayoutError", "UnsolvableLayout", "plan"]
