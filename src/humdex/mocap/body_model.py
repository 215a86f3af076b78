"""A canonical human skeleton: the tree of CANONICAL_JOINTS, its rest (T-pose) offsets and forward
kinematics from local joint rotations.

Sources that stream *local* rotations (SlimeVR over VMC, the synthetic operator) need bone
lengths to place joints; they come from a calibration (measured T-pose) or are scaled from the
operator's height with average human proportions, so that one set of code serves both.

Frame: world Z-up, right-handed, the operator faces +X and their left is +Y; quaternions wxyz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from humdex.frames import CANONICAL_JOINTS, JOINT_INDEX, HumanFrame
from humdex.geometry import quat_mul_scalar, quat_normalize_scalar, quat_rotate_scalar

#: Parent of each canonical joint (None for the root).
PARENTS: dict[str, str | None] = {
    "pelvis": None,
    "spine": "pelvis",
    "chest": "spine",
    "neck": "chest",
    "head": "neck",
    "left_shoulder": "chest",
    "left_elbow": "left_shoulder",
    "left_wrist": "left_elbow",
    "right_shoulder": "chest",
    "right_elbow": "right_shoulder",
    "right_wrist": "right_elbow",
    "left_hip": "pelvis",
    "left_knee": "left_hip",
    "left_ankle": "left_knee",
    "left_toe": "left_ankle",
    "right_hip": "pelvis",
    "right_knee": "right_hip",
    "right_ankle": "right_knee",
    "right_toe": "right_ankle",
}

#: T-pose offset of each joint from its parent, as a fraction of body height (left side; the
#: right side mirrors Y). Average adult proportions (Drillis & Contini segment ratios, rounded).
_REST_FRACTIONS: dict[str, tuple[float, float, float]] = {
    "pelvis": (0.0, 0.0, 0.55),
    "spine": (0.0, 0.0, 0.06),
    "chest": (0.0, 0.0, 0.12),
    "neck": (0.0, 0.0, 0.10),
    "head": (0.0, 0.0, 0.07),
    "left_shoulder": (0.0, 0.10, 0.08),
    "left_elbow": (0.0, 0.17, 0.0),
    "left_wrist": (0.0, 0.15, 0.0),
    "left_hip": (0.0, 0.055, -0.04),
    "left_knee": (0.0, 0.0, -0.245),
    "left_ankle": (0.0, 0.0, -0.225),
    "left_toe": (0.08, 0.0, -0.035),
}

DEFAULT_HEIGHT_M = 1.75

#: Joints in an order where every parent precedes its children (CANONICAL_JOINTS already is).
_ORDER = tuple(CANONICAL_JOINTS)
_PARENT_INDEX = np.array(
    [-1 if (p := PARENTS[j]) is None else JOINT_INDEX[p] for j in _ORDER], dtype=np.int64
)


def _mirror(name: str) -> str:
    return name.replace("right_", "left_")


def rest_offsets_from_height(height_m: float = DEFAULT_HEIGHT_M) -> np.ndarray:
    """(J, 3) T-pose offsets from each joint's parent (the root's is its position) for a person
    of `height_m`, using average proportions."""
    offsets = np.zeros((len(_ORDER), 3))
    for i, name in enumerate(_ORDER):
        fx, fy, fz = _REST_FRACTIONS[_mirror(name)]
        if name.startswith("right_"):
            fy = -fy
        offsets[i] = (fx * height_m, fy * height_m, fz * height_m)
    return offsets


def rest_offsets_from_positions(positions: np.ndarray) -> np.ndarray:
    """Offsets of a measured T-pose (global (J, 3) positions, e.g. from a calibration frame)."""
    positions = np.asarray(positions, dtype=float)
    offsets = positions.copy()
    has_parent = _PARENT_INDEX >= 0
    offsets[has_parent] = positions[has_parent] - positions[_PARENT_INDEX[has_parent]]
    return offsets


def bone_lengths(offsets: np.ndarray) -> dict[str, float]:
    """Length of the bone ending at each non-root joint."""
    return {j: float(np.linalg.norm(offsets[i])) for i, j in enumerate(_ORDER) if PARENTS[j]}


_PARENTS_LIST = _PARENT_INDEX.tolist()


@dataclass
class Skeleton:
    """Rest offsets of the canonical tree; `fk` places the joints for given local rotations."""

    offsets: np.ndarray  # (J, 3)

    def __post_init__(self) -> None:
        self.offsets = np.asarray(self.offsets, dtype=float)
        self._offsets_list = self.offsets.tolist()

    @classmethod
    def from_height(cls, height_m: float = DEFAULT_HEIGHT_M) -> Skeleton:
        return cls(rest_offsets_from_height(height_m))

    def fk(
        self, local_quats: np.ndarray, root_position: np.ndarray, timestamp: float = 0.0
    ) -> HumanFrame:
        """Global HumanFrame from (J, 4) local rotations (each relative to its parent's frame,
        identity = T-pose) and the root (pelvis) world position."""
        # plain floats: per-joint NumPy calls on 4-vectors cost more than the arithmetic
        lq = (
            local_quats
            if isinstance(local_quats, list)
            else np.asarray(local_quats, dtype=float).tolist()
        )
        off = self._offsets_list
        quats: list = [None] * len(_ORDER)
        positions: list = [None] * len(_ORDER)
        for i, p in enumerate(_PARENTS_LIST):
            if p < 0:
                quats[i] = quat_normalize_scalar(lq[i])
                positions[i] = [float(x) for x in root_position]
            else:
                quats[i] = quat_normalize_scalar(quat_mul_scalar(quats[p], lq[i]))
                r = quat_rotate_scalar(quats[p], off[i])
                pp = positions[p]
                positions[i] = [pp[0] + r[0], pp[1] + r[1], pp[2] + r[2]]
        return HumanFrame(
            timestamp, np.array(positions), np.array(quats), np.ones(len(_ORDER), dtype=bool)
        )
