"""Fast batched forward kinematics of the Wuji fingertips in NumPy, with analytic Jacobians.

MuJoCo is exact but costs a Python call per configuration; the optimizer needs fingertips and
their Jacobians in tens of microseconds per iteration, and the dataset needs them for 10^5 poses
at once. Every Wuji joint turns about +-y of its own frame, so the link rotation of joint k is
F_k Ry(q_k) = F_k + sin(q) F_k K + (1 - cos q) F_k K^2 (Rodrigues, K = [e_y]x) with F_k fixed by
the kinematic table: all 20 link steps come from three precomputed arrays in one expression, the
five fingers side by side.
"""

from __future__ import annotations

import numpy as np

from humdex.assets.wuji import WUJI_TABLE, check_side, rpy_matrix, wuji_joint_limits
from humdex.errors import HumdexError


class WujiHandKinematics:
    """Fingertip positions (palm frame, metres) of one Wuji hand from its 20 joint angles."""

    def __init__(self, side: str):
        self.side = check_side(side)
        table = WUJI_TABLE[side]
        # Arrays are laid out joint index first, (4, 5, ...): each chain step is then one
        # contiguous block, which is what makes the small matrix products fast.
        sign = np.array([[j.axis_sign for j in f[:4]] for f in table]).T  # (4, 5)
        fixed = np.array([[rpy_matrix(f[k].rpy) for f in table] for k in range(4)])  # (4,5,3,3)
        skew_y = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
        # A joint with axis -y turns by -q: fold the sign into the sine term.
        self._fixed = fixed
        self._fixed_k = (fixed @ skew_y) * sign[..., None, None]
        self._fixed_k2 = fixed @ skew_y @ skew_y
        self._sign = sign[..., None]  # (4, 5, 1)
        self._base = np.array([f[0].xyz for f in table])  # (5, 3) joint1 in the palm
        # Offset of the next joint origin (k < 3) or of the tip (k = 3) in link k: (4, 5, 3, 1).
        self._offsets = np.array([[f[k + 1].xyz if k < 3 else f[4].xyz for f in table]
                                  for k in range(4)])[..., None]
        self._layouts: dict[int, tuple[np.ndarray, ...]] = {}
        self.lower, self.upper = wuji_joint_limits(side)

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the 20 joints, radians."""
        return self.lower, self.upper

    def _layout(self, batch_dims: int) -> tuple[np.ndarray, ...]:
        """The constant arrays reshaped to broadcast against (4, *batch, 5, ...)."""
        if batch_dims not in self._layouts:
            pad = (1,) * batch_dims
            self._layouts[batch_dims] = tuple(
                a.reshape(a.shape[:1] + pad + a.shape[1:])
                for a in (self._fixed, self._fixed_k, self._fixed_k2, self._offsets, self._sign))
        return self._layouts[batch_dims]

    def _chain(self, q: np.ndarray):
        """Link rotations (4, ..., 5, 3, 3) and link offsets in the palm frame (4, ..., 5, 3)."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (20,):
            raise HumdexError(f"Wuji joint vector must end in 20 values, got shape {q.shape}")
        batch = q.shape[:-1]
        fixed, fixed_k, fixed_k2, offsets, _ = self._layout(len(batch))
        angles = np.moveaxis(q.reshape(batch + (5, 4)), -1, 0)[..., None, None]
        steps = fixed + np.sin(angles) * fixed_k + (1.0 - np.cos(angles)) * fixed_k2
        rot = np.empty_like(steps)
        rot[0] = steps[0]
        for k in range(1, 4):
            np.matmul(rot[k - 1], steps[k], out=rot[k])
        return rot, (rot @ offsets)[..., 0]

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        """Fingertips (..., 5, 3) in the palm frame for joint angles q (..., 20)."""
        return self._base + self._chain(q)[1].sum(axis=0)

    def fingertips_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertips (..., 5, 3) and d tip / d q per finger (..., 5, 3, 4) (the finger's joints).

        Column k is axis_k x (tip - origin_k); the lever (tip - origin_k) is the sum of the link
        offsets from joint k on, a reversed cumulative sum.
        """
        rot, offsets = self._chain(q)
        sign = self._layout(np.ndim(q) - 1)[4]
        lever = np.cumsum(offsets[::-1], axis=0)[::-1]  # (4, ..., 5, 3)
        axes = rot[..., :, 1] * sign  # joint axes in the palm frame
        jac = np.empty(lever.shape)
        jac[..., 0] = axes[..., 1] * lever[..., 2] - axes[..., 2] * lever[..., 1]
        jac[..., 1] = axes[..., 2] * lever[..., 0] - axes[..., 0] * lever[..., 2]
        jac[..., 2] = axes[..., 0] * lever[..., 1] - axes[..., 1] * lever[..., 0]
        return self._base + lever[0], np.moveaxis(jac, 0, -1)
