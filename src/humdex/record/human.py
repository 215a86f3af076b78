"""Human data for training: the robot state a policy expects, approximated from the operator.

Human episodes have no robot, so no measured proprioception. Following the seed (HumDex), the
state at frame t is taken to be the command sent at t-1 (state_t := action_{t-1}): the robot
would have been tracking it. The first frame has no previous action and is dropped.
The 75-D action is [35-D body command, 20 left, 20 right]; the 71-D state is [roll, pitch,
29 joints, 20 left, 20 right], so roll/pitch come from the command's roll/pitch (indices 3, 4)
and joints from its joint targets (indices 6..34).
"""

from __future__ import annotations

import numpy as np

BODY_COMMAND_ROLL_PITCH = slice(3, 5)
BODY_COMMAND_JOINTS = slice(6, 35)
HANDS_IN_ACTION = slice(35, 75)


def state_from_action(action: np.ndarray) -> np.ndarray:
    """Map (..., 75) actions to the (..., 71) state layout the same robot would report."""
    action = np.asarray(action)
    if action.shape[-1] != 75:
        raise ValueError(f"expected 75-D actions, got {action.shape[-1]}")
    return np.concatenate(
        [action[..., BODY_COMMAND_ROLL_PITCH], action[..., BODY_COMMAND_JOINTS],
         action[..., HANDS_IN_ACTION]],
        axis=-1,
    )


def human_state_action(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(state, action, kept frame indices) with state_t := action_{t-1}, first frame dropped."""
    actions = np.asarray(actions)
    if len(actions) < 2:
        return (np.zeros((0, 71), actions.dtype), np.zeros((0, 75), actions.dtype),
                np.zeros(0, dtype=np.int64))
    return state_from_action(actions[:-1]), actions[1:], np.arange(1, len(actions))
