"""The live view's pure core: the frame, the occupancy grid, the path and when it starts anew,
the markers, the grid's picture, the Foxglove channels and layout, and the parameter file."""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gridnav_core import interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_viz import channels, layout, scene, settings
from gridnav_viz.geometry import ArenaFrame, quaternion, yaw_of_heading, yaw_of_quaternion
from gridnav_viz.scene import PathTracker, VizModel

REPO = Path(__file__).resolve().parent.parent
SPEC = GridSpec.from_config()
FRAME = ArenaFrame.from_config(SPEC)
PX = 24


def state(agent, obstacles):
    return SPEC.encode(agent, obstacles, dtype=np.uint8)


# ------------------------------------------------------------------ frame
def test_the_frame_is_the_configured_arena_with_x_east_and_y_north():
    assert (FRAME.rows, FRAME.cols, FRAME.cell, FRAME.frame_id) == (8, 10, 0.25, "arena")
    assert FRAME.cell_centre((7, 0)) == pytest.approx((0.125, 0.125))          # start side, west: near the origin
    assert FRAME.cell_centre((0, 9)) == pytest.approx((2.375, 1.875))          # goal row, east
    assert FRAME.point(3.0, 8.0) == pytest.approx((0.75, 0.0))                 # robot_pose units -> metres
    # theta clockwise from north; yaw counter-clockwise from x (east)
    for theta, yaw in ((0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2), (-math.pi / 2, math.pi)):
        assert yaw_of_heading(theta) == pytest.approx(yaw)
        assert yaw_of_quaternion(*quaternion(yaw)) == pytest.approx(yaw)


# ------------------------------------------------------------------ occupancy
def test_occupancy_marks_the_obstacle_cells_100_and_the_rest_0_map_rows_running_north():
    obstacles = [(3, 3), (7, 0), (1, 9)]
    m = VizModel(SPEC, FRAME)
    m.on_state(state((6, 2), obstacles), 0.0)
    data = np.array(m.occupancy()).reshape(FRAME.rows, FRAME.cols)   # map row i at y in [i, i+1) cells
    assert sorted(map(tuple, np.argwhere(data == 100))) == sorted((FRAME.rows - 1 - r, c) for r, c in obstacles)
    assert (data == 0).sum() == 80 - 3 and set(np.unique(data)) == {0, 100}
    assert data[0, 0] == 100             # grid (7, 0): the map's first cell, at the origin
    assert VizModel(SPEC, FRAME).occupancy() is None   # nothing seen yet


# ------------------------------------------------------------------ the path
def test_cell_centres_make_the_path_when_no_pose_comes():
    m = VizModel(SPEC, FRAME)
    for t, agent in enumerate([(6, 2), (5, 3), (5, 3), (4, 3)]):
        m.on_state(state(agent, [(2, 2)]), float(t))
    assert [(p.x, p.y) for p in m.path.points] == [(2.5, 6.5), (3.5, 5.5), (3.5, 4.5)]   # the repeat adds nothing
    poses = m.path_poses()
    assert poses[1][:2] == pytest.approx(FRAME.cell_centre((5, 3)))
    assert poses[1][2] == pytest.approx(math.pi / 4)    # reached by a NE step
    assert poses[2][2] == pytest.approx(math.pi / 2)    # by a N step
    assert poses[0][2] == pytest.approx(math.pi / 4)    # the first: the way it left


def test_a_new_layout_starts_a_new_path():
    m = VizModel(SPEC, FRAME)
    m.on_state(state((6, 2), [(2, 2)]), 0.0)
    m.on_state(state((5, 2), [(2, 2)]), 1.0)
    m.take_changes()
    m.on_state(state((5, 2), [(2, 2), (3, 5)]), 2.0)
    assert {scene.PATH, scene.OCCUPANCY} <= m.take_changes()
    assert [(p.x, p.y) for p in m.path.points] == [(2.5, 5.5)]
    assert (m.path.paths, m.path.last_reset) == (2, "new layout")


@pytest.mark.parametrize("pose_first", [True, False])
def test_a_new_episodes_frame_starts_one_new_path_at_its_pose_whichever_comes_first(pose_first):
    # perception sends a frame's pose, then its state: the pose may begin the new path (the episode
    # ended, the robot is elsewhere) before the state says the layout is new, or the other way round
    m = VizModel(SPEC, FRAME)
    for i, y in enumerate((6.5, 5.5, 4.5)):
        m.on_pose(2.5, y, 0.0, i)
        m.on_state(state((int(y), 2), [(2, 2)]), i + 0.01)
    m.on_episode("sim_episode", json.dumps({"episode": 1, "outcome": "timeout", "final_cell": [4, 2]}))
    new_pose, new_state = (lambda: m.on_pose(7.5, 6.5, 0.0, 3.0)), (lambda: m.on_state(state((6, 7), [(3, 3)]), 3.01))
    for step in ((new_pose, new_state) if pose_first else (new_state, new_pose)):
        step()
    assert [(p.x, p.y) for p in m.path.points] == [(7.5, 6.5)]
    assert m.path.paths == 2, m.path.last_reset


def test_a_jump_of_more_than_a_move_starts_a_new_path():
    t = PathTracker(jump_cells=1.5)
    assert t.add(2.5, 6.5) and t.add(3.5, 5.5)     # a diagonal move: 1 cell in x and in y
    t.add(3.5, 3.5)                                # two cells north at once
    assert (len(t.points), t.last_reset) == (1, "jump")


def test_an_episode_end_starts_a_new_path_when_the_robot_shows_up_elsewhere():
    t = PathTracker()
    for y in (6.5, 5.5, 4.5):
        t.add(2.5, y)
    t.episode_ended()
    assert not t.add(2.5, 4.5) and len(t.points) == 3 and t.ended    # still where it ended: same path
    assert t.add(3.5, 5.5)                                           # one cell away, but after the end: new
    assert ([(p.x, p.y) for p in t.points], t.last_reset, t.ended) == ([(3.5, 5.5)], "new episode", False)


def test_the_records_final_cell_is_not_a_new_episode():
    # sim/episode may come before the state that shows the last move: its final_cell says where that is
    m = VizModel(SPEC, FRAME)
    m.on_state(state((2, 4), [(5, 5)]), 0.0)
    m.on_state(state((1, 4), [(5, 5)]), 1.0)
    m.on_episode("sim_episode", json.dumps({"episode": 1, "outcome": "success", "final_cell": [0, 4]}))
    m.on_state(state((0, 4), [(5, 5)]), 2.0)      # the last move, seen after the record
    assert [(p.x, p.y) for p in m.path.points] == [(4.5, 2.5), (4.5, 1.5), (4.5, 0.5)]
    m.on_state(state((6, 4), [(5, 5)]), 3.0)      # the next start
    assert [(p.x, p.y) for p in m.path.points] == [(4.5, 6.5)] and m.path.last_reset == "new episode"


def test_an_episode_end_heard_before_any_path_is_ignored():
    # sim/episode is latched (keep last 100): a viz that starts late hears old episodes first
    m = VizModel(SPEC, FRAME)
    for i in range(3):
        m.on_episode("sim_episode", json.dumps({"episode": i + 1, "outcome": "timeout"}))
    m.on_state(state((6, 2), []), 0.0)
    m.on_state(state((5, 2), []), 1.0)
    assert len(m.path.points) == 2 and m.path.paths == 1


def test_poses_make_the_path_while_they_come_and_cell_centres_when_they_stop():
    m = VizModel(SPEC, FRAME, min_step_cells=0.05, pose_timeout_s=1.0)
    m.on_pose(2.5, 6.5, 0.0, 0.0)
    m.on_state(state((6, 2), []), 0.01)
    m.on_pose(2.51, 6.49, 0.0, 0.03)       # at rest: closer than min_step
    m.on_pose(2.5, 6.2, 0.0, 0.06)
    m.on_state(state((6, 2), []), 0.07)    # a state while poses come adds no point
    assert [(p.x, p.y, p.theta) for p in m.path.points] == [(2.5, 6.5, 0.0), (2.5, 6.2, 0.0)]
    assert m.robot() == (2.5, 6.2, 0.0)
    m.on_pose(2.5, 6.2, math.pi / 2, 0.1)  # turning on the spot: the last point takes the new heading
    assert m.path.points[-1].theta == pytest.approx(math.pi / 2) and len(m.path.points) == 2
    assert m.path_poses()[-1][2] == pytest.approx(0.0)          # facing east
    m.on_state(state((5, 2), []), 5.0)     # no pose for 4.9 s: the cell centre
    assert (m.path.points[-1].x, m.path.points[-1].y) == (2.5, 5.5) and m.robot() == (2.5, 5.5, None)


def test_a_path_keeps_at_most_max_points():
    t = PathTracker(max_points=5, min_step_cells=0.0)
    for i in range(12):
        t.add(1.0 + 0.1 * i, 6.5)
    assert len(t.points) == 5 and t.points[0].x == pytest.approx(1.7)


# ------------------------------------------------------------------ markers
def test_the_heading_arrow_points_along_each_actions_move():
    m = VizModel(SPEC, FRAME)
    m.on_state(state((4, 4), []), 0.0)
    for k in range(SPEC.n_actions):
        m.on_action(k)
        arrows = [s for s in m.shapes() if s.ns == "action"]
        assert len(arrows) == 1
        a = arrows[0]
        dr, dc = SPEC.deltas[k]
        expected = np.array([dc, -dr], float) / math.hypot(dr, dc)   # a column step is +x, a row step -y
        assert [math.cos(a.yaw), math.sin(a.yaw)] == pytest.approx(expected.tolist(), abs=1e-9), SPEC.headings[k]
        assert (a.x, a.y) == pytest.approx(FRAME.cell_centre((4, 4)))
    assert scene.action_yaw(SPEC, 0) == pytest.approx(math.pi / 2)   # N is +y


def test_markers_show_the_goal_row_the_obstacles_and_the_robot():
    m = VizModel(SPEC, FRAME)
    assert [s.ns for s in m.shapes()] == ["goal"]                    # before anything is seen
    m.on_state(state((6, 2), [(3, 3), (4, 5)]), 0.0)
    by_ns = {}
    for s in m.shapes():
        by_ns.setdefault(s.ns, []).append(s)
    goal = by_ns["goal"][0]
    assert (goal.kind, goal.x, goal.y) == ("cube", pytest.approx(1.25), pytest.approx(1.875))
    assert goal.size[:2] == pytest.approx((2.5, 0.25))
    assert sorted((round(s.x, 3), round(s.y, 3)) for s in by_ns["obstacles"]) == sorted(
        tuple(round(v, 3) for v in FRAME.cell_centre(o)) for o in [(3, 3), (4, 5)])
    assert [s.id for s in by_ns["obstacles"]] == [0, 1]
    robot = by_ns["robot"][0]
    assert robot.kind == "cylinder" and (robot.x, robot.y) == pytest.approx(FRAME.cell_centre((6, 2)))
    assert "action" not in by_ns and "facing" not in by_ns         # no action yet, no pose
    assert [s.ns for s in m.shapes(show_obstacles=False)] == ["goal", "robot"]
    m.on_pose(2.5, 6.5, math.pi / 2, 0.1)
    facing = [s for s in m.shapes() if s.ns == "facing"][0]
    assert facing.yaw == pytest.approx(0.0)                         # theta east = yaw 0


# ------------------------------------------------------------------ the picture
def test_the_grid_picture_shows_goal_row_obstacles_agent_and_its_next_heading():
    obstacles = [(3, 3), (7, 9)]
    img = scene.grid_picture(SPEC, state((6, 2), obstacles), action=2, pixels_per_cell=PX)   # heading E
    assert img.shape == (8 * PX, 10 * PX, 3) and img.dtype == np.uint8
    at = lambda cell, dx=0.5, dy=0.5: tuple(img[scene.pixel_of(cell, PX, dx, dy)])   # noqa: E731
    assert at((0, 5)) == scene.GOAL_RGB
    assert at((3, 3)) == scene.OBSTACLE_RGB and at((7, 9)) == scene.OBSTACLE_RGB
    assert at((5, 5)) == scene.FREE_RGB
    assert at((6, 2), 0.5, 0.62) == scene.AGENT_RGB            # the disc, below its centre
    assert at((6, 2), 0.92, 0.5) == scene.ACTION_RGB           # the stroke east, beyond the disc
    assert at((6, 2), 0.08, 0.5) == scene.FREE_RGB             # nothing west
    assert tuple(img[3 * PX, 4 * PX + 5]) == scene.GRID_RGB    # the line between rows 2 and 3
    assert tuple(img[-1, 7]) == scene.GRID_RGB
    north = scene.grid_picture(SPEC, state((6, 2), obstacles), action=0, pixels_per_cell=PX)
    assert tuple(north[scene.pixel_of((6, 2), PX, 0.5, 0.08)]) == scene.ACTION_RGB   # towards row 0: up
    nothing = scene.grid_picture(SPEC, None, pixels_per_cell=PX)
    assert tuple(nothing[scene.pixel_of((0, 0), PX)]) == scene.GOAL_RGB
    assert tuple(nothing[scene.pixel_of((3, 3), PX)]) == scene.FREE_RGB


# ------------------------------------------------------------------ the inputs
def test_bad_inputs_are_refused_with_what_is_wrong():
    m = VizModel(SPEC, FRAME)
    with pytest.raises(scene.InputError, match="must carry 8 values"):
        m.on_q_values([1.0, 2.0], ["headings"])
    with pytest.raises(scene.InputError, match="labelled 'headings'"):
        m.on_q_values([0.0] * 8, ["rows"])
    with pytest.raises(scene.InputError, match="is not JSON"):
        m.on_episode("agent_episode", "{nope")
    with pytest.raises(scene.InputError, match="must be a JSON object"):
        m.on_episode("agent_episode", "[1, 2]")
    with pytest.raises(scene.InputError, match="not a heading 0..7"):
        m.on_action(8)
    with pytest.raises(scene.InputError, match="not finite"):
        m.on_pose(float("nan"), 1.0, 0.0, 0.0)
    assert m.q is None and m.action is None and m.pose is None and not m.episodes


def test_the_q_record_says_the_greedy_heading_and_the_last_action():
    m = VizModel(SPEC, FRAME)
    assert m.q_record() is None
    m.on_q_values([0.1, 0.9, float("nan"), 0.9, -1, 0, 0, 0], ["headings"])
    m.on_action(3)
    record = m.q_record()
    assert record["q"][2] is None and record["greedy"] == 1 and record["action"] == 3
    assert record["headings"] == list(SPEC.headings)
    assert m.action_record() == {"action": 3, "heading": "SE", "heading_deg": 135.0}
    json.dumps(record, allow_nan=False)


# ------------------------------------------------------------------ Foxglove channels and layout
def test_foxglove_channels_are_named_after_the_graphs_topics_under_the_namespace():
    specs = channels.channel_specs("/robot1")
    assert specs["camera"].topic == ifc.CAMERA_IMAGE.absolute("/robot1") == "/robot1/camera/image_raw"
    assert specs["grid_image"].topic == "/robot1/grid_state/image"
    assert specs["scene"].topic == "/robot1/viz/markers" and specs["status"].topic == "/robot1/firebird/status"
    assert len({s.topic for s in specs.values()}) == len(specs) == 10
    assert "camera" not in channels.channel_specs(camera=False)
    assert channels.channel_specs(jpeg=True)["camera"].schema == "foxglove.CompressedImage"


def test_the_layout_file_is_the_generated_one_and_opens_every_channel():
    doc = json.loads((REPO / "docs" / "foxglove_layout.json").read_text())
    assert doc == layout.layout(), "regenerate: python -m gridnav_viz.layout --write docs/foxglove_layout.json"
    text = json.dumps(doc["configById"])
    for spec in channels.channel_specs().values():
        if spec.key != "action":   # the action shows in the state transitions and the Q record
            assert f'"{spec.topic}' in text, spec.topic

    def panel_ids(node):
        return [node] if isinstance(node, str) else panel_ids(node["first"]) + panel_ids(node["second"])
    assert sorted(panel_ids(doc["layout"])) == sorted(doc["configById"])


def test_the_foxglove_scene_has_every_entity_every_time():
    from gridnav_viz.foxglove_view import SCENE_ENTITIES, scene_entities, scene_update
    m = VizModel(SPEC, FRAME)
    m.on_state(state((6, 2), [(3, 3)]), 0.0)
    m.on_action(1)
    entities = scene_entities(m.shapes())
    assert list(entities) == list(SCENE_ENTITIES)
    assert len(entities["obstacles"]["cubes"]) == 1 and len(entities["robot"]["cylinders"]) == 1
    assert len(entities["action"]["arrows"]) == 1
    assert not any(entities["facing"].values())     # no pose: an empty entity, clearing the last one
    encoded = scene_update(m.shapes(), "arena").encode()
    assert all(ns.encode() in encoded for ns in SCENE_ENTITIES) and b"arena" in encoded


# ------------------------------------------------------------------ parameters and imports
def test_every_parameter_has_a_default_with_a_comment_and_bad_values_are_named():
    text = (REPO / "config" / "viz.yaml").read_text()
    lines = text.splitlines()
    found = {}
    for i, line in enumerate(lines):
        m = re.match(r"^    (\w+):", line)
        if m:
            found[m.group(1)] = i
            assert lines[i - 1].strip().startswith("#"), f"{m.group(1)} has no comment above it"
    assert set(found) == set(settings.DESCRIPTIONS)
    from gridnav_core import config
    from types import SimpleNamespace
    good = SimpleNamespace(**config.ros_parameters("viz.yaml", "viz"))
    assert settings.check(good) == []
    for name, value, phrase in (("rate_hz", 0.0, "rate_hz must be a positive number"),
                                ("foxglove_port", 70000, "foxglove_port must be a TCP port"),
                                ("foxglove_jpeg_quality", 101, "JPEG quality 1..100"),
                                ("max_path_points", 1, "at least 2"),
                                ("min_step_cells", -1.0, "0 or more"),
                                ("foxglove_host", " ", "foxglove_host must name an address")):
        bad = SimpleNamespace(**{**vars(good), name: value})
        assert any(phrase in p for p in settings.check(bad)), name


def test_the_core_needs_no_ros_and_the_node_no_simulator_agent_or_torch():
    checks = {"gridnav_viz.scene": ("rclpy", "foxglove", "cv2", "gridnav_sim", "torch"),
              "gridnav_viz.channels": ("rclpy", "foxglove"),
              "gridnav_viz.settings": ("rclpy", "foxglove"),
              "gridnav_viz.foxglove_view": ("rclpy", "cv2", "gridnav_sim", "torch"),
              "gridnav_viz.viz_node": ("gymnasium", "torch", "gridnav_sim", "gridnav_agent", "cv2")}
    for module, heavy in checks.items():
        code = f"import sys, {module}; print(sorted(m for m in {heavy!r} if m in sys.modules))"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip() == "[]", f"importing {module} loaded {out.stdout.strip()}"


def test_the_on_board_model_grows_its_obstacles_on_one_path_shows_the_map_and_the_true_pose():
    from gridnav_core.onboard import OnboardLayout
    layout = OnboardLayout(SPEC)

    def onboard(agent, obstacles=(), seen=()):
        return layout.encode(agent, obstacles, [agent, *obstacles, *seen], dtype=np.uint8)

    m = VizModel(SPEC, FRAME)
    m.on_onboard_state(onboard((6, 2), [(5, 2)]), 0.0)
    m.on_onboard_state(onboard((5, 1), [(5, 2), (4, 1)], [(6, 2)]), 1.0)   # more seen: the same episode
    assert [p.cell for p in m.path.points] == [(6, 2), (5, 1)] and m.obstacles == ((4, 1), (5, 2))
    picture = m.picture(4)
    assert tuple(picture[4 * 7 + 2, 4 * 9 + 2]) == scene.UNSEEN_RGB      # a cell not seen yet is darker
    assert tuple(picture[4 * 6 + 2, 4 * 2 + 2]) == scene.FREE_RGB        # the start, stood on
    m.on_onboard_state(onboard((6, 7)), 2.0)                            # a new map: a new path
    assert [p.cell for p in m.path.points] == [(6, 7)]
    known = [-1] * (SPEC.rows * SPEC.cols)
    known[3] = 100
    m.on_map(SPEC.cols, SPEC.rows, known)
    assert m.occupancy() == known and scene.OCCUPANCY in m.take_changes()
    with pytest.raises(scene.InputError, match="a map of 4x4 cells"):
        m.on_map(4, 4, [0] * 16)
    m.on_pose(7.4, 6.6, 0.1, 3.0)
    m.on_true_pose(7.5, 6.5, 0.0)
    truth = [s for s in m.shapes() if s.ns == "truth"]
    assert [s.kind for s in truth] == ["cylinder", "arrow"]
    assert (truth[0].x, truth[0].y) == pytest.approx(FRAME.point(7.5, 6.5))
    assert channels.channel_specs(onboard=True)["true_pose"].topic == "/sim/pose"
    assert "true_pose" not in channels.channel_specs()
