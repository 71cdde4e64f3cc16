"""``ros2 bag record | play | info`` of ros2_lite: the bag format, QoS choice and playback
clock as units, then the installed ``ros2`` recording a 30 Hz camera the probe publishes and
playing a bag back into the probe. Bags are checked with readers that are not ours: rosbags'
rosbag2 reader, the mcap library and mcap_ros2's decoder (what Foxglove's Python tools use).

Topic names and QoS profiles come from gridnav_core.interfaces, as in every test here; the
camera publisher keeps 100 frames (see Camera).
"""

import os
import re
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import Pose2D
from rclpy.duration import Duration, Infinite
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import String

from gridnav_core import interfaces as ifc
from launch_harness import NodeProcess, executable, ros_env

pytest.importorskip("ros2_lite", reason="ros2_lite is not installed (a real ros2cli is, see docs/ros2_cli.md)")
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from ros2_lite import bagfile  # noqa: E402
from ros2_lite.bag import qos_profile  # noqa: E402

ROS2 = executable("ros2")
NO_DEFER = {"ROS2_LITE_NO_DEFER": "1"}
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

CAMERA = ifc.CAMERA_IMAGE.absolute()      # sensor_msgs/msg/Image
STATUS = ifc.FIREBIRD_STATUS.absolute()   # std_msgs/msg/String, latched
POSE = ifc.ROBOT_POSE.absolute()          # geometry_msgs/msg/Pose2D, published best effort here
WIDTH, HEIGHT = 640, 512


def camera_frame(i: int) -> bytes:
    """Frame ``i`` of an arena-like bgr8 camera: flat cells, grid lines, a moving robot, sensor noise."""
    frame = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)
    frame[::64] = 255
    frame[:, ::64] = 255
    x = (i * 7) % (WIDTH - 40)
    frame[200:240, x:x + 40] = (0, 0, 255)
    frame += np.random.default_rng(i).integers(0, 3, frame.shape, dtype=np.uint8)
    return frame.tobytes()


def image(i: int) -> Image:
    msg = Image(height=HEIGHT, width=WIDTH, encoding="bgr8", step=WIDTH * 3, data=camera_frame(i))
    msg.header.frame_id = f"frame {i}"
    msg.header.stamp.sec = i
    return msg


def ros2(*args, timeout=60.0, **kwargs):
    return subprocess.run([ROS2, *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **NO_DEFER}, **kwargs)


def error_line(out) -> str:
    """The one ``error:`` line of a failed command (and no traceback)."""
    assert "Traceback" not in out.stderr, out.stderr
    errors = [line for line in out.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1, out.stderr
    return errors[0]


def profile(qos: ifc.Qos) -> dict:
    return bagfile.qos_dict(qos.profile())


def read_bag(folder):
    """{topic: (type, [message, ...])} through rosbags' rosbag2 reader."""
    out = {}
    with Reader(folder) as reader:
        for conn in reader.connections:
            out[conn.topic] = (conn.msgtype, [])
        for conn, _t, raw in reader.messages():
            out[conn.topic][1].append(TYPESTORE.deserialize_cdr(raw, conn.msgtype))
    return out


# -- units: QoS profiles and the choices made from them ---------------------------------------

def test_qos_profiles_are_stored_as_jazzy_writes_them():
    stored = profile(ifc.latched(3))
    assert list(stored) == ["history", "depth", "reliability", "durability", "deadline", "lifespan",
                            "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"]
    assert stored["history"] == "keep_last" and stored["depth"] == 3
    assert (stored["reliability"], stored["durability"]) == ("reliable", "transient_local")
    assert stored["deadline"] == {"sec": 0, "nsec": 0}   # unset: rmw's default
    # What discovery reports for a publisher that set none: infinite, which rmw writes so.
    discovered = ifc.IMAGE.profile()
    discovered.deadline = discovered.lifespan = discovered.liveliness_lease_duration = Infinite
    assert bagfile.qos_dict(discovered)["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    # Metadata version 8 and older stored the rmw numbers; Foxy wrote other "infinite" values.
    old = bagfile.normalize_qos({"history": 3, "depth": 0, "reliability": 2, "durability": 1, "liveliness": 1,
                                 "deadline": {"sec": 2147483647, "nsec": 4294967295},
                                 "lifespan": {"sec": 0, "nsec": 5}, "liveliness_lease_duration": {}})
    assert (old["history"], old["reliability"], old["durability"], old["liveliness"]) == \
        ("unknown", "best_effort", "transient_local", "automatic")
    assert old["deadline_ns"] == bagfile.INFINITE_NS and old["lifespan_ns"] == 5
    assert "deadline_ns" not in bagfile.stored_qos(old)


def test_the_recorder_matches_every_publisher_and_queues_deep():
    reliable, latched, best_effort = profile(ifc.IMAGE), profile(ifc.latched()), profile(ifc.NEWEST_BEST_EFFORT)
    assert bagfile.recording_qos([reliable]) == {"history": "keep_last", "depth": bagfile.RECORD_DEPTH,
                                                 "reliability": "reliable", "durability": "volatile"}
    assert bagfile.recording_qos([latched])["durability"] == "transient_local"
    mixed = bagfile.recording_qos([reliable, latched, best_effort])
    assert (mixed["reliability"], mixed["durability"]) == ("best_effort", "volatile")
    deep = dict(reliable, history="keep_last", depth=500)
    assert bagfile.recording_qos([deep])["depth"] == 500
    # The choice is a profile rclpy takes, and matching works as the choice says.
    assert qos_profile(bagfile.recording_qos([latched])).durability.name == "TRANSIENT_LOCAL"


def test_the_player_offers_the_recorded_qos():
    latched = bagfile.playback_qos([profile(ifc.latched())])
    assert (latched["reliability"], latched["durability"], latched["depth"]) == ("reliable", "transient_local", 10)
    best_effort = bagfile.playback_qos([profile(ifc.NEWEST_BEST_EFFORT)])
    assert best_effort["reliability"] == "best_effort"
    # Publishers that disagreed, or none recorded: reliable and volatile, as rosbag2 offers.
    for recorded in ([profile(ifc.latched()), profile(ifc.NEWEST_BEST_EFFORT)], []):
        fallback = bagfile.playback_qos(recorded)
        assert (fallback["reliability"], fallback["durability"]) == ("reliable", "volatile")
    assert bagfile.playback_qos([profile(ifc.EVENTS)])["depth"] == 100
    # A second of messages, for a reliable volatile topic: 60 frames of a camera played at 60 Hz.
    assert bagfile.playback_qos([profile(ifc.IMAGE)], messages_per_s=60.0)["depth"] == 60
    assert bagfile.playback_qos([profile(ifc.latched())], messages_per_s=60.0)["depth"] == 10
    built = qos_profile(best_effort)
    assert (built.reliability.name, built.depth) == ("BEST_EFFORT", 10)


def test_the_playback_clock_scales_recorded_gaps_from_the_first_publish():
    clock = bagfile.PlaybackClock(rate=2.0)
    assert clock.due(5_000_000_000) is None          # the first message goes at once
    clock.sent(5_000_000_000, now=100.25)            # ...and its publish returned at 100.25
    assert clock.due(5_000_000_000) == 100.25
    assert clock.due(7_000_000_000) == pytest.approx(101.25)   # 2 s recorded, at twice the speed
    clock.sent(7_000_000_000, now=103.0)                       # late: the next ones catch up
    assert clock.due(8_000_000_000) == pytest.approx(101.75)
    with pytest.raises(ValueError):
        bagfile.PlaybackClock(rate=0.0)


# -- units: writing and reading bags ------------------------------------------------------------

def write_bag(folder, frames=30, period_ns=33_333_333, max_bag_size=bagfile.DEFAULT_MAX_BAG_SIZE,
              compression="zstd", start_ns=1_700_000_000_000_000_000):
    """A bag like a recording of the probe's camera: a latched status, frames, a best-effort pose
    every third frame. Returns {topic: [(log time, message), ...]}."""
    writer = bagfile.BagWriter(folder, compression=compression, max_bag_size=max_bag_size)
    writer.add_topic(STATUS, "std_msgs/msg/String", [profile(ifc.latched())])
    writer.add_topic(CAMERA, "sensor_msgs/msg/Image", [profile(ifc.IMAGE)])
    writer.add_topic(POSE, "geometry_msgs/msg/Pose2D", [profile(ifc.NEWEST_BEST_EFFORT)])
    sent = {STATUS: [], CAMERA: [], POSE: []}

    def put(topic, t, msg):
        writer.write(topic, t, t - 1000, serialize_message(msg))
        sent[topic].append((t, msg))
    put(STATUS, start_ns - 1_000_000, String(data="arena-1"))
    for i in range(frames):
        t = start_ns + i * period_ns
        put(CAMERA, t, image(i))
        if i % 3 == 0:
            put(POSE, t + 1, Pose2D(x=float(i), y=-2.0, theta=0.25))
    writer.close()
    return sent


def test_a_written_bag_is_what_rosbag2_and_foxglove_read(tmp_path):
    folder = tmp_path / "run"
    sent = write_bag(folder, frames=12)
    meta = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (meta["version"], meta["storage_identifier"], meta["ros_distro"]) == (9, "mcap", "jazzy")
    assert meta["relative_file_paths"] == ["run_0.mcap"] and meta["message_count"] == 1 + 12 + 4
    assert (meta["compression_format"], meta["compression_mode"]) == ("", "")   # chunk compression is inside MCAP
    assert meta["starting_time"]["nanoseconds_since_epoch"] == sent[STATUS][0][0]
    assert meta["duration"]["nanoseconds"] == sent[CAMERA][-1][0] - sent[STATUS][0][0]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics[CAMERA]["message_count"] == 12 and topics[CAMERA]["topic_metadata"]["serialization_format"] == "cdr"
    assert topics[STATUS]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert topics[CAMERA]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")

    got = read_bag(folder)
    assert {t: (ty, len(m)) for t, (ty, m) in got.items()} == {
        STATUS: ("std_msgs/msg/String", 1), CAMERA: ("sensor_msgs/msg/Image", 12),
        POSE: ("geometry_msgs/msg/Pose2D", 4)}
    assert got[CAMERA][1][7].header.frame_id == "frame 7" and got[CAMERA][1][7].data.tobytes() == camera_frame(7)

    with open(folder / "run_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas["sensor_msgs/msg/Image"].encoding == "ros2msg"
        assert "\nMSG: std_msgs/Header\n" in schemas["sensor_msgs/msg/Image"].data.decode()
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        channel = next(c for c in summary.channels.values() if c.topic == STATUS)
        assert channel.message_encoding == "cdr"
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["reliability"] == "reliable"
        assert "rosbag2" in {m.name for m in reader.iter_metadata()}
        decoded = [(ch.topic, m) for _s, ch, _r, m in reader.iter_decoded_messages(topics=[STATUS, POSE])]
    assert decoded[0][1].data == "arena-1" and [m.x for t, m in decoded if t == POSE] == [0.0, 3.0, 6.0, 9.0]


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_splitting_by_size_gives_files_that_read_as_one_bag(tmp_path, compression):
    folder = tmp_path / "split"
    limit = 2 << 20
    sent = write_bag(folder, frames=20, max_bag_size=limit, compression=compression)
    files = sorted(folder.glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    assert len(files) >= 3 and [p.name for p in files] == [f"split_{i}.mcap" for i in range(len(files))]
    meta = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [p.name for p in files]
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"] == 1 + 20 + 7
    # A file is cut once it reaches the limit: it ends over it by less than a chunk and a frame.
    for path in files[:-1]:
        assert limit - 2 * bagfile.CHUNK_SIZE < path.stat().st_size < limit + 2 * len(camera_frame(0))
    got = read_bag(folder)
    assert [m.header.frame_id for m in got[CAMERA][1]] == [f"frame {i}" for i in range(20)]
    assert [m.x for m in got[POSE][1]] == [m.x for _t, m in sent[POSE]]
    # Each file stands alone too (its own schemas and channels), as Foxglove opens one file.
    with open(files[-1], "rb") as f:
        assert {c.topic for c in make_reader(f).get_summary().channels.values()} == {STATUS, CAMERA, POSE}
    order = [t for _topic, t, _data in bagfile.iter_messages(bagfile.open_bag(folder))]
    assert order == sorted(order) and len(order) == meta["message_count"]


def test_a_recording_killed_after_a_split_leaves_the_finished_files_as_a_bag(tmp_path):
    folder = tmp_path / "killed"
    writer = bagfile.BagWriter(folder, compression="none", max_bag_size=2 << 20)
    writer.add_topic(CAMERA, "sensor_msgs/msg/Image", [profile(ifc.IMAGE)])
    i = 0
    while len(writer.done) < 2:   # two files finished, a third open: then the process dies
        writer.write(CAMERA, 1_000 + i, 1_000 + i, serialize_message(image(i)))
        i += 1
    got = read_bag(folder)
    finished = sum(f.info.count for f in writer.done)
    assert [m.header.frame_id for m in got[CAMERA][1]] == [f"frame {n}" for n in range(finished)]
    assert sorted(p.name for p in folder.glob("*.mcap")) == ["killed_0.mcap", "killed_1.mcap", "killed_2.mcap"]


def test_a_failed_write_keeps_a_readable_bag(tmp_path, monkeypatch):
    """A full disk in the middle of a chunk: the file is cut back to its last whole chunk, ended,
    and metadata.yaml says what it holds."""
    folder = tmp_path / "full"
    writer = bagfile.BagWriter(folder, compression="none")
    writer.add_topic(CAMERA, "sensor_msgs/msg/Image", [profile(ifc.IMAGE)])
    output = writer.current.out
    disk = output.file

    class FullDisk:
        """The bag's file on a disk with room for ``capacity`` bytes: a short write, then ENOSPC;
        cutting the file gives room back."""
        capacity = int(3.5 * len(camera_frame(0)))

        def write(self, data):
            room = self.capacity - disk.tell()
            if room <= 0:
                raise OSError(28, "No space left on device", str(output.path))
            return disk.write(bytes(data)[:room])

        def __getattr__(self, name):   # truncate, seek, close: the real file's
            return getattr(disk, name)
    monkeypatch.setattr(output, "file", FullDisk())
    with pytest.raises(bagfile.BagError) as failure:
        for i in range(10):
            writer.write(CAMERA, 1_000 + i, 1_000 + i, serialize_message(image(i)))
    message = str(failure.value)
    assert re.fullmatch(r"cannot write .*full_0\.mcap: No space left on device; stopped recording, "
                        r"the (\d+) messages written before are kept in .*full", message), message
    kept = int(re.search(r"the (\d+) messages", message).group(1))
    assert kept >= 2
    got = read_bag(folder)
    assert [m.header.frame_id for m in got[CAMERA][1]] == [f"frame {i}" for i in range(kept)]
    with pytest.raises(bagfile.BagError, match="stopped recording"):
        writer.write(CAMERA, 2_000, 2_000, b"")   # nothing more goes in


def test_info_prints_what_ros2_bag_info_prints(tmp_path, monkeypatch):
    monkeypatch.setenv("TZ", "UTC")
    time.tzset()
    try:
        write_bag(tmp_path / "run", frames=4, start_ns=1_700_000_000_250_000_000)
        out = ros2("bag", "info", str(tmp_path / "run"))
    finally:
        monkeypatch.undo()
        time.tzset()
    assert out.returncode == 0, out.stderr
    size = bagfile.file_size((tmp_path / "run" / "run_0.mcap").stat().st_size)
    assert out.stdout == (
        "\n"
        "Files:             run_0.mcap\n"
        f"Bag size:          {size}\n"
        "Storage id:        mcap\n"
        "ROS Distro:        jazzy\n"
        "Duration:          0.101000000s\n"
        "Start:             Nov 14 2023 22:13:20.249000000 (1700000000.249000000)\n"
        "End:               Nov 14 2023 22:13:20.350000000 (1700000000.350000000)\n"
        "Messages:          7\n"
        f"Topic information: Topic: {STATUS} | Type: std_msgs/msg/String | Count: 1 | Serialization Format: cdr\n"
        f"                   Topic: {CAMERA} | Type: sensor_msgs/msg/Image | Count: 4 | Serialization Format: cdr\n"
        f"                   Topic: {POSE} | Type: geometry_msgs/msg/Pose2D | Count: 2 | Serialization Format: cdr\n"
        "Service:           0\n"
        "Service information: \n")
    single = ros2("bag", "info", str(tmp_path / "run" / "run_0.mcap"))   # one file without its folder
    assert single.returncode == 0 and "Messages:          7\n" in single.stdout, single.stderr


def test_bag_errors_name_what_is_wrong(tmp_path):
    (tmp_path / "taken").mkdir()
    (tmp_path / "not_a_bag").mkdir()
    (tmp_path / "leftover").mkdir()
    (tmp_path / "leftover" / "leftover_0.mcap").write_bytes(b"\x89MCAP0\r\n")
    (tmp_path / "garbled").mkdir()
    (tmp_path / "garbled" / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    (tmp_path / "wrong").mkdir()
    (tmp_path / "wrong" / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: 9\n")
    (tmp_path / "a_file").write_text("")
    cases = [
        (("bag", "info", str(tmp_path / "missing")), 1, r"missing: no such bag folder"),
        (("bag", "play", str(tmp_path / "missing")), 1, r"missing: no such bag folder"),
        (("bag", "info", str(tmp_path / "not_a_bag")), 1, r"not_a_bag is not a rosbag2 bag: it has no metadata.yaml$"),
        (("bag", "play", str(tmp_path / "leftover")), 1, r"no metadata.yaml; it holds leftover_0.mcap \(a recording"),
        (("bag", "info", str(tmp_path / "garbled")), 1, r"garbled/metadata.yaml is not readable YAML"),
        (("bag", "info", str(tmp_path / "wrong")), 1, r"wrong/metadata.yaml is not rosbag2 metadata: it has no "
                                                       r"'storage_identifier'"),
        (("bag", "record", "-o", str(tmp_path / "taken"), "/x"), 1, r"output folder '.*taken' already exists"),
        (("bag", "record", "-o", str(tmp_path / "a_file" / "bag"), "/x"), 1,
         r"cannot create the bag folder '.*a_file/bag': Not a directory"),
        (("bag", "record", "-o", str(tmp_path / "new")), 2, r"give the topics to record, or -a"),
        (("bag", "record", "-o", str(tmp_path / "new"), "-b", "1000", "/x"), 2,
         r"--max-bag-size must be 0 .* at least"),
        (("bag", "record", "-o", str(tmp_path / "new"), "--compression", "bz2", "/x"), 2, r"invalid choice: 'bz2'"),
        (("bag", "play", str(tmp_path / "taken"), "--rate", "0"), 2, r"--rate must be a positive number, not '0'"),
        (("bag", "reindex", str(tmp_path)), 2, r"'ros2 bag reindex' is not supported.*ros2 bag record"),
    ]
    for args, status, pattern in cases:
        out = ros2(*args)
        assert out.returncode == status, (args, out.returncode, out.stderr)
        assert re.search(pattern, error_line(out)), (args, out.stderr)
    assert not (tmp_path / "new").exists()


# -- the command against a live graph ------------------------------------------------------------

class Camera:
    """The probe as a robot: a 30 Hz camera (``frames`` frames, then it stops) and a best-effort
    pose every third frame, counted as they are published."""

    def __init__(self, probe, frames: int):
        # Keep 100 (3 s): with keep last 1 (the contract's camera), a frame DDS cannot hand over
        # before the next one replaces it is gone whatever the reader does, and on a loaded
        # 2-core machine readers stall that long (a few of 300 frames lost, 70 in a load spike).
        # With a history as deep as the recorder's queue, the count shows what the recorder
        # itself loses.
        self.camera = probe.publisher(CAMERA, Image, ifc.EVENTS.profile())
        self.poses = probe.publisher(POSE, Pose2D, qos_profile_sensor_data)
        self.frames, self.sent, self.pose_xs = frames, 0, []
        self.done = threading.Event()
        self._node = probe.node
        self._timer = None

    def start(self):
        self._timer = self._node.create_timer(1 / 30, self._tick)

    def _tick(self):
        if self.sent == self.frames:
            self._timer.cancel()
            self.done.set()
            return
        self.camera.publish(image(self.sent))
        if self.sent % 3 == 0:
            self.poses.publish(Pose2D(x=float(self.sent), y=-2.0, theta=0.25))
            self.pose_xs.append(float(self.sent))
        self.sent += 1


@pytest.mark.ros
def test_record_keeps_every_message_of_a_30hz_camera(domain_id, probe, tmp_path):
    folder = tmp_path / "run1"
    status = probe.publisher(STATUS, String, ifc.latched().profile())
    status.publish(String(data="arena-1"))   # before the recorder exists: only a latched reader gets it
    robot = Camera(probe, frames=90)          # 3 s, about 90 MB of frames
    split = 12 << 20
    recorder = NodeProcess("ros2", "bag", "record", "-o", str(folder), "--max-bag-size", str(split),
                           CAMERA, STATUS.lstrip("/"), POSE, domain_id=domain_id, env=NO_DEFER)
    for pub in (status, robot.camera, robot.poses):
        probe.wait_for_subscriber(pub, timeout=30)
    robot.start()
    assert robot.done.wait(timeout=120), f"{robot.sent} of {robot.frames} frames published"
    # Every frame and the status are in the recorder's subscriptions once acknowledged; the
    # recorder takes what they hold when it stops.
    assert robot.camera.wait_for_all_acked(Duration(seconds=30)) and status.wait_for_all_acked(Duration(seconds=30))
    recorder.stop(timeout=60)
    assert re.search(rf"recorded \d+ messages on 3 topics into {folder}", recorder.output()), recorder.output()

    got = read_bag(folder)
    assert got[CAMERA][0] == "sensor_msgs/msg/Image" and got[STATUS][0] == "std_msgs/msg/String"
    assert got[POSE][0] == "geometry_msgs/msg/Pose2D"
    frames = got[CAMERA][1]
    assert [f.header.frame_id for f in frames] == [f"frame {i}" for i in range(robot.sent)], "a frame was lost"
    assert len(frames) == robot.sent == 90
    assert (frames[41].height, frames[41].width, frames[41].encoding) == (HEIGHT, WIDTH, "bgr8")
    assert frames[41].data.tobytes() == camera_frame(41)
    assert [m.data for m in got[STATUS][1]] == ["arena-1"]
    # Best effort promises no delivery: what was recorded is what was sent, in order.
    xs = [m.x for m in got[POSE][1]]
    assert xs and all(x in robot.pose_xs for x in xs) and xs == sorted(xs), (xs, robot.pose_xs)

    meta = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    files = meta["relative_file_paths"]
    assert len(files) >= 2 and files == [f"run1_{i}.mcap" for i in range(len(files))], files
    offered = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]
               for t in meta["topics_with_message_count"]}
    assert (offered[STATUS]["reliability"], offered[STATUS]["durability"]) == ("reliable", "transient_local")
    assert (offered[CAMERA]["reliability"], offered[POSE]["reliability"]) == ("reliable", "best_effort")
    with open(folder / files[0], "rb") as f:
        assert {c.compression for c in make_reader(f).get_summary().chunk_indexes} == {"zstd"}

    info = ros2("bag", "info", str(folder))
    assert info.returncode == 0, info.stderr
    assert f"Files:             {files[0]}\n                   {files[1]}\n" in info.stdout
    assert f"Messages:          {1 + len(frames) + len(xs)}\n" in info.stdout
    assert f"Topic: {CAMERA} | Type: sensor_msgs/msg/Image | Count: {len(frames)} | Serialization Format: cdr" \
        in info.stdout


@pytest.mark.ros
def test_record_all_takes_new_topics_and_ends_on_sigterm(domain_id, probe, tmp_path):
    recorder = NodeProcess("ros2", "bag", "record", "-o", str(tmp_path / "b"), "-a", domain_id=domain_id,
                           env=NO_DEFER)
    recorder.wait_for_output(r"recording /rosout ", timeout=30)   # the probe's log: it is recording
    status = probe.publisher(STATUS, String, ifc.latched().profile())
    status.publish(String(data="idle"))
    recorder.wait_for_output(rf"recording {STATUS} \(std_msgs/msg/String; reliable, transient_local\)", timeout=30)
    assert status.wait_for_all_acked(Duration(seconds=30))
    recorder.process.signal(signal.SIGTERM)
    assert recorder.process.wait(60) == 0, recorder.output()
    recorder.stop()
    assert [m.data for m in read_bag(tmp_path / "b")[STATUS][1]] == ["idle"]


@pytest.mark.ros
def test_a_recording_of_nothing_is_an_empty_bag(domain_id, tmp_path):
    recorder = NodeProcess("ros2", "bag", "record", "-o", str(tmp_path / "b"), "/nobody", domain_id=domain_id,
                           env=NO_DEFER)
    recorder.wait_for_output(rf"waiting for /nobody to be published \(ROS_DOMAIN_ID={domain_id}\)", timeout=30)
    recorder.stop(expect=0)
    assert read_bag(tmp_path / "b") == {}
    info = ros2("bag", "info", str(tmp_path / "b"))
    assert info.returncode == 0 and "Messages:          0\n" in info.stdout, info.stderr


@pytest.mark.ros
def test_a_full_disk_ends_the_recording_with_one_line_and_a_readable_bag(domain_id, probe, tmp_path):
    """A file size limit (ulimit -f) fails writes as a full disk does."""
    folder = tmp_path / "full"
    robot = Camera(probe, frames=300)
    robot.start()
    # ulimit -f 8192: 4 or 8 MB (the shell's block size), a few frames; the shell then becomes ros2.
    out = subprocess.run(["sh", "-c", 'ulimit -f 8192 && exec "$0" "$@"', ROS2, "bag", "record", "-o", str(folder),
                          "--compression", "none", CAMERA],
                         capture_output=True, text=True, timeout=120, env=ros_env(domain_id, **NO_DEFER))
    assert out.returncode == 1, out.stderr
    line = error_line(out)
    match = re.fullmatch(rf"ros2 bag record: error: cannot write {folder}/full_0\.mcap: File too large; "
                         rf"stopped recording, the (\d+) messages written before are kept in {folder}", line)
    assert match, line
    frames = read_bag(folder)[CAMERA][1]
    assert len(frames) == int(match.group(1)) >= 1
    first = int(frames[0].header.frame_id.split()[1])
    assert [f.header.frame_id for f in frames] == [f"frame {first + i}" for i in range(len(frames))]


class Arrivals:
    """What the probe hears on the played topics, with each message's source timestamp."""

    def __init__(self, probe):
        self._lock = threading.Condition()
        self.got = {STATUS: [], CAMERA: [], POSE: []}
        for topic, msg_type, qos in ((STATUS, String, ifc.latched().profile()),
                                     (CAMERA, Image, ifc.EVENTS.profile()),
                                     (POSE, Pose2D, qos_profile_sensor_data)):
            probe.node.create_subscription(msg_type, topic, self._store(topic), qos)

    def _store(self, topic):
        def store(msg, info):
            with self._lock:
                self.got[topic].append((info["source_timestamp"], msg))
                self._lock.notify_all()
        return store

    def wait_for(self, topic, count, timeout=30.0):
        deadline = time.monotonic() + timeout
        with self._lock:
            while len(self.got[topic]) < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"{len(self.got[topic])} of {count} messages on {topic} within {timeout} s")
                self._lock.wait(left)


@pytest.mark.ros
def test_play_publishes_every_message_in_order_at_the_rate(domain_id, probe, tmp_path):
    sent = write_bag(tmp_path / "run", frames=60)   # 2 s of a 30 Hz camera
    heard = Arrivals(probe)
    player = NodeProcess("ros2", "bag", "play", str(tmp_path / "run"), "--rate", "2",
                         "--wait-for-subscribers", "30", domain_id=domain_id, env=NO_DEFER)
    player.process.wait(120)
    player.stop(expect=0)
    heard.wait_for(CAMERA, 60)
    heard.wait_for(STATUS, 1)
    assert [m.header.frame_id for _ts, m in heard.got[CAMERA]] == [f"frame {i}" for i in range(60)]
    assert heard.got[CAMERA][23][1].data.tobytes() == camera_frame(23)
    assert [m.data for _ts, m in heard.got[STATUS]] == ["arena-1"]
    sent_xs = [m.x for _t, m in sent[POSE]]
    xs = [m.x for _ts, m in heard.got[POSE]]   # best effort: no promise that all arrive
    assert xs and all(x in sent_xs for x in xs) and xs == sorted(xs)

    # Each message left when its recorded time, halved, had passed since the first one left
    # (source timestamps: the player's own clock, whatever the delivery took).
    recorded = {(topic, i): t for topic, msgs in sent.items() for i, (t, _m) in enumerate(msgs)}
    played = [(ts, recorded[(topic, sent_index(sent, topic, m))])
              for topic, msgs in heard.got.items() for ts, m in msgs]
    played.sort()
    assert [t for _ts, t in played] == sorted(t for _ts, t in played), "played out of recorded order"
    first_ts, first_t = played[0]
    assert first_t == sent[STATUS][0][0]
    clocks = 0.002 + 0.0005 * (played[-1][1] - first_t) / 1e9   # wall clock vs monotonic clock
    for ts, t in played:
        assert (ts - first_ts) / 1e9 >= (t - first_t) / 1e9 / 2 - clocks, "a message left before its time"


def sent_index(sent, topic, msg):
    if topic == CAMERA:
        return int(msg.header.frame_id.split()[1])
    if topic == POSE:
        return [m.x for _t, m in sent[POSE]].index(msg.x)
    return 0


@pytest.mark.ros
def test_ctrl_c_ends_a_looping_play_of_some_topics(domain_id, probe, tmp_path):
    write_bag(tmp_path / "run", frames=6)
    heard = Arrivals(probe)
    player = NodeProcess("ros2", "bag", "play", str(tmp_path / "run" / "run_0.mcap"), "--loop",
                         "--topics", CAMERA.lstrip("/"), "--wait-for-subscribers", "30",
                         domain_id=domain_id, env=NO_DEFER)
    heard.wait_for(CAMERA, 8)   # more than one pass of the bag's 6 frames
    player.stop(expect=0)
    assert "Traceback" not in player.output() and "KeyboardInterrupt" not in player.output()
    assert heard.got[STATUS] == [] and heard.got[POSE] == []   # not among --topics


@pytest.mark.ros
def test_play_of_a_damaged_file_is_one_error_line(domain_id, tmp_path):
    write_bag(tmp_path / "run", frames=10, compression="zstd")
    path = tmp_path / "run" / "run_0.mcap"
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 4096] = bytes(4096)
    path.write_bytes(bytes(data))
    out = subprocess.run([ROS2, "bag", "play", str(tmp_path / "run"), "--wait-for-subscribers", "0"],
                         capture_output=True, text=True, timeout=60, env=ros_env(domain_id, **NO_DEFER))
    assert out.returncode == 1
    assert re.search(r"ros2 bag play: error: .*run_0\.mcap is damaged \(", error_line(out)), out.stderr
