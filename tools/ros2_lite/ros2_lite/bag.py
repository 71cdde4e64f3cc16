"""``ros2 bag record | play | info``: rosbag2 bags in MCAP storage (see :mod:`ros2_lite.bagfile`
for the files, the QoS choices and the playback clock; this module is the rclpy side).

Recording takes the serialized bytes of each message from subscriptions created with
``raw=True`` (no deserializing and serializing again) and hands them over a queue to a
writer thread, so the callbacks only copy and enqueue: a 30 Hz camera of 1 MB frames keeps
up. Playing publishes the recorded bytes as they are.
"""

from __future__ import annotations

import queue
import signal
import sys
import threading
import time
import traceback
from datetime import datetime

from ros2_lite import bagfile
from ros2_lite.errors import CliError, Parser
from ros2_lite.graph import Session, domain_id, import_type, is_hidden, resolve_topic

SUBVERBS = ("record", "play", "info")
#: How often the recorder looks for new topics (rosbag2's --polling-interval default).
DISCOVERY_PERIOD_S = 0.1
#: How long play waits, at most, for every topic to have a subscriber before it starts.
DEFAULT_SUBSCRIBER_WAIT_S = 3.0
#: How long play waits, at most, at the end for reliable subscribers to confirm the last messages.
ACK_WAIT_S = 5.0
#: Queued bytes above which the recorder warns that writing falls behind.
BACKLOG_WARNING = 256 << 20


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def qos_profile(choice: dict):
    """An rclpy QoSProfile from a :func:`bagfile.recording_qos` / :func:`bagfile.playback_qos` choice."""
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)

    def duration(key):
        ns = choice.get(key, bagfile.INFINITE_NS)
        return Duration(nanoseconds=ns)

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=choice["depth"],
                      reliability=ReliabilityPolicy[choice["reliability"].upper()],
                      durability=DurabilityPolicy[choice["durability"].upper()],
                      deadline=duration("deadline_ns"),
                      liveliness=LivelinessPolicy[choice.get("liveliness", "system_default").upper()],
                      liveliness_lease_duration=duration("liveliness_lease_duration_ns"))


# -- record -------------------------------------------------------------------------------

def size_argument(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise CliError(f"--max-bag-size {text!r} is not a number of bytes", usage=True) from None
    if value < 0 or 0 < value < bagfile.MIN_MAX_BAG_SIZE:
        raise CliError(f"--max-bag-size must be 0 (no splitting) or at least {bagfile.MIN_MAX_BAG_SIZE} bytes, "
                       f"not {value}", usage=True)
    return value


def record_parser() -> Parser:
    p = Parser(prog="ros2 bag record",
               description="Record topics into a rosbag2 bag (MCAP storage) until Ctrl-C.")
    p.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record (each waits until it is published)")
    p.add_argument("-a", "--all", action="store_true", help="record every topic, new ones as they appear")
    p.add_argument("--include-hidden-topics", action="store_true", help="with -a: also topics with a part starting '_'")
    p.add_argument("-o", "--output", metavar="DIR",
                   help="the bag folder to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS)")
    p.add_argument("-s", "--storage", default="mcap", choices=("mcap",), help="storage (MCAP only)")
    p.add_argument("-b", "--max-bag-size", type=size_argument, default=bagfile.DEFAULT_MAX_BAG_SIZE, metavar="BYTES",
                   help=f"start a new .mcap file at this size (default {bagfile.DEFAULT_MAX_BAG_SIZE}, "
                        "1 GiB; 0: never)")
    p.add_argument("--compression", choices=bagfile.COMPRESSIONS, default="zstd",
                   help="MCAP chunk compression (default zstd)")
    return p


class Recorder:
    """Subscribes to the topics to record and feeds a :class:`bagfile.BagWriter` from a thread."""

    def __init__(self, session: Session, writer: bagfile.BagWriter, topics: list[str] | None,
                 include_hidden: bool = False):
        self.session = session
        self.node = session.node
        self.writer = writer
        self.wanted = topics            # None: every topic
        self.include_hidden = include_hidden
        self.subscriptions = {}
        self.skipped: set[str] = set()  # topics that cannot be recorded (said once)
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.received = 0
        self.backlog = 0                # bytes queued, approximately (two threads count it)
        self.error: str | None = None
        self.started = time.monotonic()
        self._told_waiting = False
        self._thread = threading.Thread(target=self._write_loop, name="bag-writer", daemon=True)
        self._thread.start()
        self.timer = self.node.create_timer(DISCOVERY_PERIOD_S, self.discover)
        self.discover()

    # discovery, on the executor thread
    def discover(self) -> None:
        types = self.session.topic_types()
        for topic in sorted(types):
            if topic in self.subscriptions or topic in self.skipped:
                continue
            if self.wanted is not None:
                if topic not in self.wanted:
                    continue
            elif is_hidden(topic) and not self.include_hidden:
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if publishers:  # the QoS to ask for comes from the publishers
                self._subscribe(topic, types[topic], publishers)
        if self.wanted is not None:
            missing = [t for t in self.wanted if t not in self.subscriptions and t not in self.skipped]
            if not missing:
                self.timer.cancel()  # everything asked for is subscribed: no more polling
            elif not self._told_waiting and time.monotonic() - self.started > 1.0:
                _say(f"waiting for {', '.join(missing)} to be published (ROS_DOMAIN_ID={domain_id()})")
                self._told_waiting = True

    def _subscribe(self, topic: str, types: list[str], publishers) -> None:
        if len(types) > 1:
            self.skipped.add(topic)
            _say(f"warning: not recording {topic}: it carries several types ({', '.join(types)})")
            return
        try:
            msg_type = import_type(types[0])
        except CliError as exc:
            self.skipped.add(topic)
            _say(f"warning: not recording {topic}: {exc}")
            return
        offered = [bagfile.qos_dict(info.qos_profile) for info in publishers]
        type_hash = next((str(info.topic_type_hash) for info in publishers
                          if str(info.topic_type_hash).startswith("RIHS01_")), "")
        choice = bagfile.recording_qos(offered)
        qos = qos_profile(choice)
        # The writer learns the topic before any of its messages (same queue, same order).
        self.queue.put(("topic", topic, types[0], offered, type_hash))
        self.subscriptions[topic] = self.node.create_subscription(
            msg_type, topic, self._callback(topic), qos, raw=True,
            event_callbacks=self._incompatible_qos_warning(topic, choice))
        _say(f"recording {topic} ({types[0]}; {choice['reliability']}, {choice['durability']})")

    def _callback(self, topic: str):
        put = self.queue.put

        def on_message(data, info):
            received = info.get("received_timestamp") or time.time_ns()
            put((topic, received, info.get("source_timestamp") or received, data))
            self.received += 1
            self.backlog += len(data)
        return on_message

    @staticmethod
    def _incompatible_qos_warning(topic: str, choice: dict):
        from rclpy.event_handler import SubscriptionEventCallbacks

        def warn(_status):
            _say(f"warning: a publisher on {topic} offers a QoS the recording's subscription "
                 f"({choice['reliability']}, {choice['durability']}) cannot match; its messages are not "
                 "recorded (start the recording after it to match it)")
        return SubscriptionEventCallbacks(incompatible_qos=warn)

    # writing, on the writer thread
    def _write_loop(self) -> None:
        try:
            while True:
                item = self.queue.get()
                if item is None:
                    return
                if item[0] == "topic":
                    warning = self.writer.add_topic(*item[1:])
                    if warning:
                        _say(f"warning: {warning}")
                    continue
                topic, received, sent, data = item
                self.backlog -= len(data)
                self.writer.write(topic, received, sent, data)
        except bagfile.BagError as exc:
            self.error = str(exc)
        except Exception as exc:  # a bug: say so, keep what was written
            traceback.print_exc()
            self.error = f"the bag writer stopped ({type(exc).__name__}: {exc})"

    # the end
    def drain(self) -> None:
        """Take what the subscriptions already hold (messages that arrived before the stop)."""
        self.timer.cancel()
        idle = 0
        while idle < 3:  # spin_once runs one ready callback; a few idle turns mean none is left
            before = self.received
            self.session.executor.spin_once(timeout_sec=0.0)
            idle = idle + 1 if self.received == before else 0
        for sub in self.subscriptions.values():
            self.node.destroy_subscription(sub)
        self.subscriptions = {}

    def finish(self) -> None:
        self.queue.put(None)
        self._thread.join()


class _StopRequest:
    """SIGINT and SIGTERM only ask the recording to stop: the loop ends it between callbacks,
    never in the middle of one (a message taken but not queued would be lost)."""

    def __init__(self):
        self.requested = False
        self._previous = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)

    def _handle(self, _signum, _frame):
        self.requested = True

    def restore(self):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def cmd_record(argv: list[str]) -> int:
    args = record_parser().parse_intermixed_args(argv)
    if not args.all and not args.topics:
        raise CliError("give the topics to record, or -a for all of them\n"
                       f"{record_parser().format_usage().rstrip()}", usage=True)
    if args.all and args.topics:
        raise CliError("give either topics or -a, not both", usage=True)
    topics = None if args.all else sorted({resolve_topic(t) for t in args.topics})
    output = args.output or datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
    # A file size limit (ulimit -f) must end in a clear error, not kill the recorder mid-file.
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    stop = _StopRequest()
    try:
        writer = bagfile.BagWriter(output, compression=args.compression, max_bag_size=args.max_bag_size)
        with Session() as s:
            recorder = Recorder(s, writer, topics, args.include_hidden_topics)
            warned_backlog = False
            while not stop.requested and recorder.error is None:
                s.executor.spin_once(timeout_sec=0.1)
                if recorder.backlog > BACKLOG_WARNING and not warned_backlog:
                    _say(f"warning: writing falls behind: {recorder.backlog >> 20} MiB of messages wait "
                         f"to be written to {output}")
                    warned_backlog = True
            if recorder.error is None:
                recorder.drain()
            recorder.finish()
        if recorder.error is not None:
            if not writer.failed:  # the writer thread broke (a bug): still end the files it wrote
                try:
                    writer.close()
                except bagfile.BagError:
                    pass
            raise bagfile.BagError(recorder.error)
        info = writer.close()
    finally:
        stop.restore()
    total = sum(f.count for f in info.files)
    _say(f"recorded {total} messages on {len(info.topics)} topics into {output} "
         f"({len(info.files)} file{'s' if len(info.files) != 1 else ''}, {bagfile.file_size(info.size())})")
    return 0


# -- play -----------------------------------------------------------------------------------

def rate_argument(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise CliError(f"--rate must be a positive number, not {text!r}", usage=True)
    return value


def wait_argument(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0:
        raise CliError(f"--wait-for-subscribers must be a number of seconds >= 0, not {text!r}", usage=True)
    return value


def play_parser() -> Parser:
    p = Parser(prog="ros2 bag play", description="Publish a bag's messages at their recorded times.")
    p.add_argument("bag", metavar="DIR", help="the bag folder (or one .mcap file)")
    p.add_argument("-r", "--rate", type=rate_argument, default=1.0, metavar="K",
                   help="play K times as fast (default 1.0)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    p.add_argument("-l", "--loop", action="store_true", help="start again at the end, until Ctrl-C")
    p.add_argument("--wait-for-subscribers", type=wait_argument, default=DEFAULT_SUBSCRIBER_WAIT_S,
                   metavar="S", help="before the first message, wait up to S seconds until every topic has a "
                                     f"subscriber (default {DEFAULT_SUBSCRIBER_WAIT_S}; 0: start at once)")
    p.add_argument("-s", "--storage", choices=("mcap",), help="accepted; MCAP is the only storage")
    return p


def _wait_for_subscribers(publishers: dict, seconds: float) -> None:
    # A publisher that starts at once loses its first messages to a subscriber DDS has not
    # matched yet (discovery takes 0.2 s to a few seconds here); waiting for a match per topic
    # costs nothing where subscribers are there, and at most `seconds` where none will come.
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if all(pub.get_subscription_count() > 0 for pub in publishers.values()):
            return
        time.sleep(0.02)


def _wait_for_acks(publishers: dict, qos_choices: dict) -> None:
    from rclpy.duration import Duration

    deadline = time.monotonic() + ACK_WAIT_S
    for topic, pub in publishers.items():
        if qos_choices[topic]["reliability"] == "reliable" and pub.get_subscription_count():
            pub.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))


def cmd_play(argv: list[str]) -> int:
    args = play_parser().parse_intermixed_args(argv)
    bag = bagfile.open_bag(args.bag)
    topics = {t.name: t for t in bag.topics}
    if args.topics:
        wanted = [resolve_topic(t) for t in args.topics]
        unknown = [t for t in wanted if t not in topics]
        if unknown:
            raise CliError(f"{', '.join(unknown)} not in {args.bag}; its topics: {', '.join(sorted(topics))}")
        topics = {name: topics[name] for name in wanted}
    previous_term = signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM ends it as Ctrl-C does
    try:
        with Session() as s:
            publishers, choices = {}, {}
            for name, topic in sorted(topics.items()):
                if topic.serialization_format != bagfile.SERIALIZATION:
                    _say(f"warning: not playing {name}: its messages are {topic.serialization_format}, not cdr")
                    continue
                try:
                    msg_type = import_type(topic.type)
                except CliError as exc:
                    _say(f"warning: not playing {name}: {exc}")
                    continue
                per_s = topic.count / (bag.duration / 1e9) * args.rate if bag.duration else 0.0
                choices[name] = bagfile.playback_qos(topic.offered_qos, per_s)
                publishers[name] = s.node.create_publisher(msg_type, name, qos_profile(choices[name]))
            if not publishers:
                raise CliError(f"nothing to play in {args.bag}")
            count = sum(topics[name].count for name in publishers)
            _say(f"playing {count} messages on {len(publishers)} topics of {args.bag} "
                 f"({bag.duration / 1e9:.3f} s at rate {args.rate:g}{', looping' if args.loop else ''})")
            _wait_for_subscribers(publishers, args.wait_for_subscribers)
            while True:
                _play_once(bag, publishers, args.rate)
                if not args.loop:
                    break
            _wait_for_acks(publishers, choices)
    finally:
        signal.signal(signal.SIGTERM, previous_term)
    return 0


def _play_once(bag: bagfile.BagInfo, publishers: dict, rate: float) -> None:
    clock = bagfile.PlaybackClock(rate)
    for topic, log_time, data in bagfile.iter_messages(bag, publishers):
        due = clock.due(log_time)
        delay = 0.0 if due is None else due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        publishers[topic].publish(data)
        clock.sent(log_time, time.monotonic())


# -- info -------------------------------------------------------------------------------------

def info_parser() -> Parser:
    p = Parser(prog="ros2 bag info", description="Print what a bag holds.")
    p.add_argument("bag", metavar="DIR", help="the bag folder (or one .mcap file)")
    p.add_argument("-s", "--storage", choices=("mcap",), help="accepted; MCAP is the only storage")
    return p


def cmd_info(argv: list[str]) -> int:
    args = info_parser().parse_args(argv)
    print(bagfile.format_info(bagfile.open_bag(args.bag)))
    return 0


def main(argv: list[str]) -> int:
    commands = {"record": cmd_record, "play": cmd_play, "info": cmd_info}
    if not argv or argv[0] in ("-h", "--help"):
        print(f"usage: ros2 bag {{{','.join(SUBVERBS)}}} ...\n"
              "  record   record topics into a bag (ros2 bag record -h)\n"
              "  play     publish a bag's messages   (ros2 bag play -h)\n"
              "  info     what a bag holds           (ros2 bag info -h)",
              file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    if argv[0] not in commands:
        raise CliError(f"'ros2 bag {argv[0]}' is not supported by this minimal ros2 (ros2_lite); "
                       f"supported: {', '.join('ros2 bag ' + v for v in SUBVERBS)}", usage=True)
    return commands[argv[0]](argv[1:])
