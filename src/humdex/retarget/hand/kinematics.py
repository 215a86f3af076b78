"""Fast batched forward kinematics of the Wuji fingertips in NumPy, with analytic Jacobians.

MuJoCo is exact but costs a Python call per configuration; the optimizer needs fingertips and
their Jacobians in tens of microseconds per iteration, and the dataset needs them for 10^5 poses
at once. Every Wuji joint turns about +-y of its own frame, so the link rotation of joint k is
F_k Ry(q_k) = F_k + sin(q) F_k K + (1 - cos q) F_k K^2 (Rodrigues, K = [e_y]x) with F_k fixed by
the kinematic table: all 20 link steps come from three precomputed arrays in one expression, the
five fingers side by side as arrays of shape (..., 5, 4, 3, 3).
"""

from __future__ import annotations

import numpy as np

from humdex.assets.wuji import WUJI_TABLE, check_side, rpy_matrix, wuji_joint_limits
from humdex.errors import HumdexError

_CYCLE = [1, 2, 0]  # cross(a, b) = a[1,2,0] * b[2,0,1] - a[2,0,1] * b[1,2,0]
_CYCLE2 = [2, 0, 1]


class WujiHandKinematics:
    """Fingertip positions (palm frame, metres) of one Wuji hand from its 20 joint angles."""

    def __init__(self, side: str):
        self.side = check_side(side)
        table = WUJI_TABLE[side]
        sign = np.array([[j.axis_sign for j in f[:4]] for f in table])  # (5,4)
        fixed = np.array([[rpy_matrix(j.rpy) for j in f[:4]] for f in table])  # (5,4,3,3)
        skew_y = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
        self._sign = sign
        self._fixed = fixed
        # A joint with axis -y turns by -q: fold the sign into the sine term.
        self._fixed_k = (fixed @ skew_y) * sign[..., None, None]
        self._fixed_k2 = fixed @ skew_y @ skew_y
        self._base = np.array([f[0].xyz for f in table])  # (5,3) joint1 in the palm
        # Offsets expressed in link k: next joint origin (k < 3) or the tip (k = 3).
        self._offsets = np.array([[f[k + 1].xyz if k < 3 else f[4].xyz for k in range(4)]
                                  for f in table])  # (5,4,3)
        self.lower, self.upper = wuji_joint_limits(side)

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the 20 joints, radians."""
        return self.lower, self.upper

    def _chain(self, q: np.ndarray):
        """Link rotations (...,5,4,3,3) and joint origins + tip (...,5,5,3) for q (...,20)."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (20,):
            raise HumdexError(f"Wuji joint vector must end in 20 values, got shape {q.shape}")
        angles = q.reshape(q.shape[:-1] + (5, 4, 1, 1))
        steps = self._fixed + np.sin(angles) * self._fixed_k + (1.0 - np.cos(angles)) * self._fixed_k2
        rot = np.empty_like(steps)
        rot[..., 0, :, :] = steps[..., 0, :, :]
        for k in range(1, 4):
            np.matmul(rot[..., k - 1, :, :], steps[..., k, :, :], out=rot[..., k, :, :])
        offsets = (rot @ self._offsets[..., None])[..., 0]  # (...,5,4,3) in the palm frame
        points = np.empty(offsets.shape[:-2] + (5, 3))
        points[..., 0, :] = self._base
        np.cumsum(offsets, axis=-2, out=points[..., 1:, :])
        points[..., 1:, :] += self._base[:, None, :]
        return rot, points

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        """Fingertips (..., 5, 3) in the palm frame for joint angles q (..., 20)."""
        return self._chain(q)[1][..., 4, :]

    def fingertips_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertips (..., 5, 3) and d tip / d q per finger (..., 5, 3, 4) (the finger's joints)."""
        rot, points = self._chain(q)
        tip = points[..., 4, :]
        axes = rot[..., :, 1] * self._sign[..., None]  # (...,5,4,3) joint axes in the palm frame
        lever = tip[..., None, :] - points[..., :4, :]  # (...,5,4,3)
        jac = axes[..., _CYCLE] * lever[..., _CYCLE2] - axes[..., _CYCLE2] * lever[..., _CYCLE]
        return tip, np.swapaxes(jac, -1, -2)
