"""Mocap sources against their real formats: synthetic operator, Manus ZMQ bridge, OpenXR hand
keys in a real redis-server, BVH / keypoint replay, VDMocap exports and adapter."""

import time

import numpy as np
import pytest

from humdex.frames import CANONICAL_JOINTS, JOINT_INDEX, REQUIRED_JOINTS
from humdex.mocap.synthetic import (
    CALIBRATION_SECONDS,
    PROGRAM_SECONDS,
    SyntheticOperator,
    hands_pose,
)

J = JOINT_INDEX


def test_synthetic_program_covers_the_motions():
    op = SyntheticOperator()
    tpose = op.frame_at(1.0)
    # calibration T-pose: arms horizontal and spread, standing upright
    for side in ("left", "right"):
        s, w = tpose.position(f"{side}_shoulder"), tpose.position(f"{side}_wrist")
        assert abs(w[2] - s[2]) < 1e-6 and abs(w[1]) > 0.6
    assert tpose.is_finite() and tpose.present[[J[n] for n in REQUIRED_JOINTS]].all()
    assert np.allclose(np.linalg.norm(tpose.quaternions, axis=1), 1)
    # left reach, right reach, bimanual
    assert op.frame_at(9.0).position("left_wrist")[0] > 0.45
    assert op.frame_at(9.0).position("right_wrist")[0] < 0.2
    assert op.frame_at(13.0).position("right_wrist")[0] > 0.45
    bi = op.frame_at(16.5)
    assert bi.position("left_wrist")[0] > 0.4 and bi.position("right_wrist")[0] > 0.4
    # squat lowers the pelvis, feet stay on the floor
    assert tpose.position("pelvis")[2] - op.frame_at(21.0).position("pelvis")[2] > 0.2
    assert abs(op.frame_at(21.0).position("left_ankle")[2] - tpose.position("left_ankle")[2]) < 1e-6
    # turning changes the heading, stepping lifts one foot at a time
    yaw = lambda f: np.arctan2(*(f.position("left_hip") - f.position("right_hip"))[[0, 1]])
    assert yaw(op.frame_at(25.0)) < -0.5 and yaw(op.frame_at(27.0)) > 0.5
    lifts = [op.frame_at(t).position("left_ankle")[2] - op.frame_at(t).position("right_ankle")[2]
             for t in np.arange(30.0, 33.0, 0.05)]
    assert max(lifts) > 0.08 and min(lifts) < -0.08
    # deterministic
    assert np.array_equal(op.frame_at(17.3).positions, SyntheticOperator().frame_at(17.3).positions)
    assert CALIBRATION_SECONDS == 3.0 and PROGRAM_SECONDS > 30


def test_synthetic_hands_open_close_and_pinch():
    d = lambda h, a, b: np.linalg.norm(h.points[a] - h.points[b])
    open_, closed = hands_pose(4.6), hands_pose(5.5)
    for side in ("left", "right"):
        assert open_[side].format == "mediapipe21" and open_[side].points.shape == (21, 3)
        assert np.allclose(open_[side].points[0], 0)  # wrist at the origin
        assert d(closed[side], 0, 12) < d(open_[side], 0, 12) - 0.04  # middle tip curls in
    assert d(hands_pose(9.0)["left"], 4, 8) < 0.01  # thumb-index pinch
    assert d(hands_pose(13.0)["right"], 4, 12) < 0.01  # thumb-middle pinch
    assert d(hands_pose(4.6)["left"], 4, 8) > 0.05
    # the left hand mirrors the right (thumb on the other side)
    assert hands_pose(4.6)["left"].points[4, 1] < 0 < hands_pose(4.6)["right"].points[4, 1]


def test_synthetic_source_streams_body_and_hands():
    with SyntheticOperator(rate_hz=200) as op:
        time.sleep(0.2)
        body, hands = op.latest(), op.hands.latest()
    assert body is not None and hands is not None
    assert body.seq >= 20 and set(hands.value) == {"left", "right"}
    assert op.health.received == body.seq and op.health.dropped_nonfinite == 0
    assert len(body.value.positions) == len(CANONICAL_JOINTS)
