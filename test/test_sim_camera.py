"""The camera noise model (gridnav_sim.camera) against gridnav_perception's extractor.

The physical camera must still give the right grid state most of the time; a
frame that gives none (a missed marker) is allowed, a wrong state hardly ever.
The measured rates are printed (pytest -s) as well as checked.
"""

import math

import numpy as np
import pytest

from gridnav_perception.extractor import GridExtractor
from gridnav_sim.physical.camera import CameraModel, CameraNoise, marker_discs
from gridnav_core.config import ConfigError
from gridnav_sim.layouts import LayoutSampler
from gridnav_core.gridworld import GridSpec
from gridnav_sim.render import ArenaRenderer

SPEC = GridSpec.from_config()
RENDERER = ArenaRenderer(SPEC)
EXTRACTOR = GridExtractor()
PHYSICAL = CameraNoise.from_config("physical")
BODY = RENDERER.style.robot_body_rgb


def scenes(n, seed):
    """Random layouts with the robot anywhere in its cell but 0.15 cells off the edges, any heading."""
    rng = np.random.default_rng(seed)
    agents, masks = LayoutSampler(SPEC, "dynamic-dynamic", "random", episode_seed=seed).sample(n)
    for a, m in zip(agents, masks):
        r, c = SPEC.cell(a)
        x, y = c + rng.uniform(0.15, 0.85), r + rng.uniform(0.15, 0.85)
        yield (r, c), [SPEC.cell(i) for i in np.flatnonzero(m)], x, y, rng.uniform(0, 2 * math.pi)


def through(camera, x, y, heading, obstacles, dt=1 / 15):
    clean = RENDERER.render(x, y, heading, obstacles)
    frame = camera.apply(clean, dt, marker_discs(RENDERER, x, y, heading), BODY)
    return clean, EXTRACTOR.extract(np.ascontiguousarray(frame[:, :, ::-1]))  # the renderer's RGB -> BGR


def test_the_ideal_camera_changes_nothing():
    camera = CameraModel(CameraNoise.from_config("grid"), seed=0)
    assert camera.noise.is_ideal and not PHYSICAL.is_ideal
    frame = RENDERER.render(3.5, 4.5, 1.0, [(2, 2)])
    out = camera.apply(frame, 0.1, marker_discs(RENDERER, 3.5, 4.5, 1.0), BODY)
    assert out is not frame and np.array_equal(out, frame)


def test_physical_camera_still_gives_the_right_grid_most_of_the_time():
    frames = 400
    camera = CameraModel(PHYSICAL, seed=1)
    exact = wrong = 0
    missing = {"marker missed": 0, "other": 0}
    changed = []
    for cell, obstacles, x, y, heading in scenes(frames, seed=2):
        clean, detection = through(camera, x, y, heading, obstacles)
        if detection is None:
            missing["marker missed" if camera.last.missed else "other"] += 1
        elif np.array_equal(detection.state, SPEC.encode(cell, obstacles, np.uint8)):
            exact += 1
        else:
            wrong += 1
        if len(changed) < 50:
            changed.append(np.abs(camera.apply(clean, 0.0).astype(int) - clean).mean())
    print(f"\nphysical camera, {frames} frames: {exact} exact ({100 * exact / frames:.1f} %), "
          f"no state: {missing}, {wrong} wrong; mean |pixel change| {np.mean(changed):.1f} grey levels")
    assert np.mean(changed) > 3.0            # the frames really are degraded
    assert exact >= 0.95 * frames
    assert wrong <= 0.005 * frames
    assert missing["other"] <= 0.01 * frames  # light, blur and noise alone hardly ever hide the robot
    # the missed markers: about marker_miss_prob of the frames (binomial, 4 sd)
    p = PHYSICAL.marker_miss_prob
    assert missing["marker missed"] <= frames * p + 4 * math.sqrt(frames * p * (1 - p))


def test_a_missed_marker_gives_no_state_rather_than_a_wrong_one():
    camera = CameraModel(CameraNoise.from_config("physical", marker_miss_prob=1.0), seed=3)
    seen = {"front": 0, "rear": 0}
    for cell, obstacles, x, y, heading in scenes(40, seed=4):
        _, detection = through(camera, x, y, heading, obstacles)
        assert detection is None
        seen[camera.last.missed] += 1
    assert seen["front"] > 5 and seen["rear"] > 5


def test_lighting_drifts_slowly_with_the_configured_spread():
    camera = CameraModel(CameraNoise.from_config("physical", noise_sigma=0.0, blur_sigma_px=0.0,
                                                 marker_miss_prob=0.0), seed=5)
    frame = np.ascontiguousarray(RENDERER.background([])[:32, :32])  # small: only the drift matters
    dt = 0.5
    values = []
    for _ in range(4000):       # 2000 s, 100 correlation times
        camera.apply(frame, dt)
        values.append((camera.last.brightness, camera.last.contrast))
    b, c = np.array(values).T
    assert b.std() == pytest.approx(PHYSICAL.brightness_sd, rel=0.25)
    assert c.std() == pytest.approx(PHYSICAL.contrast_sd, rel=0.25) and c.mean() == pytest.approx(1.0, abs=0.03)
    # correlation over one frame: exp(-dt / drift_time)
    lag1 = np.corrcoef(b[:-1], b[1:])[0, 1]
    assert lag1 == pytest.approx(math.exp(-dt / PHYSICAL.drift_time_s), abs=0.03)


def test_a_seed_makes_the_noise_reproducible():
    frame = RENDERER.render(2.5, 5.5, 0.3, [(4, 4)])
    a, b, c = (CameraModel(PHYSICAL, seed=s) for s in (9, 9, 10))
    fa, fb, fc = (m.apply(frame, 0.1) for m in (a, b, c))
    assert np.array_equal(fa, fb) and not np.array_equal(fa, fc)


def test_bad_parameters_and_frames_are_refused_by_name():
    with pytest.raises(ConfigError, match="camera noise_sigma must be a finite number >= 0"):
        CameraNoise.from_config("physical", noise_sigma=-1.0)
    with pytest.raises(ConfigError, match="marker_miss_prob must be a probability"):
        CameraNoise.from_config("physical", marker_miss_prob=2.0)
    with pytest.raises(ValueError, match="expected an H x W x 3 uint8 frame"):
        CameraModel(PHYSICAL).apply(np.zeros((10, 10), np.uint8))
