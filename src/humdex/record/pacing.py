"""When the recorder ticks: on a 30 Hz slot grid phase-locked to the camera's frame arrivals.

Why not a free-running deadline schedule: the camera runs its own 30 Hz clock. Two free
clocks drift in phase, and whenever the recorder's deadline sits next to a frame's arrival,
jitter on either side makes one tick see the same newest frame twice and the next skip one (the
10-minute bench recorded 11 duplicated images in 18,000 that way, even with a phase slew). And
why not simply tick on every arrival: a camera slower than the rate would then set the
dataset's timebase, which LeRobot takes as frame_index / fps.

So ticks live on slots `d_k = d_0 + k * period` (slewed a little toward the camera after each
frame, so the grid follows its phase and a crystal's worth of rate difference):

- Slot k is triggered by the oldest frame not yet recorded that arrived by `d_k + late`, at its
  arrival (but not before `d_k - early`), and the bus is sampled at that instant: every camera
  frame is recorded exactly once, in order.
- No such frame by `d_k + late`: a *stall* tick (if the recorder itself woke more than `grace`
  past that deadline, as when the whole machine paused, the frame gets `grace` from the wake-up
  first: it was most likely held up by the same pause; 10-minute runs on a 2-core VM had 6-11
  such stalls and a skipped frame after each burst without this). The bus is still sampled, the image is the
  last one again, and it is counted as the camera's stall, not as a recorder duplicate. After
  two stalls in a row (the camera paused) the grid re-anchors on the next arrival.
- A recorder that fell behind (CPU starved, disk) catches up slot by slot from the camera's
  buffer, using the arrival stamps, so no frame is skipped while the buffer holds them; frames
  more than a slot older than their window (a camera faster than the rate) are skipped, and
  the sequence numbers count them.

`Tick.latency_s` is the recorder's own jitter: from the trigger (the frame's arrival or the
window's opening, or the stall deadline) to the moment the tick starts sampling. It is what the
<= 5 ms p99 target bounds; the spacing of record times also carries the camera's arrival
jitter, which is reported apart.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from humdex.bus.camera import CameraFrame, CameraSource


def _arrival(frame: CameraFrame) -> float:
    """A frame's arrival stamp (`_unrecorded` stamps frames that came without one)."""
    if frame.t_mono is None:
        raise RuntimeError(f"camera frame {frame.seq} has no arrival time")
    return frame.t_mono


@dataclass
class Tick:
    slot: float  #: monotonic seconds of the slot this tick fills
    t_trigger: float  #: monotonic seconds of the trigger (frame arrival or stall deadline)
    latency_s: float  #: trigger to tick start: the recorder's own jitter
    frame: CameraFrame | None  #: the frame to record (None only before any frame arrived)
    stalled: bool  #: no new frame in time: `frame` is the last one again


class CameraPacedClock:
    """Yields ticks on a slot grid phase-locked to a camera (see the module docstring)."""

    def __init__(
        self,
        camera: CameraSource,
        fps: float,
        early: float = 0.5,
        late: float = 0.75,
        gain: float = 0.1,
        max_slew: float = 0.03,
        grace: float = 0.25,
        clock: Callable[[], float] = time.monotonic,
    ):
        if not fps > 0:
            raise ValueError("fps must be positive")
        self.camera = camera
        self.period = 1.0 / fps
        self.early, self.late = early * self.period, late * self.period
        self.grace = grace * self.period
        self.gain, self.max_slew = gain, max_slew * self.period
        self.clock = clock
        self.last_seq: int | None = None
        self.slot: float | None = None  # the next slot to fill
        self.stalls_in_a_row = 0

    def wait(self) -> Tick:
        """Block until the next slot is decided and return its tick."""
        if self.slot is None:
            return self._first()
        deadline = self.slot + self.late
        granted = False
        while True:
            frame = self._unrecorded()
            if frame is not None and self.stalls_in_a_row >= 2:
                self.slot = max(_arrival(frame), self._next_slot())  # the camera is back: re-anchor
                deadline = self.slot + self.late
            if frame is not None and _arrival(frame) <= deadline:
                return self._camera_tick(frame)
            now = self.clock()
            if now >= deadline:
                if not granted and now - deadline > self.grace:
                    # We were not running at the deadline (the whole VM paused, or we were
                    # busy): the camera's frame is most likely delayed by the same pause, not
                    # missing. Give it `grace` from now before calling this slot a stall.
                    deadline, granted = now + self.grace, True
                    continue
                return self._stall_tick(deadline, now)
            self.camera.wait_after(self.last_seq, deadline - now)

    # ------------------------------------------------------------------ internals
    def _next_slot(self) -> float:
        if self.slot is None:
            raise RuntimeError("the clock has not seen its first frame")
        return self.slot

    def _unrecorded(self) -> CameraFrame | None:
        """The oldest frame newer than the last recorded one (with an arrival stamp), passing
        over frames more than a slot older than the current window while newer ones wait."""
        while True:
            frame = self.camera.next_after(self.last_seq)
            if frame is None or (self.last_seq is not None and frame.seq <= self.last_seq):
                return None
            if frame.t_mono is None:  # a source without arrival stamps: it arrives when seen
                frame.t_mono = self.clock()
            too_old = self.slot is not None and frame.t_mono < self.slot - self.early - self.period
            newest = self.camera.latest()
            if not too_old or newest is None or newest.seq <= frame.seq:
                return frame
            self.last_seq = frame.seq  # skipped: the recorder sees the gap in seq

    def _first(self) -> Tick:
        frame = self.camera.wait_after(None, self.period * (1 + self.late / self.period))
        now = self.clock()
        if frame is None:
            return Tick(now, now, 0.0, None, stalled=True)
        self.slot = frame.t_mono if frame.t_mono is not None else now
        return self._camera_tick(frame)

    def _camera_tick(self, frame: CameraFrame) -> Tick:
        slot, arrival = self._next_slot(), _arrival(frame)
        trigger = max(arrival, slot - self.early)
        now = self.clock()
        if now < trigger:
            time.sleep(trigger - now)
            now = self.clock()
        self.last_seq = frame.seq
        self.stalls_in_a_row = 0
        error = arrival - slot
        slew = max(-self.max_slew, min(self.max_slew, self.gain * error))
        self.slot = slot + self.period + slew
        return Tick(slot, trigger, max(0.0, now - trigger), frame, stalled=False)

    def _stall_tick(self, deadline: float, now: float) -> Tick:
        slot = self._next_slot()
        self.slot = slot + self.period
        self.stalls_in_a_row += 1
        latest = self.camera.latest()
        if latest is not None and self.last_seq is not None and latest.seq > self.last_seq:
            latest = self.camera.next_after(self.last_seq - 1)  # the last recorded one
        return Tick(slot, deadline, max(0.0, now - deadline), latest, stalled=True)
