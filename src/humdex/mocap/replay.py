"""Replay of recorded motion as a live source, paced in real time on a monotonic schedule:

- `BvhReplay`: a BVH file (any profile `load_bvh_motion` reads) as HumanFrames at the file's
  frame times, optionally looping;
- `KeypointReplay`: hand keypoints from a .npy file, (T, N, 3) for one hand or (T, 2, N, 3) for
  left and right, at a given rate and format (MediaPipe-21 by default).

Frames carry the receive (replay) time as their timestamp, so downstream velocity estimates see
the real pacing.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from humdex.errors import ParseError
from humdex.frames import HAND_FORMATS, HandKeypoints, HumanFrame, HumanMotion
from humdex.mocap.base import MocapSource, PacedThread
from humdex.retarget.hand.keypoints import FORMAT_SIZES


class _Paced(MocapSource):
    """Delivers item `i` when its time `times[i]` (seconds from start) has come."""

    def __init__(self, times: np.ndarray, loop: bool, poll_hz: float = 500.0) -> None:
        super().__init__()
        self.times = np.asarray(times, dtype=float) - float(times[0])
        self.loop = loop
        self.poll_hz = poll_hz
        self.finished = False
        self._thread: PacedThread | None = None
        self._t0 = 0.0
        self._next = 0
        self._span = float(
            self.times[-1] + (np.median(np.diff(self.times)) if len(self.times) > 1 else 0.0)
        )

    def _item(self, i: int, now: float):  # pragma: no cover - abstract
        raise NotImplementedError

    def _tick(self, _k: int) -> bool:
        now = time.monotonic()
        elapsed = now - self._t0
        if self.loop and self._span > 0:
            laps, into = divmod(elapsed, self._span)
        else:
            laps, into = 0, elapsed
        i = int(np.searchsorted(self.times, into, side="right")) - 1
        index = int(laps) * len(self.times) + i
        if i >= 0 and index >= self._next:
            self._next = index + 1
            self._deliver(self._item(i, now), now)
        if not self.loop and i >= len(self.times) - 1:
            self.finished = True
            return False
        return True

    def _start(self) -> None:
        self._t0 = time.monotonic()
        self._next = 0
        self._thread = PacedThread(self.poll_hz, self._tick, f"{self.name}-replay")
        self._thread.start()

    def _stop(self) -> None:
        if self._thread is not None:
            self._thread.stop()


class BvhReplay(_Paced):
    kind = "body"
    name = "bvh"

    def __init__(
        self,
        path: str | Path | None = None,
        loop: bool = False,
        motion: HumanMotion | None = None,
        profile: str = "auto",
    ) -> None:
        if motion is None:
            from humdex.mocap.bvh import load_bvh_motion

            motion = load_bvh_motion(path, profile=profile)
        if len(motion) == 0:
            raise ParseError(f"{path}: no frames to replay")
        self.motion = motion
        super().__init__(motion.timestamps, loop)

    @property
    def rest(self) -> HumanFrame:
        """The calibration pose, chosen as the body retargeter chooses it for a whole motion
        (the file's zero-rotation pose when it is a usable T-pose, else a frame of the clip)."""
        from humdex.retarget.calibration import choose_calibration_frame

        return choose_calibration_frame(self.motion)[0]

    def _item(self, i: int, now: float) -> HumanFrame:
        m = self.motion
        return HumanFrame(now, m.positions[i].copy(), m.quaternions[i].copy(), m.present)


class KeypointReplay(_Paced):
    kind = "hands"
    name = "keypoints"

    def __init__(
        self,
        path: str | Path | None = None,
        rate_hz: float = 30.0,
        format: str = "mediapipe21",
        side: str = "right",
        loop: bool = True,
        points: np.ndarray | None = None,
    ) -> None:
        if format not in HAND_FORMATS:
            raise ParseError(f"unknown hand format {format!r}; one of {', '.join(HAND_FORMATS)}")
        if points is None:
            from humdex.npfiles import read_npy

            points = read_npy(path, "hand keypoints")
        if not isinstance(points, np.ndarray) or not np.issubdtype(points.dtype, np.number):
            raise ParseError(
                f"hand keypoints must be a numeric (T, N, 3) array, got {type(points).__name__}"
            )
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ParseError(f"keypoint replay rate must be a positive number of Hz, got {rate_hz}")
        points = np.asarray(points, dtype=float)
        shape = points.shape
        if points.ndim == 3:
            self.sides = (side,)
            points = points[:, None]
        elif points.ndim == 4 and points.shape[1] == 2:
            self.sides = ("left", "right")
        else:
            raise ParseError(
                f"hand keypoints must be (T, N, 3) or (T, 2, N, 3), got {points.shape}"
            )
        if points.shape[-1] != 3 or len(points) == 0:
            raise ParseError(f"hand keypoints must end in 3 coordinates, got {points.shape}")
        n = FORMAT_SIZES[format]
        if points.shape[-2] != n:  # caught here, once, not as a warning on every tick
            raise ParseError(
                f"{format} keypoints have {n} points per hand, the file has "
                f"{points.shape[-2]} (shape {shape}); check ?format="
            )
        from humdex.retarget.hand.keypoints import check_metres, fingertips_in_wrist

        for k, s in enumerate(self.sides):  # millimetres from a glove SDK: refused, not retargeted
            with np.errstate(invalid="ignore", divide="ignore"):
                check_metres(fingertips_in_wrist(points[:, k], format, s), f"{path or 'keypoints'}")
        self.points = points
        self.format = format
        super().__init__(np.arange(len(points)) / rate_hz, loop)

    def _item(self, i: int, now: float) -> dict[str, HandKeypoints]:
        return {
            s: HandKeypoints(now, s, self.format, self.points[i, k])
            for k, s in enumerate(self.sides)
        }
