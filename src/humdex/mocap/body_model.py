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
    [-1 if PARENTS[j] is None else JOINT_INDEX[PARENTS[j]] for j in _ORDER], dtype=np.int64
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


# --- quaternion helpers (wxyz), vectorised over leading axes -------------------------------

def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vector(s) v by unit quaternion(s) q."""
    q = np.asarray(q, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    v = np.asarray(v, dtype=float)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_from_axis_angle(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    half = 0.5 * angle
    return np.concatenate([[np.cos(half)], np.sin(half) * axis])


IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
_PARENTS_LIST = _PARENT_INDEX.tolist()


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw]


def _qrot(q, v):
    w, x, y, z = q
    tx, ty, tz = 2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])
    return [v[0] + w * tx + y * tz - z * ty, v[1] + w * ty + z * tx - x * tz,
            v[2] + w * tz + x * ty - y * tx]


def _normalized(q):
    n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) ** 0.5
    return [q[0] / n, q[1] / n, q[2] / n, q[3] / n]


@dataclass
class Skeleton:
    """Rest offsets of the canonical tree; `fk` places the joints for given local rotations."""

    offsets: np.ndarray  # (J, 3)

    def __post_init__(self) -> None:
        self.offsets = np.asarray(self.offsets, dtype=float)
        self._offsets_list = self.offsets.tolist()

    @classmethod
    def from_height(cls, height_m: float = DEFAULT_HEIGHT_M) -> "Skeleton":
        return cls(rest_offsets_from_height(height_m))

    def fk(self, local_quats: np.ndarray, root_position: np.ndarray, timestamp: float = 0.0
           ) -> HumanFrame:
        """Global HumanFrame from (J, 4) local rotations (each relative to its parent's frame,
        identity = T-pose) and the root (pelvis) world position."""
        # plain floats: ~10x faster than per-joint numpy calls for 19 joints
        lq = local_quats if isinstance(local_quats, list) else np.asarray(
            local_quats, dtype=float).tolist()
        off = self._offsets_list
        quats: list = [None] * len(_ORDER)
        positions: list = [None] * len(_ORDER)
        for i, p in enumerate(_PARENTS_LIST):
            if p < 0:
                quats[i] = _normalized(lq[i])
                positions[i] = [float(x) for x in root_position]
            else:
                quats[i] = _normalized(_qmul(quats[p], lq[i]))
                r = _qrot(quats[p], off[i])
                pp = positions[p]
                positions[i] = [pp[0] + r[0], pp[1] + r[1], pp[2] + r[2]]
        n = len(_ORDER)
        positions = np.array(positions)
        quats = np.array(quats)
        return HumanFrame(timestamp, positions, quats, np.ones(n, dtype=bool))
