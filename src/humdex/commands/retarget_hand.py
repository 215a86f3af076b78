"""`humdex retarget hand`: glove/tracker keypoints (.npy) -> 20 Wuji joints per frame (.npz)."""

from __future__ import annotations

import argparse
import json

COMMAND = ("retarget", "hand")
HELP = "retarget recorded hand keypoints onto the Wuji hand (optimizer or learned MLP)"
FORMATS = ("mediapipe21", "openxr26", "manus25", "vdhand20", "fingertips5")


def check_out_folder(out: str, option: str = "--out"):
    """The output's folder must exist before any work: a mistyped path is one error line at once,
    not a folder tree created after minutes of labelling (humdex.validate does the check)."""
    from humdex.errors import ConfigError, HumdexError
    from humdex.validate import check_writable_file

    try:
        return check_writable_file(out)
    except HumdexError as exc:
        raise ConfigError(f"{option}: {exc}") from None


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import output_file

    parser.add_argument(
        "input", help=".npy of keypoints (T, N, 3) metres (or (N, 3) for one frame)"
    )
    parser.add_argument(
        "--format",
        required=True,
        metavar="{" + ",".join(FORMATS) + "}",
        help="keypoint layout of the input",
    )
    parser.add_argument(
        "--side", required=True, choices=["left", "right"], help="which hand the keypoints are"
    )
    parser.add_argument(
        "--method",
        choices=["opt", "mlp", "mlp_pinch"],
        default="mlp",
        help="opt: optimizer; mlp: learned network; mlp_pinch: network + pinch "
        "closure while the human pinches (default mlp)",
    )
    parser.add_argument("--model", help="MLP .safetensors (default: the model shipped for --side)")
    parser.add_argument(
        "--out",
        required=True,
        type=output_file(".npz"),
        help="output .npz: qpos, fingertips_target, fingertips_robot",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from humdex.errors import ParseError
    from humdex.npfiles import read_npy
    from humdex.retarget.hand.evaluation import make_retargeter, metrics, retarget_sequence
    from humdex.retarget.hand.keypoints import check_metres, fingertips_in_wrist

    if args.format not in FORMATS:
        raise ParseError(
            f"unknown hand keypoint format {args.format!r}; expected one of {', '.join(FORMATS)}"
        )
    out = Path(args.out)
    path = Path(args.input)
    points = read_npy(path, "hand keypoints")
    if points.ndim == 2:
        points = points[None]
    with np.errstate(invalid="ignore"):
        tips = fingertips_in_wrist(points, args.format, args.side)  # one clear error on a bad shape
    # A frame with any non-finite keypoint is a lost tracking frame, even if its tips look fine.
    valid = np.isfinite(tips).all(axis=(1, 2)) & np.isfinite(points).all(axis=(1, 2))
    tips[~valid] = np.nan
    if not valid.any():
        raise ParseError(f"{path}: no frame has finite keypoints")
    check_metres(tips[valid], str(path))
    retargeter = make_retargeter(args.method, args.side, args.model)
    result = retarget_sequence(retargeter, tips, progress=not args.quiet)
    np.savez(
        out,
        qpos=result.qpos,
        fingertips_target=result.fingertips_target,
        fingertips_robot=result.fingertips_robot,
        fingertips_human=tips,
        valid=valid,
        side=np.array(args.side),
        method=np.array(args.method),
    )
    m = metrics(result, tips)
    summary = {
        "out": str(out),
        "method": args.method,
        "side": args.side,
        "frames": m["frames"],
        "held_frames": int((~valid).sum()),
        "mean_fingertip_error_mm": round(m["mean_fingertip_error_mm"], 3),
        "p95_fingertip_error_mm": round(m["p95_fingertip_error_mm"], 3),
        "latency_us_per_frame": round(m["latency_us_per_frame"], 2),
        "joint_limit_violations": m["joint_limit_violations"],
        "pinch_success_rate": m["pinch_success_rate"],
    }
    print(json.dumps(summary))
    return 0
