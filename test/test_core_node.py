"""Node plumbing: parameters from YAML with clear errors, and the image codec."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image

from gridnav_core import image as image_codec
from gridnav_core.node import MAX_LINE, LogThrottle, ParameterError, check_command_line, declare_parameters
from launch_harness import unique_domain_id

FIXTURE = Path(__file__).parent / "fixtures" / "test_params.yaml"

DESCRIPTIONS = {"episodes": "how many", "rate": "Hz", "scenario": "which", "obstacles": "count or random",
                "verbose": "talk"}


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=unique_domain_id())
    yield ctx
    rclpy.try_shutdown(context=ctx)


def make(context, **overrides):
    node = rclpy.create_node("param_check", context=context,
                             parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    return node


def test_defaults_come_from_yaml_and_overrides_apply(context):
    node = make(context, episodes=7, rate=3, obstacles=4)
    p = declare_parameters(node, FIXTURE, DESCRIPTIONS, any_type=("obstacles",))
    assert (p.episodes, p.rate, p.scenario, p.obstacles, p.verbose) == (7, 3.0, "dynamic-dynamic", 4, False)
    assert node.get_parameter("rate").value == 3.0
    assert node.describe_parameter("episodes").description == "how many"
    node.destroy_node()


def test_unknown_and_mistyped_parameters_are_named(context):
    node = make(context, episods=7)
    with pytest.raises(ParameterError, match="unknown parameter.*episods"):
        declare_parameters(node, FIXTURE, DESCRIPTIONS)
    node.destroy_node()
    node = make(context, episodes="many")
    with pytest.raises(ParameterError, match="'episodes'.*must be int.*'many'"):
        declare_parameters(node, FIXTURE, DESCRIPTIONS)
    node.destroy_node()


def test_every_parameter_must_be_documented(context):
    node = make(context)
    with pytest.raises(ParameterError, match="missing defaults \\['extra'\\]"):
        declare_parameters(node, FIXTURE, {**DESCRIPTIONS, "extra": "x"})
    node.destroy_node()


def test_image_round_trip_bgr_and_rgb():
    pixels = np.random.default_rng(0).integers(0, 256, (4, 5, 3), dtype=np.uint8)
    msg = image_codec.fill(Image(), pixels, "bgr8")
    assert (msg.height, msg.width, msg.step, msg.encoding) == (4, 5, 15, "bgr8")
    np.testing.assert_array_equal(image_codec.to_bgr(msg), pixels)
    msg = image_codec.fill(Image(), pixels[:, :, ::-1], "rgb8")
    np.testing.assert_array_equal(image_codec.to_bgr(msg), pixels)


def test_padded_rows_are_read():
    pixels = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    padded = np.zeros((2, 12), np.uint8)
    padded[:, :9] = pixels.reshape(2, 9)
    msg = SimpleNamespace(height=2, width=3, step=12, encoding="bgr8", data=padded.tobytes())
    np.testing.assert_array_equal(image_codec.to_bgr(msg), pixels)


@pytest.mark.parametrize("fields,error", [
    (dict(encoding="mono8"), "unsupported image encoding 'mono8'"),
    (dict(height=0), "empty image"),
    (dict(step=5), "step 5 is shorter"),
    (dict(data=bytes(10)), "has 10 bytes but height x step"),
])
def test_malformed_images_are_rejected_by_name(fields, error):
    msg = SimpleNamespace(height=2, width=3, step=9, encoding="bgr8", data=bytes(18))
    for k, v in fields.items():
        setattr(msg, k, v)
    with pytest.raises(image_codec.ImageError, match=error):
        image_codec.to_bgr(msg)


# ---------------------------------------------------------------------- log throttle
def test_each_kind_of_problem_is_throttled_on_its_own_clock():
    now = [0.0]
    throttle = LogThrottle(1.0, clock=lambda: now[0])
    assert throttle.line("a", "first a") == "first a"
    assert throttle.line("b", "first b") == "first b"          # another kind is not held back by a
    assert throttle.line("a", "again a") is None
    now[0] = 0.5
    assert throttle.line("a", "again a") is None and throttle.line("c", "first c") == "first c"
    now[0] = 1.2
    # The next line of a kind says how many were held back since its last one.
    assert throttle.line("a", "later a") == "later a (2 more like it in the last 1 s)"
    assert throttle.line("b", "later b") == "later b"


def test_a_huge_log_line_is_capped():
    line = LogThrottle(1.0).line("noise", "x" * 40000)
    assert len(line) <= MAX_LINE and line.endswith("[40000 chars]")


# ---------------------------------------------------------------------- the command line
@pytest.mark.parametrize("args,error", [
    (["--ros-args", "-p", "seed"], "'seed' is not NAME:=VALUE"),
    (["--ros-args", "-p", "seed:=1:"], "is not a readable value"),
    (["--ros-args", "-p", "policy:="], "gives policy no value"),
    (["--ros-args", "-p", "port:="], "gives port no value"),
    (["--ros-args", "-p"], "-p needs NAME:=VALUE"),
    (["--ros-args", "-p", "episodes:=50", "-p", "episodes:=abc"], "parameter episodes is given twice"),
    (["--ros-args", "--params-file", "/no/such/file.yaml"], "no such file"),
])
def test_a_malformed_command_line_is_named_before_rcl_reads_it(args, error):
    with pytest.raises(ParameterError, match=error):
        check_command_line(["node", *args])


def test_a_well_formed_command_line_passes():
    check_command_line(["node", "--ros-args", "-p", "seed:=1", "-p", "policy:=''", "-p", "corners:=[1.0, 2.0]",
                        "-r", "__ns:=/robot1", "--log-level", "debug"])
    check_command_line(["node", "-p", "seed"])   # before --ros-args: the node's own arguments


@pytest.mark.ros
@pytest.mark.parametrize("command", [["perception"], ["ros2", "topic", "echo", "/grid_state", "std_msgs/msg/UInt8MultiArray"]])
def test_a_process_started_with_sigint_ignored_still_stops_cleanly_on_sigint(command, tmp_path):
    """A background job of a script inherits SIGINT ignored; SIGINT is how a supervisor stops a
    node (and Ctrl-C how a user ends `ros2 topic echo`), so both take it back."""
    import signal
    import sys
    import time

    from gridnav_bringup import supervise
    from launch_harness import executable, ros_env
    # An ignored signal stays ignored across exec: the child starts as a script's background job would.
    ignore_then_exec = "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); os.execv(sys.argv[1], sys.argv[1:])"
    proc = supervise.Process([sys.executable, "-c", ignore_then_exec, executable(command[0]), *command[1:]],
                             env=ros_env(unique_domain_id(), ROS2_LITE_NO_DEFER="1"), log_path=tmp_path / "out.log")
    try:
        ready = "perception: /camera/image_raw" if command[0] == "perception" else "waiting for topic /grid_state"
        deadline = time.monotonic() + 60
        while ready not in proc.output():
            assert proc.alive() and time.monotonic() < deadline, proc.output()
            time.sleep(0.05)
        proc.signal(signal.SIGINT)
        assert proc.proc.wait(30) == 0, proc.output()
        assert "Traceback" not in proc.output()
    finally:
        proc.stop(5.0)


def test_a_stop_signal_swallowed_by_rclpy_s_bindings_still_stops_the_node_loop():
    """A SIGINT that lands while rclpy's bindings convert a message comes out of spin_once as
    their RuntimeError ("Unable to convert call argument"); the loop must still stop."""
    from gridnav_core import node as node_module

    class BindingsThatSwallowTheInterrupt:
        def spin_once(self, timeout_sec):
            try:
                node_module._interrupt()      # what the SIGINT handler does, mid-conversion
            except KeyboardInterrupt:
                raise RuntimeError("Unable to convert call argument '0' to Python object") from None

    context = SimpleNamespace(ok=lambda: True)
    node_module._STOP_REQUESTED.clear()
    try:
        with pytest.raises(KeyboardInterrupt):
            node_module._spin_once(BindingsThatSwallowTheInterrupt(), context, node=None, timeout=0)
    finally:
        node_module._STOP_REQUESTED.clear()


def test_a_failed_take_without_a_stop_is_logged_and_survived(monkeypatch):
    from gridnav_core import node as node_module

    class FailingTake:
        def spin_once(self, timeout_sec):
            raise RuntimeError("Unable to convert call argument '0' to Python object")

    logged = []
    node = SimpleNamespace(get_logger=lambda: SimpleNamespace(error=logged.append))
    monkeypatch.setattr(node_module, "_SPIN_ERRORS", LogThrottle(2.0))
    node_module._STOP_REQUESTED.clear()
    node_module._spin_once(FailingTake(), SimpleNamespace(ok=lambda: True), node, 0)
    assert any("the executor failed: RuntimeError" in line for line in logged), logged


def test_the_shipped_fast_dds_profile_is_well_formed_and_holds_two_frames():
    """config/fastdds.xml is opt-in (docs/interfaces.md): a user who points Fast DDS at it gets a
    default participant profile whose shared-memory segment holds two 640x512 frames."""
    import xml.etree.ElementTree as ET

    from gridnav_core import config
    ns = {"dds": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(config.config_path("fastdds.xml")).getroot()
    segment = root.find(".//dds:transport_descriptor[dds:type='SHM']/dds:segment_size", ns)
    assert int(segment.text) >= 2 * 640 * 512 * 3
    assert root.find(".//dds:participant[@is_default_profile='true']", ns) is not None


def test_a_graph_that_is_not_opened_gets_the_localhost_profile_and_an_opened_one_never_inherits_it(tmp_path):
    from gridnav_core import config
    from gridnav_core.node import apply_discovery_default

    ours = str(config.config_path("fastdds_localhost.xml"))
    closed = {}
    apply_discovery_default(closed)
    assert closed == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "FASTRTPS_DEFAULT_PROFILES_FILE": ours}
    # A child that opens the graph, started by a process that had set the default for itself:
    child = dict(closed, ROS_STATIC_PEERS="192.168.1.20")
    apply_discovery_default(child)
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in child
    subnet = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    apply_discovery_default(subnet)
    assert subnet == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    own = {"FASTRTPS_DEFAULT_PROFILES_FILE": str(tmp_path / "mine.xml")}   # the user's own profile wins
    apply_discovery_default(own)
    assert own["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(tmp_path / "mine.xml")
    assert "<address>127.0.0.1</address>" in Path(ours).read_text()
    assert "<address>127.0.0.1</address>" in config.config_path("fastdds.xml").read_text()   # the speed opt-in too
    assert "interfaceWhiteList" not in config.config_path("fastdds_network.xml").read_text()



# ------------------------------------------------------------------ managed nodes
class Driver:
    """A managed node of the test's own: each transition does what ``plan`` says (None: succeeds)."""

    @staticmethod
    def make(context, plan, autostart=False):
        from gridnav_core.managed import ManagedNode, TransitionError

        class _Driver(ManagedNode):
            def __init__(self, **kwargs):
                super().__init__("driver", **kwargs)
                self.autostart = autostart
                self.calls = []

            def _step(self, name):
                self.calls.append(name)
                what = plan.get(name)
                if what == "refuse":
                    raise TransitionError(f"no {name} today")
                if what == "bug":
                    raise KeyError("oops")

            def configure(self):
                self._step("configure")

            def activate(self):
                self._step("activate")

            def deactivate(self):
                self._step("deactivate")

            def cleanup(self):
                self._step("cleanup")
        return _Driver(context=context, enable_rosout=False)


def test_a_managed_node_refuses_with_its_reason_and_a_bug_releases_everything(context):
    from gridnav_core.managed import FAILED_LINE, FAILURE, SUCCESS, ERROR

    node = Driver.make(context, {"activate": "refuse", "deactivate": "bug"})
    try:
        assert node.lifecycle_state == "unconfigured" and not node.active
        assert node.trigger_configure() == SUCCESS and node.lifecycle_state == "inactive"
        assert node.trigger_activate() == FAILURE          # refused: stays inactive, with the reason
        assert node.lifecycle_state == "inactive" and not node.active and node.failure == "no activate today"
        node.__class__.activate = lambda self: self.calls.append("activate")
        assert node.trigger_activate() == SUCCESS and node.active and node.failure == ""
        assert node.trigger_deactivate() == ERROR          # a bug: error processing releases everything
        assert node.lifecycle_state == "unconfigured" and not node.active
        assert node.calls[-2:] == ["deactivate", "cleanup"] and node.failure == "KeyError: 'oops'"
    finally:
        node.destroy_node()
    line = "[ERROR] [1797856499.3] [firebird_bridge]: configure failed: aim must be one of ('heading',)"
    match = FAILED_LINE.search(line)
    assert match.group("node", "transition", "reason") == ("firebird_bridge", "configure",
                                                          "aim must be one of ('heading',)")


def test_autostart_configures_every_managed_node_then_activates_them_and_a_refusal_is_one_error(context):
    from gridnav_core import managed

    order = []
    nodes = [Driver.make(context, {}, autostart=True), Driver.make(context, {}, autostart=False)]
    try:
        for n in nodes:
            n.calls = order
        managed.start(nodes)
        assert order == ["configure", "activate"] and nodes[0].active and not nodes[1].active
    finally:
        for n in nodes:
            n.destroy_node()
    node = Driver.make(context, {"configure": "refuse"}, autostart=True)
    try:
        with pytest.raises(ParameterError, match=r"^driver: no configure today$"):
            managed.start([node])
        assert node.lifecycle_state == "unconfigured"
    finally:
        node.destroy_node()
