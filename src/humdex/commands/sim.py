"""`humdex sim`: the simulated G1 + Wuji hands as a process on the Redis bus (or a reference replay)."""

from __future__ import annotations

import argparse
import json
import sys

from humdex.summary import emit, sim_lines

COMMAND = ("sim",)
HELP = "run the simulated G1 with two Wuji hands on the Redis/ZMQ contract, or replay a reference motion"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import existing_file, nonnegative_int, output_file, positive_float

    parser.add_argument("--config", help="YAML file of SimConfig settings (flags override it)")
    parser.add_argument(
        "--redis",
        help="Redis URL redis://[:password@]host:port/db (default redis://127.0.0.1:6379/0)",
    )
    parser.add_argument(
        "--camera", help="stream the head camera, WIDTHxHEIGHT@FPS, e.g. 640x480@30"
    )
    parser.add_argument(
        "--camera-endpoint", help="ZMQ PUB endpoint to bind (default tcp://127.0.0.1:5555)"
    )
    parser.add_argument(
        "--fast",
        action="store_true",
        default=None,
        help="run as fast as possible, not paced to wall clock",
    )
    parser.add_argument(
        "--no-policy",
        dest="policy",
        action="store_false",
        default=None,
        help="kinematic mode: joints and root set from the command (no TWIST2 policy)",
    )
    parser.add_argument(
        "--no-hands",
        dest="hands",
        action="store_false",
        default=None,
        help="the G1 without Wuji hands",
    )
    parser.add_argument(
        "--seconds",
        type=positive_float,
        help="stop after this much robot time (default: run until Ctrl-C)",
    )
    parser.add_argument(
        "--replay",
        metavar="MOTION.npz",
        type=existing_file,
        help="stream a TWIST2 reference motion through the bus (in-process unless --redis) and "
        "print a JSON score line; runs as fast as possible unless --camera is given",
    )
    parser.add_argument(
        "--report",
        metavar="OUT.json",
        type=output_file(),
        help="with --replay: also write the JSON report here",
    )
    parser.add_argument(
        "--export-xml",
        metavar="FILE",
        type=output_file(),
        help="write the robot's MJCF for inspection and exit",
    )
    parser.add_argument(
        "--task",
        help="stand the robot in a task's scene (see `humdex task list`); physics mode only",
    )
    parser.add_argument(
        "--variant", default="seen", help="with --task: the scene variant (default seen)"
    )
    parser.add_argument(
        "--seed", type=nonnegative_int, default=0, help="with --task: the scene seed (default 0)"
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the JSON summary even on a terminal (else a short summary)",
    )


def run(args: argparse.Namespace) -> int:
    from humdex.config import load_config
    from humdex.robots.sim_process import SimConfig

    cfg = load_config(
        SimConfig,
        args.config,
        redis=args.redis,
        camera=args.camera,
        camera_endpoint=args.camera_endpoint,
        fast=args.fast,
        policy=args.policy,
        hands=args.hands,
        seconds=args.seconds,
    )
    if args.export_xml:
        from humdex.robots.g1_model import export_xml

        print(export_xml(args.export_xml, hands=cfg.hands))
        return 0
    if args.report and not args.replay:
        from humdex.errors import ConfigError

        raise ConfigError("--report needs --replay")
    from humdex.validate import refuse_same_file

    refuse_same_file(args.report, [args.replay, args.config], "--report")
    refuse_same_file(args.export_xml, [args.config], "--export-xml")
    if cfg.camera:  # a bad camera spec fails before Redis is contacted or a model is built
        from humdex.robots.sim_camera import CameraSpec

        CameraSpec.parse(cfg.camera)
    scene = _task_scene(args, cfg)
    return _replay(args, cfg) if args.replay else _serve(cfg, scene, args.json)


def _task_scene(args, cfg):
    """The task scene named by --task (variant and seed checked), or None."""
    if not args.task:
        return None
    from humdex.errors import ConfigError
    from humdex.tasks import get_task
    from humdex.tasks.episode import TaskScene

    if args.replay:
        raise ConfigError("--task and --replay do not go together")
    if not cfg.hands:
        raise ConfigError("tasks need the Wuji hands: drop --no-hands")
    task = get_task(args.task)
    task.check_variant(args.variant)
    scene = TaskScene(task, mode="auto" if cfg.policy else "kinematic", camera=bool(cfg.camera))
    params = scene.reset(args.variant, args.seed)
    print(
        f"humdex sim: task {task.name}, variant {args.variant}, seed {args.seed}: {json.dumps(params)}",
        file=sys.stderr,
    )
    return scene


def _robot(cfg, camera: bool, scene=None):
    from humdex.robots.sim import SimRobot

    robot = (
        scene.robot
        if scene is not None
        else SimRobot(mode="auto" if cfg.policy else "kinematic", hands=cfg.hands, camera=camera)
    )
    print(f"humdex sim: {robot.describe_mode()}", file=sys.stderr)
    return robot


def _camera(cfg, robot, scene=None):
    if not cfg.camera:
        return None
    from humdex.robots.sim_camera import CameraSpec, CameraStream

    spec = CameraSpec.parse(cfg.camera)
    stream = CameraStream(
        robot.model.nq,
        robot.has_hands,
        spec,
        cfg.camera_endpoint,
        cfg.jpeg_quality,
        scene=scene.camera_scene() if scene is not None else None,
    )
    print(
        f"humdex sim: head camera {spec.width}x{spec.height}@{spec.fps:g} on {cfg.camera_endpoint}",
        file=sys.stderr,
    )
    return stream


def _bus(url: str, robot_key: str):
    from humdex.bus.redis_bus import RedisBus

    bus = RedisBus.from_url(url, robot=robot_key)
    bus.ping()
    return bus


def _stop_on_sigterm() -> None:
    """`kill` ends the robot like Ctrl-C does: camera stopped, summary printed."""
    import signal

    def handler(_signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _serve(cfg, scene=None, force_json: bool = False) -> int:
    from humdex.robots.outcome import SimFallWatch
    from humdex.robots.sim_process import SimLoop

    _stop_on_sigterm()
    bus = _bus(cfg.redis, cfg.robot_key)
    robot = _robot(cfg, camera=bool(cfg.camera), scene=scene)
    camera = _camera(cfg, robot, scene)
    loop = SimLoop(robot, bus, camera)
    print(
        f"humdex sim: serving on {bus.address} ({'fast' if cfg.fast else 'real time'}); Ctrl-C stops",
        file=sys.stderr,
    )
    watch = SimFallWatch(robot)  # every tick; --fast keeps its chained ticks and checks the end
    try:
        loop.run(seconds=cfg.seconds, fast=cfg.fast, before_tick=None if cfg.fast else watch)
    except KeyboardInterrupt:
        pass
    finally:
        watch(0)
        summary = loop.stats.as_dict()
        summary.update(watch.summary(), fall_checked="at the end" if cfg.fast else "every tick")
        summary["malformed_values"] = sum(bus.malformed.values())  # bad JSON, NaN, out of bounds
        if robot.controller is not None:
            summary["policy_outputs_refused"] = robot.controller.rejected_outputs
        if camera is not None:
            summary.update(camera.stats())
            camera.close()
        bus.close()
        emit(summary, sim_lines(summary), force_json)
    return 0


def _replay(args, cfg) -> int:
    from pathlib import Path

    from humdex.bus.inprocess import InProcessBus
    from humdex.robots.replay import load_reference_motion, replay

    load_reference_motion(args.replay)  # fail on a bad file before building the robot
    bus = _bus(cfg.redis, cfg.robot_key) if args.redis else InProcessBus(cfg.robot_key)
    robot = _robot(cfg, camera=bool(cfg.camera))
    camera = _camera(cfg, robot)
    try:
        report = replay(
            robot,
            bus,
            args.replay,
            seconds=cfg.seconds if cfg.seconds else 20.0,
            fast=cfg.fast or camera is None,
            progress=sys.stderr.isatty(),
        )
    finally:
        if camera is not None:
            camera.close()
    line = json.dumps(report.as_dict())
    if args.report:
        try:
            Path(args.report).write_text(line + "\n")
        except OSError as exc:
            from humdex.errors import HumdexError

            raise HumdexError(f"cannot write the report {args.report}: {exc}") from exc
    emit(report.as_dict(), sim_lines(report.as_dict()), args.json)
    return 0
