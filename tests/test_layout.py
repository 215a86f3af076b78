"""humdex.layout: the named slices cover each vector exactly once and agree with each other."""

from __future__ import annotations

import numpy as np
import pytest

from humdex import layout as L
from humdex.bus import keys


def _covered(dim: int, parts) -> np.ndarray:
    count = np.zeros(dim, int)
    for p in parts:
        count[p] += 1
    return count


def test_slices_partition_each_vector():
    assert (
        _covered(L.BodyState.DIM, [L.BodyState.ANG_VEL, L.BodyState.ROLL_PITCH, L.BodyState.JOINTS])
        == 1
    ).all()
    c = L.BodyCommand
    assert (
        _covered(c.DIM, [c.VELOCITY_XY, c.ROOT_Z, c.ROLL_PITCH, c.YAW_RATE, c.JOINTS]) == 1
    ).all()
    assert (_covered(L.Qpos.DIM, [L.Qpos.ROOT_POS, L.Qpos.ROOT_QUAT, L.Qpos.JOINTS]) == 1).all()
    s, a = L.PolicyState, L.PolicyAction
    assert (_covered(s.DIM, [s.ROLL_PITCH, s.JOINTS, *s.HANDS.values()]) == 1).all()
    assert (_covered(a.DIM, [a.BODY, *a.HANDS.values()]) == 1).all()
    for cls in (L.BodyState, L.BodyCommand, L.PolicyState, L.PolicyAction):
        assert len(cls.NAMES) == cls.DIM == len(set(cls.NAMES))
    assert (L.BodyState.DIM, L.BodyCommand.DIM, L.HAND_DOF) == (
        keys.BODY_STATE_DIM,
        keys.BODY_ACTION_DIM,
        keys.HAND_DOF,
    )


def test_joint_names_line_up_across_layouts():
    """Index i of the state's joints and of the command's joint targets is the same G1 joint."""
    state = np.array(L.BodyState.NAMES)[L.BodyState.JOINTS]
    command = np.array(L.BodyCommand.NAMES)[L.BodyCommand.JOINTS]
    assert [f"{n}_target" for n in state] == list(command)
    assert list(np.array(L.PolicyState.NAMES)[L.PolicyState.JOINTS]) == list(state)
    assert list(np.array(L.PolicyState.NAMES)[L.PolicyState.HANDS["right"]]) == L.hand_joint_names(
        "right"
    )


def test_state_from_action_is_what_a_perfect_tracker_reports():
    rng = np.random.default_rng(0)
    cmd, left, right = rng.normal(size=(5, 35)), rng.normal(size=(5, 20)), rng.normal(size=(5, 20))
    body_state = np.zeros((5, 34))
    body_state[:, L.BodyState.ANG_VEL] = rng.normal(size=(5, 3))  # not part of the policy state
    body_state[:, L.BodyState.ROLL_PITCH] = cmd[:, L.BodyCommand.ROLL_PITCH]
    body_state[:, L.BodyState.JOINTS] = cmd[:, L.BodyCommand.JOINTS]
    action = L.policy_action(cmd, left, right)
    np.testing.assert_array_equal(
        L.state_from_action(action), L.policy_state(body_state, left, right)
    )
    np.testing.assert_array_equal(action[:, L.PolicyAction.HANDS["left"]], left)
    with pytest.raises(ValueError, match="75-D"):
        L.state_from_action(action[:, :70])
