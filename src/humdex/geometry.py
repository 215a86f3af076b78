"""Rotations in one place: unit quaternions (w, x, y, z), rotation matrices, Euler angles, yaw.

Array functions broadcast over leading axes. The `*_scalar` functions take and return plain
Python floats: they are for code that handles one quaternion per control tick, where a chain of
NumPy calls on 4-element arrays costs more than the arithmetic. Euler angles follow the ZYX
(yaw, pitch, roll) convention that TWIST2's observation and command use.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "IDENTITY_QUAT",
    "axis_rotation",
    "matrix_to_quat",
    "quat_conjugate",
    "quat_from_axis_angle",
    "quat_mul",
    "quat_mul_scalar",
    "quat_normalize_scalar",
    "quat_rotate",
    "quat_rotate_scalar",
    "quat_to_matrix",
    "roll_pitch_yaw",
    "roll_pitch_yaw_scalar",
    "rotation_error",
    "rpy_matrix",
    "wrap_angle",
    "wrap_angle_scalar",
    "yaw_matrix",
]

#: The identity rotation as a wxyz quaternion.
IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


def _bilinear_forms(entries) -> np.ndarray:
    """(16, n): row a*4+b, column k holds the coefficient of u_a v_b in output k, for
    `entries[k]` a list of (a, b, coefficient) terms."""
    forms = np.zeros((4, 4, len(entries)))
    for k, terms in enumerate(entries):
        for a, b, c in terms:
            forms[a, b, k] += c
    return forms.reshape(16, len(entries))


def _symmetric(entries) -> list[list[tuple[int, int, float]]]:
    """Split each term symmetrically, so the forms of u u^T give the same result either way."""
    return [[t for a, b, c in terms for t in ((a, b, c / 2), (b, a, c / 2))] for terms in entries]


_W, _X, _Y, _Z = range(4)
#: R_ij of a unit quaternion as quadratic forms in its components (R_00 = ww + xx - yy - zz).
_MATRIX_FORMS = _bilinear_forms(
    _symmetric(
        (
            ((_W, _W, 1), (_X, _X, 1), (_Y, _Y, -1), (_Z, _Z, -1)),
            ((_X, _Y, 2), (_W, _Z, -2)),
            ((_X, _Z, 2), (_W, _Y, 2)),
            ((_X, _Y, 2), (_W, _Z, 2)),
            ((_W, _W, 1), (_X, _X, -1), (_Y, _Y, 1), (_Z, _Z, -1)),
            ((_Y, _Z, 2), (_W, _X, -2)),
            ((_X, _Z, 2), (_W, _Y, -2)),
            ((_Y, _Z, 2), (_W, _X, 2)),
            ((_W, _W, 1), (_X, _X, -1), (_Y, _Y, -1), (_Z, _Z, 1)),
        )
    )
)
#: The Hamilton product a * b as bilinear forms in (a, b).
_PRODUCT_FORMS = _bilinear_forms(
    (
        ((_W, _W, 1), (_X, _X, -1), (_Y, _Y, -1), (_Z, _Z, -1)),
        ((_W, _X, 1), (_X, _W, 1), (_Y, _Z, 1), (_Z, _Y, -1)),
        ((_W, _Y, 1), (_X, _Z, -1), (_Y, _W, 1), (_Z, _X, 1)),
        ((_W, _Z, 1), (_X, _Y, 1), (_Y, _X, -1), (_Z, _W, 1)),
    )
)


def _quat_candidates() -> np.ndarray:
    """(9, 16): the flattened matrix R -> the linear part of the symmetric 4x4 matrix K whose
    row b is 4 q_b q (plus the identity). Row b is accurate when q_b is the largest component."""
    k = np.zeros((3, 3, 4, 4))
    tr = [(0, 0, 1), (1, 1, 1), (2, 2, 1)]
    diag = {
        0: tr,
        1: [(0, 0, 1), (1, 1, -1), (2, 2, -1)],
        2: [(0, 0, -1), (1, 1, 1), (2, 2, -1)],
        3: [(0, 0, -1), (1, 1, -1), (2, 2, 1)],
    }
    for b, terms in diag.items():
        for i, j, c in terms:
            k[i, j, b, b] += c
    off = {
        (0, 1): [(2, 1, 1), (1, 2, -1)],
        (0, 2): [(0, 2, 1), (2, 0, -1)],
        (0, 3): [(1, 0, 1), (0, 1, -1)],
        (1, 2): [(0, 1, 1), (1, 0, 1)],
        (1, 3): [(0, 2, 1), (2, 0, 1)],
        (2, 3): [(1, 2, 1), (2, 1, 1)],
    }
    for (a, b), terms in off.items():
        for i, j, c in terms:
            k[i, j, a, b] += c
            k[i, j, b, a] += c
    return k.reshape(9, 16)


_QUAT_CANDIDATES = _quat_candidates()
_CANDIDATE_OFFSET = np.eye(4).reshape(16)
_CONJUGATE = np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) wxyz, normalised first, -> rotation matrices (..., 3, 3).

    One outer product and one matrix product instead of a score of elementwise calls."""
    q = np.asarray(q, dtype=float)
    q = q / np.sqrt((q * q).sum(axis=-1, keepdims=True))
    outer = (q[..., :, None] * q[..., None, :]).reshape((*q.shape[:-1], 16))
    return (outer @ _MATRIX_FORMS).reshape((*q.shape[:-1], 3, 3))


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) wxyz with w >= 0.

    Each quaternion is read from the row of K (see `_quat_candidates`) with the largest
    diagonal entry, so it stays accurate near half turns."""
    r = np.asarray(r, dtype=float)
    lead = r.shape[:-2]
    k = (r.reshape(-1, 9) @ _QUAT_CANDIDATES + _CANDIDATE_OFFSET).reshape(-1, 4, 4)
    best = np.argmax(k[:, [0, 1, 2, 3], [0, 1, 2, 3]], axis=1)
    q = k[np.arange(len(k)), best]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0) / np.sqrt((q * q).sum(axis=1, keepdims=True))
    return q.reshape((*lead, 4))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions (..., 4) wxyz (broadcast against each other)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    outer = a[..., :, None] * b[..., None, :]
    return outer.reshape((*outer.shape[:-2], 16)) @ _PRODUCT_FORMS


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugates of quaternions (..., 4): the inverse rotation of a unit quaternion."""
    return np.asarray(q, dtype=float) * _CONJUGATE


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + q[..., :1] * t + np.cross(u, t)


def quat_from_axis_angle(axis, angle: float) -> np.ndarray:
    """The (4,) quaternion of a rotation by `angle` (rad) about `axis` (any length but zero)."""
    axis = np.asarray(axis, dtype=float)
    half = 0.5 * angle
    return np.concatenate([[np.cos(half)], np.sin(half) * axis / np.linalg.norm(axis)])


def quat_mul_scalar(a, b) -> list[float]:
    """Hamilton product of two 4-sequences of floats (wxyz)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def quat_rotate_scalar(q, v) -> list[float]:
    """Rotate the 3-sequence v by the unit quaternion q (4-sequence, wxyz)."""
    w, x, y, z = q
    tx, ty, tz = 2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])
    return [
        v[0] + w * tx + y * tz - z * ty,
        v[1] + w * ty + z * tx - x * tz,
        v[2] + w * tz + x * ty - y * tx,
    ]


def quat_normalize_scalar(q) -> list[float]:
    """q / |q| for a 4-sequence of floats."""
    n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) ** 0.5
    return [q[0] / n, q[1] / n, q[2] / n, q[3] / n]


def roll_pitch_yaw(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) wxyz, normalised first, -> (..., 3) roll, pitch, yaw (ZYX)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def roll_pitch_yaw_scalar(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """`roll_pitch_yaw` of one quaternion given as floats; NaN in gives NaN out (no exception),
    and so does the zero quaternion."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        return math.nan, math.nan, math.nan
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    sin_pitch = 2 * (w * y - z * x)
    pitch = math.asin(sin_pitch if -1.0 <= sin_pitch <= 1.0 else math.copysign(1.0, sin_pitch))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angles (rad) wrapped to (-pi, pi]."""
    return -(np.mod(-np.asarray(a, dtype=float) + np.pi, 2 * np.pi) - np.pi)


def wrap_angle_scalar(a: float) -> float:
    """`wrap_angle` of one float."""
    return -(((-a + math.pi) % (2 * math.pi)) - math.pi)


def yaw_matrix(yaw: np.ndarray | float) -> np.ndarray:
    """Rotations about world z, (...,) angles -> (..., 3, 3)."""
    return axis_rotation(2, yaw)


def axis_rotation(axis: int, angles: np.ndarray | float) -> np.ndarray:
    """Rotations by `angles` (rad, any shape) about the x (0), y (1) or z (2) axis -> (..., 3, 3)."""
    angles = np.asarray(angles, dtype=float)
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros((*angles.shape, 3, 3))  # filled in place: cheaper than stacking nine parts
    i, k = ((1, 2), (2, 0), (0, 1))[axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., k, k] = c
    out[..., i, k] = -s
    out[..., k, i] = s
    return out


def rpy_matrix(rpy) -> np.ndarray:
    """(3, 3) rotation of URDF roll, pitch, yaw (fixed axes): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Rotation vectors (K, 3) of target @ current^T, world frame (angles in [0, pi))."""
    r = np.einsum("kij,klj->kil", target, current)
    v = 0.5 * np.stack(
        [r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1
    )
    s = np.linalg.norm(v, axis=1)
    c = 0.5 * (r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2] - 1.0)
    angle = np.arctan2(s, c)
    scale = np.where(s > 1e-9, angle / np.maximum(s, 1e-12), 1.0)
    return v * scale[:, None]
