"""Fixed-rate ticks on a monotonic deadline grid (`t0 + k * period`, never `sleep(1/fps)`)."""

from __future__ import annotations

from humdex.teleop.loop import DeadlineScheduler

__all__ = ["DeadlineScheduler"]
