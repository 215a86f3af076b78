"""`humdex replay`: play a recorded episode's actions or a motion on the simulated or real robot,
through teleop's safety: start from the robot's measured pose, cosine ramp into follow, joint
and rate limits, e-stop keys, and a hold then idle when the playback ends."""

from __future__ import annotations

import argparse

COMMAND = ("replay",)
HELP = "play a recorded episode or a motion on the robot (sim or redis://) through teleop's safety"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import existing_file, output_file, positive_float

    parser.add_argument(
        "source",
        metavar="EPISODE|MOTION",
        help="a recorded episode folder (its actions) or a motion .npz "
        "(`humdex retarget body` output or a TWIST2 motion)",
    )
    parser.add_argument(
        "--robot",
        default="sim",
        help="sim (simulated G1 here) or redis://HOST:PORT (a robot's bus)",
    )
    parser.add_argument(
        "--redis",
        metavar="URL",
        default=None,
        help="run the sim robot over this Redis instead of the in-process bus",
    )
    parser.add_argument(
        "--seconds",
        type=positive_float,
        default=None,
        help="stop after this long (default: the playback, plus 1 s to settle)",
    )
    parser.add_argument(
        "--follow",
        action="store_true",
        help="start playing at once (default when no keyboard is attached; else press f)",
    )
    parser.add_argument(
        "--robot-mode",
        choices=("auto", "policy", "kinematic"),
        default="auto",
        help="--robot sim: TWIST2 physics, kinematic, or auto (physics when the policy is there)",
    )
    parser.add_argument("--no-fetch", action="store_true", help="never download the policy")
    parser.add_argument(
        "--config",
        metavar="YAML",
        default=None,
        type=existing_file,
        help="teleop config: ramp_s, safety..., keys...",
    )
    parser.add_argument(
        "--key-device", metavar="PATH", default=None, help="evdev device for keys/pedals"
    )
    parser.add_argument(
        "--stats", metavar="FILE", default=None, type=output_file(), help="write the JSON summary"
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the JSON summary even on a terminal (else a short summary)",
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from humdex.commands.teleop import config_model
    from humdex.config import load_config
    from humdex.errors import HumdexError
    from humdex.summary import emit, session_lines
    from humdex.teleop.playback import load_playback
    from humdex.teleop.run import SessionOptions, run_session
    from humdex.validate import refuse_same_file

    if not Path(args.source).exists():
        raise HumdexError(f"nothing to replay: {args.source} not found")
    refuse_same_file(args.stats, [args.config, args.source], "--stats")
    cfg = load_config(config_model(), args.config)
    keys = cfg.keys.model_copy(update={"device": args.key_device}) if args.key_device else cfg.keys
    seconds = args.seconds
    if seconds is None:  # the whole playback, its ramp in, and a second to settle
        seconds = load_playback(args.source).seconds + cfg.loop.ramp_s + 1.0
    options = SessionOptions(
        body="none",
        hands=None,
        robot=args.robot,
        redis_url=args.redis,
        seconds=seconds,
        robot_mode=args.robot_mode,
        fetch=not args.no_fetch,
        follow=args.follow,
        loop=cfg.loop,
        keys=keys,
        stats_path=args.stats,
        label="replay",
        playback=args.source,
    )
    summary = run_session(options)
    emit(summary, session_lines(summary), args.json)
    return 0
