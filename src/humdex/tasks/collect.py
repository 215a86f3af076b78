"""Scripted collection attempts and the paper's collection figures.

`collect(task, variant, seeds)` runs one scripted episode per seed through the whole teleop
stack (humdex.tasks.episode) and sums up what the HumDex paper reports for collection: attempts,
successes, collection success rate, total time, time per successful episode, and why the
failures failed. Times are simulated (operator) time; wall time is reported beside it.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterable

from humdex.tasks.episode import EpisodeResult, TaskScene, run_scripted_episode


def collection_figures(results: list[EpisodeResult], wall_s: float) -> dict:
    """The collection figures of a list of episode results."""
    n = len(results)
    ok = [r for r in results if r.outcome.success]
    total = sum(r.outcome.time_s for r in results)
    subgoals = Counter(k for r in results for k, v in r.outcome.subgoals.items() if v)
    return {
        "attempts": n,
        "successes": len(ok),
        "success_rate": round(len(ok) / n, 4) if n else None,
        "total_time_s": round(total, 2),
        "time_per_success_s": round(total / len(ok), 2) if ok else None,
        "failures": dict(Counter(r.outcome.failure for r in results if not r.outcome.success)),
        "subgoal_rates": {k: round(subgoals[k] / n, 4) for k in (results[0].outcome.subgoals if n else {})},
        "wall_s": round(wall_s, 2),
    }


def collect(task, variant: str, seeds: Iterable[int], hand_method: str = "auto",
            on_result: Callable[[EpisodeResult], None] | None = None) -> tuple[list[EpisodeResult], dict]:
    """Run one scripted attempt per seed; returns the results and their collection figures."""
    task.check_variant(variant)
    scene = TaskScene(task, camera=False)
    results = []
    t0 = time.perf_counter()
    for seed in seeds:
        result = run_scripted_episode(scene, variant, int(seed), hand_method=hand_method)
        results.append(result)
        if on_result is not None:
            on_result(result)
    return results, collection_figures(results, time.perf_counter() - t0)
