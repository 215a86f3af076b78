"""The HumDex paper's hand-retargeting experiment (its table B2) in simulation.

The grid: the three trial tasks (humdex.tasks.retarget_trials) x the hand input (glove, vision:
humdex.mocap.hand_input_models) x the hand retargeter ("mlp_pinch": the learned MLP with its pinch
closure, the default; "mlp": the bare network; "optimizer"), `trials` seeded episodes per cell.
Seed k of a cell is the same scene, the same operator and the same input-noise draws in every
cell, so the retargeters are compared on the same input. The table puts the paper's real-robot
counts beside the simulated ones (the paper has no bare-MLP column).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from humdex.tasks.episode import EpisodeResult

SUBTASKS = ("scanner_triggering", "hanger_stabilization", "doll_grasping")
INPUTS = ("glove", "vision")
METHODS = ("mlp_pinch", "mlp", "optimizer")
#: The HumDex paper's table B2 (real robot, successes of 30): (input, retargeter) -> per sub-task.
PAPER_B2 = {
    ("glove", "learned"): (20, 20, 29),
    ("glove", "optimizer"): (14, 21, 23),
    ("vision", "learned"): (13, 15, 17),
    ("vision", "optimizer"): (12, 18, 15),
}
PAPER_TRIALS = 30
_PAPER_METHOD = {"mlp_pinch": "learned", "optimizer": "optimizer"}


def run_grid(
    trials: int,
    seed: int = 0,
    subtasks=SUBTASKS,
    inputs=INPUTS,
    methods=METHODS,
    on_result: Callable[[dict], None] | None = None,
) -> dict:
    """Run every cell; returns {"cells": [...], "wall_s": ...}."""
    from humdex.mocap.hand_input_models import input_model
    from humdex.tasks import get_task

    cells = []
    t0 = time.perf_counter()
    for name in subtasks:
        task = get_task(name)
        from humdex.tasks.episode import TaskScene, run_scripted_episode  # MuJoCo: not at CLI start

        scene = TaskScene(task, camera=False)
        for kind in inputs:
            task.hand_input = input_model(kind)
            for method in methods:
                results: list[EpisodeResult] = []
                for k in range(trials):
                    r = run_scripted_episode(scene, "seen", seed + k, hand_method=method)
                    results.append(r)
                    if on_result is not None:
                        on_result({"subtask": name, "input": kind, "method": method, **r.as_dict()})
                cells.append(
                    {
                        "subtask": name,
                        "input": kind,
                        "method": method,
                        "trials": trials,
                        "successes": sum(r.outcome.success for r in results),
                        "failures": [r.outcome.failure for r in results if not r.outcome.success],
                    }
                )
    return {"cells": cells, "wall_s": round(time.perf_counter() - t0, 1)}


def table(grid: dict) -> str:
    """The markdown table: one simulated row and the paper's row per sub-task."""
    cells = {(c["subtask"], c["input"], c["method"]): c for c in grid["cells"]}
    inputs = sorted({c["input"] for c in grid["cells"]}, key=INPUTS.index)
    methods = sorted({c["method"] for c in grid["cells"]}, key=METHODS.index)
    cols = [(i, m) for i in inputs for m in methods]
    head = "| sub-task | source | " + " | ".join(f"{i.capitalize()}+{m}" for i, m in cols) + " |"
    lines = [head, "|" + "---|" * (len(cols) + 2)]
    for name in (s for s in SUBTASKS if any(k[0] == s for k in cells)):
        n = SUBTASKS.index(name)
        sim = [
            f"{cells[(name, i, m)]['successes']} / {cells[(name, i, m)]['trials']}"
            if (name, i, m) in cells
            else ""
            for i, m in cols
        ]
        paper = [
            f"{PAPER_B2[(i, _PAPER_METHOD[m])][n]} / {PAPER_TRIALS}" if m in _PAPER_METHOD else "-"
            for i, m in cols
        ]
        lines.append(f"| {name} | simulation | " + " | ".join(sim) + " |")
        lines.append(f"| {name} | paper (real robot) | " + " | ".join(paper) + " |")
    return "\n".join(lines)
