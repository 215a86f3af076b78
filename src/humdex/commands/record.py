"""`humdex record`: record teleoperation (robot data) or operator-only sessions (human data).

Episodes start and stop by key (r, d discards; space and e stay teleop's e-stop), foot pedal,
fixed length (`--episode-seconds`), from scripts by signal (SIGUSR1 starts/stops, SIGUSR2
discards) or by pushing start/stop/discard/quit onto the Redis list `humdex_record_control_<robot>`.
"""

from __future__ import annotations

import argparse

COMMAND = ("record",)
HELP = "record 30 Hz demonstration episodes from the bus and a camera (start/stop by key or pedal)"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import bounded_float, output_dir, positive_float, positive_int

    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--robot-data",
        dest="mode",
        action="store_const",
        const="robot",
        help="robot episodes: ego camera, robot state, actions (default)",
    )
    mode.add_argument(
        "--human-data",
        dest="mode",
        action="store_const",
        const="human",
        help="operator-only episodes: operator camera and retargeted targets",
    )
    parser.add_argument("--config", help="YAML file of RecorderConfig (flags override it)")
    parser.add_argument("--redis", help="redis://[:password@]host:port/db (default 127.0.0.1:6379)")
    parser.add_argument(
        "--camera",
        help="tcp://HOST:PORT (ZMQ JPEG stream), realsense[:SERIAL], "
        "or a path (default: robot data tcp://127.0.0.1:5555, the robot's head "
        "camera; human data realsense, the operator's camera)",
    )
    parser.add_argument(
        "--out", type=output_dir, help="recording folder (episodes are added after existing ones)"
    )
    parser.add_argument("--task", help="task text stored with every episode")
    parser.add_argument(
        "--fps",
        type=bounded_float(0.1, 1000.0, "frames per second"),
        help="sampling rate (default 30); ticks lock to the camera's frames, "
        "so set the camera's rate",
    )
    parser.add_argument(
        "--keys",
        choices=["keyboard", "evdev", "none"],
        help="start/stop input: terminal keys (r start/stop, d discard, q quit), "
        "an evdev foot pedal, or none (scripts: --episode-seconds, "
        "signals or the Redis control key)",
    )
    parser.add_argument("--pedal-device", help="evdev device of the foot pedal")
    parser.add_argument(
        "--episode-seconds",
        type=positive_float,
        help="scripted: record back-to-back episodes of this length, no input",
    )
    parser.add_argument("--episodes", type=positive_int, help="stop after this many saved episodes")
    parser.add_argument("--duration", type=positive_float, help="stop after this many seconds")
    parser.add_argument(
        "--max-age-ms",
        type=positive_float,
        help="a recorded value older than this is stale (default 500): counted "
        "per episode, and no episode starts while an input is stale",
    )
    parser.add_argument(
        "--camera-timeout",
        type=positive_float,
        help="seconds without a camera frame before giving up (default 10)",
    )
    parser.add_argument("--quiet", action="store_true", help="no status line")


def run(args: argparse.Namespace) -> int:
    import signal

    from humdex.bus.redis_bus import RedisBus, parse_redis_url
    from humdex.config import load_config
    from humdex.errors import HumdexError
    from humdex.record.cameras import open_camera
    from humdex.record.input import open_input, stdin_can_carry_keys
    from humdex.record.recorder import Recorder, RecorderConfig, control_key

    config = load_config(
        RecorderConfig,
        args.config,
        mode=args.mode,
        redis=args.redis,
        camera=args.camera,
        out=args.out,
        task=args.task,
        fps=args.fps,
        max_age_ms=args.max_age_ms,
        camera_timeout_s=args.camera_timeout,
    )
    if args.keys or args.pedal_device:
        update = {"kind": args.keys or "evdev"}
        if args.pedal_device:
            update["device"] = args.pedal_device
        config = config.model_copy(update={"input": config.input.model_copy(update=update)})
    if args.episode_seconds:
        config = config.model_copy(
            update={"input": config.input.model_copy(update={"kind": "none"})}
        )

    if config.input.kind == "keyboard" and not stdin_can_carry_keys():
        raise HumdexError(
            "no terminal for the record keys (stdin is not a terminal or a pipe); "
            "run with --keys none and --episode-seconds N, or start/stop episodes "
            f"by SIGUSR1 or `RPUSH {control_key(config.robot)} start`"
        )
    url = parse_redis_url(config.redis)
    if config.redis_password:
        url["password"] = config.redis_password
    bus = RedisBus(**url, robot=config.robot)
    bus.ping()
    camera = open_camera(config.camera_source(), config.fps)
    inputs = open_input(config.input)

    def terminate(signum, frame):  # SIGTERM closes the running episode like Ctrl-C
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    recorder = Recorder(config, bus, camera, inputs)
    signal.signal(signal.SIGUSR1, lambda signum, frame: recorder.request("toggle"))
    signal.signal(signal.SIGUSR2, lambda signum, frame: recorder.request("discard"))
    try:
        summary = recorder.run(
            episodes=args.episodes,
            episode_seconds=args.episode_seconds,
            duration_s=args.duration,
            show_status=not args.quiet,
        )
    except KeyboardInterrupt:
        recorder.close()
        summary = None
    finally:
        inputs.close()
        camera.close()
        bus.close()
    saved = len(summary.saved) if summary else len(recorder.finished)
    print(f"saved {saved} episodes in {config.out}")
    waiting = getattr(recorder, "_waiting_reason", "")
    if saved == 0 and waiting:  # e.g. no camera frame ever arrived: not a success
        from humdex.errors import HumdexError

        raise HumdexError(
            f"no episode recorded: still {waiting} when the recorder stopped "
            f"(camera {config.camera}, Redis {bus.address})"
        )
    return 0
