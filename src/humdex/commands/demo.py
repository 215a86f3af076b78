"""`humdex demo`: the built-in synthetic operator drives the simulated G1 through the full
teleop loop and bus; no hardware, no files, no network needed."""

from __future__ import annotations

import argparse

COMMAND = ("demo",)
HELP = (
    "teleoperate the simulated robot with a built-in synthetic operator (no hardware, no "
    "files) and print a JSON summary"
)


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import bounded_float, output_file, port, positive_float

    parser.add_argument(
        "--seconds", type=positive_float, default=None, help="run this long (default: until Ctrl-C)"
    )
    parser.add_argument(
        "--redis",
        metavar="URL",
        default=None,
        help="use Redis at URL (redis://[:password@]host:port/db) instead of the in-process bus",
    )
    parser.add_argument(
        "--robot-mode",
        choices=("auto", "policy", "kinematic"),
        default="auto",
        help="TWIST2 policy physics or the kinematic stand-in (auto: policy when "
        "the policy is present or can be fetched and verified)",
    )
    parser.add_argument(
        "--no-fetch",
        action="store_true",
        help="never download the TWIST2 policy (auto then means kinematic)",
    )
    add_hand_arguments(parser)
    parser.add_argument(
        "--rate",
        type=bounded_float(1.0, 1000.0, "Hz"),
        default=100.0,
        help="loop rate, Hz (default 100)",
    )
    parser.add_argument("--viz", action="store_true", help="serve the live 3D view in a browser")
    parser.add_argument(
        "--viz-port", type=port, default=8765, help="port of the live view (default 8765)"
    )
    parser.add_argument(
        "--fast",
        action="store_true",
        help="run the loop and the physics in simulated time, as fast as the CPU "
        "allows (default length: one pass of the operator's program)",
    )
    parser.add_argument(
        "--stats",
        metavar="FILE",
        default=None,
        type=output_file(),
        help="also write the JSON summary to FILE",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the JSON summary even on a terminal (else a short summary)",
    )


def add_hand_arguments(parser: argparse.ArgumentParser) -> None:
    """--hand-method and --hand-model, as demo and teleop take them (read with `parse_models`)."""
    parser.add_argument(
        "--hand-method",
        choices=("auto", "mlp", "mlp_pinch", "optimizer", "none"),
        default="auto",
        help="auto: mlp_pinch (the MLP, plus the pinch closure while "
        "the operator pinches) when a trained model is there, else the optimizer",
    )
    parser.add_argument(
        "--hand-model",
        action="append",
        default=[],
        metavar="SIDE=FILE",
        help="trained MLP per side, e.g. --hand-model right=right.safetensors",
    )


def parse_models(items: list[str]) -> dict[str, str]:
    from humdex.errors import ConfigError

    models = {}
    for item in items:
        side, sep, path = item.partition("=")
        if not sep or side not in ("left", "right") or not path:
            raise ConfigError(f"--hand-model wants SIDE=FILE with SIDE left or right, got {item!r}")
        models[side] = path
    return models


def run(args: argparse.Namespace) -> int:
    from humdex.config import load_config
    from humdex.summary import emit, session_lines
    from humdex.teleop.loop import LoopConfig
    from humdex.teleop.run import SessionOptions, check_options, run_session

    load_config(LoopConfig, None, rate_hz=args.rate)  # a bad --rate is one line, up front
    check_options(
        SessionOptions(
            seconds=args.seconds,
            hand_models=parse_models(args.hand_model),
            hand_method=args.hand_method,
            viz_port=args.viz_port,
        )
    )

    if args.fast:
        from humdex.mocap.synthetic import CALIBRATION_SECONDS, PROGRAM_SECONDS, SyntheticOperator
        from humdex.teleop.session import run_fast
        from humdex.teleop.stats import write_json

        op = SyntheticOperator(loop=True)
        summary = run_fast(
            op.frame_at,
            op.hands_at,
            args.seconds or PROGRAM_SECONDS,
            op.frame_at(CALIBRATION_SECONDS / 2),
            robot_mode=args.robot_mode,
            hand_method=args.hand_method,
            rate_hz=args.rate,
            progress=True,
        )
        if args.stats:
            write_json(args.stats, summary)
        emit(summary, session_lines(summary), args.json)
        return 0

    options = SessionOptions(
        body="synthetic",
        hands="synthetic",
        robot="sim",
        redis_url=args.redis,
        seconds=args.seconds,
        robot_mode=args.robot_mode,
        fetch=not args.no_fetch,
        hand_method=args.hand_method,
        hand_models=parse_models(args.hand_model),
        follow=True,
        loop=load_config(LoopConfig, None, rate_hz=args.rate),
        viz=args.viz,
        viz_port=args.viz_port,
        stats_path=args.stats,
        label="demo",
    )
    summary = run_session(options)
    emit(summary, session_lines(summary), args.json)
    return 0
