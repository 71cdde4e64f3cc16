"""gridnav_core.camera_info: the one camera_info YAML file (camera_info_manager's format) of K and D."""

import pytest
import yaml

from gridnav_core import camera_info
from gridnav_core.camera_info import CameraInfo
from gridnav_core.config import ConfigError

K = (612.5, 0.0, 318.2, 0.0, 611.9, 247.6, 0.0, 0.0, 1.0)
D = (-0.21, 0.043, 0.0012, -0.0007, 0.0)

# What ROS's camera_calibration writes (its ost.yaml), field for field.
ROS_FILE = """image_width: 640
image_height: 512
camera_name: arena_camera
camera_matrix:
  rows: 3
  cols: 3
  data: [612.5, 0, 318.2, 0, 611.9, 247.6, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.21, 0.043, 0.0012, -0.0007, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [612.5, 0, 318.2, 0, 0, 611.9, 247.6, 0, 0, 0, 1, 0]
"""


def test_a_file_of_ros_calibrator_is_read_and_written_back_the_same(tmp_path):
    path = tmp_path / "ost.yaml"
    path.write_text(ROS_FILE)
    info = camera_info.read(path)
    assert (info.width, info.height, info.k, info.d, info.distortion_model, info.name) == \
        (640, 512, K, D, "plumb_bob", "arena_camera")
    assert info.calibrated and info.p == (612.5, 0.0, 318.2, 0.0, 0.0, 611.9, 247.6, 0.0, 0.0, 0.0, 1.0, 0.0)
    out = camera_info.write(tmp_path / "sub" / "again.yaml", info, "made by a test\nline two")
    text = out.read_text()
    assert text.startswith("# made by a test\n# line two\n")
    assert yaml.safe_load(text) == yaml.safe_load(ROS_FILE)
    assert camera_info.read(f"file://{out}") == info     # camera_info_manager's URL spelling too


def test_uncalibrated_is_zeros_and_bad_files_get_one_line_naming_what_is_wrong(tmp_path):
    blank = CameraInfo.uncalibrated(320, 240)
    assert not blank.calibrated and not any(blank.k + blank.r + blank.p)
    bad = tmp_path / "bad.yaml"
    cases = {
        "image_width: 640\n": "has no camera_matrix",
        ROS_FILE.replace("data: [612.5, 0, 318.2, 0, 611.9, 247.6, 0, 0, 1]", "data: [1, 2]"): "must hold 9 numbers",
        ROS_FILE.replace("data: [-0.21, 0.043, 0.0012, -0.0007, 0]", "data: [0.1, 0.2]"): "5 \\(plumb_bob",
        ROS_FILE.replace("distortion_model: plumb_bob", "distortion_model: rational_polynomial"): "does not fit 5",
        ROS_FILE.replace("image_width: 640", "image_width: -3"): "positive integers",
        ROS_FILE.replace("data: [612.5, 0, 318.2, 0, 611.9, 247.6, 0, 0, 1]",
                         "data: [612.5, 0, 318.2, 0, 611.9, 247.6, 0, 0, 2]"): "fx, fy > 0",
        "[1, 2]\n": "must hold a mapping",
    }
    for text, message in cases.items():
        bad.write_text(text)
        with pytest.raises(ConfigError, match=message) as caught:
            camera_info.read(bad)
        assert "\n" not in str(caught.value)
    with pytest.raises(ConfigError, match="cannot read"):
        camera_info.read(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="only files"):
        camera_info.read("package://gridnav/camera.yaml")
