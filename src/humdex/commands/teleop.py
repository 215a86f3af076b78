"""`humdex teleop`: live whole-body teleoperation from a suit, gloves or a recording."""

from __future__ import annotations

import argparse

COMMAND = ("teleop",)
HELP = "teleoperate the robot (sim or real over Redis) from mocap sources at a fixed rate"

_EPILOG = """sources:
  --body  synthetic | vmc://HOST:PORT (SlimeVR, default port 39539) | bvh:FILE[?loop=1]
          | xsens://HOST:PORT[?character=N] (MVN, 9763) | rokoko://HOST:PORT[?actor=NAME] (14043)
          | axis://HOST:PORT (TCP text, 7001) | axis+udp://HOST:PORT (binary, 7002)
            [?skeleton=axis-studio|FILE.bvh]
  --hands synthetic | body (the fingers an xsens/axis/rokoko --body streams)
          | manus://HOST:PORT[?left=SERIAL&right=SERIAL] | openxr+redis://HOST:PORT
          | keypoints:FILE.npy[?rate=30&side=right&format=mediapipe21] | vdhand-csv:FILE
          | vdmocap:SDK_LIBRARY | none
keys (terminal): f follow, h hold, i idle, space/e e-stop (default pose at once), q quit;
  set them, and an evdev device (foot pedal), in --config under `keys`.
"""


def config_model():
    """The --config file model (loop and keys), shared with `humdex replay`; built on first use
    so that listing commands stays cheap."""
    global _CONFIG_MODEL
    if _CONFIG_MODEL is None:
        from humdex.config import StrictModel
        from humdex.teleop.keys import KeyConfig
        from humdex.teleop.loop import LoopConfig

        class TeleopFile(StrictModel):
            loop: LoopConfig = LoopConfig()
            keys: KeyConfig = KeyConfig()

        _CONFIG_MODEL = TeleopFile
    return _CONFIG_MODEL


_CONFIG_MODEL = None


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.commands.demo import add_hand_arguments
    from humdex.validate import operator_height, output_file, port, positive_float

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = _EPILOG
    parser.add_argument("--body", default="synthetic", help="body source URI")
    parser.add_argument("--hands", default="none", help="hand source URI")
    parser.add_argument(
        "--robot",
        default="sim",
        help="sim (simulated G1 here) or redis://HOST:PORT (publish to a robot)",
    )
    parser.add_argument(
        "--redis",
        metavar="URL",
        default=None,
        help="run the sim robot over this Redis instead of the in-process bus",
    )
    parser.add_argument(
        "--config",
        metavar="YAML",
        default=None,
        help="teleop config: rate_hz, ramp_s, safety..., keys...",
    )
    parser.add_argument(
        "--calibration",
        metavar="FILE",
        default=None,
        help="T-pose calibration: reused when FILE exists, else captured and saved",
    )
    parser.add_argument(
        "--height",
        type=operator_height,
        default=None,
        help="operator height (m) for VMC bone lengths without a calibration",
    )
    parser.add_argument("--seconds", type=positive_float, default=None, help="stop after this long")
    parser.add_argument(
        "--follow",
        action="store_true",
        help="follow at once (default when no keyboard is attached)",
    )
    parser.add_argument(
        "--robot-mode",
        choices=("auto", "policy", "kinematic"),
        default="auto",
        help="sim robot: TWIST2 policy physics or the kinematic stand-in (auto: "
        "policy when the policy is present or can be fetched and verified)",
    )
    parser.add_argument("--no-fetch", action="store_true", help="never download the policy")
    add_hand_arguments(parser)
    parser.add_argument(
        "--key-device",
        metavar="PATH",
        default=None,
        help="evdev device for keys/pedals, e.g. /dev/input/by-id/...-event-kbd",
    )
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=None,
        metavar="N",
        help="run the session under SCHED_FIFO priority N (Linux, root or "
        "CAP_SYS_NICE): low jitter on a busy machine",
    )
    parser.add_argument("--viz", action="store_true", help="serve the live 3D view")
    parser.add_argument(
        "--viz-port", type=port, default=8765, help="port of the live view (default 8765)"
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
    from humdex.commands.demo import parse_models
    from humdex.config import load_config
    from humdex.summary import emit, session_lines
    from humdex.teleop.loop import LoopConfig
    from humdex.teleop.run import SessionOptions, run_session
    from humdex.validate import refuse_same_file

    refuse_same_file(args.stats, [args.config, args.calibration], "--stats")
    cfg = load_config(config_model(), args.config)
    if args.realtime_priority is not None:
        loop_cfg = cfg.loop.model_dump()
        loop_cfg["realtime_priority"] = args.realtime_priority
        cfg = cfg.model_copy(update={"loop": load_config(LoopConfig, None, **loop_cfg)})
    keys = cfg.keys.model_copy(update={"device": args.key_device}) if args.key_device else cfg.keys
    options = SessionOptions(
        body=args.body,
        hands=args.hands,
        robot=args.robot,
        redis_url=args.redis,
        seconds=args.seconds,
        robot_mode=args.robot_mode,
        fetch=not args.no_fetch,
        hand_method=args.hand_method,
        hand_models=parse_models(args.hand_model),
        calibration=args.calibration,
        height_m=args.height,
        follow=args.follow,
        loop=cfg.loop,
        keys=keys,
        viz=args.viz,
        viz_port=args.viz_port,
        stats_path=args.stats,
        label="teleop",
    )
    summary = run_session(options)
    emit(summary, session_lines(summary), args.json)
    return 0
