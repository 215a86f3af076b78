"""The parametric human hand: geometry, coupling, smooth motion and the canonical poses."""

import itertools

import numpy as np
import pytest

from humdex.errors import HumdexError
from humdex.retarget.hand import human_hand as hh


def _segment_lengths(kp):
    out = []
    for chain in hh.FINGER_KEYPOINTS:
        out.append(
            [
                np.linalg.norm(kp[..., b, :] - kp[..., a, :], axis=-1)
                for a, b in itertools.pairwise(chain)
            ]
        )
    return np.moveaxis(np.array(out), (0, 1), (-2, -1))  # (..., 5, 3)


def test_keypoints_keep_bone_lengths_for_any_pose():
    rng = np.random.default_rng(0)
    shape = hh.HandShape.random(rng)
    angles = hh.random_poses(50, rng)
    kp = hh.keypoints(angles, shape)
    assert kp.shape == (50, 21, 3)
    assert np.allclose(kp[:, 0], 0.0)
    np.testing.assert_allclose(
        _segment_lengths(kp), np.broadcast_to(shape.bone_lengths, (50, 5, 3)), atol=1e-12
    )


def test_hand_size_scales_the_whole_hand():
    angles = hh.canonical_pose("open")
    small, big = hh.keypoints(angles, hh.HandShape(0.9)), hh.keypoints(angles, hh.HandShape(1.1))
    np.testing.assert_allclose(big, small * (1.1 / 0.9), atol=1e-12)


def test_flexion_curls_toward_the_palm_side_and_left_is_the_mirror():
    open_kp = hh.keypoints(hh.canonical_pose("open"))
    fist_kp = hh.keypoints(hh.canonical_pose("fist"))
    for tip in hh.FINGERTIP_KEYPOINTS[1:]:
        assert fist_kp[tip, 0] > open_kp[tip, 0] + 0.01  # +x is the palm side
        assert fist_kp[tip, 2] < open_kp[tip, 2] - 0.05  # the tip comes back toward the wrist
    left = hh.keypoints(hh.canonical_pose("fist"), side="left")
    np.testing.assert_allclose(left, fist_kp * np.array([1.0, -1.0, 1.0]))
    assert open_kp[4, 1] > 0.05 and open_kp[20, 1] < -0.03  # thumb toward +y on a right hand


def test_random_motion_is_smooth_coupled_and_in_range():
    rng = np.random.default_rng(1)
    motion = hh.random_motion(300, rng)
    assert motion.shape == (300, 5, 4)
    assert (motion >= hh.JOINT_RANGES[..., 0] - 1e-12).all() and (
        motion <= hh.JOINT_RANGES[..., 1] + 1e-12
    ).all()
    step = np.abs(np.diff(motion, axis=0)).max()
    assert step < 0.35, "a 30 fps random motion must not jump"
    assert np.ptp(motion[:, 1:, 2], axis=0).min() > 0.3, "every finger must actually move"
    np.testing.assert_allclose(
        motion[:, 1:, 3], np.clip(2 / 3 * motion[:, 1:, 2], 0, None), atol=1e-9
    )


@pytest.mark.parametrize("finger", [1, 2, 3, 4])
def test_pinch_poses_touch_the_fingertip_and_leave_the_others(finger):
    shape = hh.HandShape.random(np.random.default_rng(finger))
    name = f"pinch_{hh.FINGERS[finger]}"
    kp = hh.keypoints(hh.canonical_pose(name, shape), shape)
    gaps = [np.linalg.norm(kp[4] - kp[t]) for t in hh.FINGERTIP_KEYPOINTS[1:]]
    assert abs(gaps[finger - 1] - hh.CONTACT_GAP) < 1e-3
    assert min(g for i, g in enumerate(gaps) if i != finger - 1) > 0.03


def test_every_canonical_pose_is_within_range_and_contacts_are_met():
    shape = hh.HandShape(1.05)
    lo, hi = hh.JOINT_RANGES[..., 0], hh.JOINT_RANGES[..., 1]
    for spec in hh.CANONICAL_POSES:
        q = hh.canonical_pose(spec.name, shape)
        assert (q >= lo - 1e-9).all() and (q <= hi + 1e-9).all(), spec.name
        if spec.contact:
            kp = hh.keypoints(q, shape)
            finger, point = spec.contact
            gap = np.linalg.norm(kp[4] - kp[hh.FINGER_KEYPOINTS[finger][point]])
            assert gap < hh.CONTACT_GAP + 1e-3, spec.name


def test_bad_inputs_are_clear_errors():
    with pytest.raises(HumdexError, match="unknown canonical pose"):
        hh.canonical_pose("peace")
    with pytest.raises(HumdexError, match="shape"):
        hh.keypoints(np.zeros((5, 3)))
    with pytest.raises(HumdexError, match="side"):
        hh.keypoints(np.zeros((5, 4)), side="middle")
