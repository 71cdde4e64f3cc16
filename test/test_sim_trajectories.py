"""Trajectory pictures: their size, that each thing is drawn where its cells are, contact sheets,
and the transfer report's sheet of test episodes."""

import argparse
import json

import numpy as np
import pytest
from matplotlib.colors import to_rgb

from gridnav_core.gridworld import GridSpec
from gridnav_sim import trajectories as tj

SPEC = GridSpec.from_config()
START = (6, 2)
OBSTACLES = [(3, 5), (4, 8)]
PATH = [(2.5, 6.5), (2.5, 5.5), (2.5, 4.5), (2.5, 3.5), (2.5, 2.5), (2.5, 1.5), (2.5, 0.5)]
OPTIMAL = [(6, 7), (5, 7), (4, 7), (3, 7), (2, 7), (1, 7), (0, 7)]   # a column of its own, to find it apart


def rgb(colour):
    return np.array(to_rgb(colour)) * 255


def pixel(image, geo, x, y):
    px, py = geo.to_pixels(x, y)
    return image[int(round(py)), int(round(px))].astype(float)


def near(image, geo, x, y, colour, radius=3, tolerance=40):
    """Some pixel within ``radius`` of cell point (x, y) has ``colour``."""
    px, py = (int(round(v)) for v in geo.to_pixels(x, y))
    patch = image[py - radius:py + radius + 1, px - radius:px + radius + 1].astype(float)
    return bool((np.linalg.norm(patch - rgb(colour), axis=2) < tolerance).any())


def close(a, colour, tolerance=40):
    return float(np.linalg.norm(a - rgb(colour))) < tolerance


@pytest.fixture(scope="module")
def picture():
    return tj.draw_trajectory(SPEC, START, OBSTACLES, PATH, OPTIMAL, "success", title="episode 1")


def test_the_picture_has_the_size_of_its_geometry(picture):
    geo = tj.PictureGeometry.of(SPEC)
    assert picture.shape == (geo.height, geo.width, 3) and picture.dtype == np.uint8
    assert geo.width == geo.left + SPEC.cols * geo.cell_px + geo.right
    bare = tj.draw_trajectory(SPEC, START, OBSTACLES, PATH, OPTIMAL, "success", legend=False, cell_px=30)
    small = tj.PictureGeometry.of(SPEC, cell_px=30, legend=False)
    assert bare.shape == (small.height, small.width, 3) and small.height < geo.height
    wide = GridSpec.from_config().resized(6, 14)
    assert tj.draw_trajectory(wide, (5, 0), [], [(0.5, 5.5)]).shape[1] == tj.PictureGeometry.of(wide).width


def test_the_path_obstacles_goal_row_and_end_line_are_drawn_where_their_cells_are(picture):
    geo = tj.PictureGeometry.of(SPEC)
    # Between two path points (off its dots), on the policy's line.
    for y in (6.0, 4.0, 2.0):
        assert close(pixel(picture, geo, 2.5, y), tj.POLICY_COLOUR, tolerance=60), y
    # The optimal path's dashes run down column 7's centre line.
    assert all(near(picture, geo, 7.5, y, tj.OPTIMAL_COLOUR, radius=6) for y in (5.5, 3.5, 1.5))
    # Obstacles are blocks filling their cells (but the inset).
    for r, c in OBSTACLES:
        for dx, dy in ((0.5, 0.5), (0.2, 0.2), (0.8, 0.75)):
            assert close(pixel(picture, geo, c + dx, r + dy), tj.OBSTACLE_COLOUR), (r, c, dx, dy)
    # An empty cell is board; the goal row is the goal colour; the end line under it black.
    assert close(pixel(picture, geo, 5.3, 6.3), tj.BOARD_COLOUR)
    assert not near(picture, geo, 5.5, 6.5, tj.POLICY_COLOUR, radius=10)
    assert close(pixel(picture, geo, 4.3, 0.3), tj.GOAL_COLOUR)
    assert close(pixel(picture, geo, 5.3, 1.0), "black")
    # The start is its dark disc, the end of a success its star.
    assert close(pixel(picture, geo, START[1] + 0.5, START[0] + 0.5), tj.START_COLOUR)
    assert near(picture, geo, *PATH[-1], tj.OUTCOME_COLOURS["success"])


def test_a_collision_is_marked_where_it_touched():
    path = [(4.5, 6.5), (4.6, 5.6), (4.8, 4.7), (5.05, 4.1)]
    image = tj.draw_trajectory(SPEC, (6, 4), OBSTACLES, path, None, "collision", contact=(5.05, 3.95))
    geo = tj.PictureGeometry.of(SPEC)
    assert close(pixel(image, geo, 5.05, 3.95), tj.OUTCOME_COLOURS["collision"])


def test_a_physical_collision_ends_where_the_robot_touched_with_its_chassis_drawn_round():
    radius = tj.physical_footprint()
    assert 0 < radius < 0.5
    record = {"episode": 4, "outcome": "collision", "moves": 1, "cost": 1.41, "optimal_cost": 5.0, "world": "physical",
              "start": [5, 3], "obstacles": [[4, 4]], "contact": [3.9, 4.8],
              "path": [[3.5, 5.5], [3.9, 4.8], [4.3, 4.3]]}   # the last point: the pose nudged into the cell
    image = tj.draw_record(SPEC, record)
    geo = tj.PictureGeometry.of(SPEC)
    assert close(pixel(image, geo, 3.9, 4.8), tj.OUTCOME_COLOURS["collision"])
    assert near(image, geo, 3.9 - radius, 4.8, tj.OUTCOME_COLOURS["collision"], radius=2)    # the chassis' edge
    assert not near(image, geo, 4.4, 4.2, tj.POLICY_COLOUR, radius=3, tolerance=60)      # not drawn to the nudge


def test_a_record_of_the_sim_is_drawn_from_its_own_fields():
    record = {"episode": 3, "outcome": "timeout", "moves": 50, "cost": 50.0, "optimal_cost": 4.0,
              "start": [4, 1], "obstacles": [[2, 2]], "path": [[1.5, 4.5], [1.52, 3.9], [1.49, 3.5]]}
    image = tj.draw_record(SPEC, record)
    geo = tj.PictureGeometry.of(SPEC)
    assert image.shape == (geo.height, geo.width, 3)
    assert close(pixel(image, geo, 2.5, 2.5), tj.OBSTACLE_COLOUR)
    assert near(image, geo, 1.49, 3.5, tj.OUTCOME_COLOURS["timeout"])
    # An old record without a path still draws (the start alone).
    bare = {k: v for k, v in record.items() if k != "path"}
    assert tj.draw_record(SPEC, bare).shape == image.shape


def test_the_contact_sheet_tiles_the_pictures_in_order_under_a_title_and_over_a_legend():
    tiles = [tj.draw_trajectory(SPEC, START, OBSTACLES, PATH[:k + 2], OPTIMAL, "timeout", title=f"episode {k}",
                                legend=False) for k in range(5)]
    h, w = tiles[0].shape[:2]
    gap = 8
    sheet = tj.contact_sheet(tiles, columns=3, title="a title", gap=gap)
    title_h = sheet.shape[0] - (2 * h + 3 * gap) - tj.legend_band(sheet.shape[1]).shape[0]
    assert title_h > 0 and sheet.shape[1] == 3 * w + 4 * gap
    for k, tile in enumerate(tiles):
        r, c = divmod(k, 3)
        y, x = title_h + gap + r * (h + gap), gap + c * (w + gap)
        assert np.array_equal(sheet[y:y + h, x:x + w], tile), k
    # The sixth place is left blank.
    y, x = title_h + gap + h + gap, gap + 2 * (w + gap)
    assert (sheet[y:y + h, x:x + w] == 255).all()
    assert tj.contact_sheet(tiles[:2], columns=4, legend=False).shape == (h + 2 * gap, 2 * w + 3 * gap, 3)
    with pytest.raises(ValueError):
        tj.contact_sheet([])
    # The legend wraps onto more rows on a narrow sheet rather than running off it.
    assert tj.legend_band(430).shape[0] > tj.legend_band(1700).shape[0]


def test_the_episodes_picked_show_failures_and_successes():
    outcomes = ["success"] * 10 + ["collision", "timeout", "collision"] + ["success"] * 5
    assert tj.pick_episodes(outcomes, 4) == [0, 1, 10, 11]
    assert tj.pick_episodes(outcomes, 1) == [0]
    assert tj.pick_episodes(["collision", "timeout", "success"], 3) == [0, 1, 2]
    assert tj.pick_episodes(["collision"] * 5, 3) == [0, 1, 2]   # too few successes: failures fill in
    assert tj.pick_episodes(["success"] * 2, 6) == [0, 1]


def test_save_png_writes_a_png_and_an_unwritable_place_is_an_oserror(tmp_path, picture):
    from matplotlib.image import imread

    path = tj.save_png(tmp_path / "one.png", picture)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert imread(path).shape[:2] == picture.shape[:2]
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError):
        tj.save_png(tmp_path / "file" / "two.png", picture)


def test_the_transfer_report_draws_test_episodes_and_links_them(tmp_path):
    from gridnav_bringup import transfer

    def record(n, outcome):
        return {"episode": n, "outcome": outcome, "moves": 3, "cost": 3.0, "optimal_cost": 3.0, "start": [3, 4],
                "obstacles": [[1, 1]], "path": [[4.5, 3.5], [4.4, 2.5], [4.3, 1.5], [4.3, 0.7]],
                "contact": [4.3, 1.2] if outcome == "collision" else None}

    zero = transfer.Condition("zero-shot", {"mode": "infer"}, [("test", 3)], seed=1)
    zero.records = [{"phase": "test", "trained": 0, "outcome": o, "episode": record(i + 1, o), "agent_saw": o}
                    for i, o in enumerate(["success", "collision", "success"])]
    tuned = transfer.Condition("fine-tuned", {"mode": "train"}, [("test", 2), ("train", 2), ("test", 2)], seed=2)
    tuned.records = [{"phase": p, "trained": t, "outcome": "success", "episode": record(i + 1, "success"),
                      "agent_saw": "success"} for i, (p, t) in enumerate([("test", 0), ("test", 0), ("train", 1),
                                                                         ("train", 2), ("test", 2), ("test", 2)])]
    tuned.records.append({"phase": "test", "trained": 2, "outcome": "stuck", "episode": None, "agent_saw": None})
    args = argparse.Namespace(arena=None, bridge_aim=None, time_scale=4.0, test_episodes=2, zero_shot_episodes=3)
    transfer.report([zero, tuned], args, tmp_path / "policy.pt", tmp_path, 60.0, argv=[], final=False)
    sheet = tmp_path / "trajectories.png"
    assert sheet.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (tmp_path / "transfer.md").read_text()
    assert "![trajectories](trajectories.png)" in md and "5 test episodes" in md   # zero-shot 3, fine-tuned its last 2
    assert json.loads((tmp_path / "transfer.json").read_text())["results"]["zero-shot"]["records"]
