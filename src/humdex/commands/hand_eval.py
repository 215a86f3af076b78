"""`humdex hand eval`: learned vs optimizer report (metrics.json, table.md, PNGs)."""

from __future__ import annotations

import argparse
import json

COMMAND = ("hand", "eval")
HELP = "compare the learned hand retargeter with the optimizer: metrics, canonical poses, pictures"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import nonnegative_int, output_dir, positive_int

    parser.add_argument(
        "--model", help="trained .safetensors (default: the model shipped for --side)"
    )
    parser.add_argument("--report", required=True, type=output_dir, help="output folder")
    parser.add_argument(
        "--side", choices=["left", "right"], help="hand side (default: the model's)"
    )
    parser.add_argument(
        "--heldout-frames",
        type=positive_int,
        default=2000,
        help="generated held-out sequence frames",
    )
    parser.add_argument(
        "--seed",
        type=nonnegative_int,
        default=1000,
        help="seed of the held-out sequences (not the training seed)",
    )
    parser.add_argument(
        "--shared",
        help="folder holding data/hands/mediapipe21_right_dexretargeting.npy "
        "(default: ../shared next to the working directory, if present)",
    )
    parser.add_argument("--no-render", action="store_true", help="skip the PNG pictures")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from humdex.errors import HumdexError
    from humdex.retarget.hand.evaluation import REAL_RECORDING, evaluate
    from humdex.retarget.hand.mlp import load_tensors

    side = args.side
    if args.model:
        model_side = load_tensors(args.model)[1].side
        if side and side != model_side:
            raise HumdexError(f"{args.model} is a {model_side} hand model, but --side is {side}")
        side = model_side
    side = side or "right"
    if args.heldout_frames < 10:
        raise HumdexError("--heldout-frames must be at least 10")
    shared = Path(args.shared) if args.shared else Path.cwd().parent / "shared"
    recording = shared.joinpath(*REAL_RECORDING)
    if not recording.is_file():
        if args.shared:  # asked for explicitly: a wrong folder is an error, not a silent skip
            raise HumdexError(f"--shared {args.shared}: {'/'.join(REAL_RECORDING)} not found there")
        print(
            f"humdex hand eval: the real recording {'/'.join(REAL_RECORDING)} is not under "
            f"{shared}; evaluating generated sequences only (give --shared DIR)",
            file=sys.stderr,
        )
    report = evaluate(
        args.model,
        side,
        args.report,
        args.heldout_frames,
        args.seed,
        shared if recording.is_file() else None,
        render=not args.no_render,
        progress=not args.quiet,
    )
    summary = {
        "report": args.report,
        "side": side,
        "real_recording": str(recording) if recording.is_file() else None,
    }
    for name, block in report["sets"].items():
        for method, m in block.items():
            summary[f"{name}.{method}.mean_fingertip_error_mm"] = round(
                m["mean_fingertip_error_mm"], 3
            )
            summary[f"{name}.{method}.mean_jerk"] = (
                round(m["mean_jerk"], 1) if m["mean_jerk"] else None
            )
    print(json.dumps(summary))
    return 0
