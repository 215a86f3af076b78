"""Physical bounds of every value allowed into the robot: the 35-D body command, hand targets.

Finite is not enough: a finite 1e20 root height or velocity made MuJoCo crash and would make a
real controller do something wild. A value outside these bounds is refused where it enters (the
bus decoder counts it with the malformed values; replay files and policy outputs are checked
by their readers), never clipped into something that looks valid. The bounds are generous
(joint limits plus a margin, then the robot clips into the limits as before), so no real
motion is refused: TWIST2's reference motions stay well inside them.

The G1 joint limits are a copy of the robot model's (tests check they agree), so the bus can
check a command without loading MuJoCo.
"""

from __future__ import annotations

import functools
import math

import numpy as np

#: Joint targets may exceed the joint limits by this much (then the robot clips them).
JOINT_MARGIN_RAD = 0.3
#: [vx, vy] m/s, root z m, [roll, pitch] rad, yaw rate rad/s: (low, high) of the command's root part.
ROOT_BOUNDS: tuple[tuple[str, float, float], ...] = (
    ("vx (m/s)", -5.0, 5.0),
    ("vy (m/s)", -5.0, 5.0),
    ("root height (m)", 0.1, 1.5),
    ("roll (rad)", -math.pi / 2, math.pi / 2),
    ("pitch (rad)", -math.pi / 2, math.pi / 2),
    ("yaw rate (rad/s)", -40.0, 40.0),
)

#: (lower, upper) of the 29 G1 joints in MuJoCo order, radians (the robot model's jnt_range).
G1_LIMITS = np.array(
    [
        (-2.5307, 2.8798),
        (-0.5236, 2.9671),
        (-2.7576, 2.7576),
        (-0.0873, 2.8798),
        (-0.8727, 0.5236),
        (-0.2618, 0.2618),
        (-2.5307, 2.8798),
        (-2.9671, 0.5236),
        (-2.7576, 2.7576),
        (-0.0873, 2.8798),
        (-0.8727, 0.5236),
        (-0.2618, 0.2618),
        (-2.618, 2.618),
        (-0.52, 0.52),
        (-0.52, 0.52),
        (-3.0892, 2.6704),
        (-1.5882, 2.2515),
        (-2.618, 2.618),
        (-1.0472, 2.0944),
        (-1.9722, 1.9722),
        (-1.6144, 1.6144),
        (-1.6144, 1.6144),
        (-3.0892, 2.6704),
        (-2.2515, 1.5882),
        (-2.618, 2.618),
        (-1.0472, 2.0944),
        (-1.9722, 1.9722),
        (-1.6144, 1.6144),
        (-1.6144, 1.6144),
    ]
)

_ROOT_LOW = np.array([b[1] for b in ROOT_BOUNDS])
_ROOT_HIGH = np.array([b[2] for b in ROOT_BOUNDS])
BODY_LOW = np.concatenate([_ROOT_LOW, G1_LIMITS[:, 0] - JOINT_MARGIN_RAD])
BODY_HIGH = np.concatenate([_ROOT_HIGH, G1_LIMITS[:, 1] + JOINT_MARGIN_RAD])


def _first_outside(values: np.ndarray, low: np.ndarray, high: np.ndarray) -> int | None:
    """Index of the first value outside [low, high] (NaN compares false, so it is outside)."""
    inside = (values >= low) & (values <= high)
    return None if inside.all() else int(np.argmin(inside))


def body_command_problem(command: np.ndarray) -> str | None:
    """Why a 35-D body command must not reach the robot, or None when it is within bounds."""
    command = np.asarray(command, dtype=np.float64)
    if command.shape != BODY_LOW.shape:
        return f"expected {BODY_LOW.shape[0]} values, got shape {command.shape}"
    i = _first_outside(command, BODY_LOW, BODY_HIGH)
    if i is None:
        return None
    what = ROOT_BOUNDS[i][0] if i < 6 else f"joint {i - 6} target (rad)"
    return f"{what} = {command[i]:.6g} outside [{BODY_LOW[i]:.3g}, {BODY_HIGH[i]:.3g}]"


@functools.cache
def hand_bounds(side: str) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) allowed for a Wuji hand's 20 targets: its joint limits plus the margin."""
    from humdex.assets.wuji import wuji_joint_limits

    lower, upper = wuji_joint_limits(side)
    return lower - JOINT_MARGIN_RAD, upper + JOINT_MARGIN_RAD


def hand_target_problem(side: str, target: np.ndarray) -> str | None:
    """Why a 20-D hand target must not reach the hand, or None when it is within bounds."""
    low, high = hand_bounds(side)
    target = np.asarray(target, dtype=np.float64)
    if target.shape != low.shape:
        return f"expected {low.shape[0]} values, got shape {target.shape}"
    i = _first_outside(target, low, high)
    if i is None:
        return None
    return f"hand joint {i} target {target[i]:.6g} rad outside [{low[i]:.3g}, {high[i]:.3g}]"
