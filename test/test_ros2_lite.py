"""ros2_lite, the small ``ros2`` command: its YAML formatter and QoS choice as
units, then the installed ``ros2`` executable as a subprocess on the test's
own ROS domain, against topics the probe publishes.

``ROS2_LITE_NO_DEFER=1`` keeps these runs on the shim even on a machine
with a real ROS 2 sourced; deferring is tested on its own with fake ones.
"""

import math
import os
import re
import subprocess
import textwrap
import time
from types import SimpleNamespace

import numpy as np
import pytest
from geometry_msgs.msg import Point, Pose, Pose2D, PoseArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Empty, String, UInt8MultiArray

from launch_harness import NodeProcess, executable, ros_env

# The Makefile installs the shim only where no real ros2cli is importable.
pytest.importorskip("ros2_lite", reason="ros2_lite is not installed (a real ros2cli is, see docs/ros2_cli.md)")
from ros2_lite import cli, yamlfmt  # noqa: E402
from ros2_lite.graph import matching_qos  # noqa: E402
from ros2_lite.topic import RateWindow, format_rate  # noqa: E402

ROS2 = executable("ros2")
NO_DEFER = {"ROS2_LITE_NO_DEFER": "1"}


# -- the YAML formatter --------------------------------------------------------------

def test_nested_messages_and_sequences_of_messages():
    msg = PoseArray()
    msg.header.frame_id = "map"
    msg.header.stamp.sec = 12
    msg.poses = [Pose(position=Point(x=1.0, y=-2.5, z=0.0)), Pose()]
    msg.poses[1].orientation.w = 0.5
    expected = textwrap.dedent("""\
        header:
          stamp:
            sec: 12
            nanosec: 0
          frame_id: map
        poses:
        - position:
            x: 1.0
            y: -2.5
            z: 0.0
          orientation:
            x: 0.0
            y: 0.0
            z: 0.0
            w: 1.0
        - position:
            x: 0.0
            y: 0.0
            z: 0.0
          orientation:
            x: 0.0
            y: 0.0
            z: 0.0
            w: 0.5""")
    assert yamlfmt.to_yaml(msg) == expected


def test_arrays_truncate_summarise_and_show_empty():
    msg = UInt8MultiArray(data=list(range(200)))
    text = yamlfmt.to_yaml(msg)
    assert text.startswith("layout:\n  dim: []\n  data_offset: 0\ndata:\n- 0\n- 1\n")
    items = [line for line in text.splitlines() if line.startswith("- ")]
    assert items[-2:] == ["- 127", "- '...'"] and len(items) == 129
    short = yamlfmt.to_yaml(msg, opts=yamlfmt.Options(truncate_length=3))
    assert short.endswith("data:\n- 0\n- 1\n- 2\n- '...'")
    full = yamlfmt.to_yaml(msg, opts=yamlfmt.Options(truncate_length=None))
    assert full.endswith("- 198\n- 199")
    summary = yamlfmt.to_yaml(msg, opts=yamlfmt.Options(no_arr=True))
    assert summary.endswith("data: '<sequence<uint8>, length 200>'")
    # Fixed-size arrays arrive as numpy arrays; their numbers print as plain floats.
    info = CameraInfo()
    info.k = np.arange(9, dtype=np.float64)
    assert "\nk:\n- 0.0\n- 1.0\n" in yamlfmt.to_yaml(info)
    assert "\nd: []\n" in yamlfmt.to_yaml(info)


def test_scalars_read_back_as_what_they_are():
    assert yamlfmt.to_yaml(String(data="hello gridnav")) == "data: hello gridnav"
    quoted = {"": "''", "true": "'true'", "42": "'42'", "-1.5": "'-1.5'", "a: b": "'a: b'",
              "it's": "it's", "'x'": "'''x'''", "#tag": "'#tag'", " pad": "' pad'",
              "two\nlines": '"two\\nlines"'}
    for text, shown in quoted.items():
        assert yamlfmt.format_string(text) == shown, text
    assert [yamlfmt.format_float(v) for v in (math.nan, math.inf, -math.inf, 1e-05, 0.25)] == \
        [".nan", ".inf", "-.inf", "1.0e-05", "0.25"]
    assert yamlfmt.format_scalar(np.bool_(True)) == "true" and yamlfmt.format_scalar(False) == "false"
    assert yamlfmt.format_scalar(np.float32(0.5)) == "0.5" and yamlfmt.format_scalar(np.uint8(7)) == "7"
    assert yamlfmt.to_yaml(Empty()) == "{}"
    assert yamlfmt.to_yaml(String(data="x" * 10), opts=yamlfmt.Options(truncate_length=4)) == "data: xxxx..."
    assert yamlfmt.to_yaml(String(data="abc"), opts=yamlfmt.Options(no_str=True)) == "data: '<string, length 3>'"


def test_field_paths_and_their_errors():
    pose = Pose(position=Point(x=3.0))
    assert yamlfmt.field_value(pose, "position.x") == (3.0, "double")
    value, type_str = yamlfmt.field_value(pose, "position")
    assert yamlfmt.to_yaml(value, type_str) == "x: 3.0\ny: 0.0\nz: 0.0"
    with pytest.raises(KeyError, match="position has no field 'w'; its fields: x, y, z"):
        yamlfmt.field_value(pose, "position.w")
    with pytest.raises(KeyError, match="'position.x' is a double, it has no field 'y'"):
        yamlfmt.field_value(pose, "position.x.y")


# -- QoS choice, rate statistics, deferring -------------------------------------------

def publisher_info(reliability, durability):
    return SimpleNamespace(qos_profile=QoSProfile(depth=1, reliability=reliability, durability=durability))


def test_echo_qos_matches_every_publisher():
    R, B = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
    T, V = DurabilityPolicy.TRANSIENT_LOCAL, DurabilityPolicy.VOLATILE
    both = matching_qos([publisher_info(R, T), publisher_info(B, V)])
    assert (both.reliability, both.durability) == (B, V)
    latched = matching_qos([publisher_info(R, T), publisher_info(R, T)])
    assert (latched.reliability, latched.durability) == (R, T)
    nobody = matching_qos([])
    assert (nobody.reliability, nobody.durability) == (R, V)
    forced = matching_qos([publisher_info(R, T)], reliability="best_effort", durability="volatile", depth=3)
    assert (forced.reliability, forced.durability, forced.depth) == (B, V, 3)


def test_rate_window_statistics():
    window = RateWindow(3)
    assert window.stats() is None
    for t in (0.0, 0.1, 0.3, 0.4):  # the window keeps the last three: gaps 0.2 and 0.1
        window.add(t)
    rate, lo, hi, std, n = window.stats()
    assert (rate, lo, hi, std, n) == pytest.approx((1 / 0.15, 0.1, 0.2, 0.05, 3))
    assert format_rate(window.stats()) == \
        "average rate: 6.667\n\tmin: 0.100s max: 0.200s std dev: 0.05000s window: 3"


def fake_ros2(folder, text="echo REAL-ROS2 \"$@\""):
    folder.mkdir()
    path = folder / "ros2"
    path.write_text(f"#!/bin/sh\n{text}\n")
    path.chmod(0o755)
    return path


def test_a_real_ros2_on_path_wins_and_shims_are_skipped(tmp_path):
    real = fake_ros2(tmp_path / "real")
    # Another checkout's shim (its pip wrapper names ros2_lite) is no real ros2.
    other_shim = fake_ros2(tmp_path / "shim", "exec python -c 'from ros2_lite.cli import main'")
    path = os.pathsep.join([str(other_shim.parent), os.path.dirname(ROS2), str(real.parent)])
    assert cli.find_real_ros2({"PATH": path}, argv0=ROS2) == [str(real)]
    assert cli.find_real_ros2({"PATH": path, "ROS2_LITE_NO_DEFER": "1"}, argv0=ROS2) is None
    assert cli.find_real_ros2({"PATH": os.path.dirname(ROS2)}, argv0=ROS2) is None
    # End to end: the installed shim hands its whole command line over.
    out = subprocess.run([ROS2, "topic", "echo", "/x", "--once"], capture_output=True, text=True, timeout=30,
                         env={**os.environ, "PATH": path})
    assert (out.returncode, out.stdout) == (0, "REAL-ROS2 topic echo /x --once\n"), out.stderr


def test_an_importable_ros2cli_wins(tmp_path):
    (tmp_path / "ros2cli").mkdir()
    (tmp_path / "ros2cli" / "__init__.py").write_text("")
    (tmp_path / "ros2cli" / "cli.py").write_text(
        "import sys\ndef main():\n    print('FAKE-ROS2CLI', sys.argv)\n    return 3\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "PATH": os.path.dirname(ROS2)}
    out = subprocess.run([ROS2, "node", "list"], capture_output=True, text=True, timeout=30, env=env)
    assert out.returncode == 3 and out.stdout == "FAKE-ROS2CLI ['ros2', 'node', 'list']\n", out.stderr


# -- the command against a live graph --------------------------------------------------

def ros2(domain_id, *args, timeout=30.0):
    return subprocess.run([ROS2, *args], capture_output=True, text=True, timeout=timeout,
                          env=ros_env(domain_id, **NO_DEFER))


def start(domain_id, *args):
    return subprocess.Popen([ROS2, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ros_env(domain_id, **NO_DEFER))


def finish(proc, timeout=30.0):
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, f"{proc.args} exited {proc.returncode}:\n{err}"
    assert "Traceback" not in err, err
    return out


def publish_at_20hz(probe):
    """The probe as a little robot: text, bytes, a best-effort pose, a camera image."""
    pubs = {
        "/chatter": (probe.publisher("/chatter", String), String(data="hello gridnav")),
        "/bytes": (probe.publisher("/bytes", UInt8MultiArray), UInt8MultiArray(data=[1, 2, 3, 250])),
        "/robot/pose": (probe.publisher("/robot/pose", Pose2D, qos_profile_sensor_data),
                        Pose2D(x=1.5, y=-2.0, theta=0.25)),
    }
    image = Image(height=6, width=8, encoding="rgb8", step=24, data=bytes(range(144)))
    image.header.frame_id = "camera"
    pubs["/camera/image_raw"] = (probe.publisher("/camera/image_raw", Image), image)
    probe.node.create_timer(0.05, lambda: [pub.publish(msg) for pub, msg in pubs.values()])
    return pubs


def message(out):
    """The first message of echo's output, as its YAML lines."""
    assert "\n---\n" in out, out
    return out.split("\n---\n")[0].splitlines()


def until_listed(domain_id, args, wanted, timeout=60.0):
    """Run a one-shot listing until it shows ``wanted`` (discovery on a loaded machine can take
    longer than one listing's spin time); its lines."""
    deadline = time.monotonic() + timeout
    while True:
        lines = finish(start(domain_id, *args)).splitlines()
        if wanted <= set(lines) or time.monotonic() > deadline:
            return lines


@pytest.mark.ros
def test_topic_list_and_types(domain_id, probe):
    publish_at_20hz(probe)
    wanted = {"/chatter", "/bytes", "/robot/pose", "/camera/image_raw"}
    names = until_listed(domain_id, ("topic", "list"), wanted)
    assert wanted <= set(names), names
    assert names == sorted(names)
    lines = {"/chatter [std_msgs/msg/String]", "/bytes [std_msgs/msg/UInt8MultiArray]",
             "/robot/pose [geometry_msgs/msg/Pose2D]", "/camera/image_raw [sensor_msgs/msg/Image]"}
    typed = until_listed(domain_id, ("topic", "list", "-t"), lines)
    assert lines <= set(typed), typed


@pytest.mark.ros
def test_echo_once_prints_each_type(domain_id, probe):
    publish_at_20hz(probe)
    runs = {topic: start(domain_id, "topic", "echo", topic, "--once")
            for topic in ("/chatter", "/bytes", "/robot/pose", "/camera/image_raw")}
    # The pose is best effort: heard only because echo matched the publisher's QoS.
    field = start(domain_id, "topic", "echo", "robot/pose", "geometry_msgs/msg/Pose2D", "--once", "--field", "x")
    out = {topic: finish(proc) for topic, proc in runs.items()}
    assert message(out["/chatter"]) == ["data: hello gridnav"]
    assert message(out["/bytes"]) == ["layout:", "  dim: []", "  data_offset: 0", "data:",
                                      "- 1", "- 2", "- 3", "- 250"]
    assert message(out["/robot/pose"]) == ["x: 1.5", "y: -2.0", "theta: 0.25"]
    image = message(out["/camera/image_raw"])
    assert image[:5] == ["header:", "  stamp:", "    sec: 0", "    nanosec: 0", "  frame_id: camera"]
    assert image[5:11] == ["height: 6", "width: 8", "encoding: rgb8", "is_bigendian: 0", "step: 24", "data:"]
    assert image[11:13] == ["- 0", "- 1"] and image[-2:] == ["- 127", "- '...'"] and len(image) == 11 + 129
    assert finish(field) == "1.5\n---\n"
    assert all(o.count("---") == 1 for o in out.values())


@pytest.mark.ros
def test_echo_hears_latched_topics_and_waits_for_new_ones(domain_id, probe):
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe.publisher("/map_name", String, latched).publish(String(data="arena-1"))
    with NodeProcess("ros2", "topic", "echo", "/late", "--once", domain_id=domain_id, env=NO_DEFER) as early:
        # Published once, before this subscriber existed: only transient-local hears it.
        got = ros2(domain_id, "topic", "echo", "/map_name", "--once")
        assert got.returncode == 0 and message(got.stdout) == ["data: arena-1"], got.stderr
        early.wait_for_output("waiting for topic /late")
        late = probe.publisher("/late", String)
        probe.node.create_timer(0.1, lambda: late.publish(String(data="here now")))
        early.proc.wait(30)
        assert early.proc.returncode == 0 and "data: here now\n---\n" in early.output(), early.output()


@pytest.mark.ros
def test_hz_reports_the_rate_until_ctrl_c(domain_id, probe):
    publish_at_20hz(probe)
    hz = NodeProcess("ros2", "topic", "hz", "/camera/image_raw", "--window", "40", domain_id=domain_id,
                     env=NO_DEFER)
    try:
        hz.wait_for_output(r"(average rate: .*\n\tmin: .*\n){2}", timeout=30)
    finally:
        hz.stop(expect=0)
    out = hz.output()
    assert "Traceback" not in out, out
    reports = re.findall(r"average rate: ([\d.]+)\n\tmin: ([\d.]+)s max: ([\d.]+)s "
                         r"std dev: ([\d.]+)s window: (\d+)", out)
    assert len(reports) >= 2, out
    for rate, lo, hi, std, window in reports:
        # 20 Hz published; loose bounds, the machine is shared with training jobs. The mean period
        # lies between min and max; each is printed to 3 decimals, so allow half of the last one.
        assert 10.0 < float(rate) < 30.0 and float(lo) - 5e-4 <= 1 / float(rate) <= float(hi) + 5e-4, out
        assert 2 <= int(window) <= 40


@pytest.mark.ros
def test_node_list_shows_the_probe(domain_id, probe):
    names = until_listed(domain_id, ("node", "list"), {"/probe"})
    assert "/probe" in names, names
    assert not any(name.startswith("/_") for name in names), "its own node is hidden"
    deadline = time.monotonic() + 60
    while (count := int(finish(start(domain_id, "node", "list", "--count-nodes")))) < len(names):
        assert time.monotonic() < deadline, count
    assert count == len(names) >= 1


# -- ros2 run and the errors -------------------------------------------------------

def test_run_starts_a_console_script_with_its_arguments():
    out = subprocess.run([ROS2, "run", "gridnav_sim", "demo", "--episodes", "1"], capture_output=True,
                         text=True, timeout=60, env={**os.environ, **NO_DEFER})
    assert out.returncode == 0, out.stderr
    assert re.search(r"^\s+0\s+planner\s+True", out.stdout, re.M), out.stdout
    assert not re.search(r"^\s+1\s+planner", out.stdout, re.M), "--episodes 1 reached the demo"


def test_run_prefers_the_colcon_layout(tmp_path):
    lib = tmp_path / "lib" / "gridnav_sim"
    lib.mkdir(parents=True)
    (lib / "demo").write_text('#!/bin/sh\necho colcon-demo "$@"\n')
    (lib / "demo").chmod(0o755)
    env = {**os.environ, **NO_DEFER, "AMENT_PREFIX_PATH": str(tmp_path)}
    out = subprocess.run([ROS2, "run", "gridnav_sim", "demo", "--ros-args", "-p", "x:=1"],
                         capture_output=True, text=True, timeout=30, env=env)
    assert (out.returncode, out.stdout) == (0, "colcon-demo --ros-args -p x:=1\n"), out.stderr


@pytest.mark.parametrize("args,status,error", [
    (["run", "gridnav_simm", "demo"], 1, r"package 'gridnav_simm' not found.*did you mean gridnav_sim"),
    (["run", "gridnav_sim", "dmeo"], 1, r"package 'gridnav_sim' has no executable 'dmeo'; its executables: .*demo"),
    (["run", "gridnav_sim"], 2, r"missing <executable>"),
    (["launch", "gridnav_bringup", "x.launch.py"], 2,
     r"verb 'launch' is not supported.*supported verbs: run, topic, node, bag, service, param"),
    (["topic", "pub", "/x"], 2, r"'ros2 topic pub' is not supported.*ros2 topic list, ros2 topic echo, ros2 topic hz"),
    (["node", "info", "/x"], 2, r"'ros2 node info' is not supported.*ros2 node list"),
    (["topic", "echo", "/x", "--qos-reliability", "sometimes"], 2, r"invalid choice: 'sometimes'"),
    (["topic", "list", "--verbose"], 2, r"unrecognized arguments: --verbose\nusage: ros2 topic list"),
    (["topic", "echo", "/x", "no_such_msgs/msg/Thing"], 1, r"cannot import no_such_msgs.msg"),
    (["topic", "echo", "/x", "std_msgs/msg/Strin"], 1, r"std_msgs.msg has no 'Strin'; it has: .*String"),
    (["topic", "echo", "/x", "std_msgs/msg/String", "--field", "dta", "--qos-reliability", "reliable",
      "--qos-durability", "volatile"], 2, r"--field dta: String has no field 'dta'; its fields: data"),
    ([], 2, r"usage: ros2 <verb>"),
])
def test_errors_name_what_is_wrong(args, status, error):
    out = subprocess.run([ROS2, *args], capture_output=True, text=True, timeout=30, env={**os.environ, **NO_DEFER})
    assert out.returncode == status, (out.returncode, out.stderr)
    assert re.search(error, out.stderr, re.S), out.stderr
    assert "Traceback" not in out.stderr


def test_ctrl_c_while_waiting_exits_cleanly(domain_id):
    proc = NodeProcess("ros2", "topic", "echo", "/nobody", domain_id=domain_id, env=NO_DEFER)
    proc.wait_for_output("waiting for topic /nobody")
    proc.stop(expect=0)
    assert "Traceback" not in proc.output() and "KeyboardInterrupt" not in proc.output()
