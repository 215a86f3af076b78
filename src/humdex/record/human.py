"""Human data for training: the robot state a policy expects, approximated from the operator.

Human episodes have no robot, so no measured proprioception. Following the HumDex paper, the
state at frame t is taken to be the command sent at t-1 (state_t := action_{t-1}): the robot
would have been tracking it. The first frame has no previous action and is dropped.
`humdex.layout.state_from_action` maps the 75-D action onto the 71-D state layout.
"""

from __future__ import annotations

import numpy as np

from humdex.layout import PolicyAction, PolicyState, state_from_action

__all__ = ["human_state_action", "state_from_action"]


def human_state_action(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(state, action, kept frame indices) with state_t := action_{t-1}, first frame dropped."""
    actions = np.asarray(actions)
    if len(actions) < 2:
        empty = np.zeros(0, dtype=np.int64)
        return (
            np.zeros((0, PolicyState.DIM), actions.dtype),
            np.zeros((0, PolicyAction.DIM), actions.dtype),
            empty,
        )
    return state_from_action(actions[:-1]), actions[1:], np.arange(1, len(actions))
