"""The simulator contract: encoding, rewards, boundaries, truncation, bad input."""

import numpy as np
import pytest

from gridnav_core import config
from gridnav_core.gridworld import GridSpec, LayoutError
from gridnav_sim.world import GridWorld

SPEC = GridSpec.from_config()
N, NE, E, SE, S, SW, W, NW = range(8)


def test_numbers_come_from_the_yaml():
    cfg = config.load()
    assert (SPEC.rows, SPEC.cols) == (cfg["arena"]["rows"], cfg["arena"]["cols"]) == (8, 10)
    assert SPEC.n_features == 240 and SPEC.n_actions == 8
    assert SPEC.rewards.diagonal == cfg["rewards"]["diagonal"] == -1.41
    assert SPEC.max_steps == cfg["episode"]["max_steps"]


def test_encoding_order_is_cell_major_agent_goal_obstacle():
    state = SPEC.encode((3, 4), [(5, 6), (1, 0)])
    assert state.dtype == np.float32 and state.shape == (240,)
    assert state[3 * (3 * 10 + 4) + 0] == 1          # agent bit of cell (3, 4)
    assert state[3 * (5 * 10 + 6) + 2] == 1          # obstacle bit of (5, 6)
    assert state[3 * (1 * 10 + 0) + 2] == 1          # obstacle bit of (1, 0)
    goal_bits = state[1::3].reshape(8, 10)
    assert goal_bits[0].all() and not goal_bits[1:].any()
    assert state.sum() == 1 + 2 + 10
    assert SPEC.decode(state) == ((3, 4), ((1, 0), (5, 6)))
    assert SPEC.encode((3, 4), [], dtype=np.uint8).dtype == np.uint8


def test_headings_are_clockwise_from_north():
    assert SPEC.deltas.tolist() == [[-1, 0], [-1, 1], [0, 1], [1, 1], [1, 0], [1, -1], [0, -1], [-1, -1]]


@pytest.mark.parametrize("action,reward", [(N, -1.0), (E, -1.0), (S, -1.0), (W, -1.0),
                                           (NE, -1.41), (SE, -1.41), (SW, -1.41), (NW, -1.41)])
def test_move_rewards(action, reward):
    world = GridWorld(SPEC)
    world.reset((4, 4), [])
    res = world.step(action)
    assert res.reward == pytest.approx(reward)
    assert not res.terminated and not res.truncated
    dr, dc = SPEC.deltas[action]
    assert world.agent == (4 + dr, 4 + dc)


def test_obstacle_terminates_with_penalty():
    world = GridWorld(SPEC)
    world.reset((4, 4), [(3, 5)])
    res = world.step(NE)
    assert (res.reward, res.terminated, res.collision, res.success) == (-25.0, True, True, False)
    assert res.obs[3 * (3 * 10 + 5) + 0] == 1  # the agent entered the obstacle cell
    with pytest.raises(RuntimeError):
        world.step(N)


def test_goal_line_terminates_with_bonus_from_any_column():
    for col in (0, 5, 9):
        world = GridWorld(SPEC)
        world.reset((1, col), [])
        res = world.step(N)
        assert (res.reward, res.terminated, res.success, res.collision) == (25.0, True, True, False)
    world.reset((1, 0), [])
    assert world.step(NE).success  # diagonally onto the line


@pytest.mark.parametrize("start,action", [((7, 3), S), ((7, 3), SE), ((4, 0), W), ((4, 9), E),
                                          ((4, 0), NW), ((7, 9), SE), ((7, 0), SW)])
def test_leaving_the_arena_costs_five_and_stays(start, action):
    world = GridWorld(SPEC)
    world.reset(start, [])
    res = world.step(action)
    assert res.reward == -5.0 and res.bumped
    assert world.agent == start and not res.terminated


def test_truncation_at_the_step_limit():
    world = GridWorld(SPEC)
    world.reset((7, 0), [])
    for i in range(SPEC.max_steps):
        res = world.step(S)  # bumps the bottom wall forever
        assert res.truncated == (i == SPEC.max_steps - 1)
        assert not res.terminated
    assert world.done


def test_bad_layouts_name_the_problem():
    world = GridWorld(SPEC)
    with pytest.raises(LayoutError, match="outside"):
        world.reset((8, 0), [])
    with pytest.raises(LayoutError, match="on an obstacle"):
        world.reset((3, 3), [(3, 3)])
    with pytest.raises(LayoutError, match="goal line"):
        world.reset((0, 3), [])
    with pytest.raises(LayoutError, match="outside"):
        world.reset((3, 3), [(2, 11)])
    with pytest.raises(LayoutError, match="pair"):
        world.reset("a", [])
    with pytest.raises(ValueError, match="out of range"):
        world.reset((3, 3), [])
        world.step(8)


def test_bad_scenarios_name_the_problem():
    with pytest.raises(ValueError, match="unknown scenario 'fixed'"):
        SPEC.check_scenario("fixed", 2)
    with pytest.raises(ValueError, match="out of range"):
        SPEC.check_scenario("dynamic-dynamic", 71)
    with pytest.raises(ValueError, match="out of range"):
        SPEC.check_scenario("dynamic-dynamic", -1)
    with pytest.raises(ValueError, match="integer or 'random'"):
        SPEC.check_scenario("dynamic-dynamic", "many")
    assert SPEC.check_scenario("fixed-fixed", "4") == 4


def test_bad_config_names_the_file(tmp_path):
    bad = tmp_path / "gridnav.yaml"
    bad.write_text("arena: [1, 2\n")
    with pytest.raises(config.ConfigError, match="not valid YAML"):
        config.read_yaml(bad)
    bad.write_text("arena: {rows: 8}\n")
    with pytest.raises(config.ConfigError, match="missing"):
        GridSpec.from_config(config.read_yaml(bad))


def test_a_transition_record_round_trips_and_refuses_garbage():
    import pytest
    from gridnav_core import transitions
    spec = GridSpec.from_config()
    t = transitions.Transition(spec.encode((3, 4), [(2, 2)], np.uint8), 7, -1.41, spec.encode((2, 3), [(2, 2)], np.uint8),
                               False, "move", 12, spec.rows, spec.cols, spec.bits_per_cell)
    back = transitions.decode(transitions.encode(t))
    assert (back.action, back.terminal, back.outcome, back.episode, back.rows) == (7, False, "move", 12, 8)
    assert back.reward == pytest.approx(-1.41) and np.array_equal(back.state, t.state)
    assert np.array_equal(back.next_state, t.next_state)
    with pytest.raises(transitions.TransitionError, match="no GNT1 header"):
        transitions.decode(b"hello")
    with pytest.raises(transitions.TransitionError, match="a 8x10x3 record has 498 bytes, got 497"):
        transitions.decode(transitions.encode(t)[:-1])


def test_other_arenas_keep_the_papers_density_and_step_share():
    spec = GridSpec.from_config()
    assert spec.resized(8, 10) == spec
    for rows, cols, most, steps in ((6, 8, 5, 39), (16, 20, 32, 100), (12, 15, 18, 75)):
        other = spec.resized(rows, cols)
        other.validate()
        assert (other.rows, other.cols, other.random_obstacles, other.max_steps) == (rows, cols, (1, most), steps)
        assert other.n_features == 3 * rows * cols
