"""Who may drive the robot: by default only processes of this host reach the graph.

Two network namespaces joined by a veth pair stand in for two hosts (root is needed; the
traffic stays inside them). In host A runs the Firebird bridge, started as ``ros2 run`` would
start it, with no discovery setting of its own: the default comes from gridnav's node
plumbing. Host B runs a stranger: a plain rclpy publisher of ``/action`` with ROS's stock
settings. A second publisher in host A sends other actions, the positive control: the bridge
is up and discovering. Then the same with the opt-in, ``ROS_STATIC_PEERS`` on both hosts.

The one-sided case: the stranger names host A in its own ``ROS_STATIC_PEERS`` and host A names
nobody. Network namespaces share ``/dev/shm`` (and so could meet through Fast DDS's shared
memory, which a real second host cannot), so the stranger gets a private tmpfs there
(``unshare -m``): what is tested is what crosses the network.
"""

import os
import re
import shutil
import subprocess
import sys
import time

import pytest

from gridnav_bringup import supervise
from gridnav_firebird.emulator import RecordingFirmware

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PUBLISHER = """
import sys, rclpy
from rclpy.node import Node
from std_msgs.msg import UInt8
rclpy.init()
node = Node(sys.argv[2])
pub = node.create_publisher(UInt8, "/action", 10)
node.create_timer(0.1, lambda: pub.publish(UInt8(data=int(sys.argv[1]))))
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


def run(*cmd, check=True):
    return subprocess.run(cmd, capture_output=True, text=True, check=check)


@pytest.fixture
def two_hosts():
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 for network namespaces")
    tag = f"{os.getpid() % 10000}"
    a, b = f"gnA{tag}", f"gnB{tag}"
    net = 10 + os.getpid() % 200
    ips = {a: f"10.77.{net}.1", b: f"10.77.{net}.2"}
    try:
        for ns in (a, b):
            run("ip", "netns", "add", ns)
            run("ip", "-n", ns, "link", "set", "lo", "up")
        run("ip", "link", "add", f"va{tag}", "netns", a, "type", "veth", "peer", "name", f"vb{tag}", "netns", b)
        for ns, dev in ((a, f"va{tag}"), (b, f"vb{tag}")):
            run("ip", "-n", ns, "addr", "add", f"{ips[ns]}/24", "dev", dev)
            run("ip", "-n", ns, "link", "set", dev, "up", "multicast", "on")
        # DDS reads the interfaces once, at start: wait until both ends have carrier.
        deadline = time.monotonic() + 10
        for ns, dev in ((a, f"va{tag}"), (b, f"vb{tag}")):
            while "state UP" not in run("ip", "-n", ns, "-o", "link", "show", dev).stdout:
                assert time.monotonic() < deadline, f"{dev} in {ns} did not come up"
                time.sleep(0.05)
        yield a, b, ips
    finally:
        for ns in (a, b):
            run("ip", "netns", "del", ns, check=False)


def in_host(ns, argv, env, log, private_shm=False):
    if private_shm:   # its own /dev/shm, as a process of another machine has
        argv = ["unshare", "-m", "sh", "-c", 'mount -t tmpfs tmpfs /dev/shm && exec "$@"', "sh", *argv]
    return supervise.Process(["ip", "netns", "exec", ns, *argv], env=env, log_path=log)


#: What a process's environment says about discovery and Fast DDS profiles: none of the test's own.
DISCOVERY_VARIABLES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "FASTRTPS_DEFAULT_PROFILES_FILE",
                       "FASTDDS_DEFAULT_PROFILES_FILE")


def clean_env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in DISCOVERY_VARIABLES}
    env.update(ROS_DOMAIN_ID="7", PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0", **extra)
    return env


def moves_of(bridge, action):
    return len(re.findall(rf"move \d+: action {action} ", bridge.output()))


def heard_from(bridge, action):
    """Actions the bridge got from the publisher of ``action``: moves it made, and refusals while
    another's move was under way (on a loaded machine the other publisher can keep it busy)."""
    return moves_of(bridge, action) + len(re.findall(rf"refused action {action}\b", bridge.output()))


def drive_session(tmp_path, hosts, bridge_env, stranger_env, local_moves=10, timeout=90.0, private_shm=False):
    """Start bridge, local control and stranger; wait for ``local_moves`` moves of the control."""
    a, b, _ = hosts
    with RecordingFirmware() as robot:
        bridge = in_host(a, [supervise.find_executable("firebird_bridge"), "--ros-args", "-p", f"port:={robot.device_path}",
                             "-p", "turn_time_per_45deg:=0.02", "-p", "drive_time_per_cell:=0.05",
                             "-p", "pause_after_turn:=0.0", "-p", "cmd_timeout:=30.0"],
                         bridge_env, tmp_path / "bridge.log")
        local = in_host(a, [sys.executable, "-c", PUBLISHER, "0", "local_control"], bridge_env, tmp_path / "local.log")
        stranger = in_host(b, [sys.executable, "-c", PUBLISHER, "4", "stranger"], stranger_env,
                           tmp_path / "stranger.log", private_shm)
        try:
            deadline = time.monotonic() + timeout
            while moves_of(bridge, 0) < local_moves:
                assert time.monotonic() < deadline and bridge.alive(), bridge.output()[-2000:]
                if heard_from(bridge, 4) and stranger_env.get("ROS_STATIC_PEERS"):
                    break   # the opt-in case only needs the stranger to be heard
                time.sleep(0.05)
            return moves_of(bridge, 0), heard_from(bridge, 4), bridge.output()
        finally:
            for proc in (stranger, local, bridge):
                proc.stop(10.0)
                proc.finish_output()


def test_by_default_a_stranger_on_the_network_cannot_drive_the_robot(two_hosts, tmp_path):
    local, strange, out = drive_session(tmp_path, two_hosts, clean_env(), clean_env())
    assert local >= 10, out[-2000:]
    # Both publish at 10 Hz; the bridge takes whichever action comes when it is idle: had it heard
    # the stranger, about half of these moves would be the stranger's.
    assert strange == 0, f"the bridge heard the stranger {strange} times:\n{out[-2000:]}"


def test_with_static_peers_the_other_host_is_heard(two_hosts, tmp_path):
    a, b, ips = two_hosts
    bridge_env = clean_env(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=ips[b])
    stranger_env = clean_env(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=ips[a])
    local, strange, out = drive_session(tmp_path, two_hosts, bridge_env, stranger_env, local_moves=1000,
                                        timeout=90.0)
    assert strange >= 1, f"the peer was never heard ({local} local moves):\n{out[-2000:]}"


@pytest.mark.parametrize("profile", ["default", "fastdds.xml"])
def test_a_stranger_that_names_this_host_as_its_peer_is_not_heard(two_hosts, tmp_path, profile):
    """One-sided: the stranger sets ROS_STATIC_PEERS to host A; host A opened nothing. With gridnav's
    default, and with the opt-in speed profile (config/fastdds.xml), nothing from host B arrives."""
    from gridnav_core import config

    a, b, ips = two_hosts
    bridge_env = clean_env() if profile == "default" else clean_env(
        FASTRTPS_DEFAULT_PROFILES_FILE=str(config.config_path("fastdds.xml")))
    stranger_env = clean_env(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=ips[a])
    local, strange, out = drive_session(tmp_path, two_hosts, bridge_env, stranger_env, private_shm=True)
    assert local >= 10, out[-2000:]
    assert strange == 0, f"the bridge heard the one-sided stranger {strange} times:\n{out[-2000:]}"
