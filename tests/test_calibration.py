"""Rest-pose calibration: offsets are computed (any bone convention, any heading), not typed in."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import shared_path
from helpers import human_frame_from_robot
from humdex.errors import SkeletonError
from humdex.frames import JOINT_INDEX, HumanFrame
from humdex.retarget import calibration as cal
from humdex.retarget.body import Q_STAND, BodyRetargeter
from humdex.retarget.metrics import human_keypoints, limb_direction_errors, robot_keypoints

JOINTS = [
    "pelvis",
    "chest",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_hip",
    "right_knee",
    "right_ankle",
]


def _qpos(q, yaw=0.0, z=0.793):
    out = np.zeros(36)
    out[2] = z
    out[3:7] = Rotation.from_euler("z", yaw).as_quat()[[3, 0, 1, 2]]
    out[7:] = q
    return out


@pytest.fixture(scope="module")
def retargeter():
    return BodyRetargeter()


def test_offsets_undo_any_bone_convention(retargeter):
    conventions = {j: Rotation.random(random_state=i).as_matrix() for i, j in enumerate(JOINTS)}
    rest = human_frame_from_robot(_qpos(np.zeros(29)), conventions=conventions)
    c = retargeter.calibrate(rest)
    assert np.abs(c.q_calibration).max() < 1e-3  # the robot is posed like the human
    for body, joint in retargeter.config.orientation_links.items():
        if body in retargeter.config.flat_at_calibration:
            continue
        assert np.allclose(c.link_offsets[body], conventions[joint].T, atol=1e-3), body
    assert np.allclose(c.pelvis_offset, conventions["pelvis"].T, atol=1e-6)


def test_rotated_rest_pose_gives_the_same_motion(retargeter):
    """The same human facing another way at calibration (and in motion) retargets alike."""
    conventions = {
        j: Rotation.random(random_state=10 + i).as_matrix() for i, j in enumerate(JOINTS)
    }
    q = Q_STAND.copy()
    q[15:18] = [-0.6, 0.5, 0.2]
    results = []
    for yaw in (0.0, 2.0):
        rest = human_frame_from_robot(_qpos(np.zeros(29), yaw), conventions=conventions)
        retargeter.calibrate(rest, floor_z=float(rest.position("left_ankle")[2]))
        human = human_frame_from_robot(_qpos(q, yaw + 0.3, z=0.76), conventions=conventions)
        out = retargeter.retarget(human)
        err = limb_direction_errors(
            human_keypoints(human.positions[None]), robot_keypoints(out[None])
        )
        assert err.max() < 1.5
        results.append(out[7:])
    assert np.allclose(results[0], results[1], atol=1e-3)


def test_a_pose_calibration_frame(retargeter):
    """Calibrating on an arms-down pose (not the zero pose) also works."""
    a_pose = np.zeros(29)
    a_pose[[16, 23]] = [0.3, -0.3]
    a_pose[[18, 25]] = 0.3
    rest = human_frame_from_robot(_qpos(a_pose))
    c = retargeter.calibrate(rest)
    assert np.abs(c.q_calibration[15:29] - a_pose[15:29]).max() < 0.05


def test_bad_calibration_poses_fail_clearly(retargeter):
    rest = human_frame_from_robot(_qpos(np.zeros(29)))
    rest.present = rest.present.copy()
    rest.present[JOINT_INDEX["left_knee"]] = False
    with pytest.raises(SkeletonError, match="left_knee"):
        retargeter.calibrate(rest)


def test_zero_pose_that_is_not_standing_is_replaced_by_a_frame():
    from humdex.mocap.bvh import load_bvh_motion

    motion = load_bvh_motion(shared_path("data", "mocap", "bandai1_bow_active_001.bvh"))
    assert not cal.is_standing_pose(motion.rest)
    frame, where = cal.choose_calibration_frame(motion)
    assert where.startswith("frame ") and cal.is_standing_pose(frame)
    cmu = load_bvh_motion(shared_path("data", "mocap", "cmu_01_01.bvh"))
    assert cal.choose_calibration_frame(cmu)[1] == "rest pose"


def test_foot_yaw_falls_back_when_the_foot_has_no_length():
    frame = HumanFrame(0.0, np.zeros((19, 3)), np.tile([1.0, 0, 0, 0], (19, 1)))
    assert cal.foot_yaw(frame, "left", 0.7) == 0.7
