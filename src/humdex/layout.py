"""The layouts of the vectors humdex passes around, as named slices and joint names.

- `BodyState` (34): the TWIST2 body state on the bus: root angular velocity, roll, pitch, the
  29 G1 joints.
- `BodyCommand` (35): the TWIST2 body command: planar velocity, root height, roll, pitch, yaw
  rate, the 29 joint targets.
- `Qpos` (36): a retargeted robot pose: root position, root quaternion (wxyz), 29 joints.
- `PolicyState` (71) and `PolicyAction` (75): what the LeRobot export and the ACT policy see:
  the body state after its angular velocity, then both hands' 20 joints; the body command,
  then both hands' 20 targets.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from humdex.assets.g1 import G1_JOINT_NAMES

__all__ = [
    "HAND_DOF",
    "SIDES",
    "BodyCommand",
    "BodyState",
    "PolicyAction",
    "PolicyState",
    "Qpos",
    "hand_joint_names",
    "policy_action",
    "policy_state",
    "state_from_action",
]

SIDES = ("left", "right")
HAND_DOF = 20
BODY_JOINTS = len(G1_JOINT_NAMES)


def hand_joint_names(side: str) -> list[str]:
    """The 20 Wuji joints of one hand as the datasets name them, thumb first."""
    return [f"{side}_hand_finger{f}_joint{j}" for f in range(1, 6) for j in range(1, 5)]


class BodyState:
    """The 34-D body state."""

    DIM = 34
    ANG_VEL = slice(0, 3)
    ROLL_PITCH = slice(3, 5)
    JOINTS = slice(5, 34)
    #: The part a policy sees: everything after the angular velocity.
    POLICY = slice(3, 34)
    NAMES = ("ang_vel_x", "ang_vel_y", "ang_vel_z", "roll", "pitch", *G1_JOINT_NAMES)


class BodyCommand:
    """The 35-D TWIST2 body command."""

    DIM = 35
    VELOCITY_XY = slice(0, 2)
    ROOT_Z = 2
    ROLL_PITCH = slice(3, 5)
    YAW_RATE = 5
    JOINTS = slice(6, 35)
    NAMES = (
        "vx",
        "vy",
        "root_z",
        "roll",
        "pitch",
        "yaw_rate",
        *(f"{j}_target" for j in G1_JOINT_NAMES),
    )


class Qpos:
    """The 36-D robot pose of the body retargeter."""

    DIM = 36
    ROOT_POS = slice(0, 3)
    ROOT_QUAT = slice(3, 7)
    JOINTS = slice(7, 36)


class PolicyState:
    """The 71-D policy state (LeRobot `observation.state`)."""

    DIM = 71
    BODY = slice(0, 31)
    ROLL_PITCH = slice(0, 2)
    JOINTS = slice(2, 31)
    HANDS: Mapping[str, slice] = MappingProxyType({"left": slice(31, 51), "right": slice(51, 71)})
    NAMES = (
        "roll",
        "pitch",
        *G1_JOINT_NAMES,
        *hand_joint_names("left"),
        *hand_joint_names("right"),
    )


class PolicyAction:
    """The 75-D policy action (LeRobot `action`)."""

    DIM = 75
    BODY = slice(0, 35)
    HANDS: Mapping[str, slice] = MappingProxyType({"left": slice(35, 55), "right": slice(55, 75)})
    NAMES = (
        *BodyCommand.NAMES,
        *(f"{n}_target" for n in hand_joint_names("left")),
        *(f"{n}_target" for n in hand_joint_names("right")),
    )


def policy_state(body_state: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(..., 71) policy state from (..., 34) body states and (..., 20) measured hand joints."""
    body = np.asarray(body_state)[..., BodyState.POLICY]
    return np.concatenate([body, np.asarray(left), np.asarray(right)], axis=-1)


def policy_action(body_command: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(..., 75) policy action from (..., 35) body commands and (..., 20) hand targets."""
    return np.concatenate([np.asarray(body_command), np.asarray(left), np.asarray(right)], axis=-1)


def state_from_action(action: np.ndarray) -> np.ndarray:
    """The (..., 71) state a robot tracking the (..., 75) actions would report: the command's
    roll, pitch and joint targets, then the hand targets."""
    action = np.asarray(action)
    if action.shape[-1] != PolicyAction.DIM:
        raise ValueError(f"expected {PolicyAction.DIM}-D actions, got {action.shape[-1]}")
    body = action[..., PolicyAction.BODY]
    return np.concatenate(
        [
            body[..., BodyCommand.ROLL_PITCH],
            body[..., BodyCommand.JOINTS],
            action[..., PolicyAction.HANDS["left"].start : PolicyAction.HANDS["right"].stop],
        ],
        axis=-1,
    )
