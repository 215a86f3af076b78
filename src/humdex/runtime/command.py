"""The command a robot is sent each tick, its safe idle value and the mode state machine."""

from __future__ import annotations

from humdex.teleop.state_machine import (
    IDLE_BODY,
    MODES,
    OPEN_HAND,
    Q_DEFAULT,
    Command,
    StateMachine,
    Transition,
    cosine_weight,
    idle_command,
)

__all__ = ["IDLE_BODY", "MODES", "OPEN_HAND", "Q_DEFAULT", "Command", "StateMachine", "Transition",
           "cosine_weight", "idle_command"]
