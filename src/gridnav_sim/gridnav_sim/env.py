"""``GridNav-v0``: the paper's grid world as a gymnasium environment.

Observation ``Box(0, 1, (240,), float32)``, action ``Discrete(8)``. Keywords
``scenario=`` and ``obstacles=`` select a scenario of Tables II-IV;
``layout_seed=`` fixes what the ``fixed-*`` scenarios keep fixed.
``reset(options={"agent": (r, c), "obstacles": [(r, c), ...]})`` poses an
exact layout. ``info`` of ``reset`` carries ``optimal_cost`` (the planner's),
``info`` of ``step`` carries ``success`` and ``collision``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .layouts import LayoutSampler
from gridnav_core.gridworld import GridSpec
from .planner import plan
from .render import ArenaRenderer
from .world import GridWorld


class GridNavEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, scenario: str = "dynamic-dynamic", obstacles: int | str = "random",
                 layout_seed: int | None = 0, render_mode: str | None = None,
                 spec: GridSpec | None = None):
        self.grid = spec or GridSpec.from_config()
        self.scenario = scenario
        self.obstacle_count = self.grid.check_scenario(scenario, obstacles)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; supported: rgb_array")
        self.render_mode = render_mode
        self.layout_seed = layout_seed
        self.observation_space = spaces.Box(0.0, 1.0, (self.grid.n_features,), np.float32)
        self.action_space = spaces.Discrete(self.grid.n_actions)
        self.world = GridWorld(self.grid)
        self._sampler: LayoutSampler | None = None
        self._heading = 0.0
        self._renderer: ArenaRenderer | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if self._sampler is None or seed is not None:
            episode_seed = int(self.np_random.integers(2**63))
            self._sampler = LayoutSampler(self.grid, self.scenario, self.obstacle_count,
                                          self.layout_seed, episode_seed)
        options = options or {}
        unknown = set(options) - {"agent", "obstacles"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; known: agent, obstacles")
        if options:
            if "agent" not in options:
                raise ValueError("reset options must give 'agent' (and may give 'obstacles')")
            agent, obstacles = options["agent"], options.get("obstacles", ())
        else:
            cells, masks = self._sampler.sample(1)
            agent = self.grid.cell(cells[0])
            obstacles = [self.grid.cell(i) for i in np.flatnonzero(masks[0])]
        obs = self.world.reset(agent, obstacles)
        best = plan(self.grid, self.world.agent, self.world.obstacles)  # raises if unsolvable
        self._heading = 0.0
        return obs, {"optimal_cost": best.cost, "optimal_path": best.path, "optimal_actions": best.actions}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in Discrete({self.grid.n_actions})")
        res = self.world.step(int(action))
        if not res.bumped:
            self._heading = self.grid.heading_radians(int(action))
        info = {"success": res.success, "collision": res.collision, "bumped": res.bumped, "cost": res.cost}
        return res.obs, res.reward, res.terminated, res.truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = ArenaRenderer(self.grid)
        return self._renderer.render_cell(self.world.agent, self._heading, self.world.obstacles)
