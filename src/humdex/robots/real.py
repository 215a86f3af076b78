"""The real G1: a bridge to TWIST2's low-level server on the robot and the Wuji hand servers.

On the robot, TWIST2's own low-level server runs the policy and motors, and `humdex hand-server`
drives each hand; both speak the Redis contract. So the real robot, seen from humdex, is only
the bus: `apply` publishes the (validated, clipped) command, `state` reads what the robot
published and refuses a state that has gone stale instead of passing old data on as current.
Code written against SimRobot runs unchanged against this.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from humdex.bus.base import Bus
from humdex.errors import HumdexError
from humdex.frames import RobotCommand, RobotState
from humdex.robots.base import Robot
from humdex.robots.limits import body_command_problem, hand_target_problem

STATE_TIMEOUT_S = 0.5


class RobotLinkError(HumdexError):
    """The robot's state is missing or stale: its low-level server is not running or unreachable."""


class RealRobot(Robot):
    """Commands out and state in over the bus; `step` paces the caller to the control rate."""

    def __init__(
        self, bus: Bus, control_dt: float = 0.02, state_timeout_s: float = STATE_TIMEOUT_S
    ):
        from humdex.assets.g1 import g1_joint_limits
        from humdex.assets.wuji import wuji_joint_limits

        self.bus = bus
        self.control_dt = control_dt
        self.state_timeout_s = state_timeout_s
        self.joint_lower, self.joint_upper = g1_joint_limits()
        self.hand_limits = {side: wuji_joint_limits(side) for side in ("left", "right")}
        self._next_tick = time.perf_counter()

    def apply(self, command: RobotCommand) -> None:
        body = np.asarray(command.body, dtype=np.float64)
        problem = body_command_problem(body)
        if problem is not None:
            raise HumdexError(f"body command refused: {problem}")
        body = body.copy()
        body[6:] = np.clip(body[6:], self.joint_lower, self.joint_upper)
        hands = {}
        for side, target in command.hands.items():
            target = np.asarray(target, dtype=np.float64)
            problem = hand_target_problem(side, target)
            if problem is not None:
                raise HumdexError(f"{side} hand target refused: {problem}")
            lo, hi = self.hand_limits[side]
            hands[side] = np.clip(target, lo, hi)
        self.bus.publish_command(replace(command, body=body, hands=hands))  # neck, Dex3 as given

    def step(self) -> None:
        """Wait for the next control tick (deadline schedule; a late caller is not made later)."""
        self._next_tick += self.control_dt
        delay = self._next_tick - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        elif delay < -self.control_dt:
            self._next_tick = time.perf_counter()

    def state(self) -> RobotState:
        state = self.bus.read_state()
        if state is None:
            raise RobotLinkError(
                "no robot state on the bus: is TWIST2's low-level server running on the robot?"
            )
        age = time.time() - state.timestamp
        if age > self.state_timeout_s:
            raise RobotLinkError(
                f"robot state is {age:.1f} s old: the robot's low-level server stopped publishing"
            )
        return state

    def close(self) -> None:
        self.bus.close()
