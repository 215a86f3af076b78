"""The small interface every hand retargeter (optimizer, learned MLP) offers the teleop loop."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from humdex.errors import HumdexError


class HandRetargetError(HumdexError):
    """Fingertip targets a hand retargeter cannot use (wrong shape, NaN, infinite)."""


def check_fingertips(fingertips, batch: bool = False) -> np.ndarray:
    """Fingertips as a float array (5, 3) (or (T, 5, 3) with batch=True); one clear error if not."""
    try:
        arr = np.asarray(fingertips, dtype=float)
    except (TypeError, ValueError):
        raise HandRetargetError(
            f"fingertips must be numbers, got {type(fingertips).__name__}"
        ) from None
    want = "(T, 5, 3)" if batch else "(5, 3)"
    if arr.shape[-2:] != (5, 3) or arr.ndim != (3 if batch else 2):
        raise HandRetargetError(
            f"fingertips must have shape {want} (thumb first, metres), got {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise HandRetargetError("fingertips contain NaN or infinite values")
    return arr


class HandRetargeter(ABC):
    """Maps the five fingertips (wrist frame, metres, thumb first) to the 20 Wuji joint targets.

    `__call__` is the run-time entry: it validates the input, may keep state between frames
    (`reset` clears it) and always returns finite joint targets within `joint_limits`.
    """

    side: str
    joint_limits: tuple[np.ndarray, np.ndarray]

    @abstractmethod
    def retarget(self, fingertips: np.ndarray) -> np.ndarray:
        """Joint targets (20,) for validated fingertips (5, 3)."""

    def reset(self) -> None:
        """Forget any state kept between frames (start of a new sequence)."""

    def __call__(self, fingertips) -> np.ndarray:
        q = np.asarray(self.retarget(check_fingertips(fingertips)), dtype=float)
        if q.shape != (20,) or not np.isfinite(q).all():
            raise HandRetargetError(f"{type(self).__name__} produced no finite 20-joint solution")
        lower, upper = self.joint_limits
        return np.clip(q, lower, upper)
