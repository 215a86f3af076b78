"""Benchmark of the simulated tasks, printing ONE JSON line.

- per task (and for PickBread per variant): the scripted operator's collection success rate
  through the whole stack (operator -> body IK and hand retargeting -> teleop loop and safety ->
  bus -> TWIST2 and hand PD -> physics) over `--attempts` seeded attempts, with failure reasons
  and sub-goal rates; the seeds start at SEED0, away from the small seeds the operator's script
  was developed on;
- simulation speed with the task scene, hands and physics: the robot stepping from the idle
  command headless (real-time factor), and the same rendering the head camera at 30 Hz
  (320x240, offscreen); also the whole scripted stack's real-time factor from the collection.

Usage: python bench/tasks.py [--attempts N] [--quick] [--tasks a,b]   (needs the TWIST2 policy:
../shared/assets or `humdex assets fetch twist2`). A task without a scripted operator yet is
reported as such, not run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
SHARED = Path(__file__).resolve().parents[2] / "shared"
if "HUMDEX_ASSET_DIR" not in os.environ and (SHARED / "assets").is_dir():
    os.environ["HUMDEX_ASSET_DIR"] = str(SHARED / "assets")


SEED0 = 1000


def sim_speed(task, seconds: float, camera_hz: float | None) -> float:
    """Robot seconds per wall second, stepping the idle command (and rendering the head camera)."""
    from humdex.tasks.episode import TaskScene
    from humdex.tasks.render import SceneCameras

    scene = TaskScene(task, camera=camera_hz is not None)
    scene.reset(next(iter(task.variants)), 0)
    cams = SceneCameras(scene.model) if camera_hz else None
    every = round(1.0 / (camera_hz * scene.robot.control_dt)) if camera_hz else 0
    steps = int(seconds / scene.robot.control_dt)
    t0 = time.perf_counter()
    for k in range(steps):
        scene.robot.step()
        if cams is not None and k % max(every, 1) == 0:
            cams.head_image(scene.data)
    wall = time.perf_counter() - t0
    if cams is not None:
        cams.close()
    return round(steps * scene.robot.control_dt / wall, 2)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--attempts", type=int, default=30)
    ap.add_argument("--quick", action="store_true", help="3 attempts, seen variant only")
    ap.add_argument(
        "--variant-attempts",
        type=int,
        help="attempts of the other PickBread variants (default --attempts)",
    )
    ap.add_argument(
        "--tasks",
        default="pick_bread,place_basket,open_door",
        help="comma-separated task names (default: the three tasks of part I)",
    )
    args = ap.parse_args()
    import os

    from humdex.errors import HumdexError
    from humdex.tasks import get_task
    from humdex.tasks.collect import collect

    attempts = 3 if args.quick else args.attempts
    out: dict = {
        "bench": "tasks",
        "attempts": attempts,
        "cores": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }
    for name in args.tasks.split(","):
        task = get_task(name)
        variants = (
            ["seen"]
            if (args.quick or name != "pick_bread")
            else ["seen", "position", "object", "background"]
        )
        row = {}
        for variant in variants:
            n = (
                attempts
                if variant == "seen" or args.variant_attempts is None
                else args.variant_attempts
            )
            try:
                results, fig = collect(task, variant, range(SEED0, SEED0 + n))
            except HumdexError as exc:  # a task whose scripted operator is not written yet
                row[variant] = {"not_run": str(exc)}
                break
            sim_s = sum(r.outcome.time_s for r in results)
            fig["stack_real_time_factor"] = round(sim_s / fig["wall_s"], 2)
            row[variant] = fig
            print(
                f"{name}/{variant}: {fig['successes']}/{fig['attempts']}",
                file=sys.stderr,
                flush=True,
            )
        row["sim_speed_headless_x"] = sim_speed(task, 5.0, None)
        row["sim_speed_head_camera_30hz_x"] = sim_speed(task, 5.0, 30.0)
        out[name] = row
    print(json.dumps(out))


if __name__ == "__main__":
    main()
