"""Loop latency under gridnav's localhost Fast DDS profile against Fast DDS's own transports, interleaved.

    .venv/bin/python bench/transport_profiles.py [--rounds 4] [--samples 100] [--sizes 640x512 320x256]

A Fast DDS profile is read once per process, so each chunk (one profile, one frame size,
``--samples`` moves of the separate graph) is bench/loop_latency.py in a process of its own,
and the two profiles take turns, round after round: the machine's load falls on both alike.
*localhost*: gridnav's default (config/fastdds_localhost.xml: shared memory with Fast DDS's
512 KiB segment, UDP on the loopback interface only; docs/security.md). *builtin*: Fast DDS's
own transports (shared memory and UDP on every interface), what gridnav used before. Writes
docs/bench/transport_profiles.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import fragment
import numpy as np

HERE = Path(__file__).resolve().parent


def chunk(profile: str, size: str, samples: int, out: Path) -> list[float]:
    env = {k: v for k, v in os.environ.items() if k not in ("FASTRTPS_DEFAULT_PROFILES_FILE",
                                                             "FASTDDS_DEFAULT_PROFILES_FILE")}
    argv = [sys.executable, str(HERE / "loop_latency.py"), "--samples", str(samples), "--sizes", size,
            "--modes", "separate", "--raw-json", str(out)]
    if profile == "builtin":
        argv += ["--fastdds-profile", "builtin"]
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text())[0]["ms"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--samples", type=int, default=100)
    ap.add_argument("--sizes", nargs="+", default=["640x512", "320x256"])
    args = ap.parse_args()
    profiles = ("builtin", "localhost")
    got = {(p, s): [] for p in profiles for s in args.sizes}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for size in args.sizes:
                for profile in (profiles if r % 2 == 0 else profiles[::-1]):   # neither always goes first
                    got[profile, size] += chunk(profile, size, args.samples, Path(tmp) / "chunk.json")
                    print(f"round {r + 1}: {size} {profile}: {len(got[profile, size])} samples", flush=True)
    lines = ["# Loop latency: gridnav's localhost profile against Fast DDS's own transports", "",
             f"Command: `.venv/bin/python bench/transport_profiles.py --rounds {args.rounds} --samples {args.samples} "
             f"--sizes {' '.join(args.sizes)}`  ", fragment.machine("Fast DDS (rmw_fastrtps_cpp)"), "",
             "The separate graph of bench/loop_latency.py (camera at 30 Hz, perception, agent, bridge), frame to "
             "first motor byte. The two profiles take turns, chunk by chunk, each chunk a process of its own "
             "(a profile is read once per process), so the machine's load falls on both alike. *builtin*: Fast "
             "DDS's own transports on every interface (gridnav before its localhost profile); *localhost*: "
             "config/fastdds_localhost.xml, shared memory with the same 512 KiB segment and UDP on loopback only "
             "(docs/security.md).", "",
             "| frame size | profile | samples | median | p95 | p99 | p95 against builtin |", "|---|---|---|---|---|---|---|"]
    for size in args.sizes:
        base = np.percentile(got["builtin", size], 95)
        for profile in profiles:
            ms = np.array(got[profile, size])
            lines.append(f"| {size} | {profile} | {len(ms)} | {np.median(ms):.1f} ms | {np.percentile(ms, 95):.1f} ms "
                         f"| {np.percentile(ms, 99):.1f} ms | {np.percentile(ms, 95) / base:.2f} |")
    fragment.write("transport_profiles.md", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
