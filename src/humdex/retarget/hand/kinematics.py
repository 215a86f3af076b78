"""Fast batched forward kinematics of the Wuji fingertips in NumPy, with analytic Jacobians.

The dataset, the start tables of the optimizer and the evaluation need fingertips for many
poses at once, without a MuJoCo model or a Python loop; `MujocoHandKinematics` gives the same
numbers from the built MuJoCo model, one configuration at a time faster (what the optimizer's
iterations use by default). Every Wuji joint turns about +-y of its own frame, so the link rotation of joint k is
F_k Ry(q_k) = F_k + sin(q) F_k K + (1 - cos q) F_k K^2 (Rodrigues, K = [e_y]x) with F_k fixed by
the kinematic table: all 20 link steps come from three precomputed arrays in one expression, the
five fingers side by side.
"""

from __future__ import annotations

import numpy as np

from humdex.assets.wuji import WUJI_TABLE, check_side, wuji_joint_limits
from humdex.errors import HumdexError
from humdex.geometry import rpy_matrix

#: Poses per block in large batches: the (4, n, 5, 3, 3) temporaries then stay in cache.
_CHUNK = 512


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
        self._offsets = np.array(
            [[f[k + 1].xyz if k < 3 else f[4].xyz for f in table] for k in range(4)]
        )[..., None]
        self._layouts: dict[int, tuple] = {}  # 5 arrays, then two axis orders
        self.lower, self.upper = wuji_joint_limits(side)

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the 20 joints, radians."""
        return self.lower, self.upper

    def _layout(self, batch_dims: int) -> tuple:
        """The constant arrays reshaped to broadcast against (4, *batch, 5, ...), and the axis
        orders that move the joint index to the front and back (np.moveaxis is slow)."""
        if batch_dims not in self._layouts:
            pad = (1,) * batch_dims
            arrays = tuple(
                a.reshape(a.shape[:1] + pad + a.shape[1:])
                for a in (self._fixed, self._fixed_k, self._fixed_k2, self._offsets, self._sign)
            )
            to_front = (batch_dims + 1, *range(batch_dims + 1))  # (*b, 5, 4) -> (4, *b, 5)
            to_back = (*range(1, batch_dims + 3), 0)  # (4, *b, 5, 3) -> (*b, 5, 3, 4)
            self._layouts[batch_dims] = (*arrays, to_front, to_back)
        return self._layouts[batch_dims]

    def _chain(self, q: np.ndarray):
        """Link rotations (4, ..., 5, 3, 3), link offsets in the palm frame (4, ..., 5, 3), layout."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (20,):
            raise HumdexError(f"Wuji joint vector must end in 20 values, got shape {q.shape}")
        batch = q.shape[:-1]
        layout = self._layout(len(batch))
        fixed, fixed_k, fixed_k2, offsets = layout[:4]
        angles = q.reshape((*batch, 5, 4)).transpose(layout[5])[..., None, None]
        steps = fixed + np.sin(angles) * fixed_k + (1.0 - np.cos(angles)) * fixed_k2
        rot = np.empty_like(steps)
        rot[0] = steps[0]
        for k in range(1, 4):
            np.matmul(rot[k - 1], steps[k], out=rot[k])
        return rot, (rot @ offsets)[..., 0], layout

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        """Fingertips (..., 5, 3) in the palm frame for joint angles q (..., 20)."""
        q = np.asarray(q, dtype=float)
        if q.ndim > 1 and q.size > 20 * _CHUNK:  # keep the temporaries in cache
            flat = q.reshape(-1, q.shape[-1])
            out = np.concatenate(
                [self.fingertips(flat[i : i + _CHUNK]) for i in range(0, len(flat), _CHUNK)]
            )
            return out.reshape((*q.shape[:-1], 5, 3))
        return self._base + self._chain(q)[1].sum(axis=0)

    def fingertips_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertips (..., 5, 3) and d tip / d q per finger (..., 5, 3, 4) (the finger's joints).

        Column k is axis_k x (tip - origin_k); the lever (tip - origin_k) is the sum of the link
        offsets from joint k on, a reversed cumulative sum.
        """
        rot, offsets, layout = self._chain(q)
        sign = layout[4]
        lever = np.cumsum(offsets[::-1], axis=0)[::-1]  # (4, ..., 5, 3)
        axes = rot[..., :, 1] * sign  # joint axes in the palm frame
        jac = np.empty(lever.shape)
        jac[..., 0] = axes[..., 1] * lever[..., 2] - axes[..., 2] * lever[..., 1]
        jac[..., 1] = axes[..., 2] * lever[..., 0] - axes[..., 0] * lever[..., 2]
        jac[..., 2] = axes[..., 0] * lever[..., 1] - axes[..., 1] * lever[..., 0]
        return self._base + lever[0], jac.transpose(layout[6])


class MujocoHandKinematics:
    """The same fingertips and Jacobians from MuJoCo on the model built from the same table.

    For one configuration at a time MuJoCo's C code is faster than NumPy's per-call overhead
    (see bench/hand_optimizer.py), so the optimizer uses it by default; `WujiHandKinematics`
    stays the batched path and the reference the tests compare both with.
    It keeps MjData buffers: use one instance per thread.
    """

    def __init__(self, side: str, slots: int = 2):
        import mujoco

        from humdex.assets.wuji import WUJI_TIP_SITES, wuji_hand_model

        self._mujoco = mujoco
        self.side = check_side(side)
        self.model = wuji_hand_model(side, actuators=False, builtin=True)
        self._data = [mujoco.MjData(self.model) for _ in range(slots)]
        self._sites = [self.model.site(name).id for name in WUJI_TIP_SITES[side]]
        self._fingers = np.arange(5)
        if self.model.nv != 20:
            raise HumdexError(f"the built Wuji model has {self.model.nv} DoF, expected 20")
        self.lower, self.upper = wuji_joint_limits(side)

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the 20 joints, radians."""
        return self.lower, self.upper

    def _slot(self, i: int):
        while i >= len(self._data):
            self._data.append(self._mujoco.MjData(self.model))
        return self._data[i]

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        """Fingertips (..., 5, 3) in the palm frame for joint angles q (..., 20)."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (20,):
            raise HumdexError(f"Wuji joint vector must end in 20 values, got shape {q.shape}")
        flat = q.reshape(-1, 20)
        out = np.empty((len(flat), 5, 3))
        data = self._slot(0)
        for i, row in enumerate(flat):
            data.qpos[:] = row
            self._mujoco.mj_kinematics(self.model, data)
            out[i] = data.site_xpos[self._sites]
        return out.reshape((*q.shape[:-1], 5, 3))

    def fingertips_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertips (K, 5, 3) and d tip / d q per finger (K, 5, 3, 4) for q (K, 20) or (20,)."""
        mj = self._mujoco
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (20,) or q.ndim > 2:
            raise HumdexError(f"Wuji joint vectors must have shape (20,) or (K, 20), got {q.shape}")
        flat = q.reshape(-1, 20)
        tip = np.empty((len(flat), 5, 3))
        full = np.empty((len(flat), 5, 3, 20))  # each site's Jacobian, written in place
        for c, row in enumerate(flat):
            data = self._slot(c)
            data.qpos[:] = row
            mj.mj_kinematics(self.model, data)
            mj.mj_comPos(self.model, data)
            for f, site in enumerate(self._sites):
                mj.mj_jacSite(self.model, data, full[c, f], None, site)
            tip[c] = data.site_xpos[self._sites]
        jac = full.reshape(len(flat), 5, 3, 5, 4)[
            :, self._fingers, :, self._fingers, :
        ]  # (5, K, 3, 4)
        jac = np.swapaxes(jac, 0, 1)
        if q.ndim == 1:
            return tip[0], jac[0]
        return tip, jac
