"""Glove conventions: every keypoint format gives the same fingertips in the one wrist frame."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import shared_path
from humdex.errors import HumdexError, ParseError
from humdex.frames import HandKeypoints
from humdex.retarget.hand.keypoints import (
    OPENXR26_JOINTS,
    VDHAND_TIP_EXTENSION,
    fingertips_from_keypoints,
    fingertips_in_wrist,
    keypoints_in_wrist,
    openxr26_from_message,
    wrist_frame,
)

# A right hand in its wrist frame (metres), MediaPipe-21 order: slightly flexed, thumb toward +y.
_HAND = np.array(
    [
        [0, 0, 0],
        [0.010, 0.028, 0.022],
        [0.012, 0.045, 0.045],
        [0.020, 0.060, 0.068],
        [0.030, 0.070, 0.088],
        [0, 0.025, 0.090],
        [0.015, 0.028, 0.125],
        [0.035, 0.029, 0.140],
        [0.055, 0.030, 0.148],
        [0, 0, 0.092],
        [0.018, 0.001, 0.130],
        [0.040, 0.002, 0.147],
        [0.062, 0.003, 0.153],
        [0.004, -0.020, 0.086],
        [0.022, -0.023, 0.118],
        [0.042, -0.025, 0.132],
        [0.062, -0.026, 0.138],
        [0.008, -0.038, 0.074],
        [0.022, -0.045, 0.098],
        [0.036, -0.050, 0.110],
        [0.050, -0.053, 0.117],
    ],
    dtype=float,
)
_TIPS = _HAND[[4, 8, 12, 16, 20]]


def _openxr(mp):
    palm = (mp[0] + mp[9]) / 2
    out = [palm, mp[0], mp[1], mp[2], mp[3], mp[4]]
    for f in range(1, 5):
        mcp = mp[4 * f + 1]
        out += [mp[0] + 0.3 * (mcp - mp[0]), mcp, mp[4 * f + 2], mp[4 * f + 3], mp[4 * f + 4]]
    return np.array(out)


def _manus(mp):
    out = [mp[0], mp[1], mp[2], mp[3], mp[4]]
    for f in range(1, 5):
        mcp = mp[4 * f + 1]
        out += [mp[0] + 0.4 * (mcp - mp[0]), mcp, mp[4 * f + 2], mp[4 * f + 3], mp[4 * f + 4]]
    return np.array(out)


def _vdhand(mp):
    """Chains whose finger bases average to the wrist; returns points and the extrapolated tips."""
    offsets = np.array(
        [[0.0, 0.01, 0.01], [0.0, 0.003, 0.01], [0.0, -0.003, 0.01], [0.0, -0.01, 0.01]]
    )
    offsets -= offsets.mean(axis=0)
    chains = [[mp[0] + [0.005, 0.015, 0.01], mp[1], mp[2], mp[3]]]
    for f in range(1, 5):
        chains.append([mp[0] + offsets[f - 1], mp[4 * f + 1], mp[4 * f + 2], mp[4 * f + 3]])
    chains = np.array(chains)
    tips = chains[:, 3] + VDHAND_TIP_EXTENSION * (chains[:, 3] - chains[:, 2])
    return chains.reshape(20, 3), tips


def _in_wrist(points, fmt="mediapipe21"):
    """Ground truth: the same hand re-expressed in the wrist frame the module defines."""
    return keypoints_in_wrist(points, fmt, "right")


@pytest.fixture
def pose():
    """A random rigid motion of the source coordinates (the glove's world frame)."""
    rng = np.random.default_rng(7)
    return Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)


@pytest.mark.parametrize("fmt", ["mediapipe21", "openxr26", "manus25", "vdhand20"])
def test_every_format_gives_the_same_wrist_frame_tips(fmt, pose):
    rot, shift = pose
    expected = _in_wrist(_HAND)[[4, 8, 12, 16, 20]]
    if fmt == "mediapipe21":
        points = _HAND
    elif fmt == "openxr26":
        points = _openxr(_HAND)
    elif fmt == "manus25":
        points = _manus(_HAND)
    else:
        points, tips = _vdhand(_HAND)
        origin, frame = wrist_frame(_HAND[0], _HAND[5], _HAND[9], _HAND[17], "right")
        expected = (tips - origin) @ frame
    moved = points @ rot.T + shift
    np.testing.assert_allclose(fingertips_in_wrist(moved, fmt, "right"), expected, atol=1e-12)


def test_frame_axes_follow_the_convention():
    tips = fingertips_in_wrist(_HAND, "mediapipe21", "right")
    assert (tips[1:, 2] > 0.1).all()  # +z toward the fingers
    assert tips[0, 1] > 0.05 and tips[4, 1] < -0.03  # +y toward the thumb (right hand)
    assert (tips[1:, 0] > 0.03).all()  # +x out of the palm, where the fingers flex
    _, frame = wrist_frame(_HAND[0], _HAND[5], _HAND[9], _HAND[17], "right")
    np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame) == pytest.approx(1.0)


def test_left_hand_is_the_mirror_of_the_right(pose):
    rot, shift = pose
    mirror = np.diag([1.0, -1.0, 1.0])  # a left hand seen in the same right-handed coordinates
    left = (_HAND @ mirror) @ rot.T + shift
    right_tips = fingertips_in_wrist(_HAND, "mediapipe21", "right")
    left_tips = fingertips_in_wrist(left, "mediapipe21", "left")
    # Mirrored: on the left +y points to the little finger (as on the Wuji left palm), x and z agree.
    np.testing.assert_allclose(left_tips, right_tips * [1, -1, 1], atol=1e-12)
    # Read as a right hand, the palm normal flips: the fingers would flex to -x. The side matters.
    wrong = fingertips_in_wrist(left, "mediapipe21", "right")
    np.testing.assert_allclose(wrong, right_tips * [-1, 1, 1], atol=1e-12)


def test_sequences_match_single_frames_and_nan_frames_stay_local():
    rng = np.random.default_rng(1)
    seq = np.stack([_HAND @ Rotation.random(random_state=rng).as_matrix().T for _ in range(6)])
    seq[3, 9] = np.nan  # the middle MCP: the whole frame of t=3 is undefined
    out = fingertips_in_wrist(seq, "mediapipe21", "right")
    assert out.shape == (6, 5, 3)
    assert np.isnan(out[3]).all() and np.isfinite(np.delete(out, 3, axis=0)).all()
    for t in (0, 5):
        np.testing.assert_allclose(out[t], fingertips_in_wrist(seq[t], "mediapipe21", "right"))


def test_fingertips5_pass_through_and_hand_keypoints():
    np.testing.assert_array_equal(fingertips_in_wrist(_TIPS, "fingertips5", "left"), _TIPS)
    sample = HandKeypoints(0.0, "right", "openxr26", _openxr(_HAND))
    np.testing.assert_allclose(
        fingertips_from_keypoints(sample), _in_wrist(_HAND)[[4, 8, 12, 16, 20]], atol=1e-12
    )


def test_openxr_message_from_redis():
    points = _openxr(_HAND)
    message = {"is_active": True, "timestamp": 1}
    message.update(
        {
            f"LeftHand{n}": [list(p), [1, 0, 0, 0]]
            for n, p in zip(OPENXR26_JOINTS, points, strict=True)
        }
    )
    np.testing.assert_allclose(openxr26_from_message(message, "left"), points)
    assert OPENXR26_JOINTS[1] == "Wrist" and OPENXR26_JOINTS[25] == "LittleTip"
    del message["LeftHandIndexTip"]
    with pytest.raises(ParseError, match="LeftHandIndexTip"):
        openxr26_from_message(message, "left")


def test_real_recording_in_wrist_frame():
    video = np.load(shared_path("data", "hands", "mediapipe21_right_dexretargeting.npy"))
    tips = fingertips_in_wrist(video, "mediapipe21", "right")
    assert tips.shape == (len(video), 5, 3) and np.isfinite(tips).all()
    assert (np.median(tips[:, 1:, 2], axis=0) > 0.08).all()
    assert np.median(tips[:, 0, 1]) > np.median(tips[:, 4, 1]) + 0.05
    pinch = np.linalg.norm(tips[:, 0] - tips[:, 1], axis=-1)
    raw = np.linalg.norm(video[:, 4] - video[:, 8], axis=-1)
    np.testing.assert_allclose(pinch, raw, atol=1e-12)  # a rigid change of frame


@pytest.mark.parametrize(
    "args, message",
    [
        ((np.zeros((20, 3)), "mediapipe21", "right"), r"shape \(21, 3\)"),
        ((np.zeros((2, 21, 2)), "mediapipe21", "right"), "shape"),
        ((np.zeros((21, 3)), "leapmotion", "right"), "unknown hand keypoint format"),
        ((np.zeros((21, 3)), "mediapipe21", "both"), "side"),
        (("not numbers", "fingertips5", "right"), "numbers"),
    ],
)
def test_bad_input_is_one_clear_error(args, message):
    with pytest.raises(HumdexError, match=message) as info:
        fingertips_in_wrist(*args)
    assert "\n" not in str(info.value)
