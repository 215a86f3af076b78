"""Safety rules between a command producer (teleop, a policy, a task) and the robot, one class
per rule, each logging what it does with a time.

- `FreshnessWatchdog`: no new body frame for 100 ms -> hold; for 500 ms -> ramp to idle.
- `FrameFilter`: a frame with a NaN/inf anywhere is dropped (never retargeted).
- `CommandGuard`: every outgoing joint target is clamped to the joint limits and moves at most
  `velocity_limit * dt` per tick; a non-finite command is never sent (the last one is kept).
- e-stop: a key sends the default pose immediately (see state_machine, `default` has no ramp).
- `BusGuard`: a failing bus (Redis down) never stalls the loop: failures are reported once per
  second and publishing is retried every `retry_s`, so it resumes within 1 s of the bus coming back.
- `FaultLog`: every transition and fault, timestamped, also sent to the `humdex.teleop` logger.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from humdex.config import StrictModel
from humdex.errors import HumdexError
from humdex.runtime.command import Command

log = logging.getLogger("humdex.teleop")


class SafetyConfig(StrictModel):
    """Thresholds of the safety rules (seconds, rad/s)."""

    hold_after_s: float = 0.1
    idle_after_s: float = 0.5
    body_velocity_limit: float = 4.0  #: rad/s, every body joint unless overridden
    body_velocity_limits: list[float] | None = None  #: 29 per-joint limits, G1 order
    hand_velocity_limit: float = 12.0  #: rad/s, Wuji joints
    root_height_range: tuple[float, float] = (0.35, 0.95)  #: m, command index 2
    root_velocity_max: float = 1.0  #: m/s, |vx|, |vy|
    root_tilt_max: float = 0.6  #: rad, |roll|, |pitch|
    yaw_rate_max: float = 2.0  #: rad/s
    bus_report_every_s: float = 1.0
    bus_retry_s: float = 0.1


@dataclass
class Fault:
    time: float  #: wall clock (time.time()), for logs that outlive the process
    monotonic: float
    kind: str
    message: str

    def as_dict(self) -> dict:
        return {"time": round(self.time, 4), "kind": self.kind, "message": self.message}


@dataclass
class FaultLog:
    """Timestamped record of transitions and faults, with counts per kind."""

    events: list[Fault] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    keep: int = 1000

    def record(
        self, kind: str, message: str, now: float | None = None, level: int = logging.WARNING
    ) -> None:
        mono = time.monotonic() if now is None else now
        self.counts[kind] = self.counts.get(kind, 0) + 1
        if len(self.events) < self.keep:
            self.events.append(Fault(time.time(), mono, kind, message))
        log.log(level, "%.3f %s: %s", time.time(), kind, message)


class FreshnessWatchdog:
    """Says what the body stream's age demands: "ok", "hold" (>= hold_after) or "idle"."""

    def __init__(self, hold_after_s: float = 0.1, idle_after_s: float = 0.5) -> None:
        self.hold_after_s = hold_after_s
        self.idle_after_s = idle_after_s

    def verdict(self, now: float, last_receive: float | None) -> str:
        if last_receive is None:
            return "idle"
        age = now - last_receive
        if age >= self.idle_after_s:
            return "idle"
        if age >= self.hold_after_s:
            return "hold"
        return "ok"


def all_finite(*arrays) -> bool:
    return all(bool(np.isfinite(np.asarray(a, dtype=float)).all()) for a in arrays)


#: body command index ranges by the limit that bounds them (TWIST2 layout)
BODY_LIMITS = {
    "root_velocity": slice(0, 2),
    "root_height": slice(2, 3),
    "root_tilt": slice(3, 5),
    "yaw_rate": slice(5, 6),
    "joint_range": slice(6, 35),
}


class CommandGuard:
    """Clamps a Command to limits and a per-tick velocity bound; refuses non-finite commands.

    `clamped_ticks` counts ticks where anything moved; `clamped_by` counts them per limit
    (root_velocity, root_height, root_tilt, yaw_rate, joint_range, joint_rate, hand_range,
    hand_rate), so a summary says which limit is doing the work.
    """

    def __init__(
        self,
        config: SafetyConfig,
        joint_lower: np.ndarray,
        joint_upper: np.ndarray,
        hand_lower: np.ndarray | None = None,
        hand_upper: np.ndarray | None = None,
    ) -> None:
        c = config
        self.lower = np.concatenate(
            [
                [
                    -c.root_velocity_max,
                    -c.root_velocity_max,
                    c.root_height_range[0],
                    -c.root_tilt_max,
                    -c.root_tilt_max,
                    -c.yaw_rate_max,
                ],
                joint_lower,
            ]
        )
        self.upper = np.concatenate(
            [
                [
                    c.root_velocity_max,
                    c.root_velocity_max,
                    c.root_height_range[1],
                    c.root_tilt_max,
                    c.root_tilt_max,
                    c.yaw_rate_max,
                ],
                joint_upper,
            ]
        )
        per_joint = (
            np.full(29, c.body_velocity_limit)
            if c.body_velocity_limits is None
            else np.asarray(c.body_velocity_limits, dtype=float)
        )
        if per_joint.shape != (29,):
            raise ValueError("body_velocity_limits needs 29 values (G1 joint order)")
        # root entries are commands, not positions: bound only their range, not their rate
        self.body_rate = np.concatenate([np.full(6, np.inf), per_joint])
        self.hand_lower = hand_lower
        self.hand_upper = hand_upper
        self.hand_rate = c.hand_velocity_limit
        self.last: Command | None = None
        self.clamped_ticks = 0
        self.clamped_by: dict[str, int] = {}
        #: a value within this of its limit is not counted as clamped (float noise on a target
        #: that sits at its limit, e.g. a joint the IK pinned there)
        self.tolerance = 1e-9

    def apply(self, cmd: Command, dt: float, bypass_rate: bool = False) -> Command | None:
        """The command to send (clamped), or None if `cmd` is not finite (caller keeps the last)."""
        if not all_finite(cmd.body, *cmd.hands.values()):
            return None
        hit: set[str] = set()
        body = np.clip(cmd.body, self.lower, self.upper)
        moved = np.abs(body - cmd.body) > self.tolerance
        hit.update(name for name, idx in BODY_LIMITS.items() if moved[idx].any())
        hands = {}
        for side, q in cmd.hands.items():
            if self.hand_lower is not None:
                clipped = np.clip(q, self.hand_lower, self.hand_upper)
                if (np.abs(clipped - q) > self.tolerance).any():
                    hit.add("hand_range")
                q = clipped
            hands[side] = q
        if self.last is not None and not bypass_rate and dt > 0:
            step = self.body_rate * dt
            limited = np.clip(body, self.last.body - step, self.last.body + step)
            if (np.abs(limited - body) > self.tolerance).any():
                hit.add("joint_rate")
            body = limited
            for side, q in hands.items():
                prev = self.last.hands.get(side)
                if prev is not None:
                    limited = np.clip(q, prev - self.hand_rate * dt, prev + self.hand_rate * dt)
                    if (np.abs(limited - q) > self.tolerance).any():
                        hit.add("hand_rate")
                    hands[side] = limited
        if hit:
            self.clamped_ticks += 1
            for name in hit:
                self.clamped_by[name] = self.clamped_by.get(name, 0) + 1
        out = Command(body, hands)
        self.last = out.copy()
        return out


class BusGuard:
    """Publishes through `publish(command)` without ever letting a bus failure stop the loop.

    While the bus is down, a retry happens at most every `retry_s` (a refused connection costs
    well under a millisecond) and one line is reported per `report_every_s`.
    """

    def __init__(
        self, publish, faults: FaultLog, retry_s: float = 0.1, report_every_s: float = 1.0
    ) -> None:
        self._publish = publish
        self.faults = faults
        self.retry_s = retry_s
        self.report_every_s = report_every_s
        self.down_since: float | None = None
        self._next_retry = 0.0
        self._next_report = 0.0
        self.failed_ticks = 0
        self.outages: list[float] = []  #: seconds each outage lasted (seen from here)
        self.last_error = ""

    @property
    def up(self) -> bool:
        return self.down_since is None

    def publish(self, command, now: float) -> bool:
        """True when the command went out; False when skipped or failed (bus down)."""
        if self.down_since is not None and now < self._next_retry:
            self.failed_ticks += 1
            self._maybe_report(now)
            return False
        try:
            self._publish(command)
        except Exception as exc:  # noqa: BLE001 - any bus error must not stop the loop
            self.failed_ticks += 1
            self.last_error = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
            if self.down_since is None:
                self.down_since = now
                self._next_report = now
            self._next_retry = now + self.retry_s
            self._maybe_report(now)
            return False
        if self.down_since is not None:
            outage = now - self.down_since
            self.outages.append(outage)
            self.faults.record(
                "bus_recovered", f"publishing again after {outage:.2f} s", now, logging.INFO
            )
            self.down_since = None
        return True

    def _maybe_report(self, now: float) -> None:
        if now >= self._next_report:
            down = now - (self.down_since if self.down_since is not None else now)
            self.faults.record(
                "bus_down", f"bus unavailable for {down:.2f} s ({self.last_error})", now
            )
            self._next_report = now + self.report_every_s


def hand_limits() -> tuple[np.ndarray, np.ndarray] | None:
    """Wuji joint limits (same for both sides), or None when the hand model is unavailable."""
    try:
        from humdex.retarget.hand.kinematics import WujiHandKinematics

        return WujiHandKinematics("right").joint_limits
    except (ImportError, HumdexError, OSError) as exc:
        log.warning("hand joint limits unavailable (%s); hand targets clamped by the robot", exc)
        return None
