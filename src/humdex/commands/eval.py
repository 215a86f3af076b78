"""`humdex eval`: a policy in a task scene for N seeded trials: success rate (95% Wilson
interval), per-trial outcomes, sub-goal rates, and MP4s of the first trials."""

from __future__ import annotations

import argparse

COMMAND = ("eval",)
HELP = (
    "evaluate a policy (ACT checkpoint, idle, or replay:EPISODE) on a task variant over seeded "
    "trials by the task's success predicate"
)


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import nonnegative_int, output_dir, positive_float, positive_int

    parser.add_argument(
        "--policy",
        required=True,
        help="ACT checkpoint folder (e.g. runs/NAME/best), `idle` (the idle command: scores 0), "
        "or replay:EPISODE_DIR (a recorded episode's actions, open loop)",
    )
    parser.add_argument("--task", required=True, help="task name (see `humdex task list`)")
    parser.add_argument("--variant", default="seen", help="task variant (default seen)")
    parser.add_argument("--trials", type=positive_int, default=10, help="trials (default 10)")
    parser.add_argument(
        "--seed",
        type=nonnegative_int,
        default=0,
        help="seed of the first trial; trial k uses seed + k",
    )
    parser.add_argument(
        "--out",
        type=output_dir,
        required=True,
        help="folder for summary.json, trials.jsonl and the trial videos",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        help="worker processes, each with its own simulator (results do not depend on it)",
    )
    parser.add_argument(
        "--video-trials",
        type=nonnegative_int,
        default=2,
        help="write an MP4 (head camera | third-person camera) of the first M trials (default 2)",
    )
    parser.add_argument(
        "--execution",
        choices=["ensemble", "chunk"],
        default="ensemble",
        help="combine chunks by temporal ensembling (default) or play them open loop",
    )
    parser.add_argument(
        "--time-limit",
        type=positive_float,
        help="episode time limit in seconds (default: the task's own)",
    )


def run(args: argparse.Namespace) -> int:
    import json
    import os
    import sys
    from pathlib import Path

    os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported
    from humdex.assets.twist2 import twist2_policy_available
    from humdex.errors import ConfigError
    from humdex.tasks import get_task
    from humdex.tasks.episode import KINEMATIC_REFUSAL
    from humdex.tasks.evaluate import EvalSettings, evaluate, load_policy, write_results

    task = get_task(args.task)
    task.check_variant(args.variant)
    policy = load_policy(args.policy)  # bad checkpoints fail here, before any simulator starts
    if hasattr(policy, "close"):
        policy.close()
    if not twist2_policy_available():
        raise ConfigError(KINEMATIC_REFUSAL)
    out = Path(args.out)
    settings = EvalSettings(
        task.name, args.variant, args.policy, args.execution, args.time_limit, video_dir=str(out)
    )

    def report(t: dict) -> None:
        print(
            f"humdex eval: seed {t['seed']}: {'success' if t['success'] else t['failure']} "
            f"at {t['time_s']:.1f} s {t['subgoals']}",
            file=sys.stderr,
            flush=True,
        )

    out.mkdir(parents=True, exist_ok=True)
    result, trials = evaluate(
        settings,
        list(range(args.seed, args.seed + args.trials)),
        args.workers,
        args.video_trials,
        on_trial=report,
    )
    write_results(out, result, trials)
    print(json.dumps({k: v for k, v in result.items() if k != "outcomes"}))
    return 0
