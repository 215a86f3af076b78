"""Instrumentation of the teleop loop: per-tick timings, receive->publish latency, a one-line live
status and the JSON summary written at exit (`--stats FILE`).

Per tick it records when the tick started relative to its deadline (jitter), the time spent
reading sources, retargeting the body and the hands, and publishing, and for every freshly
retargeted frame the latency from its receive time to the end of the publish. Event ticks (woken
by a fresh frame between deadlines) are counted apart: they have phase times and latencies but no
deadline, so `ticks`, `rate_hz`, `jitter_ms` and `mode_ticks` describe the fixed-rate grid only.
Percentiles cover the latest `RECENT_SAMPLES` samples of each measurement (counts cover the run).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from itertools import islice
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


#: Samples kept per measurement: the latest 10 minutes at 100 Hz (~0.5 MB each).
RECENT_SAMPLES = 60_000


class RecentSamples:
    """The latest `capacity` float samples in constant memory (a ring), oldest first on read.

    Why not a list: a teleop session runs for hours, and its per-tick lists of Python floats
    (~1,300 a second at 100 Hz with event ticks) grew by ~150 MB an hour. Reads as a NumPy
    array (`np.asarray`), by index and by `latest(n)`.
    """

    def __init__(self, capacity: int = RECENT_SAMPLES) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self._buf = np.empty(capacity)
        self.total = 0  #: samples ever appended (len() is how many are kept)

    def append(self, value: float) -> None:
        self._buf[self.total % len(self._buf)] = value
        self.total += 1

    def __len__(self) -> int:
        return min(self.total, len(self._buf))

    def values(self) -> np.ndarray:
        """The kept samples, oldest first (a copy)."""
        cap = len(self._buf)
        if self.total <= cap:
            return self._buf[: self.total].copy()
        start = self.total % cap
        return np.concatenate((self._buf[start:], self._buf[:start]))

    def latest(self, n: int) -> np.ndarray:
        """The newest `n` samples (fewer when fewer are kept), oldest first."""
        n = min(n, len(self))
        if n <= 0:
            return np.empty(0)
        return self._buf[np.arange(self.total - n, self.total) % len(self._buf)]

    def __getitem__(self, index):
        return self.values()[index]

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        values = self.values()
        return values if dtype is None else values.astype(dtype)


class LoopStats:
    """Accumulates per-tick measurements (seconds), the latest `RECENT_SAMPLES` of each."""

    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = rate_hz
        self.jitter = RecentSamples()  #: tick start minus its deadline
        self.phase = {p: RecentSamples() for p in PHASES}
        self.tick_total = RecentSamples()
        self.latency_body = RecentSamples()
        #: receive time of the frame behind each latency_body sample (to line it up with events)
        self.latency_body_received = RecentSamples()
        self.latency_hands = RecentSamples()
        self.ticks = 0  #: grid ticks (one per period)
        self.event_ticks = 0  #: extra ticks woken by a fresh frame between grid ticks
        self.missed_ticks = 0
        #: (monotonic time, deadlines skipped, seconds late) per late wake-up: the running
        #: loop's scheduler records them (DeadlineScheduler.missed_events)
        self.missed_events: Sequence[tuple[float, int, float]] = ()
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
        lat = self.latency_body.latest(int(self.rate_hz))
        jit = self.jitter.latest(int(self.rate_hz))
        rate = self.ticks / max(self.elapsed(), 1e-9)
        return (
            f"mode {mode:7s} | {rate:6.1f} Hz | latency p50 "
            f"{(np.median(lat) * 1e3 if lat.size else float('nan')):5.2f} ms | jitter max "
            f"{(jit.max() * 1e3 if jit.size else float('nan')):5.2f} ms | missed {self.missed_ticks}"
            f" | faults {faults} | bus {'up' if bus_up else 'DOWN'}"
        )

    def summary(self) -> dict:
        elapsed = self.elapsed()
        return {
            "ticks": self.ticks,
            "seconds": round(elapsed, 3),
            "rate_hz": round(self.ticks / elapsed, 3) if elapsed > 0 else 0.0,
            "target_rate_hz": self.rate_hz,
            "missed_ticks": self.missed_ticks,
            # when (s after the start), how many deadlines, how late (ms): the first 100
            "missed_tick_events": [
                [round(t - self.started, 3), n, round(late * 1e3, 1)]
                for t, n, late in islice(self.missed_events, 100)
            ],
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
