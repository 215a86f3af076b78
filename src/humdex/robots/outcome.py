"""Did the robot fall, and how well did it track: the outcome of a session, for any robot.

`FALL_HEIGHT_M` / `FALL_TILT_RAD` are the one fall rule (pelvis below the height, or roll or
pitch past the tilt). In-process robots apply it to their own pose (`SimFallWatch`); a robot
known only through the bus (a real G1, `humdex sim` in another process) through `BusOutcome`,
a thread with its own connection that samples the published state against the command being
sent: the state carries roll and pitch but no height, so over the bus only the tilt counts.
"""

from __future__ import annotations

import threading
import time

import numpy as np

FALL_HEIGHT_M = 0.4  #: pelvis below this counts as a fall
FALL_TILT_RAD = 1.0  #: |roll| or |pitch| past this counts as a fall


def is_fallen(roll: float, pitch: float, height: float | None = None) -> bool:
    tilted = max(abs(roll), abs(pitch)) > FALL_TILT_RAD
    return tilted or (height is not None and height < FALL_HEIGHT_M)


class SimFallWatch:
    """`before_tick` hook of `SimLoop`: notes the first fall of the in-process robot."""

    def __init__(self, robot) -> None:
        self.robot = robot
        self.fell_at: float | None = None

    def __call__(self, _k: int):
        if self.fell_at is None:
            roll, pitch, _ = self.robot.roll_pitch_yaw
            if is_fallen(roll, pitch, float(self.robot.pelvis_position[2])):
                self.fell_at = float(self.robot.sim_time)
        return None

    def summary(self) -> dict:
        return {
            "fell": self.fell_at is not None,
            "fell_at_s": None if self.fell_at is None else round(self.fell_at, 3),
            "fall_rule": f"pelvis below {FALL_HEIGHT_M} m or tilt past {FALL_TILT_RAD} rad",
        }


class BusOutcome:
    """Samples the robot's published state and the command on the bus at `rate_hz` in a thread:
    falls (tilt) and joint tracking error (|command joints - measured joints|, mean over joints),
    both only from states fresher than `max_age_s`."""

    def __init__(self, bus, rate_hz: float = 50.0, max_age_s: float = 0.5) -> None:
        self.bus = bus
        self.period = 1.0 / rate_hz
        self.max_age_s = max_age_s
        self.errors: list[float] = []
        self.states = 0
        self.fell_at: float | None = None
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bus-outcome", daemon=True)

    def start(self) -> BusOutcome:
        self._t0 = time.monotonic()
        self._thread.start()
        return self

    def sample(self) -> None:
        """One reading (the thread's step; callable directly)."""
        state = self.bus.read_state()
        if state is None or abs(time.time() - state.timestamp) > self.max_age_s:
            return
        self.states += 1
        roll, pitch = float(state.body[3]), float(state.body[4])
        if self.fell_at is None and is_fallen(roll, pitch):
            self.fell_at = time.monotonic() - self._t0
        command = self.bus.read_command(())
        if command.body is not None:
            self.errors.append(float(np.mean(np.abs(command.body[6:] - state.body[5:]))))

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            try:
                self.sample()
            except Exception:  # noqa: BLE001 - an observer never stops the session
                continue

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)

    def summary(self) -> dict:
        e = np.asarray(self.errors)
        # no state seen: nobody can say whether it fell (None), not "it stood"
        return {
            "fell": (self.fell_at is not None) if self.states else None,
            "fell_at_s": None if self.fell_at is None else round(self.fell_at, 3),
            "fall_rule": f"tilt past {FALL_TILT_RAD} rad (robot state over the bus)",
            "robot_states_seen": self.states,
            "joint_tracking_error_rad": {
                "mean": round(float(e.mean()), 4) if e.size else None,
                "p95": round(float(np.percentile(e, 95)), 4) if e.size else None,
            },
        }
