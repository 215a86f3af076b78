"""Helpers shared by several test files (imported as `helpers`; not a test file itself)."""

from __future__ import annotations

import numpy as np

from humdex.frames import JOINT_INDEX, HumanFrame
from humdex.geometry import matrix_to_quat, quat_to_matrix
from humdex.retarget.body_config import BodyRetargetConfig, load_body_config


def human_frame_from_robot(qpos: np.ndarray, config: BodyRetargetConfig | None = None,
                           conventions: dict[str, np.ndarray] | None = None,
                           timestamp: float = 0.0) -> HumanFrame:
    """A synthetic "human" from a G1 pose: keypoints at the robot's keypoints, each mapped joint's
    orientation = the robot link's, times an optional per-joint convention rotation (a skeleton's
    own bone axes). Used to check that the IK recovers a known robot pose."""
    import mujoco

    from humdex.assets import load_g1
    from humdex.frames import CANONICAL_JOINTS

    config = config or load_body_config()
    model = load_g1()
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    n = len(CANONICAL_JOINTS)
    positions = np.full((n, 3), np.nan)
    quats = np.full((n, 4), np.nan)
    present = np.zeros(n, dtype=bool)
    pelvis = model.body("pelvis").id
    for name, body in config.keypoints.items():
        positions[JOINT_INDEX[name]] = data.xpos[model.body(body).id]
        present[JOINT_INDEX[name]] = True
    quats[JOINT_INDEX["pelvis"]] = data.xquat[pelvis]
    for body, joint in config.orientation_links.items():
        quats[JOINT_INDEX[joint]] = data.xquat[model.body(body).id]
        if joint not in config.keypoints:
            positions[JOINT_INDEX[joint]] = data.xpos[model.body(body).id]
            present[JOINT_INDEX[joint]] = True
    for joint, rot in (conventions or {}).items():
        j = JOINT_INDEX[joint]
        quats[j] = matrix_to_quat(quat_to_matrix(quats[j]) @ rot)
    return HumanFrame(timestamp, positions, quats, present)
