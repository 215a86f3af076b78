"""The Robot interface shared by the simulated G1 and the bridge to a real one.

A robot is driven in control ticks: `apply` a RobotCommand (kept until the next one), `step` one
tick, read its `state`. Whoever drives it (the sim process, replay, tests) never needs to know
whether physics, a kinematic stand-in or real hardware sits behind it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

from humdex.frames import RobotCommand, RobotState


class Robot(ABC):
    #: Seconds of robot time one `step` advances.
    control_dt: float = 0.02

    @abstractmethod
    def apply(self, command: RobotCommand) -> None:
        """Set the command the robot follows from the next step on (validated, never NaN)."""

    @abstractmethod
    def step(self) -> None:
        """Advance one control tick."""

    @abstractmethod
    def state(self) -> RobotState:
        """Measured state now (34-D body, 20-D hands)."""

    def close(self) -> None:
        """Release devices or threads; the default has none."""
