"""Posture fidelity of a retargeting: the limb-direction error.

For each frame and each of 9 segments (upper arm, forearm, thigh, shin on both sides, pelvis to
mid-shoulder) the angle between the human segment and the robot segment, each expressed in its own
heading frame (up = world up, lateral = left hip minus right hip on the ground plane). Directions
only, so the measure is scale-invariant: it judges the posture, not the scaling. On the robot the
upper arms and thighs start at the joints they swing out about (shoulder- and hip-roll links in
the default config; see body_default.yaml).

Also here: the height of the robot's soles above the floor (feet that float or sink).
"""

from __future__ import annotations

import numpy as np

from humdex.frames import REQUIRED_JOINTS

#: Keypoints the metric reads, in this order (canonical joint names; see frames.CANONICAL_JOINTS).
KEYPOINTS: tuple[str, ...] = REQUIRED_JOINTS
KEYPOINT_INDEX = {name: i for i, name in enumerate(KEYPOINTS)}

#: The 9 segments (from, to); "mid_shoulder" is the midpoint of the two shoulders.
SEGMENTS: tuple[tuple[str, str], ...] = (
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
    ("pelvis", "mid_shoulder"),
)
SEGMENT_NAMES: tuple[str, ...] = (
    "left_upper_arm",
    "left_forearm",
    "right_upper_arm",
    "right_forearm",
    "left_thigh",
    "left_shin",
    "right_thigh",
    "right_shin",
    "torso",
)


def segment_matrix() -> np.ndarray:
    """(9, 13) coefficients C with segment vectors = C @ keypoints (linear, so IK can use it too)."""
    c = np.zeros((len(SEGMENTS), len(KEYPOINTS)))
    for s, (a, b) in enumerate(SEGMENTS):
        c[s, KEYPOINT_INDEX[a]] -= 1.0
        if b == "mid_shoulder":
            c[s, KEYPOINT_INDEX["left_shoulder"]] += 0.5
            c[s, KEYPOINT_INDEX["right_shoulder"]] += 0.5
        else:
            c[s, KEYPOINT_INDEX[b]] += 1.0
    return c


def heading_yaw(keypoints: np.ndarray) -> np.ndarray:
    """Yaw (rad) of the heading frame whose lateral axis is left hip - right hip on the ground.

    keypoints (..., 13, 3) -> (...). Forward is lateral x up.
    """
    lateral = (
        keypoints[..., KEYPOINT_INDEX["left_hip"], :]
        - keypoints[..., KEYPOINT_INDEX["right_hip"], :]
    )
    return np.arctan2(-lateral[..., 0], lateral[..., 1])


def pelvis_yaw(qpos: np.ndarray) -> np.ndarray:
    """Heading yaw (T,) of G1 qpos (T, 36) from the pelvis orientation: the heading of the hip
    pitch joints, which sit on the pelvis. The roll-link hip keypoints swing 3 cm fore and aft
    with hip pitch, so their left-right line would turn the heading frame with every stride."""
    quat = np.atleast_2d(np.asarray(qpos, dtype=float))[:, 3:7]
    w, x, y, z = quat.T
    # lateral axis = R[:, 1] of the pelvis; yaw = atan2(-R[0, 1], R[1, 1]) as in heading_yaw
    r01 = 2 * (x * y - w * z)
    r11 = 1 - 2 * (x * x + z * z)
    return np.arctan2(-r01, r11)


def segments_in_heading_frame(keypoints: np.ndarray, yaw: np.ndarray | None = None) -> np.ndarray:
    """Unit segment vectors (..., 9, 3) expressed in each frame's own heading frame (its yaw
    from the hips, or given)."""
    keypoints = np.asarray(keypoints, dtype=float)
    vectors = np.einsum("sk,...kd->...sd", segment_matrix(), keypoints)
    yaw = (heading_yaw(keypoints) if yaw is None else np.asarray(yaw, dtype=float))[..., None]
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = vectors[..., 0], vectors[..., 1]
    local = np.stack([c * x + s * y, -s * x + c * y, vectors[..., 2]], axis=-1)
    norm = np.linalg.norm(local, axis=-1, keepdims=True)
    return local / np.maximum(norm, 1e-12)


def limb_direction_errors(
    human: np.ndarray, robot: np.ndarray, robot_yaw: np.ndarray | None = None
) -> np.ndarray:
    """Angle in degrees (T, 9) between human and robot segments, keypoints (T, 13, 3) each;
    `robot_yaw` (T,) is the robot's heading (pelvis_yaw of its qpos), else taken from its hips."""
    h = segments_in_heading_frame(human)
    r = segments_in_heading_frame(robot, robot_yaw)
    cos = np.clip(np.sum(h * r, axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def summarize(errors: np.ndarray) -> dict[str, float]:
    """Mean and 95th percentile (degrees) over all frames and segments."""
    errors = np.asarray(errors, dtype=float)
    return {
        "mean_limb_direction_error_deg": float(np.mean(errors)),
        "p95_limb_direction_error_deg": float(np.percentile(errors, 95)),
    }


def human_keypoints(positions: np.ndarray) -> np.ndarray:
    """Canonical joint positions (T, J, 3) (frames.CANONICAL_JOINTS order) -> keypoints (T, 13, 3)."""
    from humdex.frames import JOINT_INDEX

    return np.asarray(positions)[..., [JOINT_INDEX[name] for name in KEYPOINTS], :]


def robot_limb_errors(
    human_positions: np.ndarray, qpos: np.ndarray, keypoint_bodies: dict[str, str] | None = None
) -> np.ndarray:
    """limb_direction_errors (T, 9) of a retargeting: canonical joint positions (T, J, 3) of the
    human against the G1 qpos (T, 36), the robot in its pelvis heading frame."""
    return limb_direction_errors(
        human_keypoints(human_positions), robot_keypoints(qpos, keypoint_bodies), pelvis_yaw(qpos)
    )


def robot_keypoints(qpos: np.ndarray, keypoint_bodies: dict[str, str] | None = None) -> np.ndarray:
    """Forward kinematics of G1 qpos (T, 36) -> keypoint positions (T, 13, 3) in the world.

    `keypoint_bodies` maps each keypoint to a robot body (default: the retargeter's default config).
    """
    import mujoco

    from humdex.assets import load_g1

    if keypoint_bodies is None:
        from humdex.retarget.body_config import load_body_config

        keypoint_bodies = load_body_config().keypoints
    model = load_g1()
    data = mujoco.MjData(model)
    ids = [model.body(keypoint_bodies[name]).id for name in KEYPOINTS]
    qpos = np.atleast_2d(np.asarray(qpos, dtype=float))
    out = np.empty((len(qpos), len(KEYPOINTS), 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[t] = data.xpos[ids]
    return out


def sole_geoms(model) -> np.ndarray:
    """(2, n) ids of the contact spheres under the left and right G1 feet (ankle-roll links)."""
    import mujoco

    ids = []
    for side in ("left", "right"):
        body = model.body(f"{side}_ankle_roll_link").id
        ids.append(
            [
                g
                for g in range(model.ngeom)
                if model.geom_bodyid[g] == body
                and model.geom_contype[g]
                and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
            ]
        )
    if not ids[0] or len(ids[0]) != len(ids[1]):
        raise ValueError("expected the same contact spheres under both G1 feet")
    return np.array(ids, dtype=int)


def sole_heights(qpos: np.ndarray) -> np.ndarray:
    """Height (T, 2) of the lowest contact sphere under each G1 foot (left, right), floor z = 0."""
    import mujoco

    from humdex.assets import load_g1

    model = load_g1()
    data = mujoco.MjData(model)
    ids = sole_geoms(model)
    radii = model.geom_size[ids, 0]
    qpos = np.atleast_2d(np.asarray(qpos, dtype=float))
    out = np.empty((len(qpos), 2))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[t] = (data.geom_xpos[ids, 2] - radii).min(axis=1)
    return out
