"""Rest-pose calibration: per-link rotation offsets between a source skeleton and the G1.

Skeletons disagree on what "zero rotation" means for each bone (a CMU upper arm at rest points
sideways with an identity rotation, a Mixamo one has its own axes, the G1's links have theirs), so
offsets are computed, never typed in. At the calibration frame (the BVH zero pose, or any frame
the user picks, e.g. a T-pose) the robot is posed onto the human by a positions/bone-directions
only IK, then for every mapped link `offset_i = R_human_i^-1 R_robot_i`. At run time the link's
target is `R_human_i(t) offset_i`. Nothing here depends on the source skeleton's conventions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from humdex.errors import SkeletonError
from humdex.frames import JOINT_INDEX, HumanFrame
from humdex.geometry import quat_to_matrix
from humdex.retarget.metrics import KEYPOINTS, heading_yaw, human_keypoints, segment_matrix


@dataclass
class Calibration:
    """Everything the retargeter learns from the calibration pose (see module docstring)."""

    #: robot body name -> (3, 3) offset R_human^-1 R_robot, for links whose human joint is present
    link_offsets: dict[str, np.ndarray]
    #: (3, 3) offset of the pelvis: the robot root is R_human_pelvis @ pelvis_offset
    pelvis_offset: np.ndarray
    #: robot segment lengths (9,), metres, in metrics.SEGMENTS order
    robot_segment_lengths: np.ndarray
    #: human segment lengths (9,) at the calibration pose, source units after conversion (m)
    human_segment_lengths: np.ndarray
    #: human-to-robot scale per limb group
    scale: dict[str, float]
    #: joint positions (29,) of the robot posed like the human at the calibration frame
    q_calibration: np.ndarray
    #: the human ankle / toe heights when a foot is flat on the floor (world z); None: estimated
    floor_z: float | None = None
    floor_toe_z: float | None = None
    #: whether the skeleton has toe joints (then the lower of ankle and toe meets the floor)
    toes: bool = False


def human_segment_lengths(keypoints: np.ndarray) -> np.ndarray:
    """Lengths (..., 9) of the metric's segments from keypoints (..., 13, 3)."""
    return np.linalg.norm(np.einsum("sk,...kd->...sd", segment_matrix(), keypoints), axis=-1)


def limb_scales(
    robot_lengths: np.ndarray,
    human_lengths: np.ndarray,
    factors: dict[str, float],
    height: float | None = None,
    robot_height: float | None = None,
) -> dict[str, float]:
    """Human-to-robot scale of arms, legs and torso: segment-length ratios (or robot/operator
    height when the operator's height is given), times the configured per-limb factors."""
    groups = {"arm": [0, 1, 2, 3], "leg": [4, 5, 6, 7], "torso": [8]}
    scales = {}
    for group, idx in groups.items():
        if height is not None and robot_height is not None:
            base = robot_height / height
        else:
            base = float(np.sum(robot_lengths[idx]) / max(np.sum(human_lengths[idx]), 1e-9))
        scales[group] = base * factors[group]
    return scales


def check_calibration_pose(rest: HumanFrame) -> None:
    """Raise a clear error when the calibration pose lacks a joint the retargeter needs."""
    missing = [name for name in KEYPOINTS if not rest.present[JOINT_INDEX[name]]]
    if missing:
        raise SkeletonError(f"calibration pose lacks the canonical joints: {', '.join(missing)}")
    if not rest.is_finite():
        raise SkeletonError("calibration pose has non-finite joint positions or rotations")
    lengths = human_segment_lengths(human_keypoints(rest.positions[None]))[0]
    if np.any(lengths < 1e-4):
        raise SkeletonError(
            "calibration pose has a zero-length limb; pick another calibration frame"
        )


def is_standing_pose(frame: HumanFrame, min_cos: float = 0.7) -> bool:
    """True when a pose can serve as calibration: torso up, both legs down (world z).

    Some files' zero pose is not a standing human (Bandai-Namco's lies along an axis and folds the
    legs onto the torso; the root rotation stands it up); such a pose gives meaningless offsets.
    """
    if not frame.is_finite():
        return False
    p = frame.positions
    kp = p[[JOINT_INDEX[k] for k in KEYPOINTS]]
    torso = 0.5 * (kp[1] + kp[4]) - kp[0]
    legs = [kp[9] - kp[7], kp[12] - kp[10]]
    up = [torso / max(np.linalg.norm(torso), 1e-12)] + [
        -v / max(np.linalg.norm(v), 1e-12) for v in legs
    ]
    return bool(all(u[2] >= min_cos for u in up))


def choose_calibration_frame(motion) -> tuple[HumanFrame, str]:
    """The motion's zero pose when it is a standing pose, else its first standing frame.

    Returns the frame and a short description ("rest pose" or "frame N") for reports.
    """
    rest = getattr(motion, "rest", None)
    if rest is not None and is_standing_pose(rest):
        return rest, "rest pose"
    for i in range(len(motion)):
        frame = motion.frame(i)
        if is_standing_pose(frame):
            return frame, f"frame {i}"
    raise SkeletonError(
        "no standing pose to calibrate on (zero pose and every frame fail the "
        "torso-up/legs-down check); give a calibration frame explicitly"
    )


def human_heading(positions: np.ndarray) -> np.ndarray:
    """Heading yaw (...,) of canonical joint positions (..., J, 3)."""
    return heading_yaw(human_keypoints(positions))


def foot_yaw(rest: HumanFrame, side: str, default: float) -> float:
    """Heading of a foot (ankle -> toe on the ground plane), or `default` without a toe joint."""
    toe, ankle = JOINT_INDEX[f"{side}_toe"], JOINT_INDEX[f"{side}_ankle"]
    if not rest.present[toe]:
        return default
    v = rest.positions[toe] - rest.positions[ankle]
    if np.hypot(v[0], v[1]) < 1e-6 or not np.isfinite(v).all():
        return default
    return float(np.arctan2(v[1], v[0]))


def compute_offsets(
    human_quats: dict[str, np.ndarray], robot_mats: dict[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """offset_i = R_human_i^-1 R_robot_i for every link present in both (quaternions wxyz in)."""
    offsets = {}
    for body, quat in human_quats.items():
        r_h = quat_to_matrix(quat)
        offsets[body] = r_h.T @ robot_mats[body]
    return offsets
