"""The simulated robot behind the bus: read the command, step, publish the state.

- `SimLoop` (with its `CommandWatchdog` for stale commands): the loop of `humdex sim`, in its
  own process, the way TWIST2's sim server runs.
- `SimRobotRunner`: the same robot stepped in a thread of the caller's process (the demo, the
  tasks), or stepped by the caller one tick at a time; `RobotTracker` scores what it did.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from humdex.frames import RobotCommand
from humdex.mocap.base import PacedThread
from humdex.robots.outcome import FALL_HEIGHT_M, FALL_TILT_RAD
from humdex.robots.sim_process import CommandWatchdog, SimLoop

__all__ = ["CommandWatchdog", "RobotTracker", "SimLoop", "SimRobotRunner"]

log = logging.getLogger("humdex.runtime")


@dataclass
class RobotTracker:
    """Tracking error between the command the robot got and what it did, and falls."""

    joint_errors: list[float] = field(default_factory=list)
    height_errors: list[float] = field(default_factory=list)
    fell: bool = False
    fell_at: float | None = None
    steps: int = 0

    def summary(self) -> dict:
        j = np.asarray(self.joint_errors)
        h = np.asarray(self.height_errors)
        return {
            "fell": self.fell,
            "fell_at_s": None if self.fell_at is None else round(self.fell_at, 3),
            "robot_steps": self.steps,
            "joint_tracking_error_rad": {
                "mean": round(float(j.mean()), 4) if j.size else None,
                "p95": round(float(np.percentile(j, 95)), 4) if j.size else None,
            },
            "root_height_error_m": {"mean": round(float(h.mean()), 4) if h.size else None},
        }


class SimRobotRunner:
    """Steps a SimRobot from the bus in its own thread at its control rate (real time), or as
    fast as possible when `realtime` is False (then `step_once` is called by the caller)."""

    def __init__(self, robot, bus, realtime: bool = True, settle_s: float = 1.0) -> None:
        self.robot = robot
        self.bus = bus
        self.realtime = realtime
        self.settle_s = settle_s
        self.tracker = RobotTracker()
        self._thread: PacedThread | None = None
        self._lock = threading.Lock()
        self.error: str | None = None

    def step_once(self) -> None:
        sample = self.bus.read_command(tuple(self.robot.hand_qadr) or ("left", "right"))
        if sample.body is not None:
            self.robot.apply(
                RobotCommand(time.time(), sample.body, dict(sample.hands), dict(sample.hand_mode))
            )
        with self._lock:
            self.robot.step()
            state = self.robot.state()
        self.bus.publish_state(state)
        tr = self.tracker
        tr.steps += 1
        t = self.robot.sim_time
        z = float(self.robot.pelvis_position[2])
        rpy = self.robot.roll_pitch_yaw
        if not tr.fell and (z < FALL_HEIGHT_M or max(abs(rpy[0]), abs(rpy[1])) > FALL_TILT_RAD):
            tr.fell, tr.fell_at = True, t
        if t >= self.settle_s:
            cmd = self.robot.body_command
            tr.joint_errors.append(float(np.mean(np.abs(cmd[6:] - state.body[5:]))))
            tr.height_errors.append(abs(float(cmd[2]) - z))

    def _tick(self, _k: int) -> bool:
        try:
            self.step_once()
        except Exception as exc:  # noqa: BLE001 - report once, stop the robot thread
            self.error = f"{type(exc).__name__}: {exc}"
            log.error("robot stopped: %s", self.error)
            return False
        return True

    def start(self) -> None:
        if self.realtime:
            self._thread = PacedThread(1.0 / self.robot.control_dt, self._tick, "sim-robot")
            self._thread.start()

    def stop(self) -> None:
        if self._thread is not None:
            self._thread.stop()

    def snapshot(self) -> np.ndarray:
        """A copy of the robot's qpos (body and hands) for the live view, taken between steps."""
        with self._lock:
            return self.robot.data.qpos.copy()
