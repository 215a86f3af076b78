"""`humdex collect`: the task's scripted operator through the whole teleop stack, attempt after
attempt, with the paper's collection figures (attempts, successes, rate, time, failure reasons)."""

from __future__ import annotations

import argparse

COMMAND = ("collect",)
HELP = (
    "run a task's scripted operator through the teleop stack for N seeded attempts, record the "
    "successful ones (30 Hz robot-data episodes) and report the collection figures"
)


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import nonnegative_int, output_dir, positive_int

    parser.add_argument("--task", required=True, help="task name (see `humdex task list`)")
    parser.add_argument("--variant", default="seen", help="task variant (default seen)")
    parser.add_argument("--episodes", type=positive_int, default=10, help="attempts (default 10)")
    parser.add_argument(
        "--seed",
        type=nonnegative_int,
        default=0,
        help="seed of the first attempt; attempt k uses seed + k",
    )
    parser.add_argument(
        "--out",
        type=output_dir,
        help="folder for the recorded episodes (episode_NNNN), attempts.jsonl "
        "and figures.json; without it nothing is recorded",
    )
    parser.add_argument(
        "--camera",
        default="160x120",
        help="head-camera image size of the recorded episodes, "
        "WIDTHxHEIGHT (default 160x120; recorded at 30 Hz of simulated time)",
    )
    parser.add_argument(
        "--keep-failures",
        action="store_true",
        help="keep failed attempts' episodes too (their info says success: false)",
    )


def run(args: argparse.Namespace) -> int:
    import json
    import os
    import sys
    from pathlib import Path

    if args.out:
        os.environ.setdefault("MUJOCO_GL", "egl")  # the head camera renders; before mujoco loads

    from humdex.robots.sim_camera import CameraSpec
    from humdex.tasks import get_task
    from humdex.tasks.collect import collect

    task = get_task(args.task)
    task.check_variant(args.variant)
    camera = CameraSpec.parse(args.camera)
    out = Path(args.out) if args.out else None
    lines = []

    def report(result) -> None:
        line = json.dumps(result.as_dict())
        lines.append(line)
        o = result.outcome
        print(
            f"humdex collect: seed {result.seed}: {'success' if o.success else o.failure} "
            f"at {o.time_s:.1f} s {o.subgoals}",
            file=sys.stderr,
            flush=True,
        )
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / "attempts.jsonl").write_text("\n".join(lines) + "\n")

    _, figures = collect(
        task,
        args.variant,
        range(args.seed, args.seed + args.episodes),
        on_result=report,
        record_out=out,
        image_size=(camera.width, camera.height),
        keep_failures=args.keep_failures,
    )
    figures = {"task": task.name, "variant": args.variant, **figures}
    if out is not None:
        (out / "figures.json").write_text(json.dumps(figures, indent=1) + "\n")
    print(json.dumps(figures))
    return 0
