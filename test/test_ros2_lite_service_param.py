"""``ros2 service call`` and ``ros2 param list | get | set | dump`` of ros2_lite: YAML values into
messages and parameter values as units, then the installed ``ros2`` against a service the probe
serves and against a real gridnav node (the sim, its parameters and its /reset)."""

import json
import os
import re
import subprocess
import time

import pytest
import yaml
from geometry_msgs.msg import Pose, PoseArray
from rcl_interfaces.msg import ParameterValue
from sensor_msgs.msg import Image
from std_srvs.srv import SetBool

from gridnav_core import interfaces as ifc
from launch_harness import NodeProcess, executable, ros_env

pytest.importorskip("ros2_lite", reason="ros2_lite is not installed (a real ros2cli is, see docs/ros2_cli.md)")
from ros2_lite import values  # noqa: E402

ROS2 = executable("ros2")
NO_DEFER = {"ROS2_LITE_NO_DEFER": "1"}


def ros2(domain_id, *args, timeout=60.0):
    return subprocess.run([ROS2, *args], capture_output=True, text=True, timeout=timeout,
                          env=ros_env(domain_id, **NO_DEFER))


def ok(out) -> str:
    assert out.returncode == 0 and "Traceback" not in out.stderr, (out.args, out.returncode, out.stderr)
    return out.stdout


def failed(out, status: int) -> str:
    """The one line of a failed command (a usage mistake adds the verb's usage after it)."""
    assert out.returncode == status, (out.args, out.returncode, out.stderr)
    text = out.stderr.split("\nusage: ")[0] if status == 2 else out.stderr
    # A call made before discovery has seen the service first says it is waiting: a status line, not the error.
    text = "".join(line for line in text.splitlines(keepends=True) if not line.startswith("waiting for service "))
    assert "Traceback" not in out.stderr and text.strip().count("\n") == 0, out.stderr
    return text.strip()


# -- units: YAML into messages -------------------------------------------------------------

def test_yaml_fills_nested_fields_and_arrays_of_messages():
    pose = values.fill_message(Pose(), values.load_mapping("{position: {x: 1, y: -2.5}, orientation: {w: 0.5}}"))
    assert (pose.position.x, pose.position.y, pose.position.z, pose.orientation.w) == (1.0, -2.5, 0.0, 0.5)
    poses = values.fill_message(PoseArray(), {"header": {"frame_id": "map", "stamp": {"sec": 3}},
                                              "poses": [{"position": {"x": 1.0}}, {}]})
    assert poses.header.frame_id == "map" and poses.header.stamp.sec == 3
    assert [p.position.x for p in poses.poses] == [1.0, 0.0]
    img = values.fill_message(Image(), {"height": 1, "width": 2, "encoding": "mono8", "data": [7, 8]})
    assert list(img.data) == [7, 8]
    assert values.fill_message(SetBool.Request(), values.load_mapping("")).data is False
    assert values.fill_message(SetBool.Request(), values.load_mapping("data: true")).data is True


@pytest.mark.parametrize("text,error", [
    ("{dta: true}", r"SetBool_Request has no field 'dta'; its fields: data"),
    ("{data: 3}", r"data is a bool: give true or false, not 3"),
    ("{data: [unclosed", r"is not YAML"),
    ("[true]", r"is not a YAML mapping of field names to values"),
])
def test_yaml_values_that_do_not_fit_are_named(text, error):
    with pytest.raises(values.BadValue, match=error):
        values.fill_message(SetBool.Request(), values.load_mapping(text))


def test_yaml_type_errors_name_the_field_path():
    with pytest.raises(values.BadValue, match=r"position\.x is a number \(double\), not 'far'"):
        values.fill_message(Pose(), {"position": {"x": "far"}})
    with pytest.raises(values.BadValue, match=r"header\.frame_id is a string: quote the value"):
        values.fill_message(PoseArray(), {"header": {"frame_id": 12}})
    with pytest.raises(values.BadValue, match=r"poses\[1\] is a Pose message"):
        values.fill_message(PoseArray(), {"poses": [{}, 5]})
    with pytest.raises(values.BadValue, match=r"height is a uint32: -1 is not in \[0, 4294967295\]"):
        values.fill_message(Image(), {"height": -1})


# -- units: parameter values --------------------------------------------------------------

@pytest.mark.parametrize("text,declared,kind,value", [
    ("15", None, values.INTEGER, 15),
    ("15", values.DOUBLE, values.DOUBLE, 15.0),          # an integer fits a double parameter
    ("15.5", None, values.DOUBLE, 15.5),
    ("true", None, values.BOOL, True),
    ("dynamic-dynamic", None, values.STRING, "dynamic-dynamic"),
    ("random", None, values.STRING, "random"),
    ("4", values.STRING, values.STRING, "4"),            # a string parameter keeps the text
    ("[1, 2]", None, values.INTEGER_ARRAY, [1, 2]),
    ("[1, 2.5]", None, values.DOUBLE_ARRAY, [1.0, 2.5]),
    ("[1, 2]", values.DOUBLE_ARRAY, values.DOUBLE_ARRAY, [1.0, 2.0]),
    ("[a, b]", None, values.STRING_ARRAY, ["a", "b"]),
    ("[]", values.INTEGER_ARRAY, values.INTEGER_ARRAY, []),
    ("{a: 1}", None, values.STRING, "{a: 1}"),           # not a parameter value: the text, as ros2cli
    ("a: b: c", None, values.STRING, "a: b: c"),
])
def test_parameter_values_are_read_as_yaml(text, declared, kind, value):
    assert values.parse_parameter(text, declared) == (kind, value)


def test_parameter_values_that_cannot_be_are_refused():
    with pytest.raises(values.BadValue, match="mixes types"):
        values.parse_parameter("[1, a]")
    with pytest.raises(values.BadValue, match="64 bits"):
        values.parse_parameter(str(1 << 63))


def test_parameter_values_print_and_dump_like_ros2cli():
    assert values.get_text(values.parameter_value(values.DOUBLE, 7.5)) == "Double value is: 7.5"
    assert values.get_text(values.parameter_value(values.STRING_ARRAY, ["a"])) == "String values are: ['a']"
    assert values.get_text(values.parameter_value(values.INTEGER, 3), hide_type=True) == "3"
    assert values.get_text(ParameterValue()) == "Parameter not set."
    assert values.python_value(values.parameter_value(values.INTEGER_ARRAY, [1, 2])) == [1, 2]
    assert values.python_value(values.parameter_value(values.BYTE_ARRAY, [1, 255])) == [1, 255]
    text = values.dump_text("/sim", {"camera_rate": 7.5, "qos_overrides./x.subscription.depth": 3, "mode": "direct"})
    assert yaml.safe_load(text) == {"/sim": {"ros__parameters": {
        "camera_rate": 7.5, "mode": "direct", "qos_overrides": {"/x": {"subscription": {"depth": 3}}}}}}


# -- ros2 service call -----------------------------------------------------------------------

@pytest.mark.ros
def test_service_call_waits_for_the_service_and_prints_request_and_response(domain_id, probe):
    name = "/probe/set_flag"
    call = NodeProcess("ros2", "service", "call", name.lstrip("/"), "std_srvs/srv/SetBool", "{data: true}",
                       domain_id=domain_id, env=NO_DEFER)
    call.wait_for_output(rf"waiting for service {name} to become available \(ROS_DOMAIN_ID={domain_id}\)",
                         timeout=30)
    requests = []

    def serve(request, response):
        requests.append(request.data)
        response.success, response.message = True, f"flag is {'on' if request.data else 'off'}"
        return response
    probe.node.create_service(SetBool, name, serve)
    assert call.process.wait(30) == 0, call.output()
    call.stop()
    assert requests == [True]
    assert call.output().endswith(
        "requester: making request: std_srvs.srv.SetBool_Request(data=True)\n\n"
        "response:\nstd_srvs.srv.SetBool_Response(success=True, message='flag is on')\n\n"), call.output()
    wrong = ros2(domain_id, "service", "call", name, "std_srvs/srv/Trigger")
    assert failed(wrong, 1) == f"ros2 service call: error: service {name} has type std_srvs/srv/SetBool, " \
                                "not std_srvs/srv/Trigger"


@pytest.mark.parametrize("args,status,error", [
    (["/x", "std_srvs/srv/SetBool", "{dta: true}"], 2, r"request of std_srvs/srv/SetBool: SetBool_Request has no "
                                                       r"field 'dta'; its fields: data"),
    (["/x", "std_srvs/srv/SetBool", "{data: [oops"], 2, r"is not YAML"),
    (["/x", "std_srvs/srv/SetBol"], 1, r"service type std_srvs/srv/SetBol: std_srvs.srv has no 'SetBol'; "
                                       r"it has: .*SetBool"),
    (["/x", "std_msgs/msg/String"], 2, r"std_msgs/msg/String is not a service type"),
    (["/x", "no_such_srvs/Thing"], 1, r"cannot import no_such_srvs.srv"),
    (["/x"], 2, r"the following arguments are required: service_type"),
])
def test_service_call_errors_name_what_is_wrong(args, status, error):
    out = subprocess.run([ROS2, "service", "call", *args], capture_output=True, text=True, timeout=30,
                         env={**os.environ, **NO_DEFER})
    assert re.search(error, failed(out, status), re.S), out.stderr


# -- ros2 param, and /reset, against the sim ---------------------------------------------------

@pytest.mark.ros
def test_param_verbs_and_reset_against_the_sim(domain_id, tmp_path):
    sim = NodeProcess("sim", domain_id=domain_id, params=dict(mode="direct", camera_rate=7.5))
    try:
        names = ok(ros2(domain_id, "param", "list", "/sim")).splitlines()
        assert {"  scenario", "  camera_rate", "  mode", "  seed"} <= set(names) and names == sorted(names), names
        assert ok(ros2(domain_id, "param", "get", "sim", "camera_rate")) == "Double value is: 7.5\n"
        assert ok(ros2(domain_id, "param", "get", "/sim", "mode", "--hide-type")) == "direct\n"
        assert failed(ros2(domain_id, "param", "get", "/sim", "camera_rat"), 1) == \
            "ros2 param get: error: node /sim has no parameter 'camera_rat'; did you mean camera_rate or camera?"
        # gridnav nodes read these only at start-up; the node says so, and the value stays.
        assert failed(ros2(domain_id, "param", "set", "/sim", "camera_rate", "30"), 1) == \
            "ros2 param set: error: setting parameter camera_rate of /sim failed: " \
            "Trying to set a read-only parameter: camera_rate."
        typed = ok(ros2(domain_id, "param", "list", "/sim", "--param-type", "--filter", "camera"))
        assert typed == "  camera (type: string)\n  camera_rate (type: double)\n"

        dump = ok(ros2(domain_id, "param", "dump", "/sim"))
        params = yaml.safe_load(dump)["/sim"]["ros__parameters"]
        assert (params["camera_rate"], params["mode"], params["scenario"]) == (7.5, "direct", "dynamic-dynamic")
        assert set(params) == {n.strip() for n in names}

        reply = ok(ros2(domain_id, "service", "call", ifc.RESET.absolute(), ifc.RESET.type))
        match = re.fullmatch(r"requester: making request: std_srvs\.srv\.Trigger_Request\(\)\n\n"
                             r"response:\nstd_srvs\.srv\.Trigger_Response\(success=True, message='(.*)'\)\n\n", reply)
        assert match, reply
        assert set(json.loads(match.group(1))) >= {"episode", "start", "obstacles"}
    finally:
        sim.stop()

    # The dump is a parameter file the node itself takes back: a sim started from it has the values.
    params_file = tmp_path / "sim.yaml"
    params_file.write_text(dump)
    again = NodeProcess("sim", "--ros-args", "--params-file", str(params_file), domain_id=domain_id)
    try:
        assert ok(ros2(domain_id, "param", "get", "/sim", "camera_rate")) == "Double value is: 7.5\n"
        assert ok(ros2(domain_id, "param", "get", "/sim", "mode", "--hide-type")) == "direct\n"
    finally:
        again.stop()


@pytest.mark.ros
def test_param_list_of_every_node_and_missing_nodes(domain_id, probe):
    deadline = time.monotonic() + 60
    while True:   # discovery on a loaded machine can take longer than one listing's spin time
        out = ok(ros2(domain_id, "param", "list"))
        if "/probe:\n" in out or time.monotonic() > deadline:
            break
    assert "/probe:\n  start_type_description_service\n  use_sim_time\n" in out, out
    missing = ros2(domain_id, "param", "get", "/prob", "use_sim_time", "--timeout", "2")
    # The hint needs /probe discovered within those 2 s, which a loaded machine may not manage.
    assert re.fullmatch(rf"ros2 param get: error: node /prob not found within 2 s \(ROS_DOMAIN_ID={domain_id}\)"
                        r"(; did you mean /probe\?)?", failed(missing, 1))
