"""rosbag2 bags in MCAP storage, without rclpy: metadata.yaml, the MCAP files, QoS choice,
message definitions, ``ros2 bag info``'s text and the playback clock.

A bag is a folder ``NAME/`` holding ``metadata.yaml`` and ``NAME_0.mcap``, ``NAME_1.mcap``...
as rosbag2 of ROS 2 Jazzy writes them (metadata version 9), so a real ``ros2 bag``,
``rosbags`` and Foxglove read them:

- each MCAP file is self-contained (profile ``ros2``): a ``ros2msg`` schema per type with the
  full definition text (dependencies after ``====`` separators, from rosbags' Jazzy type
  store), a ``cdr`` channel per topic whose metadata carries ``offered_qos_profiles`` and
  ``topic_type_hash``, chunks compressed with zstd or lz4, and a ``rosbag2`` metadata record;
- compression is MCAP chunk compression, inside the storage, so metadata.yaml's
  ``compression_format``/``compression_mode`` stay empty (rosbag2's "file" and "message"
  modes compress whole files or messages, which is something else).

The rclpy side (subscribing, publishing) is in :mod:`ros2_lite.bag`.
"""

from __future__ import annotations

import errno
import heapq
import importlib
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

from ros2_lite import __version__
from ros2_lite.errors import CliError

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9          # what rosbag2 0.26 (Jazzy) writes
STORAGE_ID = "mcap"
SERIALIZATION = "cdr"
COMPRESSIONS = ("zstd", "lz4", "none")
DEFAULT_MAX_BAG_SIZE = 1 << 30  # bytes; 0: one file however long the recording
MIN_MAX_BAG_SIZE = 64 << 10
CHUNK_SIZE = 1 << 20          # MCAP's default: a chunk is compressed and indexed as one
LIBRARY = f"ros2_lite-{__version__}"


class BagError(CliError):
    """A bag that cannot be read or written: one line for the user, exit status 1."""


def _needs(package: str):
    return BagError(f"ros2 bag needs the Python package '{package}' (pinned in gridnav's requirements.txt; "
                    f"pip install {package}) in {sys.executable}")


def _require(module: str, package: str) -> None:
    try:
        importlib.import_module(module)
    except ImportError:
        raise _needs(package) from None


# -- QoS profiles as metadata.yaml stores them ---------------------------------------

INFINITE_NS = (1 << 63) - 1   # RMW_DURATION_INFINITE
# What Foxy-era bags wrote for "infinite" (rosbag2 translates them the same way).
_FOXY_INFINITE = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF), (INFINITE_NS // 10**9, INFINITE_NS % 10**9)}

# Metadata version <= 8 stored the policies as their rmw enum numbers.
_POLICY_NUMBERS = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown", "best_available"),
    "liveliness": ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown",
                   "best_available"),
}


def _duration(ns: int) -> dict:
    return {"sec": ns // 10**9, "nsec": ns % 10**9}


def qos_dict(profile) -> dict:
    """An rclpy QoSProfile (or anything with its attributes) as a version-9 metadata entry."""
    def policy(value) -> str:
        return value.name.lower() if hasattr(value, "name") else str(value)

    def ns(value) -> int:
        return min(int(getattr(value, "nanoseconds", value)), INFINITE_NS)

    return {
        "history": policy(profile.history),
        "depth": int(profile.depth),
        "reliability": policy(profile.reliability),
        "durability": policy(profile.durability),
        "deadline": _duration(ns(profile.deadline)),
        "lifespan": _duration(ns(profile.lifespan)),
        "liveliness": policy(profile.liveliness),
        "liveliness_lease_duration": _duration(ns(profile.liveliness_lease_duration)),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def normalize_qos(entry: dict) -> dict:
    """A stored profile (version 9 names or version <= 8 numbers) in version-9 form, keys in
    rosbag2's order; the durations also as nanoseconds under ``*_ns`` keys (infinite:
    :data:`INFINITE_NS`), which are never written out."""
    def policy(key: str) -> str:
        value = entry.get(key, "system_default")
        if isinstance(value, int) and not isinstance(value, bool):
            names = _POLICY_NUMBERS[key]
            value = names[value] if 0 <= value < len(names) else "unknown"
        return str(value).lower()

    def nanoseconds(key: str) -> int:
        d = entry.get(key) or {}
        sec, nsec = int(d.get("sec", 0)), int(d.get("nsec", 0))
        return INFINITE_NS if (sec, nsec) in _FOXY_INFINITE else min(sec * 10**9 + nsec, INFINITE_NS)

    out = {"history": policy("history"), "depth": int(entry.get("depth", 0) or 0),
           "reliability": policy("reliability"), "durability": policy("durability")}
    for key in ("deadline", "lifespan", "liveliness", "liveliness_lease_duration"):
        if key == "liveliness":
            out[key] = policy(key)
        else:
            ns = nanoseconds(key)
            out[key], out[key + "_ns"] = _duration(ns), ns
    out["avoid_ros_namespace_conventions"] = bool(entry.get("avoid_ros_namespace_conventions", False))
    return out


def stored_qos(profile: dict) -> dict:
    """A normalized profile without its ``*_ns`` helper keys: what the files hold."""
    return {k: v for k, v in profile.items() if not k.endswith("_ns")}


#: The recorder's history depth: about three seconds of a 30 Hz camera may wait in the
#: subscription's queue while this process is busy, before the oldest would be dropped.
RECORD_DEPTH = 100
#: The player's least history depth (rosbag2's), or the recorded one if larger...
PLAY_DEPTH = 10
#: ...or as many messages as it publishes in this many seconds on the topic, so that a
#: subscriber that stalls (or finishes discovering the player) within it still gets them all.
PLAY_WINDOW_S = 1.0
MAX_PLAY_DEPTH = 1000


def recording_qos(offered: list[dict]) -> dict:
    """The subscription a recorder needs to hear every publisher in ``offered`` (version-9
    profiles of the publishers) without losing a message.

    - reliable when every publisher is reliable (a reliable reader does not match a
      best-effort writer; a best-effort reader hears both, with best effort);
    - transient local when every publisher is, so latched topics hand over what they hold
      (a transient-local reader does not match a volatile writer);
    - keep last :data:`RECORD_DEPTH` (or a publisher's larger depth), so a burst waits in the
      queue instead of pushing out unread messages.
    """
    profiles = [normalize_qos(q) for q in offered]
    reliable = bool(profiles) and all(q["reliability"] == "reliable" for q in profiles)
    latched = bool(profiles) and all(q["durability"] == "transient_local" for q in profiles)
    depths = [q["depth"] for q in profiles if q["history"] == "keep_last"]
    return {"history": "keep_last", "depth": max([RECORD_DEPTH, *depths]),
            "reliability": "reliable" if reliable else "best_effort",
            "durability": "transient_local" if latched else "volatile"}


def playback_qos(recorded: list[dict], messages_per_s: float = 0.0) -> dict:
    """The publisher a player offers for a topic recorded with ``recorded`` profiles, played at
    ``messages_per_s``.

    Like rosbag2: if every recorded publisher offered the same compatibility policies
    (reliability, durability, deadline, liveliness), offer those; otherwise (or with nothing
    recorded) reliable and volatile, which every volatile subscription can match.

    History: keep last :data:`PLAY_DEPTH`, or the recorded depth if larger (DDS discovery does
    not carry the publisher's history, so bags usually hold ``unknown``, depth 0). A reliable
    volatile topic keeps :data:`PLAY_WINDOW_S` of messages if that is more: a reliable writer
    drops what falls out of its history unacknowledged, and a subscriber on a loaded machine
    can stall, or still be discovering the player, for a fraction of a second (10 frames of a
    camera played at 60 Hz are 0.17 s). Latched topics keep the recorded depth, which is what a
    late subscriber is meant to get.
    """
    profiles = [normalize_qos(q) for q in recorded]
    default = {"history": "keep_last", "depth": PLAY_DEPTH, "reliability": "reliable",
               "durability": "volatile", "deadline_ns": INFINITE_NS, "liveliness": "system_default",
               "liveliness_lease_duration_ns": INFINITE_NS}
    window = min(MAX_PLAY_DEPTH, int(messages_per_s * PLAY_WINDOW_S + 0.999))
    if not profiles:
        return dict(default, depth=max(PLAY_DEPTH, window))
    keys = ("reliability", "durability", "deadline_ns", "liveliness", "liveliness_lease_duration_ns")
    first = profiles[0]
    if any(tuple(q[k] for k in keys) != tuple(first[k] for k in keys) for q in profiles[1:]):
        return default
    chosen = dict(default, **{k: first[k] for k in keys})
    # "unknown" or "best_available" cannot be offered; fall back to the defaults for those.
    if chosen["reliability"] not in ("reliable", "best_effort", "system_default"):
        chosen["reliability"] = "reliable"
    if chosen["durability"] not in ("transient_local", "volatile", "system_default"):
        chosen["durability"] = "volatile"
    if chosen["liveliness"] not in ("automatic", "manual_by_topic", "system_default"):
        chosen["liveliness"] = "system_default"
    depths = [q["depth"] for q in profiles if q["history"] == "keep_last"]
    if chosen["reliability"] != "best_effort" and chosen["durability"] != "transient_local":
        depths.append(window)
    chosen["depth"] = max([PLAY_DEPTH, *depths])
    return chosen


def _yaml():
    try:
        import yaml
    except ImportError:
        raise _needs("PyYAML") from None
    return yaml


def qos_text(profiles: list[dict]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel's metadata (a YAML list)."""
    return _yaml().safe_dump([stored_qos(q) for q in profiles],
                             sort_keys=False, default_flow_style=False) if profiles else ""


# -- message definitions -----------------------------------------------------------------

_UNKNOWN_TYPE = re.compile(r"Type '([^']+)' is unknown")


class Definitions:
    """The full ``ros2msg`` definition text and RIHS01 hash of message types.

    From rosbags' ROS 2 Jazzy type store; a type it does not know (a package of your own) is
    read from ``share/<package>/msg/<Type>.msg`` of the ament prefixes and this Python's.
    """

    def __init__(self):
        try:
            from rosbags.typesys import Stores, get_typestore
        except ImportError:
            raise _needs("rosbags") from None
        self.store = get_typestore(Stores.ROS2_JAZZY)
        self._cache: dict[str, tuple[str, str, str]] = {}

    def get(self, type_name: str) -> tuple[str, str, str]:
        """(schema encoding, definition text, type hash); encoding "" when nothing is known."""
        if type_name not in self._cache:
            self._cache[type_name] = self._find(type_name)
        return self._cache[type_name]

    def _find(self, type_name: str) -> tuple[str, str, str]:
        from rosbags.typesys.base import TypesysError

        for _ in range(64):  # one more .msg file per round, for each dependency missing
            try:
                text, _md5 = self.store.generate_msgdef(type_name, ros_version=2)
                return "ros2msg", text, self.store.hash_rihs01(type_name)
            except TypesysError as exc:
                match = _UNKNOWN_TYPE.search(str(exc))
                if not match or not self._load_msg_file(match.group(1)):
                    return "", "", ""
        return "", "", ""

    def _load_msg_file(self, type_name: str) -> bool:
        from rosbags.typesys import get_types_from_msg

        package, _, name = type_name.partition("/msg/")
        if not name:
            return False
        prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
        for prefix in prefixes:
            path = Path(prefix, "share", package, "msg", f"{name}.msg")
            if path.is_file():
                try:
                    self.store.register(get_types_from_msg(path.read_text(), type_name))
                    return True
                except Exception:  # an unreadable definition: record without one
                    return False
        return False


# -- metadata.yaml -------------------------------------------------------------------------

@dataclass
class TopicInfo:
    name: str
    type: str
    offered_qos: list[dict] = field(default_factory=list)   # version-9 profiles, one per publisher
    type_hash: str = ""
    count: int = 0
    serialization_format: str = SERIALIZATION

    def metadata(self) -> dict:
        return {"topic_metadata": {"name": self.name, "type": self.type,
                                   "serialization_format": self.serialization_format,
                                   "offered_qos_profiles": [stored_qos(q) for q in self.offered_qos],
                                   "type_description_hash": self.type_hash},
                "message_count": self.count}


@dataclass
class FileInfo:
    path: str        # relative to the bag folder
    start: int = 0   # ns since the epoch, of its first message (log time)
    end: int = 0
    count: int = 0

    def add(self, log_time: int) -> None:
        self.start = log_time if self.count == 0 else min(self.start, log_time)
        self.end = max(self.end, log_time)
        self.count += 1

    def metadata(self) -> dict:
        return {"path": self.path, "starting_time": {"nanoseconds_since_epoch": self.start},
                "duration": {"nanoseconds": self.end - self.start}, "message_count": self.count}


@dataclass
class BagInfo:
    """What metadata.yaml says about a bag (or what an MCAP file's summary says)."""
    path: Path
    files: list[FileInfo]
    topics: list[TopicInfo]
    storage_id: str = STORAGE_ID
    version: int = METADATA_VERSION
    compression_format: str = ""
    compression_mode: str = ""
    ros_distro: str = ""
    start: int = 0
    duration: int = 0
    message_count: int = 0

    @property
    def end(self) -> int:
        return self.start + self.duration

    def file_paths(self) -> list[Path]:
        folder = self.path if self.path.is_dir() else self.path.parent
        return [folder / f.path for f in self.files]

    def size(self) -> int:
        return sum(p.stat().st_size for p in self.file_paths() if p.exists())


def metadata_dict(info: BagInfo) -> dict:
    """The ``rosbag2_bagfile_information`` mapping, keys in the order rosbag2 writes them."""
    counted = [f for f in info.files if f.count]
    start = min((f.start for f in counted), default=0)
    end = max((f.end for f in counted), default=0)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_ID,
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.count for f in info.files),
        "topics_with_message_count": [t.metadata() for t in info.topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in info.files],
        "files": [f.metadata() for f in info.files],
        "custom_data": None,
        "ros_distro": info.ros_distro or os.environ.get("ROS_DISTRO") or "jazzy",
    }


def metadata_text(info: BagInfo, wrapped: bool = True) -> str:
    inner = metadata_dict(info)
    return _yaml().safe_dump({"rosbag2_bagfile_information": inner} if wrapped else inner,
                             sort_keys=False, default_flow_style=False, width=1 << 16)


def write_metadata(info: BagInfo) -> None:
    """metadata.yaml, replaced at once (a reader never sees half a file)."""
    path = info.path / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + ".tmp")
    tmp.write_text(metadata_text(info))
    os.replace(tmp, path)


def _get(mapping: Any, key: str, where: str):
    if not isinstance(mapping, dict) or key not in mapping:
        raise BagError(f"{where} is not rosbag2 metadata: it has no '{key}'")
    return mapping[key]


def read_metadata(folder: Path) -> BagInfo:
    path = folder / METADATA_FILE
    yaml = _yaml()
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise BagError(f"cannot read {path}: {exc.strerror}") from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise BagError(f"{path} is not readable YAML: {str(exc).splitlines()[0]}") from None
    meta = _get(doc, "rosbag2_bagfile_information", str(path))
    try:
        version = int(_get(meta, "version", str(path)))
        if version > METADATA_VERSION:
            raise BagError(f"{path}: metadata version {version} is newer than this ros2 reads "
                           f"(up to {METADATA_VERSION}, ROS 2 Jazzy)")
        storage = _get(meta, "storage_identifier", str(path))
        if storage != STORAGE_ID:
            raise BagError(f"{folder} is a '{storage}' bag; this minimal ros2 reads MCAP bags only "
                           f"(convert it with a full ROS 2 install: ros2 bag convert)")
        mode = (meta.get("compression_mode") or "").lower()
        if mode not in ("", "none"):
            raise BagError(f"{folder} uses rosbag2 '{mode}' compression ({meta.get('compression_format')}); "
                           "this minimal ros2 reads MCAP chunk compression only")
        topics = []
        for entry in _get(meta, "topics_with_message_count", str(path)) or []:
            tm = _get(entry, "topic_metadata", str(path))
            qos = tm.get("offered_qos_profiles") or []
            if isinstance(qos, str):  # version <= 8: a YAML document inside the YAML
                qos = yaml.safe_load(qos) or []
            topics.append(TopicInfo(name=_get(tm, "name", str(path)), type=_get(tm, "type", str(path)),
                                    offered_qos=[normalize_qos(q) for q in qos],
                                    type_hash=tm.get("type_description_hash", "") or "",
                                    count=int(entry.get("message_count", 0)),
                                    serialization_format=tm.get("serialization_format", SERIALIZATION)))
        relative = [str(p) for p in _get(meta, "relative_file_paths", str(path)) or []]
        per_file = {str(f.get("path")): f for f in meta.get("files") or [] if isinstance(f, dict)}
        files = []
        for rel in relative:
            f = per_file.get(rel, {})
            start = int((f.get("starting_time") or {}).get("nanoseconds_since_epoch", 0))
            files.append(FileInfo(path=Path(rel).name, start=start,
                                  end=start + int((f.get("duration") or {}).get("nanoseconds", 0)),
                                  count=int(f.get("message_count", 0))))
        start = int(_get(meta, "starting_time", str(path)).get("nanoseconds_since_epoch", 0))
        duration = int(_get(meta, "duration", str(path)).get("nanoseconds", 0))
        count = int(_get(meta, "message_count", str(path)))
    except (TypeError, ValueError, AttributeError) as exc:
        raise BagError(f"{path} is not valid rosbag2 metadata ({exc})") from None
    missing = [f.path for f in files if not (folder / f.path).is_file()]
    if missing:
        raise BagError(f"{folder}: {', '.join(missing)} listed in {METADATA_FILE} but missing")
    return BagInfo(path=folder, files=files, topics=topics, storage_id=storage, version=version,
                   compression_format=meta.get("compression_format") or "", compression_mode=mode,
                   ros_distro=meta.get("ros_distro") or "", start=start, duration=duration, message_count=count)


# -- reading --------------------------------------------------------------------------------

def _mcap_reader(stream):
    try:
        from mcap.reader import make_reader
    except ImportError:
        raise _needs("mcap") from None
    return make_reader(stream)


def _mcap_info(path: Path) -> BagInfo:
    """A lone ``.mcap`` file as a bag of one file, from its summary (or a scan without one)."""
    topics: dict[int, TopicInfo] = {}
    counts: dict[int, int] = {}
    start = end = total = 0
    with open(path, "rb") as stream:
        reader = _mcap_reader(stream)
        summary = reader.get_summary()
        if summary is not None and summary.statistics is not None:
            channels, schemas = summary.channels, summary.schemas
            counts = dict(summary.statistics.channel_message_counts)
            start, end = summary.statistics.message_start_time, summary.statistics.message_end_time
            total = summary.statistics.message_count
        else:
            channels, schemas = {}, {}
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                channels[channel.id] = channel
                if schema is not None:
                    schemas[schema.id] = schema
                counts[channel.id] = counts.get(channel.id, 0) + 1
                start = message.log_time if not total else min(start, message.log_time)
                end = max(end, message.log_time)
                total += 1
    yaml = _yaml()
    for cid, channel in sorted(channels.items()):
        schema = schemas.get(channel.schema_id)
        qos = yaml.safe_load(channel.metadata.get("offered_qos_profiles") or "[]") or []
        topics[cid] = TopicInfo(name=channel.topic, type=schema.name if schema else "",
                                offered_qos=[normalize_qos(q) for q in qos],
                                type_hash=channel.metadata.get("topic_type_hash", ""),
                                count=counts.get(cid, 0), serialization_format=channel.message_encoding)
    return BagInfo(path=path, files=[FileInfo(path.name, start, end, total)], topics=list(topics.values()),
                   start=start, duration=end - start, message_count=total)


def open_bag(path: str | os.PathLike) -> BagInfo:
    """A bag folder (or a single ``.mcap`` file), checked: one clear :class:`BagError` if not."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag folder")
    if path.is_file():
        if path.suffix != ".mcap":
            raise BagError(f"{path} is neither a bag folder nor an .mcap file")
        try:
            return _mcap_info(path)
        except BagError:
            raise
        except OSError as exc:
            raise BagError(f"cannot read {path}: {exc.strerror}") from None
        except Exception as exc:  # the mcap library's many ways to say "damaged"
            raise BagError(f"{path} is not a readable MCAP file ({type(exc).__name__}: {exc})") from None
    if not (path / METADATA_FILE).is_file():
        mcaps = sorted(p.name for p in path.glob("*.mcap"))
        hint = (f"; it holds {', '.join(mcaps[:3])}{'...' if len(mcaps) > 3 else ''} (a recording that did not "
                f"finish? each .mcap file can be given on its own)") if mcaps else ""
        raise BagError(f"{path} is not a rosbag2 bag: it has no {METADATA_FILE}{hint}")
    return read_metadata(path)


def iter_messages(bag: BagInfo, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time in ns, serialized message) of every message, in log time order across files."""
    wanted = None if topics is None else set(topics)

    def one(path: Path):
        try:
            with open(path, "rb") as stream:
                for _schema, channel, message in _mcap_reader(stream).iter_messages(
                        topics=None if wanted is None else sorted(wanted), log_time_order=True):
                    yield message.log_time, channel.topic, message.data
        except BagError:
            raise
        except OSError as exc:
            raise BagError(f"cannot read {path}: {exc.strerror}") from None
        except Exception as exc:
            raise BagError(f"{path} is damaged ({type(exc).__name__}: {exc})") from None

    for log_time, topic, data in heapq.merge(*(one(p) for p in bag.file_paths()), key=lambda m: m[0]):
        yield topic, log_time, data


# -- writing --------------------------------------------------------------------------------

class _Output:
    """An unbuffered file that writes each record whole and knows how far it got, so a
    failed write can be cut back to the last complete record."""

    def __init__(self, path: Path):
        self.path = path
        self.file = open(path, "xb", buffering=0)
        self.offset = 0

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        done = 0
        while done < len(view):  # an unbuffered write may be partial
            written = self.file.write(view[done:])
            done += written
            self.offset += written
        return done

    def tell(self) -> int:
        return self.offset

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.file.close()


class _McapFile:
    """One MCAP file of a bag; counts only what has reached the file."""

    def __init__(self, folder: Path, name: str, compression: str, chunk_size: int):
        from mcap.writer import CompressionType, Writer

        kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self.info = FileInfo(path=name)
        self.out = _Output(folder / name)
        self.writer = Writer(self.out, chunk_size=chunk_size, compression=kind)
        self.writer.start(profile="ros2", library=LIBRARY)
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._pending: list[tuple[str, int]] = []   # in the chunk being built, not yet in the file
        self.pending_bytes = 0
        self._committed = self.out.offset
        # Where the file could be cut and ended if a later write fails: (offset, what it then held).
        self._cut_points: list[tuple[int, FileInfo, dict[str, int]]] = [self._cut_point()]

    def _cut_point(self):
        return self.out.offset, FileInfo(**vars(self.info)), dict(self.counts)

    @property
    def size(self) -> int:
        """Bytes the file will have once the chunk being built is written (an upper bound)."""
        return self.out.offset + self.pending_bytes

    def messages(self) -> int:
        return self.info.count + len(self._pending)

    def add_topic(self, topic: TopicInfo, definition: tuple[str, str, str]) -> None:
        encoding, text, _ = definition
        if topic.type not in self.schemas:
            self.schemas[topic.type] = self.writer.register_schema(topic.type, encoding, text.encode())
        self.channels[topic.name] = self.writer.register_channel(
            topic.name, SERIALIZATION, self.schemas[topic.type],
            {"offered_qos_profiles": qos_text(topic.offered_qos), "topic_type_hash": topic.type_hash})
        self._commit()

    def write(self, topic: str, log_time: int, publish_time: int, data: bytes) -> None:
        self.writer.add_message(self.channels[topic], log_time, data, publish_time)
        self._pending.append((topic, log_time))
        self.pending_bytes += len(data) + 64
        self._commit()

    def _commit(self) -> None:
        # Between calls the file holds whole records only; when it grew, the chunk holding
        # every pending message was written.
        if self.out.offset != self._committed:
            for topic, log_time in self._pending:
                self.info.add(log_time)
                self.counts[topic] = self.counts.get(topic, 0) + 1
            self._pending.clear()
            self.pending_bytes = 0
            self._committed = self.out.offset
            self._cut_points.append(self._cut_point())

    def finish(self, metadata) -> None:
        """Write the last chunk, then the ``rosbag2`` metadata record (``metadata()``, the bag's
        metadata as rosbag2 stores it in each file), the summary and the footer."""
        self.writer.flush()
        self._commit()
        self.writer.add_metadata("rosbag2", {"serialized_metadata": metadata()})
        self.writer.finish()
        self.out.close()

    def salvage(self) -> None:
        """After a failed write: cut the file back to its last whole chunk and end it with a
        footer without summary (MCAP readers then read it by scanning). If even the footer
        does not fit, cut one chunk more and try again: a full disk gets the room back."""
        from mcap.data_stream import RecordBuilder
        from mcap.records import DataEnd, Footer
        from mcap.writer import MCAP0_MAGIC

        builder = RecordBuilder()
        DataEnd(0).write(builder)
        Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
        ending = builder.end() + MCAP0_MAGIC
        self._pending.clear()
        try:
            for offset, info, counts in reversed(self._cut_points):
                self.info, self.counts = info, counts
                try:
                    self.out.file.truncate(offset)
                    self.out.file.seek(offset)
                    self.out.offset = offset
                    self.out.write(ending)
                    return
                except OSError:
                    continue
            self.info, self.counts = FileInfo(path=self.info.path), {}  # not even a header fits
        finally:
            self.out.close()


class BagWriter:
    """Writes a rosbag2 MCAP bag into a new folder, a new file each ``max_bag_size`` bytes.

    Not thread-safe: one thread writes (the recorder's writer thread). Any OSError (a full
    disk, a file size limit) ends the bag where it got to and raises :class:`BagError`
    naming what was kept; see :meth:`write`.
    """

    def __init__(self, folder: str | os.PathLike, compression: str = "zstd",
                 max_bag_size: int = DEFAULT_MAX_BAG_SIZE):
        if compression not in COMPRESSIONS:
            raise BagError(f"compression '{compression}' is not one of {', '.join(COMPRESSIONS)}")
        # The libraries, before any folder is made.
        _require("mcap.writer", "mcap")
        if compression != "none":
            _require(*{"zstd": ("zstandard", "zstandard"), "lz4": ("lz4.frame", "lz4")}[compression])
        self.definitions = Definitions()
        self.folder = Path(folder)
        if self.folder.exists():
            raise BagError(f"output folder '{self.folder}' already exists; choose another -o or remove it")
        try:
            self.folder.mkdir(parents=True)
        except OSError as exc:
            raise BagError(f"cannot create the bag folder '{self.folder}': {exc.strerror}") from None
        self.name = self.folder.name
        self.compression = compression
        self.max_bag_size = max_bag_size
        # A chunk must be small against the split size, or files overshoot it by a chunk.
        self.chunk_size = CHUNK_SIZE if not max_bag_size else max(4096, min(CHUNK_SIZE, max_bag_size // 8))
        self.topics: dict[str, TopicInfo] = {}
        self._defs: dict[str, tuple[str, str, str]] = {}
        self.done: list[_McapFile] = []
        self.failed: str | None = None
        self.current: _McapFile | None = None
        self.current = self._guard(lambda: self._open(0))

    def info(self, with_current: bool = True) -> BagInfo:
        """What the bag holds so far: the finished files, and what reached the current one."""
        files = self.done + ([self.current] if self.current and with_current else [])
        counts: dict[str, int] = {}
        for f in files:
            for topic, n in f.counts.items():
                counts[topic] = counts.get(topic, 0) + n
        topics = [TopicInfo(t.name, t.type, t.offered_qos, t.type_hash, counts.get(t.name, 0))
                  for t in self.topics.values()]
        return BagInfo(path=self.folder, files=[f.info for f in files], topics=topics)

    def add_topic(self, name: str, type_name: str, offered_qos: list[dict], type_hash: str = "") -> str:
        """Register a topic; returns "" or a warning (no message definition found for its type)."""
        definition = self.definitions.get(type_name)
        topic = TopicInfo(name, type_name, [normalize_qos(q) for q in offered_qos], type_hash or definition[2])
        self.topics[name] = topic
        self._defs[name] = definition
        self._guard(lambda: self.current.add_topic(topic, definition))
        if not definition[0]:
            return (f"no message definition found for {type_name}: {name} is recorded, but readers that "
                    f"need the schema (Foxglove, rosbags) cannot decode it")
        return ""

    def write(self, topic: str, log_time: int, publish_time: int, data: bytes) -> None:
        def write():
            if self.max_bag_size and self.current.messages() and self.current.size >= self.max_bag_size:
                self._split()
            self.current.write(topic, log_time, publish_time, data)
        self._guard(write)

    def close(self) -> BagInfo:
        """Finish the last file and write metadata.yaml; the bag's summary."""
        if self.current is not None:
            self._guard(self._finish_current)
        self._guard(lambda: write_metadata(self.info()))
        return self.info()

    # -- internals
    def _open(self, index: int) -> _McapFile:
        f = _McapFile(self.folder, f"{self.name}_{index}.mcap", self.compression, self.chunk_size)
        for name, topic in self.topics.items():
            f.add_topic(topic, self._defs[name])
        return f

    def _finish_current(self) -> None:
        current = self.current
        self.current = None
        self.done.append(current)
        try:
            current.finish(lambda: metadata_text(self.info(), wrapped=False))
        except BaseException:
            self.done.pop()
            self.current = current
            raise

    def _split(self) -> None:
        self._finish_current()
        self.current = self._open(len(self.done))
        # A crash from here on still leaves the finished files readable as a bag.
        write_metadata(self.info(with_current=False))

    def _guard(self, action):
        if self.failed:
            raise BagError(self.failed)
        try:
            return action()
        except OSError as exc:
            self.failed = self._fail(exc)
            raise BagError(self.failed) from None

    def _fail(self, exc: OSError) -> str:
        where = exc.filename or (self.current.out.path if self.current else self.folder)
        what = exc.strerror or errno.errorcode.get(exc.errno or 0, str(exc))
        if self.current is not None:
            self.current.salvage()
            self.done.append(self.current)
            self.current = None
        info = self.info()
        kept = sum(f.count for f in info.files)
        try:
            write_metadata(info)
            saved = f"the {kept} messages written before are kept in {self.folder}"
        except OSError as exc2:
            saved = (f"the {kept} messages written before are in {', '.join(f.path for f in info.files)}, "
                     f"but {METADATA_FILE} could not be written either ({exc2.strerror})")
        return f"cannot write {where}: {what}; stopped recording, {saved}"


# -- ros2 bag info -------------------------------------------------------------------------

def _time_point(ns: int) -> str:
    sec, frac = divmod(ns, 10**9)
    local = time.localtime(sec)
    return f"{time.strftime('%b %e %Y', local)} {time.strftime('%H:%M:%S', local)}.{frac:09d} ({sec}.{frac:09d})"


def file_size(size: int) -> str:
    """As rosbag2 prints sizes: ``30.1 MiB``."""
    units = ("B", "KiB", "MiB", "GiB", "TiB")
    value, index = float(size), 0
    while value >= 1024 and index < 4:
        value /= 1024
        index += 1
    return f"{value:.0f} {units[0]}" if index == 0 else f"{value:.1f} {units[index]}"


def is_service_event(topic: TopicInfo) -> bool:
    return topic.name.endswith("/_service_event") and topic.type.endswith("_Event")


def format_info(bag: BagInfo) -> str:
    """What rosbag2 0.26's ``ros2 bag info`` prints (service event topics listed as services)."""
    pad = " " * 19
    topics = [t for t in bag.topics if not is_service_event(t)]
    services = [t for t in bag.topics if is_service_event(t)]
    sec, frac = divmod(bag.duration, 10**9)
    lines = [
        "",
        "Files:             " + f"\n{pad}".join(f.path for f in bag.files),
        f"Bag size:          {file_size(bag.size())}",
        f"Storage id:        {bag.storage_id}",
        f"ROS Distro:        {bag.ros_distro or 'unknown'}",
        f"Duration:          {sec}.{frac:09d}s",
        f"Start:             {_time_point(bag.start)}",
        f"End:               {_time_point(bag.end)}",
        f"Messages:          {bag.message_count - sum(t.count for t in services)}",
        "Topic information: " + f"\n{pad}".join(
            f"Topic: {t.name} | Type: {t.type} | Count: {t.count} | Serialization Format: {t.serialization_format}"
            for t in topics),
        f"Service:           {len(services)}",
        "Service information: " + f"\n{pad}  ".join(
            f"Service: {t.name[:-len('/_service_event')]} | Type: {t.type[:-len('_Event')]} | "
            f"Event Count: {t.count} | Serialization Format: {t.serialization_format}" for t in services),
    ]
    return "\n".join(lines)


# -- the playback clock --------------------------------------------------------------------

class PlaybackClock:
    """When each message goes out: ``(log time - first log time) / rate`` after the first
    message has been published.

    Anchoring on the end of the first publish (not on when playing started) means no message
    ever leaves earlier after the first than the recorded gap allows. A player that falls
    behind (a slow publish, a loaded machine) sends the late messages at once to catch up, as
    rosbag2 does, so the whole bag still takes its duration / rate. Times are seconds of
    ``time.monotonic()``, log times ns.
    """

    def __init__(self, rate: float):
        if not rate > 0:
            raise ValueError("rate must be positive")
        self.rate = rate
        self.anchor: float | None = None
        self.first = 0

    def due(self, log_time: int) -> float | None:
        """When to publish the message of ``log_time``; None: now (the first one)."""
        if self.anchor is None:
            return None
        return self.anchor + (log_time - self.first) / 1e9 / self.rate

    def sent(self, log_time: int, now: float) -> None:
        """Call after each publish, with the time it returned."""
        if self.anchor is None:
            self.anchor, self.first = now, log_time
