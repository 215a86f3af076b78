"""Fixed-rate ticks on a monotonic deadline grid (`t0 + k * period`, never `sleep(1/fps)`, which
drifts): a tick that starts more than a period late skips the missed deadlines (counted)
instead of bursting to catch up."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

__all__ = ["DeadlineScheduler"]


class DeadlineScheduler:
    """Waits for deadlines `t0 + k * period` on a monotonic clock."""

    def __init__(
        self,
        rate_hz: float,
        spin_s: float = 0.0007,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError("rate must be positive")
        self.period = 1.0 / rate_hz
        self.spin_s = spin_s
        self.clock = clock
        self.sleep = sleep
        self.t0 = 0.0  #: the grid's origin, set by start()
        self.k = 0
        self.missed = 0
        #: (clock time it was noticed, deadlines skipped, seconds late) of each late wake-up,
        #: the latest 1000: when they happened says whether the machine stalled (bench/teleop.py)
        self.missed_events: deque[tuple[float, int, float]] = deque(maxlen=1000)

    def start(self, t0: float | None = None) -> float:
        self.t0 = self.clock() if t0 is None else t0
        self.k = 0
        return self.t0

    @property
    def deadline(self) -> float:
        return self.t0 + self.k * self.period

    def slew(self, shift: float) -> None:
        """Move all future deadlines by `shift` seconds (kept small per tick by the caller)."""
        self.t0 += shift

    def advance(self) -> float:
        """Move to the next deadline (skipping, and counting, whole periods already missed)."""
        self.k += 1
        now = self.clock()
        late = now - self.deadline
        if late > self.period:  # whole periods missed: skip them, never burst
            skip = int(late / self.period) + 1
            self.k += skip
            self.missed += skip
            self.missed_events.append((now, skip, late))
        return self.deadline

    def spin_until(self, deadline: float) -> float:
        """Sleep until `spin_s` before `deadline`, then spin (releasing the GIL so sources can
        deliver) until it; returns the start jitter (how late we are)."""
        remaining = deadline - self.clock()
        if remaining > self.spin_s:
            self.sleep(remaining - self.spin_s)
        while True:
            now = self.clock()
            if now >= deadline:
                return now - deadline
            self.sleep(0)

    def wait_next(self) -> tuple[float, float]:
        """Advance to the next deadline, wait for it; returns (deadline, start jitter)."""
        deadline = self.advance()
        return deadline, self.spin_until(deadline)
