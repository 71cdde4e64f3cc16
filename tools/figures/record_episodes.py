"""Run the graph with bringup and keep every /sim/episode record (JSON lines), for pictures.

    python tools/figures/record_episodes.py --out episodes.jsonl -- \
        --world physical --time-scale 4 --episodes 8 --policy runs/fast/policy.pt

Everything after ``--`` goes to ``ros2 run gridnav_bringup bringup`` (``--episodes N`` is
required: that many records are awaited). The graph runs on a free ROS domain of the tools'
band, claimed as transfer claims its own; bringup's output goes to the terminal. The records
come in with the topic's own QoS (reliable, transient local, depth 100).
"""

import argparse
import json
import sys
import threading
import time

from gridnav_bringup import supervise
from gridnav_core import interfaces as ifc
from gridnav_core.node import new_context


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--timeout", type=float, default=900.0, help="give up after this many seconds")
    ap.add_argument("bringup", nargs=argparse.REMAINDER, help="-- then bringup's options")
    args = ap.parse_args()
    bringup_args = [a for a in args.bringup if a != "--"]
    if "--episodes" not in bringup_args:
        ap.error("pass bringup's --episodes N after --")
    count = int(bringup_args[bringup_args.index("--episodes") + 1])

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    claim = supervise.claim_domains(1)[0]
    context = new_context(claim.domain)
    node = rclpy.create_node("episode_recorder", context=context)
    records: dict[int, dict] = {}
    enough = threading.Event()

    def on_episode(msg):
        record = json.loads(msg.data)
        records[int(record["episode"])] = record   # a record heard twice is kept once
        if len(records) >= count:
            enough.set()

    node.create_subscription(ifc.SIM_EPISODE.msg_type, ifc.SIM_EPISODE.name, on_episode, ifc.SIM_EPISODE.sub_qos())
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    graph = supervise.Process([supervise.find_executable("bringup"), "--domain-id", str(claim.domain),
                               *bringup_args], name="bringup")
    deadline = time.monotonic() + args.timeout
    try:
        while not enough.is_set() and time.monotonic() < deadline and graph.alive():
            executor.spin_once(timeout_sec=0.1)
        end = time.monotonic() + 5.0   # records the sim sent just before bringup stopped it
        while not enough.is_set() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    finally:
        status = graph.stop(30.0) if graph.alive() else graph.returncode
        graph.finish_output()
        rclpy.try_shutdown(context=context)
        claim.release()
    with open(args.out, "w") as f:
        for number in sorted(records):
            f.write(json.dumps(records[number]) + "\n")
    print(f"{len(records)} of {count} records in {args.out} (bringup exit status {status})")
    return 0 if enough.is_set() else 1


if __name__ == "__main__":
    sys.exit(main())
