"""`humdex task list`: the simulated tasks, their variants and success criteria (and pictures)."""

from __future__ import annotations

import argparse

COMMAND = ("task", "list")
HELP = "list the simulated tasks, their variants and success criteria; --render DIR writes pictures"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import nonnegative_int, output_dir

    parser.add_argument(
        "--render",
        metavar="DIR",
        type=output_dir,
        help="write one PNG per task and variant (head camera | third-person camera)",
    )
    parser.add_argument("--task", help="only this task")
    parser.add_argument(
        "--seed", type=nonnegative_int, default=0, help="scene seed of the pictures (default 0)"
    )


def run(args: argparse.Namespace) -> int:
    import os

    if args.render:
        os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported
    from humdex.tasks import get_task, task_names

    names = [get_task(args.task).name] if args.task else list(task_names())
    for name in names:
        task = get_task(name)
        print(
            f"{task.name} ({task.title}): success when {task.success_text}; "
            f"limit {task.time_limit_s:g} s; sub-goals {', '.join(task.subgoal_names)}"
        )
        for variant, what in task.variants.items():
            print(f"  {variant:18s} {what}")
    if args.render:
        from humdex.tasks.render import render_variants

        for name in names:
            for path in render_variants(get_task(name), args.render, seed=args.seed):
                print(path)
    return 0
