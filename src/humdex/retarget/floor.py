"""The floor under a drifting capture: causal floor tracking from the standing foot.

A capture's root can drift vertically over its own floor (video and IMU suits estimate the
height; one of the test clips rises 13 cm in 0.4 s and stays there). A fixed floor, a low
percentile of the whole clip, then leaves the robot's feet floating or sunk. A window
percentile cannot tell that from a jump on a clip shorter than its window, so the tracker uses
what a drifting capture still shows: a lower foot that holds its height for `still_time`
(range within `still_range`) stands on the floor, wherever the floor is now. The floor offset
then moves to that height with time constant `time_constant` (no step in the robot's root
height) and holds while the foot is off the floor. A real jump stays a jump: a foot in
ballistic flight never holds its height for 0.15 s (around the apex it moves g·t²/8 ≈ 2.8 cm
over 0.15 s). Causal, one frame at a time: the same tracker serves a whole clip offline and a live
stream.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from humdex.retarget.body_config import FloorTracking


class FloorTracker:
    """Offset of the floor from its calibrated height, updated with each frame's lower-foot
    clearance (human metres above the calibrated floor)."""

    def __init__(self, config: FloorTracking):
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Back to the calibrated floor, with no history."""
        self.offset = 0.0
        self._times: deque[float] = deque()
        self._heights: deque[float] = deque()

    def update(self, timestamp: float, clearance: float) -> float:
        """The floor offset after this frame; a non-finite clearance leaves it unchanged."""
        cfg = self.config
        if not (cfg.enabled and math.isfinite(clearance) and math.isfinite(timestamp)):
            return self.offset
        times, heights = self._times, self._heights
        last = times[-1] if times else None
        if last is not None and timestamp <= last:  # a repeated or rewound clock: start over
            times.clear()
            heights.clear()
            last = None
        times.append(timestamp)
        heights.append(clearance)
        while timestamp - times[0] > cfg.still_time:
            times.popleft()
            heights.popleft()
        # still: the window holds two samples or more and spans still_time (within a frame: after
        # a gap longer than still_time nothing is known of the foot in between), and the foot
        # held its height
        if last is None or len(times) < 2:
            return self.offset
        span_ok = timestamp - times[0] >= cfg.still_time - (timestamp - last)
        if (
            span_ok and max(heights) - min(heights) <= cfg.still_range
        ):  # standing: the floor is here
            self.offset += (clearance - self.offset) * (
                1.0 - math.exp(-(timestamp - last) / cfg.time_constant)
            )
        return self.offset

    def track(self, timestamps: np.ndarray, clearance: np.ndarray) -> np.ndarray:
        """Offsets (T,) after each of T frames, continuing from the current state."""
        return np.array(
            [self.update(float(t), float(c)) for t, c in zip(timestamps, clearance, strict=True)]
        )
