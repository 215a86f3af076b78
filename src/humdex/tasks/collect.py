"""Scripted collection attempts and the paper's collection figures.

`collect(task, variant, seeds)` runs one scripted episode per seed through the whole teleop
stack (humdex.tasks.episode) and sums up what the HumDex paper reports for collection: attempts,
successes, collection success rate, total time, time per successful episode, and why the
failures failed. Times are simulated (operator) time; wall time is reported beside it. With
`record_out`, each attempt is recorded (humdex.tasks.recording) and kept only if it succeeded
(`keep_failures` keeps the failed ones too, flagged in their info).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path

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
        "subgoal_rates": {
            k: round(subgoals[k] / n, 4) for k in (results[0].outcome.subgoals if n else {})
        },
        "wall_s": round(wall_s, 2),
    }


def collect(
    task,
    variant: str,
    seeds: Iterable[int],
    hand_method: str = "auto",
    on_result: Callable[[EpisodeResult], None] | None = None,
    record_out: str | Path | None = None,
    image_size: tuple[int, int] = (160, 120),
    keep_failures: bool = False,
) -> tuple[list[EpisodeResult], dict]:
    """Run one scripted attempt per seed; returns the results and their collection figures
    (with `record_out`: also the kept and discarded episode counts)."""
    from humdex.bus.inprocess import InProcessBus
    from humdex.tasks.recording import EpisodeRecording

    task.check_variant(variant)
    scene = TaskScene(task, camera=record_out is not None)
    results = []
    kept = discarded = 0
    t0 = time.perf_counter()
    for seed in seeds:
        bus, recording, on_step = None, None, None
        if record_out is not None:
            bus = InProcessBus()
            recording = EpisodeRecording(
                scene, bus, record_out, f"{task.title}: {task.success_text}", *image_size
            )
            on_step = recording.on_step
        result = run_scripted_episode(
            scene, variant, int(seed), hand_method=hand_method, on_step=on_step, bus=bus
        )
        if recording is not None:
            name = recording.finish(result, keep=result.outcome.success or keep_failures)
            result.episode = name
            kept, discarded = kept + (name is not None), discarded + (name is None)
        results.append(result)
        if on_result is not None:
            on_result(result)
    figures = collection_figures(results, time.perf_counter() - t0)
    if record_out is not None:
        figures.update({"episodes_kept": kept, "episodes_discarded": discarded})
    return results, figures
