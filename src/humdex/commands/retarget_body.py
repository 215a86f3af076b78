"""`humdex retarget body`: a BVH file to G1 joint positions and the 35-D TWIST2 command."""

from __future__ import annotations

import argparse

COMMAND = ("retarget", "body")
HELP = "retarget a BVH motion (any common skeleton) onto the G1: qpos, 35-D commands, quality"

LONG_CLIP_FRAMES = 1000


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import (
        bounded_float,
        existing_file,
        operator_height,
        output_file,
        positive_float,
    )

    parser.add_argument(
        "input", metavar="INPUT.bvh", type=existing_file, help="motion capture file (BVH)"
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="OUT.npz",
        type=output_file(".npz"),
        help="output: qpos (T,36), command (T,35), timestamps (T,), joint_names (29)",
    )
    parser.add_argument(
        "--profile",
        default="auto",
        metavar="NAME|FILE|auto",
        help="skeleton profile name, a YAML joint-name mapping, or auto (detect)",
    )
    parser.add_argument(
        "--height",
        type=operator_height,
        default=None,
        metavar="M",
        help="operator height in metres (default: scale from the calibration pose)",
    )
    parser.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="retargeting config (YAML; keys of humdex/retarget/body_default.yaml)",
    )
    parser.add_argument(
        "--frames",
        default=None,
        metavar="A:B",
        help="retarget only input frames A..B-1 (Python slice, either side optional)",
    )
    parser.add_argument(
        "--calibration-frame",
        default="auto",
        metavar="auto|rest|N",
        help="pose for the rest-pose offsets: the zero pose when it is a standing "
        "pose, else the first standing frame (auto); the zero pose (rest); frame N",
    )
    parser.add_argument(
        "--command-rate",
        type=bounded_float(1.0, 1000.0, "Hz"),
        default=None,
        metavar="HZ",
        help="also store the commands resampled to HZ (50 = the TWIST2 policy rate) "
        "as command_resampled / command_timestamps",
    )
    parser.add_argument(
        "--render",
        default=None,
        metavar="OUT.png|OUT.mp4",
        type=output_file(".png", ".mp4"),
        help="also draw the human beside the robot (PNG: 4 labelled frames; MP4: "
        "the whole motion, or --render-seconds of it)",
    )
    parser.add_argument(
        "--render-seconds",
        type=positive_float,
        default=None,
        metavar="S",
        help="with --render OUT.mp4: only the first S seconds",
    )


def _check_output(source, qpos, command) -> None:
    """Never write NaN or a command the robot would refuse (a wrong Frame Time or unit did)."""
    import numpy as np

    from humdex.errors import ParseError
    from humdex.robots.limits import body_command_problem

    nan = int((~np.isfinite(qpos)).sum() + (~np.isfinite(command)).sum())
    if nan:
        raise ParseError(
            f"{source}: retargeting gave {nan} non-finite values; is the file's Frame Time right?"
        )
    for k, row in enumerate(command):
        problem = body_command_problem(row)
        if problem is not None:
            raise ParseError(
                f"{source}: frame {k}: the robot command leaves its bounds ({problem}); "
                "expected a human motion in the file's stated units"
            )


def parse_frames(text: str | None, total: int) -> slice:
    """'A:B' -> slice, checked against the clip length (one clear error otherwise)."""
    from humdex.errors import ConfigError

    if text is None:
        return slice(0, total)
    start, sep, stop = text.partition(":")
    try:
        a = int(start) if start.strip() else 0
        b = int(stop) if stop.strip() else total
    except ValueError:
        raise ConfigError(f"--frames {text!r}: expected A:B with integers") from None
    if not sep:
        raise ConfigError(f"--frames {text!r}: expected A:B")
    a, b, _ = slice(a, b).indices(total)
    if b - a < 1:
        raise ConfigError(f"--frames {text!r}: selects no frame of the {total} in the file")
    return slice(a, b)


def run(args: argparse.Namespace) -> int:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    import json
    import sys
    import time
    from pathlib import Path

    import numpy as np

    from humdex.assets import G1_JOINT_NAMES
    from humdex.errors import ConfigError, ParseError
    from humdex.frames import HumanMotion
    from humdex.mocap.bvh import load_bvh_motion
    from humdex.retarget import calibration as cal
    from humdex.retarget.body import BodyRetargeter, joint_limit_violations
    from humdex.retarget.body_config import load_body_config
    from humdex.retarget.command import build_commands
    from humdex.retarget.metrics import robot_limb_errors, summarize

    source = Path(args.input)
    if not source.is_file():
        raise ParseError(f"{source}: file not found")
    out = Path(args.out)
    if out.suffix != ".npz":
        raise ConfigError(f"--out {out}: expected a .npz file name")
    if not out.parent.is_dir():
        raise ConfigError(f"--out {out}: folder {out.parent} does not exist")
    if args.render and Path(args.render).suffix.lower() not in (".png", ".mp4"):
        raise ConfigError(f"--render {args.render}: expected a .png or .mp4 file name")
    if args.render_seconds is not None and not 0 < args.render_seconds < float("inf"):
        raise ConfigError(f"--render-seconds must be a positive number, got {args.render_seconds}")
    if args.render and not Path(args.render).parent.is_dir():
        raise ConfigError(
            f"--render {args.render}: folder {Path(args.render).parent} does not exist"
        )
    if args.command_rate is not None and not 1.0 <= args.command_rate <= 1000.0:
        raise ConfigError(f"--command-rate {args.command_rate}: expected 1..1000 Hz")
    config = load_body_config(args.config, height=args.height)

    motion = load_bvh_motion(source, profile=args.profile)
    if len(motion) == 0:
        raise ParseError(f"{source}: no motion frames")
    window = parse_frames(args.frames, len(motion))
    retargeter = BodyRetargeter(config)
    if args.calibration_frame == "auto":
        calib, where = cal.choose_calibration_frame(motion)
    elif args.calibration_frame == "rest":
        calib, where = motion.rest, "rest pose"
    else:
        try:
            index = int(args.calibration_frame)
            calib, where = motion.frame(range(len(motion))[index]), f"frame {index}"
        except (ValueError, IndexError):
            raise ConfigError(
                f"--calibration-frame {args.calibration_frame!r}: auto, rest or a "
                f"frame number below {len(motion)}"
            ) from None
    clip = HumanMotion(
        motion.timestamps[window],
        motion.positions[window],
        motion.quaternions[window],
        motion.present,
        motion.source,
    )
    retargeter.calibrate(calib)

    start = time.perf_counter()
    qpos = retargeter.retarget_motion(clip, progress=len(clip) > LONG_CLIP_FRAMES)
    elapsed = time.perf_counter() - start

    timestamps = clip.timestamps - clip.timestamps[0]
    _, command = build_commands(qpos, timestamps)
    _check_output(source, qpos, command)
    errors = robot_limb_errors(clip.positions, qpos, config.keypoints)
    errors = errors[np.isfinite(errors).all(axis=1)]
    arrays = {
        "qpos": qpos,
        "command": command,
        "timestamps": timestamps,
        "joint_names": np.array(G1_JOINT_NAMES),
    }
    if args.command_rate is not None:
        arrays["command_timestamps"], arrays["command_resampled"] = build_commands(
            qpos, timestamps, resample_hz=args.command_rate
        )
    np.savez(out, **arrays)
    summary = {
        "input": str(source),
        "skeleton": motion.source.rsplit(":", 1)[-1],
        "calibration": where,
        "frames": len(qpos),
        "frames_per_second": round(len(qpos) / max(elapsed, 1e-9), 1),
        "joint_limit_violations": joint_limit_violations(qpos),
        "nan_values": int(np.isnan(qpos).sum() + np.isnan(command).sum()),
        "min_root_height_m": round(float(qpos[:, 2].min()), 4),
        **{k: round(v, 3) for k, v in summarize(errors).items()},
        "out": str(out),
    }
    if args.render:
        from humdex.viz.render import render_side_by_side

        seconds = args.render_seconds
        span = float(timestamps[-1]) if seconds is None else min(seconds, float(timestamps[-1]))
        if Path(args.render).suffix.lower() == ".mp4":
            print(
                f"rendering {span:.1f} s of {float(timestamps[-1]):.1f} s to {args.render}",
                file=sys.stderr,
            )
        render_side_by_side(
            args.render,
            qpos,
            clip.positions,
            clip.present,
            timestamps,
            scale=retargeter.calibration.scale["leg"],
            seconds=seconds,
            progress=sys.stderr.isatty() or span > 5,
        )
        summary["render"] = str(args.render)
    print(json.dumps(summary))
    return 0
