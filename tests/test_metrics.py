"""Limb-direction error: known angles, heading and scale invariance, summary statistics."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from humdex.retarget.metrics import (
    KEYPOINT_INDEX,
    SEGMENT_NAMES,
    limb_direction_errors,
    robot_keypoints,
    summarize,
)


def standing_keypoints() -> np.ndarray:
    p = {
        "pelvis": (0, 0, 1.0),
        "left_shoulder": (0, 0.2, 1.5),
        "left_elbow": (0, 0.45, 1.5),
        "left_wrist": (0, 0.7, 1.5),
        "right_shoulder": (0, -0.2, 1.5),
        "right_elbow": (0, -0.2, 1.25),
        "right_wrist": (0.25, -0.2, 1.25),
        "left_hip": (0, 0.1, 0.95),
        "left_knee": (0, 0.1, 0.5),
        "left_ankle": (0, 0.1, 0.08),
        "right_hip": (0, -0.1, 0.95),
        "right_knee": (0.1, -0.1, 0.5),
        "right_ankle": (0, -0.1, 0.08),
    }
    out = np.zeros((13, 3))
    for name, xyz in p.items():
        out[KEYPOINT_INDEX[name]] = xyz
    return out


def test_known_angle_on_one_segment():
    human = standing_keypoints()
    robot = human.copy()
    # bend the left forearm by 30 degrees about the vertical, around the elbow
    elbow, wrist = KEYPOINT_INDEX["left_elbow"], KEYPOINT_INDEX["left_wrist"]
    rot = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    robot[wrist] = robot[elbow] + rot @ (human[wrist] - human[elbow])
    err = limb_direction_errors(human[None], robot[None])[0]
    assert err[SEGMENT_NAMES.index("left_forearm")] == np.float64(err.max())
    assert abs(err[SEGMENT_NAMES.index("left_forearm")] - 30.0) < 1e-9
    assert np.allclose(np.delete(err, SEGMENT_NAMES.index("left_forearm")), 0.0, atol=1e-6)


def test_heading_frame_and_scale_invariance():
    human = standing_keypoints()
    turn = Rotation.from_euler("z", 2.7).as_matrix()
    robot = 0.6 * human @ turn.T + np.array([3.0, -1.0, 0.2])
    assert np.allclose(limb_direction_errors(human[None], robot[None]), 0.0, atol=1e-6)
    # a tilt is not a heading change: it counts
    tilt = Rotation.from_euler("y", 20, degrees=True).as_matrix()
    err = limb_direction_errors(human[None], (human @ tilt.T)[None])[0]
    assert abs(err[SEGMENT_NAMES.index("torso")] - 20.0) < 1e-6


def test_summary_statistics():
    errors = np.arange(100, dtype=float).reshape(10, 10)[:, :9]
    s = summarize(errors)
    assert s["mean_limb_direction_error_deg"] == np.mean(errors)
    assert s["p95_limb_direction_error_deg"] == np.percentile(errors, 95)


def test_robot_keypoints_follow_the_pose():
    qpos = np.zeros((2, 36))
    qpos[:, 2], qpos[:, 3] = 0.79, 1.0
    qpos[1, 7 + 3] = 1.0  # left knee bent
    kp = robot_keypoints(qpos)
    assert kp.shape == (2, 13, 3)
    err = limb_direction_errors(kp[:1], kp[1:])[0]
    assert (
        err[SEGMENT_NAMES.index("left_shin")] > 50 and err[SEGMENT_NAMES.index("right_shin")] < 1e-6
    )
