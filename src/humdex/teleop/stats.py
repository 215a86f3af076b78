"""Instrumentation of the teleop loop: per-tick timings, receive->publish latency, a one-line live
status and the JSON summary written at exit (`--stats FILE`).

Per tick it records when the tick started relative to its deadline (jitter), the time spent
reading sources, retargeting the body and the hands, and publishing, and for every freshly
retargeted frame the latency from its receive time to the end of the publish. Event ticks (woken
by a fresh frame between deadlines) are counted apart: they have phase times and latencies but no
deadline, so `ticks`, `rate_hz`, `jitter_ms` and `mode_ticks` describe the fixed-rate grid only.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

PHASES = ("read", "body", "hands", "publish")


def percentiles(values, qs=(50, 90, 99)) -> dict[str, float]:
    """{"p50": ..., ...} in the values' unit, or {} when there are none."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 0:
        return {}
    return {f"p{q}": float(np.percentile(arr, q)) for q in qs}


def _ms(d: dict[str, float]) -> dict[str, float]:
    return {k: round(v * 1e3, 4) for k, v in d.items()}


class LoopStats:
    """Accumulates per-tick measurements (seconds) in growable arrays."""

    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = rate_hz
        self.jitter: list[float] = []  #: tick start minus its deadline
        self.phase: dict[str, list[float]] = {p: [] for p in PHASES}
        self.tick_total: list[float] = []
        self.latency_body: list[float] = []
        self.latency_hands: list[float] = []
        self.ticks = 0  #: grid ticks (one per period)
        self.event_ticks = 0  #: extra ticks woken by a fresh frame between grid ticks
        self.missed_ticks = 0
        #: (monotonic time, deadlines skipped, seconds late) per late wake-up (the scheduler's)
        self.missed_events: list[tuple[float, int, float]] = []
        self.fresh_body = 0
        self.fresh_hands = 0
        self.published = 0
        self.started = time.monotonic()
        self.ended: float | None = None
        self.mode_ticks: dict[str, int] = {}

    def record_tick(self, jitter: float | None, phases: dict[str, float], mode: str) -> None:
        """One tick's timings; `jitter` None marks an event tick (off the grid: counted apart,
        its phase times and latency kept, no start jitter)."""
        if jitter is None:
            self.event_ticks += 1
        else:
            self.ticks += 1
            self.jitter.append(jitter)
            self.mode_ticks[mode] = self.mode_ticks.get(mode, 0) + 1
        total = 0.0
        for p in PHASES:
            v = phases.get(p, 0.0)
            self.phase[p].append(v)
            total += v
        self.tick_total.append(total)

    def elapsed(self) -> float:
        return (self.ended or time.monotonic()) - self.started

    def status_line(self, mode: str, faults: int, bus_up: bool) -> str:
        """One line for the terminal: mode, achieved rate, latency, jitter, faults."""
        recent = slice(-int(self.rate_hz), None)
        lat = self.latency_body[recent]
        jit = self.jitter[recent]
        rate = self.ticks / max(self.elapsed(), 1e-9)
        return (f"mode {mode:7s} | {rate:6.1f} Hz | latency p50 "
                f"{(np.median(lat) * 1e3 if lat else float('nan')):5.2f} ms | jitter max "
                f"{(max(jit) * 1e3 if jit else float('nan')):5.2f} ms | missed {self.missed_ticks}"
                f" | faults {faults} | bus {'up' if bus_up else 'DOWN'}")

    def summary(self) -> dict:
        elapsed = self.elapsed()
        return {
            "ticks": self.ticks,
            "seconds": round(elapsed, 3),
            "rate_hz": round(self.ticks / elapsed, 3) if elapsed > 0 else 0.0,
            "target_rate_hz": self.rate_hz,
            "missed_ticks": self.missed_ticks,
            # when (s after the start), how many deadlines, how late (ms): the first 100
            "missed_tick_events": [[round(t - self.started, 3), n, round(late * 1e3, 1)]
                                   for t, n, late in self.missed_events[:100]],
            "event_ticks": self.event_ticks,
            "fresh_body_frames": self.fresh_body,
            "fresh_hand_frames": self.fresh_hands,
            "published": self.published,
            "jitter_ms": _ms(percentiles(np.abs(self.jitter))),
            "latency_ms": _ms(percentiles(self.latency_body)),
            "hand_latency_ms": _ms(percentiles(self.latency_hands)),
            "phase_ms": {p: _ms(percentiles(v, (50, 99))) for p, v in self.phase.items()},
            "tick_ms": _ms(percentiles(self.tick_total, (50, 99))),
            "mode_ticks": dict(self.mode_ticks),
        }


def write_json(path: str | Path, data: dict) -> None:
    Path(path).write_text(json.dumps(data, indent=2, default=float) + "\n")
