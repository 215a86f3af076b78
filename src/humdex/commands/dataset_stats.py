"""`humdex dataset stats DIR [--json FILE]`: what a dataset or recording holds."""

from __future__ import annotations

import argparse

COMMAND = ("dataset", "stats")
HELP = "episodes, frames, durations, per-group ranges, stale/stall counts and action jerk"


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", help="LeRobot dataset folder, or a recording folder")
    parser.add_argument(
        "--json",
        metavar="FILE",
        help="also write every number as JSON (per episode too); - for stdout",
    )


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from humdex.record.stats import dataset_stats, describe

    if args.json not in (None, "-"):
        from humdex.validate import check_writable_file

        check_writable_file(args.json, (".json",))  # before the work, not after
    stats = dataset_stats(args.dataset)
    if args.json == "-":
        print(json.dumps(stats, indent=1))
        return 0
    print("\n".join(describe(stats)))
    if args.json:
        Path(args.json).write_text(json.dumps(stats, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0
