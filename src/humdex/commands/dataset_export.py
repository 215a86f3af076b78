"""`humdex dataset export DIR --to lerobot --out OUT [--human]`."""

from __future__ import annotations

import argparse

COMMAND = ("dataset", "export")
HELP = "export recorded episodes as a LeRobot v3 dataset (robot data, or human data with --human)"


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="recording folder holding episode_NNNN folders")
    parser.add_argument("--to", choices=["lerobot"], default="lerobot", help="output format")
    parser.add_argument("--out", required=True, help="dataset folder to create")
    parser.add_argument(
        "--human",
        action="store_true",
        help="human data: state_t := action_{t-1}, first frame dropped",
    )
    parser.add_argument("--codec", default="libx264", help="PyAV video encoder (default libx264)")
    parser.add_argument("--crf", type=int, default=23, help="H.264 quality (lower = better)")
    parser.add_argument("--gop", type=int, default=10, help="keyframe interval in frames")
    parser.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from humdex.record.lerobot import ExportOptions, export_lerobot

    options = ExportOptions(codec=args.codec, crf=args.crf, gop=args.gop)
    summary = export_lerobot(
        args.recording,
        args.out,
        human=args.human,
        options=options,
        progress=not args.no_progress,
        overwrite=args.overwrite,
    )
    print(
        f"wrote {summary.out}: {summary.episodes} episodes, {summary.frames} frames, "
        f"embodiment {summary.embodiment}"
        + (f", skipped {', '.join(summary.skipped)}" if summary.skipped else "")
    )
    return 0
