"""Draw /sim/episode records (JSON lines, from record_episodes.py) as trajectory pictures.

    python tools/figures/draw_records.py episodes.jsonl --sheet physical_trajectories.png \
        [--title TEXT] [--pick K] [--episode N --picture one.png]

The contact sheet holds every record in episode order, or with ``--pick K`` K of them (the
first failures, up to half, and the first successes); ``--episode N --picture`` also writes
that episode alone, with its legend.
"""

import argparse
import json
import sys

from gridnav_core.gridworld import GridSpec
from gridnav_sim.trajectories import contact_sheet, draw_record, pick_episodes, save_png


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("records")
    ap.add_argument("--sheet", required=True)
    ap.add_argument("--title", default="")
    ap.add_argument("--columns", type=int, default=4)
    ap.add_argument("--pick", type=int)
    ap.add_argument("--episode", type=int)
    ap.add_argument("--picture")
    args = ap.parse_args()
    with open(args.records) as f:
        records = [json.loads(line) for line in f if line.strip()]
    spec = GridSpec.from_config()
    shown = [records[i] for i in pick_episodes([r["outcome"] for r in records], args.pick)] if args.pick else records
    tiles = [draw_record(spec, r, legend=False) for r in shown]
    save_png(args.sheet, contact_sheet(tiles, args.columns, title=args.title, path_label="robot's centre",
                                          footprint=any(r.get("world") == "physical" for r in shown)))
    if args.episode is not None and args.picture:
        record = next(r for r in records if r["episode"] == args.episode)
        save_png(args.picture, draw_record(spec, record))
    outcomes = [r["outcome"] for r in records]
    print(f"{len(shown)} of {len(records)} episodes ({outcomes.count('success')} successes) drawn in {args.sheet}: "
          f"episodes {', '.join(str(r['episode']) for r in shown)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
