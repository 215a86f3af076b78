"""Pinch closure: move a hand pose's thumb and pinching fingers until their robot gaps are what
the human's pinch asks for.

Why a step of its own: the finger-wise MLP computes each finger from that finger's tip alone, so it
cannot close a thumb-finger gap. Each network misses its tip by a few millimetres, independently,
and the per-finger scaling moves the two tips of a human contact apart. This is the coupling that
runs after the network, on pinch frames only. It uses the optimizer's pinch rule (the same config:
weight ramp from `pinch_start` to `pinch_full`, robot distance d^2 / `pinch_start`), but solves for
the gaps alone, by a few Gauss-Newton steps. Each finger moves along its coupled joints
(joint4 = ratio * joint3, the optimizer's prior), so it keeps its shape. One step costs one MuJoCo
kinematics call and a 15x15 solve, not the optimizer's whole-hand iteration.
"""

from __future__ import annotations

import numpy as np

from humdex.retarget.hand.kinematics import MujocoHandKinematics
from humdex.retarget.hand.optimizer import HandOptimizerConfig, pinch_rule

_solve, _sqrt, _minimum, _maximum = np.linalg.solve, np.sqrt, np.minimum, np.maximum


class PinchCloser:
    """Closes the thumb-finger gaps of a joint pose (20,) for given human fingertips (5, 3).

    The wanted robot gap of pair k is fixed before the steps, from the pose it starts from:
    g*_k = g0_k + s_k (d_k u0_k - g0_k), with g0_k the start's thumb->finger vector, u0_k its
    direction, d_k the target distance and s_k in [0, 1] the pinch weight's share. So a pair
    entering the pinch zone (s = 0) is left where it is and the step blends in smoothly.
    """

    def __init__(
        self,
        side: str,
        config: HandOptimizerConfig | None = None,
        iterations: int = 3,
        tolerance: float = 2e-4,
        damping: float = 1e-6,
        max_step: float = 0.3,
    ):
        if iterations < 1:
            raise ValueError(f"iterations must be at least 1, got {iterations}")
        self.config = config = config or HandOptimizerConfig()
        if config.pinch_full >= config.pinch_start:
            raise ValueError("pinch_full must be smaller than pinch_start")
        self.kinematics = MujocoHandKinematics(side)
        self.side = self.kinematics.side
        self.lower, self.upper = self.kinematics.joint_limits
        self.iterations, self.tolerance2, self.max_step = iterations, tolerance**2, max_step
        # Coupled joint basis per finger: [j1, j2, j3] -> [j1, j2, j3, ratio * j3].
        basis = np.zeros((5, 4, 3))
        basis[:, 0, 0] = basis[:, 1, 1] = basis[:, 2, 2] = 1.0
        basis[:, 3, 2] = config.coupling_ratio
        self._basis = basis
        self._damping = damping * np.eye(15)  # m^2 per rad^2: keeps a step at a singular pose short
        self._pinch_start2 = config.pinch_start**2

    def pinching(self, fingertips: np.ndarray) -> bool:
        """Whether any human thumb-finger gap is inside the pinch zone (under `pinch_start`)."""
        gap = fingertips[1:] - fingertips[0]
        return bool((gap * gap).sum(axis=1).min() < self._pinch_start2)

    def close(self, q: np.ndarray, fingertips: np.ndarray) -> np.ndarray:
        """Joints (20,): `q` with the thumb and pinching fingers moved to the wanted gaps."""
        share, dist, _, _ = pinch_rule(np.asarray(fingertips, dtype=float), self.config)
        active = np.flatnonzero(share > 0.0)
        q = np.clip(np.asarray(q, dtype=float), self.lower, self.upper)
        if not len(active):
            return q
        tip, jac = self.kinematics.fingertips_and_jacobian(q)
        gap0 = tip[active + 1] - tip[0]
        norm0 = _sqrt((gap0 * gap0).sum(axis=1, keepdims=True))
        direction = np.where(norm0 > 1e-6, gap0 / _maximum(norm0, 1e-12), 0.0)
        s = share[active, None]
        wanted = gap0 + s * (direction * dist[active, None] - gap0)  # (P, 3)
        rows = np.zeros((3 * len(active), 15))
        for iteration in range(self.iterations):
            if iteration:  # the start's kinematics are those above
                tip, jac = self.kinematics.fingertips_and_jacobian(q)
            residual = (tip[active + 1] - tip[0] - wanted).reshape(-1)
            if residual @ residual < self.tolerance2:
                break
            coupled = jac @ self._basis  # (5, 3, 3): d tip / d coupled joints, per finger
            for row, f in enumerate(active):
                rows[3 * row : 3 * row + 3, :3] = -coupled[0]
                rows[3 * row : 3 * row + 3, 3 * (f + 1) : 3 * (f + 2)] = coupled[f + 1]
            step = _solve(rows.T @ rows + self._damping, -(rows.T @ residual))
            delta = (self._basis @ step.reshape(5, 3, 1)).reshape(20)
            largest = np.abs(delta).max()
            if largest > self.max_step:  # a long first step can overshoot: keep its direction
                delta *= self.max_step / largest
            q = q + delta
            q = _minimum(_maximum(q, self.lower, out=q), self.upper, out=q)
        return q
