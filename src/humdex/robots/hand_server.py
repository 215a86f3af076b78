"""Hand server for the real robot: drives one Wuji hand from the bus, like HumDex's Wuji server.

Each tick it reads the hand's target, stamp and mode from Redis, chooses what to send
(follow: the target while it is fresh; hold: the last target; default: the open pose), low-pass
filters it (no step reaches the motors), clips it to the hand's joint limits, sends it to the
device and writes the measured joints back as `state_wuji_hand_<side>`. A target older than
500 ms is not followed: the hand holds.

The device sits behind `HandDriver`. `WujihandpyDriver` talks to a real hand through the optional
`wujihandpy` package; it is UNTESTED HERE (no package, no device on this machine). The Redis side is
tested against a real redis-server with `LoopbackTestDriver`, a stand-in that is a test fixture,
not a hand model.
"""

from __future__ import annotations

import contextlib
import math
import time
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Callable

import numpy as np
from pydantic import Field

from humdex.bus.base import Bus, now_ms
from humdex.config import StrictModel
from humdex.errors import HumdexError

HAND_DOF = 20
STALE_AFTER_S = 0.5


class HandServerConfig(StrictModel):
    side: str = "right"
    redis: str = "redis://127.0.0.1:6379/0"
    robot_key: str = "unitree_g1_with_hands"
    # Bounds matter: a NaN or negative rate or cutoff would make the low-pass gain NaN or negative,
    # and that is what the hand would receive.
    rate_hz: float = Field(100.0, gt=0, le=1000, allow_inf_nan=False)
    cutoff_hz: float = Field(5.0, gt=0, allow_inf_nan=False)  # first-order low-pass on the targets
    stale_after_s: float = Field(STALE_AFTER_S, gt=0, allow_inf_nan=False)
    serial: str | None = None  # Wuji hand serial number; None: the only one connected
    driver: str = "wujihandpy"  # or "loopback-test" (a no-hardware stand-in for testing)


class HandDriver(ABC):
    """The device side: 20 joints in the contract's order (finger 1 = thumb .. 5, joints 1..4)."""

    @abstractmethod
    def read_positions(self) -> np.ndarray:
        """Measured joint positions, radians (20,)."""

    @abstractmethod
    def write_targets(self, q: np.ndarray) -> None:
        """Send joint position targets, radians (20,), already filtered and within limits."""

    def close(self) -> None:
        """Disable the motors / release the device."""


class WujihandpyDriver(HandDriver):
    """A real Wuji hand through `wujihandpy` (pip install 'humdex[wuji]').

    UNTESTED HERE: neither the package nor a hand exists on the development machine; the calls
    follow the SDK's documented bulk API (Hand(serial_number=...), write_joint_enabled,
    read_joint_actual_position / write_joint_target_position on (5, 4) arrays).
    """

    def __init__(self, serial: str | None = None):
        try:
            import wujihandpy
        except ImportError as exc:
            raise HumdexError(
                "the hand server drives a real Wuji hand and needs wujihandpy: pip install 'humdex[wuji]'"
            ) from exc
        try:
            self.hand = wujihandpy.Hand(serial_number=serial) if serial else wujihandpy.Hand()
            self.hand.write_joint_enabled(True)
        except Exception as exc:  # the SDK raises its own types for a missing/busy device
            raise HumdexError(
                f"no Wuji hand found{f' with serial {serial}' if serial else ''}: {exc}"
            ) from exc

    def read_positions(self) -> np.ndarray:
        return np.asarray(self.hand.read_joint_actual_position(), dtype=np.float64).reshape(
            HAND_DOF
        )

    def write_targets(self, q: np.ndarray) -> None:
        self.hand.write_joint_target_position(np.asarray(q, dtype=np.float64).reshape(5, 4))

    def close(self) -> None:
        # best effort on shutdown: the device may already be gone, whatever the SDK raises then
        with contextlib.suppress(Exception):
            self.hand.write_joint_enabled(False)


class LoopbackTestDriver(HandDriver):
    """TEST STAND-IN, not a hand: measured positions follow the targets with a first-order lag."""

    def __init__(self, start: np.ndarray | None = None, lag_s: float = 0.03, dt: float = 0.01):
        self.q = np.zeros(HAND_DOF) if start is None else np.array(start, dtype=np.float64)
        self.alpha = 1.0 - math.exp(-dt / lag_s)
        self.sent: list[np.ndarray] = []

    def read_positions(self) -> np.ndarray:
        return self.q.copy()

    def write_targets(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=np.float64)
        self.sent.append(q.copy())
        self.q += self.alpha * (q - self.q)


class HandServer:
    """One hand, one bus; `tick()` is one control period, `run()` paces ticks on a deadline schedule."""

    def __init__(
        self,
        bus: Bus,
        driver: HandDriver,
        side: str,
        rate_hz: float = 100.0,
        cutoff_hz: float = 5.0,
        stale_after_s: float = STALE_AFTER_S,
        clock_ms: Callable[[], int] = now_ms,
    ):
        from humdex.assets.wuji import wuji_joint_limits

        self.bus, self.driver, self.side = bus, driver, side
        self.dt = 1.0 / rate_hz
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * self.dt)
        self.stale_after_s = stale_after_s
        self.clock_ms = clock_ms
        self.lower, self.upper = wuji_joint_limits(side)
        self.default_pose = np.clip(np.zeros(HAND_DOF), self.lower, self.upper)
        self.filtered = np.clip(
            driver.read_positions(), self.lower, self.upper
        )  # start where the hand is
        self.goal = self.filtered.copy()
        self.mode = "follow"
        self.status: Counter[str] = Counter()

    def tick(self) -> np.ndarray:
        """Read → choose the goal → filter → clip → send → publish the measured state."""
        sample = self.bus.read_command([self.side])
        self.mode = sample.hand_mode.get(
            self.side, "follow"
        )  # no mode key: follow (HumDex's default)
        target = sample.hands.get(self.side)
        stamp = sample.hand_stamp_ms.get(self.side)
        if self.mode == "default":
            self.goal = self.default_pose
            self.status["default"] += 1
        elif (
            self.mode == "follow"
            and target is not None
            and stamp is not None
            and (self.clock_ms() - stamp) / 1000.0 <= self.stale_after_s
        ):
            self.goal = np.clip(target, self.lower, self.upper)
            self.status["follow"] += 1
        else:
            self.status["hold" if self.mode == "hold" else "stale"] += 1
        self.filtered = np.clip(
            self.filtered + self.alpha * (self.goal - self.filtered), self.lower, self.upper
        )
        self.driver.write_targets(self.filtered)
        measured = self.driver.read_positions()
        if np.all(np.isfinite(measured)) and measured.shape == (HAND_DOF,):
            self.bus.publish_hand_state(self.side, measured)
        return self.filtered

    def run(self, seconds: float | None = None) -> None:
        total = None if seconds is None else round(seconds / self.dt)
        schedule = time.perf_counter()
        k = 0
        while total is None or k < total:
            self.tick()
            k += 1
            schedule += self.dt
            delay = schedule - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -self.dt:
                schedule = time.perf_counter()
