"""Fine-tune a policy offline from recordings of real episodes: no recorded move is wasted.

    ros2 run gridnav_agent learn_offline BAG [BAG ...] --policy runs/sim/policy.pt --out runs/offline
        [--episodes K] [--updates N] [--lr LR] [--include-tests] [--preset fast]

A BAG is a rosbag2 folder (or one ``.mcap`` file) holding the agent's ``agent/transition``
records (one per real move, gridnav_core.transitions) and its ``agent/episode`` records,
under any namespace: ``ros2 bag record -o BAG /agent/transition /agent/episode``, or
``bringup --record``. The learner is the agent's train mode without the robot: the same
preset, replay buffer, batch size and learning rate (config/agent_node.yaml, or the options),
the same reward (the record's eq. 6 reward, the goal move charged as the preset says), the
weights of ``--policy`` to start from. Training episodes are those recorded with learning on;
``--episodes K`` takes the first K of them across the bags in the order given, ``--updates N``
makes N gradient steps (default: as many as the online run had made by then, from its episode
records). Writes ``DIR/policy.pt``; test it with ``transfer --conditions zero-shot --policy``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gridnav_core import config, transitions
from gridnav_core.gridworld import GridSpec

TRANSITION_SUFFIX = "agent/transition"
EPISODE_SUFFIX = "agent/episode"


class RecordingError(ValueError):
    """A bag that cannot be read, or holds nothing to learn from."""


@dataclass
class Recording:
    """What the bags hold: every transition, and the agent's episode records by episode number."""

    transitions: list = field(default_factory=list)     # gridnav_core.transitions.Transition, in order
    episodes: list = field(default_factory=list)        # agent/episode records (dicts), in order
    bad_records: int = 0


def mcap_files(path: Path) -> list[Path]:
    if path.is_file():
        if path.suffix != ".mcap":
            raise RecordingError(f"{path} is neither a bag folder nor an .mcap file")
        return [path]
    if not path.is_dir():
        raise RecordingError(f"{path}: no such bag folder")
    meta = path / "metadata.yaml"
    if meta.is_file():
        try:
            info = config.read_yaml(meta)["rosbag2_bagfile_information"]
            names = [Path(p).name for p in info["relative_file_paths"]]
        except (config.ConfigError, KeyError, TypeError) as exc:
            raise RecordingError(f"{meta} is not rosbag2 metadata ({exc})") from None
        files = [path / n for n in names]
        missing = [f.name for f in files if not f.is_file()]
        if missing:
            raise RecordingError(f"{path}: {', '.join(missing)} listed in metadata.yaml but missing")
        return files
    files = sorted(path.glob("*.mcap"))   # a recording that did not finish its metadata
    if not files:
        raise RecordingError(f"{path} holds no .mcap file: not a rosbag2 MCAP bag")
    return files


def read_bags(paths, warn=print) -> Recording:
    """The transitions and episode records of the bags, in the order given, each file as written.

    A file cut short (a recorder killed before it finished) is read up to where it breaks: the
    messages before that are as good as any, and ``warn`` says how the file ended.
    """
    from mcap.reader import NonSeekingReader
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String, UInt8MultiArray

    rec = Recording()
    for path in (Path(p) for p in paths):
        for file in mcap_files(path):
            count = 0
            try:
                with open(file, "rb") as stream:
                    # Read front to back, as written: no footer or index needed.
                    for _schema, channel, message in NonSeekingReader(stream).iter_messages():
                        count += 1
                        topic = channel.topic
                        try:
                            if topic.endswith(TRANSITION_SUFFIX):
                                rec.transitions.append(transitions.from_message(
                                    deserialize_message(message.data, UInt8MultiArray)))
                            elif topic.endswith(EPISODE_SUFFIX):
                                rec.episodes.append(json.loads(deserialize_message(message.data, String).data))
                        except Exception:   # noqa: BLE001 - a bad record is counted, not fatal
                            rec.bad_records += 1
            except OSError as exc:
                raise RecordingError(f"cannot read {file}: {exc.strerror}") from None
            except Exception as exc:   # the mcap library's ways to say "damaged" or "cut short"
                if not count:
                    raise RecordingError(f"{file} is not a readable MCAP file ({type(exc).__name__}: {exc})") from None
                warn(f"learn_offline: {file} ends early after {count} messages ({type(exc).__name__}: {exc}); "
                     "using those")
    if not rec.transitions:
        raise RecordingError(f"no {TRANSITION_SUFFIX} records in {', '.join(map(str, paths))}; record "
                             f"/{TRANSITION_SUFFIX} and /{EPISODE_SUFFIX} (the agent publishes one transition per "
                             "real move)")
    return rec


@dataclass
class Selection:
    transitions: list
    episodes: int          # training episodes taken
    tests: int             # test episodes taken (with --include-tests)
    online_updates: int | None   # updates the online run had made by the last episode taken (None: unknown)


def select(rec: Recording, episodes: int | None = None, include_tests: bool = False) -> Selection:
    """The transitions of the first ``episodes`` training episodes (all, if None), plus the test
    episodes recorded before the last of them when ``include_tests``.

    An episode is known by its agent/episode record (its number and whether learning was on);
    the moves of one whose record is missing (the recording stopped mid-episode) are left out.
    Episode numbers restart when the agent restarts, so the order of the records decides.
    """
    chosen: list[tuple[int, int]] = []   # (segment, episode number): which moves to keep
    segment, last_number, taken, tests, updates = 0, None, 0, 0, None
    for record in rec.episodes:
        number = int(record.get("episode", -1))
        if last_number is not None and number <= last_number:
            segment += 1   # a new agent (a new bag, a restart)
        last_number = number
        if episodes is not None and taken >= episodes:
            break
        if record.get("learning"):
            taken += 1
            chosen.append((segment, number))
            updates = record.get("updates", updates)
        elif include_tests:
            tests += 1
            chosen.append((segment, number))
    wanted = set(chosen)
    kept, segment, last = [], 0, None
    for t in rec.transitions:
        if last is not None and t.episode < last:
            segment += 1
        last = t.episode
        if (segment, t.episode) in wanted:
            kept.append(t)
    if episodes is not None and taken < episodes:
        raise RecordingError(f"the recordings hold {taken} training episodes, fewer than the {episodes} asked for")
    if not kept:
        raise RecordingError("no transitions of training episodes in the recordings (were they recorded with "
                             "learning on, in the agent's train mode?)")
    return Selection(kept, taken, tests, None if updates is None else int(updates))


def fine_tune(policy: str, selection: Selection, updates: int, out: Path, preset_name: str, lr: float,
              batch_size: int, seed: int = 0, device: str = "cpu") -> Path:
    """Learn ``updates`` gradient steps on the selection, from the weights of ``policy``; the new policy file."""
    import torch

    from . import checkpoint
    from .learner import DQNLearner, LearnerSettings
    from .networks import build_featurizer
    from .online import learning_reward
    from .policy import check_serves, load_network
    from .presets import NetworkSpec, load_preset
    from .replay import ReplayBuffer

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    first = selection.transitions[0]
    spec = GridSpec.from_config()
    if (first.rows, first.cols) != (spec.rows, spec.cols):
        spec = spec.resized(first.rows, first.cols)
    preset = load_preset(preset_name)
    net, payload = load_network(policy, device)
    metadata = payload["metadata"]
    check_serves(metadata, spec, policy)
    featurize = build_featurizer(NetworkSpec.from_mapping(metadata["network"]), spec)
    learner = DQNLearner(net, LearnerSettings.from_preset(preset, lr), device)
    ts = selection.transitions
    state = np.stack([t.state for t in ts]).astype(np.float32)
    nxt = np.stack([t.next_state for t in ts]).astype(np.float32)
    with torch.no_grad():
        x, x2 = featurize(torch.from_numpy(state)).numpy(), featurize(torch.from_numpy(nxt)).numpy()
    buffer = ReplayBuffer(len(ts), featurize.n_inputs, seed=seed, device=device)
    buffer.add(x, np.array([t.action for t in ts]),
               np.array([learning_reward(spec, t, preset.charge_goal_move) for t in ts], np.float32),
               x2, np.array([float(t.terminal) for t in ts], np.float32))
    start = time.perf_counter()
    for _ in range(updates):
        learner.update(buffer.sample(min(batch_size, len(buffer))))
    out.mkdir(parents=True, exist_ok=True)
    meta = {**metadata, "offline": {"started_from": str(policy), "training_episodes": selection.episodes,
                                    "test_episodes": selection.tests, "transitions": len(ts), "updates": updates,
                                    "lr": learner.settings.lr, "preset": preset_name,
                                    "seconds": round(time.perf_counter() - start, 2)},
            "git_revision": checkpoint.git_revision(), "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    return checkpoint.save(out / "policy.pt", learner.online.state_dict(), meta)


def main(argv=None) -> int:
    from .checkpoint import CheckpointError, CheckpointWriteError

    defaults = config.ros_parameters("agent_node.yaml", "agent")
    ap = argparse.ArgumentParser(prog="learn_offline", description=__doc__.strip().splitlines()[0])
    ap.add_argument("bags", nargs="+", help="rosbag2 folders (or .mcap files) with agent/transition records")
    ap.add_argument("--policy", required=True, help="the weights to start from (the simulator's)")
    ap.add_argument("--out", required=True, help="folder for the fine-tuned policy.pt")
    ap.add_argument("--episodes", type=int, default=None, help="the first K training episodes (default: all)")
    ap.add_argument("--updates", type=int, default=None,
                    help="gradient steps (default: as many as the online run made by then)")
    ap.add_argument("--include-tests", action="store_true", help="learn from recorded test episodes too")
    ap.add_argument("--preset", default=defaults["preset"], help="learner preset (default: the agent's)")
    ap.add_argument("--lr", type=float, default=defaults["lr"], help="learning rate (0: the preset's)")
    ap.add_argument("--batch-size", type=int, default=defaults["batch_size"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.episodes is not None and args.episodes < 1:
        ap.error("--episodes must be at least 1")
    if args.updates is not None and args.updates < 0:
        ap.error("--updates must be 0 or more")
    if args.batch_size < 1 or args.lr < 0:
        ap.error("--batch-size must be at least 1 and --lr 0 or more")
    try:
        selection = select(read_bags(args.bags), args.episodes, args.include_tests)
        updates = args.updates
        if updates is None:
            if selection.online_updates is None:
                raise RecordingError("the episode records carry no update counts (an older agent): give --updates")
            updates = selection.online_updates
        print(f"learn_offline: {selection.episodes} training episodes"
              + (f" and {selection.tests} test episodes" if args.include_tests else "")
              + f", {len(selection.transitions)} transitions; {updates} gradient steps from {args.policy}", flush=True)
        path = fine_tune(args.policy, selection, updates, Path(args.out), args.preset, args.lr, args.batch_size,
                         args.seed)
    except (RecordingError, CheckpointError, config.ConfigError) as exc:
        print(f"learn_offline: error: {exc}", file=sys.stderr)
        return 2
    except (CheckpointWriteError, OSError) as exc:
        print(f"learn_offline: error: cannot write the policy: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("learn_offline: interrupted; nothing written", file=sys.stderr)
        return 130
    print(f"learn_offline: wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
