"""What a training run is asked for (the trainer node's parameters), and the checks of it.

No torch here: the trainer node checks its parameters with these before it imports the trainer,
so a bad parameter is one line within a second, not after torch has loaded.
"""

from __future__ import annotations

from dataclasses import dataclass

from .devices import device_problem


@dataclass
class RunSettings:
    """What to train on and for how long (the trainer node's parameters)."""

    scenario: str = "dynamic-dynamic"
    obstacles: int | str = "random"
    episodes: int = 20000
    preset: str = "fast"
    seed: int = 0
    layout_seed: int = 0          # what the fixed-* scenarios keep fixed
    device: str = "cpu"
    threads: int = 1              # torch threads; 1 keeps small updates steady on 2 cores
    test_episodes: int = 1000
    eval_every: int = 1000        # episodes between test evaluations (0: only eval_at and the end)
    eval_at: tuple[int, ...] = () # extra milestones (a table's rows, a benchmark's grid)
    # With eval_every: evaluations before training and early on, so the curve shows learning.
    eval_early: tuple[int, ...] = (0, 100, 200, 300, 500, 700)
    run_dir: str | None = None
    resume: str = ""              # checkpoint to continue from ("" = fresh start)
    tensorboard: bool = True
    diagonal_past_obstacle: str = ""  # pass | collide; "" = the preset's, else config/gridnav.yaml's
    robot_moves: str = ""             # a bridge of config/robot_moves.yaml; "" = the preset's; "none": grid moves
    checkpoint_every_s: float = 30.0  # seconds between saves of checkpoints/latest.pt, besides evaluations
    # Arenas to train on, as (rows, cols): () = the configured arena only. Each gets the preset's
    # n_envs games side by side; a network whose weights serve any arena (ego_window) is needed.
    train_sizes: tuple[tuple[int, int], ...] = ()
    # The random column's largest obstacle count: 0 = config/gridnav.yaml's (8, the paper's); 24 is three
    # times the paper's density. Training and its test episodes both draw from 1..max_obstacles.
    max_obstacles: int = 0

    def check(self) -> None:
        """ValueError naming the first setting that cannot work."""
        if self.episodes < 1:
            raise ValueError(f"episodes must be positive, got {self.episodes}")
        problem = device_problem(self.device)
        if problem:
            raise ValueError(problem)
        if self.threads < 1:
            raise ValueError(f"threads must be at least 1, got {self.threads}")
        if self.test_episodes < 1:
            raise ValueError(f"test_episodes must be at least 1, got {self.test_episodes}")
        if self.eval_every < 0:
            raise ValueError(f"eval_every must be 0 (evaluate at the end only) or more, got {self.eval_every}")
        if any(m < 0 for m in self.eval_at):
            raise ValueError(f"eval_at milestones must be 0 or more, got {list(self.eval_at)}")
        if not self.checkpoint_every_s > 0:
            raise ValueError(f"checkpoint_every_s must be a positive number of seconds, got {self.checkpoint_every_s}")
        if self.max_obstacles < 0:
            raise ValueError(f"max_obstacles must be 0 (gridnav.yaml's) or more, got {self.max_obstacles}")
        for size in self.train_sizes:
            if len(size) != 2 or not (2 <= size[0] <= 64 and 1 <= size[1] <= 64):
                raise ValueError(f"train_sizes must be (rows, cols) pairs of 2..64 and 1..64, got {size!r}")
