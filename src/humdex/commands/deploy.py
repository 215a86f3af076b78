"""`humdex deploy`: run a trained ACT policy on the robot's bus at 30 Hz, in place of the operator."""

from __future__ import annotations

import argparse
import json

COMMAND = ("deploy",)
HELP = "run a trained ACT policy on the simulated robot or a Redis bus (30 Hz, async inference)"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import nonnegative_float, output_file, positive_float, positive_int

    parser.add_argument(
        "--policy", required=True, help="checkpoint folder, e.g. runs/two_stage/best"
    )
    parser.add_argument(
        "--robot",
        default=None,
        help="'sim' (MuJoCo G1 in this process, default) or redis://[:pw@]host:port/db",
    )
    parser.add_argument(
        "--seconds", type=positive_float, default=None, help="how long to run (default 60)"
    )
    parser.add_argument(
        "--camera", default=None, help="ZMQ camera stream (default tcp://127.0.0.1:5555)"
    )
    parser.add_argument(
        "--execution",
        choices=("ensemble", "chunk"),
        default=None,
        help="temporal ensembling (default) or chunk execution with re-planning",
    )
    parser.add_argument(
        "--replan-every", type=positive_int, default=None, help="chunk mode: ticks per plan"
    )
    parser.add_argument(
        "--ensemble-k", type=nonnegative_float, default=None, help="ensembling weight exp(-k i)"
    )
    parser.add_argument(
        "--embodiment",
        default=None,
        help="normalisation stats to use (default: the checkpoint's, normally robot)",
    )
    parser.add_argument(
        "--input",
        choices=("none", "keyboard"),
        default=None,
        help="keyboard: space/s starts and holds, q stops (default: run at once)",
    )
    parser.add_argument(
        "--sim-mode",
        choices=("auto", "policy", "kinematic"),
        default=None,
        help="--robot sim: TWIST2 policy physics or the kinematic stand-in "
        "(auto: policy when its file is present)",
    )
    parser.add_argument(
        "--threads", type=positive_int, default=None, help="torch threads for inference"
    )
    parser.add_argument("--device", default=None, help="cpu (default) or cuda")
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=None,
        help="SCHED_FIFO priority (1-99) of the 30 Hz loop thread, and of the "
        "private redis-server of --robot sim (needs root or CAP_SYS_NICE); on a "
        "loaded CPU this is what holds the 30 Hz period",
    )
    parser.add_argument(
        "--sim-nice",
        type=int,
        default=None,
        help="--robot sim: niceness of the simulator child on a shared CPU",
    )
    parser.add_argument("--config", help="YAML file of deploy options (flags override it)")
    parser.add_argument(
        "--report", type=output_file(), help="also write the JSON report to this file"
    )
    parser.add_argument(
        "--video",
        metavar="OUT.mp4",
        type=output_file(".mp4"),
        help="rollout video: the head camera frames during the run",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the JSON summary even on a terminal (else a short summary)",
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from humdex.config import load_config
    from humdex.policy.act.deploy import DeployConfig, deploy
    from humdex.summary import deploy_lines, emit

    cfg = load_config(
        DeployConfig,
        args.config,
        policy=args.policy,
        robot=args.robot,
        seconds=args.seconds,
        camera=args.camera,
        execution=args.execution,
        replan_every=args.replan_every,
        ensemble_k=args.ensemble_k,
        embodiment=args.embodiment,
        input=args.input,
        sim_mode=args.sim_mode,
        threads=args.threads,
        device=args.device,
        realtime_priority=args.realtime_priority,
        sim_nice=args.sim_nice,
        video=args.video,
    )
    from humdex.validate import check_torch_device, refuse_same_file

    check_torch_device(cfg.device)
    policy_files = list(Path(cfg.policy).iterdir()) if Path(cfg.policy).is_dir() else []
    refuse_same_file(args.report, [args.config, *policy_files], "--report")
    refuse_same_file(args.video, [args.config, *policy_files], "--video")
    report = deploy(cfg)
    line = json.dumps(report)
    emit(report, deploy_lines(report), args.json)
    if args.report:
        Path(args.report).write_text(line + "\n")
    return 0
