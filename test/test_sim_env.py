"""GridNav-v0: registration, gymnasium's checker, posed layouts, rendering."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gridnav_sim  # noqa: F401
from gridnav_core.gridworld import LayoutError
from gridnav_sim.planner import UnsolvableLayout


@pytest.mark.parametrize("scenario,count", [("fixed-fixed", 2), ("fixed-dynamic", 6),
                                            ("dynamic-dynamic", "random")])
def test_check_env_passes(scenario, count):
    env = gym.make("GridNav-v0", scenario=scenario, obstacles=count)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (240,) and env.observation_space.dtype == np.float32
    assert env.action_space.n == 8


def test_reset_poses_an_exact_layout_and_reports_the_optimal_cost():
    env = gym.make("GridNav-v0")
    obs, info = env.reset(seed=0, options={"agent": (5, 5), "obstacles": [(4, 5)]})
    assert info["optimal_cost"] == pytest.approx(5.41)
    assert obs[3 * 55] == 1 and obs[3 * 45 + 2] == 1
    obs, reward, terminated, truncated, info = env.step(0)
    assert (reward, terminated, truncated, info["collision"], info["success"]) == (-25.0, True, False, True, False)


def test_reset_rejects_bad_layouts_by_name():
    env = gym.make("GridNav-v0")
    with pytest.raises(LayoutError, match="on an obstacle"):
        env.reset(options={"agent": (3, 3), "obstacles": [(3, 3)]})
    with pytest.raises(LayoutError, match="outside"):
        env.reset(options={"agent": (9, 3)})
    with pytest.raises(UnsolvableLayout):
        env.reset(options={"agent": (7, 0), "obstacles": [(6, 0), (6, 1), (7, 1)]})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"start": (3, 3)})


def test_constructor_rejects_bad_scenarios():
    with pytest.raises(ValueError, match="unknown scenario"):
        gym.make("GridNav-v0", scenario="static")
    with pytest.raises(ValueError, match="out of range"):
        gym.make("GridNav-v0", obstacles=100)


def test_seeded_resets_repeat():
    env = gym.make("GridNav-v0")
    a = [env.reset(seed=7)[0] for _ in range(1)] + [env.reset()[0] for _ in range(3)]
    b = [env.reset(seed=7)[0] for _ in range(1)] + [env.reset()[0] for _ in range(3)]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_render_shows_board_obstacles_goal_and_robot():
    env = gym.make("GridNav-v0", render_mode="rgb_array")
    env.reset(seed=0, options={"agent": (5, 5), "obstacles": [(2, 2)]})
    frame = env.render()
    assert frame.shape == (512, 640, 3) and frame.dtype == np.uint8
    style = env.unwrapped._renderer.style
    def colour_at(r, c):
        return tuple(frame[int((r + 0.5) * 64), int((c + 0.5) * 64) + 20])
    assert colour_at(2, 2) == style.obstacle_rgb
    assert colour_at(0, 7) == style.goal_rgb
    assert colour_at(6, 6) == style.board_rgb
    # red marker ahead (north) of the centre, blue behind
    cy, cx = int(5.5 * 64), int(5.5 * 64)
    off = int(style.marker_offset_cells * 64)
    assert tuple(frame[cy - off, cx]) == style.marker_front_rgb
    assert tuple(frame[cy + off, cx]) == style.marker_rear_rgb
    env.step(2)  # east: the markers turn with the robot
    frame = env.render()
    cx = int(6.5 * 64)
    assert tuple(frame[cy, cx + off]) == style.marker_front_rgb
