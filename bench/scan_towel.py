"""Benchmark of Scan&Pack and HangTowel, printing ONE JSON line.

- the scripted operator's collection success rate through the whole stack over `--attempts`
  seeded attempts per task (variant seen), with failure reasons and sub-goal rates;
- the towel's cost: headless simulation speed (simulated s per wall s, idle robot) of the
  HangTowel scene and of the same rod-and-hanger scene without the towel (Hanger
  Stabilization's), and the wall seconds the towel adds per simulated second.

Usage: python bench/scan_towel.py [--attempts N] [--quick]   (needs ../shared/assets or a fetched policy)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tasks import sim_speed


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--attempts", type=int, default=30)
    ap.add_argument("--quick", action="store_true", help="2 attempts per task")
    ap.add_argument("--speed-only", action="store_true", help="only the simulation speeds")
    args = ap.parse_args()
    from humdex.tasks import get_task
    from humdex.tasks.collect import collect

    attempts = 2 if args.quick else args.attempts
    out: dict = {
        "bench": "scan_towel",
        "attempts": attempts,
        "note": "2-core machine shared with other work: timings are noisy",
    }
    with_towel = sim_speed(get_task("hang_towel"), 5.0, None)
    without = sim_speed(get_task("hanger_stabilization"), 5.0, None)
    out["hang_towel_headless_x"] = with_towel
    out["same_scene_without_towel_x"] = without
    out["towel_wall_s_per_sim_s"] = round(1.0 / with_towel - 1.0 / without, 3)
    if not args.speed_only:
        for name in ("scan_pack", "hang_towel"):
            results, fig = collect(get_task(name), "seen", range(attempts))
            fig["stack_real_time_factor"] = round(
                sum(r.outcome.time_s for r in results) / fig["wall_s"], 2
            )
            out[name] = fig
            print(f"{name}: {fig['successes']}/{fig['attempts']}", file=sys.stderr, flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
