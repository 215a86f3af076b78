"""When the recorder ticks: on each camera frame's arrival, with a deadline fallback.

Why not a free-running 30 Hz deadline schedule: the camera runs its own 30 Hz clock. Two free
clocks drift in phase, and whenever the recorder's deadline sits next to a frame's arrival,
jitter on either side makes one tick see the same newest frame twice and the next skip one (the
10-minute bench recorded 11 duplicated images in 18,000 that way, even with a phase slew). So
the camera drives the tick: each frame newer than the last recorded one triggers a tick at its
arrival, and the bus is sampled at that instant. Every camera frame is recorded exactly once.

- A frame that arrives less than `min_gap` periods after the previous tick waits until then
  (a camera faster than the rate is decimated; a backlog after a stall drains at up to
  1/min_gap times the rate, oldest frame first, so none is skipped).
- When no new frame came within `1 + grace` periods of the previous camera tick, the clock
  ticks anyway (a *stall* tick): the bus is still sampled, the image is the last one again, and
  the episode counts it as the camera's stall, not as a recorder duplicate. While the camera
  stays silent, stall ticks keep the plain period, on a grid that skips whole missed periods.

`Tick.latency_s` is the recorder's own jitter: from the trigger (the frame's arrival, or the
stall deadline) to the moment the tick starts sampling. It is what the <= 5 ms p99 target
bounds; the spacing of record times also carries the camera's arrival jitter, reported apart.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

from humdex.bus.camera import CameraFrame, CameraSource


@dataclass
class Tick:
    t_trigger: float  #: monotonic seconds of the trigger (frame arrival or stall deadline)
    latency_s: float  #: trigger to tick start: the recorder's own jitter
    frame: CameraFrame | None  #: the frame to record (None only before any frame arrived)
    stalled: bool  #: no new frame in time: `frame` is the last one again
    missed: int = 0  #: whole periods with no tick at all (the recorder itself was stalled)


class CameraPacedClock:
    """Yields ticks paced by a camera's frame arrivals (see the module docstring)."""

    def __init__(self, camera: CameraSource, fps: float, min_gap: float = 0.5,
                 grace: float = 0.75, clock: Callable[[], float] = time.monotonic):
        if not fps > 0:
            raise ValueError("fps must be positive")
        self.camera = camera
        self.period = 1.0 / fps
        self.min_gap = min_gap
        self.grace = grace
        self.clock = clock
        self.last_seq: int | None = None
        self._t_last: float | None = None
        self._last_stalled = False

    def wait(self) -> Tick:
        """Block until the next tick is due and return it."""
        now = self.clock()
        if self._t_last is None:
            earliest, fallback = now, now + self.period * (1 + self.grace)
        else:
            earliest = self._t_last + self.min_gap * self.period
            fallback = self._t_last + self.period * (1 + (0 if self._last_stalled else self.grace))
        if now < earliest:
            time.sleep(earliest - now)
        frame = self.camera.wait_after(self.last_seq, fallback - self.clock())
        now = self.clock()
        if frame is not None and (self.last_seq is None or frame.seq > self.last_seq):
            arrival = frame.t_mono if frame.t_mono is not None else now
            trigger = max(arrival, earliest)
            self._last_stalled = False
            self.last_seq = frame.seq
            return self._tick(trigger, now, frame, stalled=False)
        missed = 0
        if now - fallback >= self.period:  # whole periods slept through: skip, never burst
            missed = int((now - fallback) / self.period)
            fallback += missed * self.period
        self._last_stalled = True
        latest = self.camera.latest()
        if latest is not None and self.last_seq is None:
            self.last_seq = latest.seq
        return self._tick(fallback, now, latest, stalled=True, missed=missed)

    def _tick(self, trigger: float, now: float, frame, stalled: bool, missed: int = 0) -> Tick:
        self._t_last = trigger
        return Tick(trigger, max(0.0, now - trigger), frame, stalled, missed)
