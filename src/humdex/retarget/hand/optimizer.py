"""Optimization retargeter: five fingertip targets -> 20 Wuji joints, one small least-squares
problem per frame, solved by box-bounded Gauss-Newton on analytic fingertip Jacobians.

Cost (all residuals in metres, or metres per radian for the priors, relative to the fingertip
weight):

- fingertips: robot tip f - s_f * human tip f, the human tips scaled about the wrist per finger
  (s_f = robot reach / human reach of that finger, `finger_scales`, or `finger_scale` given);
- pinch: for each thumb-finger pair whose human gap d is under `pinch_start`, the robot's
  thumb-finger distance must be d^2 / pinch_start (a 1.5 cm human pinch asks for 0.75 cm, a
  contact stays a contact), with a weight that ramps smoothly from 0 at `pinch_start` to
  `pinch_weight` at `pinch_full`; only the distance counts, not the direction of approach;
- coupling prior: joint4 - ratio * joint3 of every finger (DIP ~ 0.7 PIP; thumb IP ~ MCP), the
  soft constraint that makes a 4-DoF finger's solution unique for a 3-D target;
- smoothness: q - q_prev with a small weight, only when a previous solution is given.

Solver: Levenberg-Marquardt with joint limits as hard bounds (a joint at its limit whose
gradient points outward is held for the step); a step that raises the cost is taken back and
retried with more damping, so the cost never rises. Without pinch terms the fingers are
independent: five 4x4 systems instead of one
20x20. Two starts are solved side by side (the nearest pose of a fixed table, and the nearest of
another branch: a finger reaches most points with the MCP flexed and the PIP straight or the
other way round), the better one kept per finger; in a pinch the first start's thumb and finger
come from a fixed table of robot thumb-finger contacts. The starts are functions of the target
alone (`init_mode="fixed"`: one fixed guess), so a label depends only on its input, and on
`prev` through the smoothness term alone: that is how the dataset is labelled.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from pydantic import Field

from humdex.config import StrictModel
from humdex.retarget.hand.base import HandRetargeter, HandRetargetError, check_fingertips
from humdex.retarget.hand.kinematics import MujocoHandKinematics, WujiHandKinematics

#: Wrist-to-fingertip distance of an extended adult hand (thumb .. little), metres: the default
#: human hand that `finger_scales` compares the robot with when no measurement is given.
REFERENCE_HUMAN_REACH: tuple[float, ...] = (0.135, 0.175, 0.185, 0.175, 0.150)


#: Start tables per (side, table options), shared by all optimizers of a process (read only).
_TABLES: dict[tuple, tuple] = {}


def _expand(mask: np.ndarray, ndim: int) -> np.ndarray:
    """`mask` with trailing axes added to broadcast against an array of `ndim` dimensions."""
    return mask.reshape(mask.shape + (1,) * (ndim - mask.ndim))


class HandOptimizerConfig(StrictModel):
    """Weights and options of the optimization retargeter (YAML-loadable with `load_config`)."""

    finger_scale: list[float] | None = Field(
        None,
        min_length=5,
        max_length=5,
        description="human->robot scale per finger; None: robot reach / human_reach",
    )
    human_reach: list[float] = Field(list(REFERENCE_HUMAN_REACH), min_length=5, max_length=5)
    position_weight: float = Field(1.0, gt=0)
    pinch_start: float = Field(
        0.03, gt=0, description="human thumb-finger gap where pinch begins (m)"
    )
    pinch_full: float = Field(
        0.015, gt=0, description="gap below which the pinch has full weight (m)"
    )
    pinch_weight: float = Field(5.0, ge=0)
    coupling_ratio: list[float] = Field([1.0, 0.7, 0.7, 0.7, 0.7], min_length=5, max_length=5)
    coupling_weight: list[float] = Field(
        [0.01] * 5,
        min_length=5,
        max_length=5,
        description="metres of tip error per radian, per finger",
    )
    smooth_weight: float = Field(
        0.002, ge=0, description="metres of tip error per radian of change"
    )
    max_iterations: int = Field(3, ge=1)
    max_iterations_pinch: int = Field(6, ge=1, description="when a pinch term is active")
    tolerance: float = Field(2e-4, gt=0, description="stop when no joint moves more (rad)")
    damping: float = Field(
        1e-7, ge=0, description="smallest Levenberg-Marquardt damping (m^2/rad^2)"
    )
    damping_start: float = Field(1e-4, ge=0, description="first Levenberg-Marquardt damping")
    max_step: float = Field(0.5, gt=0, description="largest joint change per iteration (rad)")
    kinematics: Literal["mujoco", "numpy"] = Field(
        "mujoco",
        description="fingertips + Jacobians per iteration: MuJoCo on the built model "
        "(faster for one configuration) or the NumPy kinematics (identical numbers)",
    )
    init_mode: Literal["lookup", "fixed"] = Field(
        "lookup",
        description="lookup: start each finger from the nearest entry of a fixed table "
        "of coupled poses (a function of the target alone); fixed: always the same guess",
    )
    init_fraction: list[float] = Field(
        [0.3, 0.3, 0.3, 0.3],
        min_length=4,
        max_length=4,
        description="fixed initial guess: lower + fraction * (upper - lower) for joint1..4",
    )
    contact_distance: float = Field(
        0.01, gt=0, description="table pose pairs closer than this seed pinches (m)"
    )
    contact_samples: int = Field(512, ge=16, description="thumb poses sampled for the pinch seeds")
    branch_separation: float = Field(
        0.6, gt=0, description="rad (joint-space distance): how far the second start differs"
    )
    lookup_grid: list[int] = Field(
        [16, 7, 16],
        min_length=3,
        max_length=3,
        description="lookup table samples of joint1, joint2, joint3",
    )


def robot_finger_reach(side: str) -> np.ndarray:
    """Wrist (palm origin) to fingertip distance of each robot finger, extended, metres (5,)."""
    kin = WujiHandKinematics(side)
    extended = np.clip(0.0, kin.lower, kin.upper)
    return np.linalg.norm(kin.fingertips(extended), axis=-1)


def finger_scales(side: str, human_reach: Sequence[float] = REFERENCE_HUMAN_REACH) -> np.ndarray:
    """Per-finger human->robot scale: robot reach / human reach (wrist to extended fingertip)."""
    human = np.asarray(human_reach, dtype=float)
    if human.shape != (5,) or not (human > 0).all():
        raise HandRetargetError(f"human_reach must be 5 positive lengths, got {human_reach}")
    return robot_finger_reach(side) / human


def pinch_rule(
    human: np.ndarray, config: HandOptimizerConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The pinch rule for human fingertips (5, 3), per thumb-finger pair (4,): the share in
    [0, 1] (smoothstep from `pinch_start` down to `pinch_full`), the robot distance it asks for
    (d^2 / pinch_start: a 1.5 cm human pinch asks for 0.75 cm), the human thumb->finger vectors
    (4, 3) and their lengths. The optimizer's pinch terms and the MLP's pinch closure share it."""
    gap = human[1:] - human[0]
    dist = np.sqrt((gap * gap).sum(axis=1))
    t = np.minimum(
        np.maximum((config.pinch_start - dist) / (config.pinch_start - config.pinch_full), 0.0), 1.0
    )
    return t * t * (3.0 - 2.0 * t), dist * dist / config.pinch_start, gap, dist


class HandOptimizer(HandRetargeter):
    """Per-frame optimization retargeter of one Wuji hand (see module docstring)."""

    def __init__(self, side: str, config: HandOptimizerConfig | None = None):
        self.config = config = config or HandOptimizerConfig()
        if config.pinch_full >= config.pinch_start:
            raise HandRetargetError("pinch_full must be smaller than pinch_start")
        self._batch_kinematics = WujiHandKinematics(side)  # tables: many poses at once
        self.kinematics = (
            MujocoHandKinematics(side) if config.kinematics == "mujoco" else self._batch_kinematics
        )
        self.side = self.kinematics.side
        self.joint_limits = self.kinematics.joint_limits
        self.lower, self.upper = self.joint_limits
        self.scale = np.asarray(
            config.finger_scale
            if config.finger_scale is not None
            else finger_scales(side, config.human_reach),
            dtype=float,
        )
        span = self.upper - self.lower
        self.initial_guess = self.lower + np.tile(config.init_fraction, 5) * span
        # Linear priors: rows of A q (coupling), and identity rows for the smoothness term.
        coupling = np.zeros((5, 20))
        for f, ratio in enumerate(config.coupling_ratio):
            coupling[f, 4 * f + 3] = 1.0
            coupling[f, 4 * f + 2] = -ratio
        coupling *= np.asarray(config.coupling_weight)[:, None]
        # Every weight is divided by the position weight (same minimiser), so the fingertip
        # residuals enter the normal equations unweighted.
        coupling /= config.position_weight
        self._coupling = coupling
        self._smooth2 = (config.smooth_weight / config.position_weight) ** 2
        self._hess_prior = coupling.T @ coupling
        self._hess_smooth = self._hess_prior + self._smooth2 * np.eye(20)
        self._blocks_prior = self._diagonal_blocks(self._hess_prior)
        self._blocks_smooth = self._diagonal_blocks(self._hess_smooth)
        self._zeros = np.zeros(20)
        self._eye3 = np.eye(3)
        self._fingers = np.arange(5)
        self._prev: np.ndarray | None = None
        key = (
            self.side,
            tuple(config.lookup_grid),
            tuple(config.coupling_ratio),
            tuple(config.init_fraction),
            config.contact_samples,
            config.contact_distance,
        )
        if key not in _TABLES:  # the tables depend on the hand and these options only
            self._table_q, self._table_tips = self._lookup_table()  # (5, M, 4), (5, M, 3)
            self._table_q_sq = (self._table_q**2).sum(axis=2)
            self._table_tips_sq = (self._table_tips**2).sum(axis=2)
            self._contacts = self._contact_table()
            _TABLES[key] = (
                self._table_q,
                self._table_tips,
                self._table_q_sq,
                self._table_tips_sq,
                self._contacts,
            )
        (self._table_q, self._table_tips, self._table_q_sq, self._table_tips_sq, self._contacts) = (
            _TABLES[key]
        )

    @staticmethod
    def _diagonal_blocks(hess: np.ndarray) -> np.ndarray:
        """The five per-finger 4x4 blocks (5, 4, 4) of a block-diagonal 20x20 matrix."""
        fingers = np.arange(5)
        return np.ascontiguousarray(hess.reshape(5, 4, 5, 4)[fingers, :, fingers, :])

    def _lookup_table(self) -> tuple[np.ndarray, np.ndarray]:
        """A fixed table of M coupled poses per finger: joints (5, M, 4), fingertips (5, M, 3): a
        grid of joint1..3, joint4 from the coupling prior. Fixed: a start depends on the target only."""
        n1, n2, n3 = self.config.lookup_grid
        lo, hi = self.lower.reshape(5, 4), self.upper.reshape(5, 4)
        u = np.stack(
            np.meshgrid(
                np.linspace(0, 1, n1), np.linspace(0, 1, n2), np.linspace(0, 1, n3), indexing="ij"
            ),
            axis=-1,
        ).reshape(-1, 3)  # (M, 3) in [0, 1]
        q = np.empty((len(u), 5, 4))
        q[..., :3] = lo[:, :3] + u[:, None, :] * (hi[:, :3] - lo[:, :3])
        ratio = np.asarray(self.config.coupling_ratio)
        q[..., 3] = np.clip(ratio * q[..., 2], lo[:, 3], hi[:, 3])
        tips = self._batch_kinematics.fingertips(q.reshape(-1, 20))
        return np.ascontiguousarray(np.swapaxes(q, 0, 1)), np.ascontiguousarray(
            np.swapaxes(tips, 0, 1)
        )

    def _contact_table(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per finger 1..4: thumb poses (P, 4), finger table indices (P,) and their fingertips
        (P, 2, 3) with the two tips within `contact_distance`: seeds for pinches. The thumb
        poses are a fixed (seeded) sample of all four joints, since pinches bend the IP with the
        MCP straight, which the coupled table lacks."""
        lo, hi = self.lower[:4], self.upper[:4]
        thumb_q = np.random.default_rng(0).uniform(lo, hi, size=(self.config.contact_samples, 4))
        q = np.tile(self.initial_guess, (len(thumb_q), 1))
        q[:, :4] = thumb_q
        thumb = self._batch_kinematics.fingertips(q)[:, 0]
        table = []
        for f in range(1, 5):
            tips = self._table_tips[f]
            gap2 = (
                (thumb * thumb).sum(1)[:, None]
                + self._table_tips_sq[f][None, :]
                - 2.0 * thumb @ tips.T
            )
            ti, fi = np.nonzero(gap2 < self.config.contact_distance**2)
            table.append((thumb_q[ti], fi, np.stack([thumb[ti], tips[fi]], axis=1)))
        return table

    def _initial_guesses(
        self, goal: np.ndarray, pinch_share: np.ndarray | None = None
    ) -> np.ndarray:
        """Starting points (K, 20): the nearest table pose per finger, and the nearest pose of a
        different branch (a finger reaches most points two ways, e.g. MCP flexed with the PIP
        straight or bent; near a joint limit only one of them gets there). In a strong pinch the
        thumb and that finger of the first start come from the nearest table contact instead."""
        if self.config.init_mode == "fixed":
            return self.initial_guess[None].copy()
        # Squared distances as |a|^2 - 2 a.b (+ |b|^2): one matrix product, no (5, M, 3) temporaries.
        dist = self._table_tips_sq - 2.0 * (self._table_tips @ goal[:, :, None])[..., 0]
        first = dist.argmin(axis=1)
        q_first = self._table_q[self._fingers, first]  # (5, 4)
        apart = (
            self._table_q_sq
            - 2.0 * (self._table_q @ q_first[:, :, None])[..., 0]
            + (q_first * q_first).sum(axis=1)[:, None]
        )
        second = np.where(apart > self.config.branch_separation**2, dist, np.inf).argmin(axis=1)
        q_second = self._table_q[self._fingers, second]
        if pinch_share is not None and pinch_share.max() >= 0.5:
            f = int(pinch_share.argmax())
            thumb_q, fi, tips = self._contacts[f]
            if len(fi):
                err = tips - goal[[0, f + 1]]
                best = int(np.einsum("pjk,pjk->p", err, err).argmin())
                q_first = q_first.copy()
                q_first[0] = thumb_q[best]
                q_first[f + 1] = self._table_q[f + 1, fi[best]]
        return np.stack([q_first.reshape(20), q_second.reshape(20)])

    def _pinch(self, human: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Weights (4,), target robot thumb-finger distances (4,) and the human thumb->finger
        directions (4, 3) from the human tips."""
        share, target, gap, dist = pinch_rule(human, self.config)
        weight = self.config.pinch_weight / self.config.position_weight * share
        return weight, target, gap / np.maximum(dist, 1e-9)[:, None]

    def _pinch_goal(self, goal, pinch_w, pinch_dist, pinch_dir) -> np.ndarray:
        """Fingertip goals moved toward the pinch (by its weight's share) to seed the lookup: the
        pinching pair meets around its midpoint at the distance the pinch term asks for."""
        share = self._pinch_share(pinch_w)[:, None]  # (4, 1) in [0, 1]
        mid = (goal[:1] + goal[1:]) / 2
        half = pinch_dir * (pinch_dist / 2)[:, None]
        out = goal.copy()
        out[1:] += share * (mid + half - goal[1:])
        out[0] += (share * (mid - half - goal[0])).sum(axis=0) / max(1.0, share.sum())
        return out

    def _pinch_share(self, pinch_w: np.ndarray) -> np.ndarray:
        return pinch_w / max(self.config.pinch_weight / self.config.position_weight, 1e-12)

    @staticmethod
    def _pinch_residual(tip, pinch_w, pinch_dist, pinch_dir) -> np.ndarray:
        """(K, 4, 3): robot thumb->finger vector minus the target distance along its own
        direction (the human's where the robot tips meet), weighted. Only the distance counts."""
        gap = tip[:, 1:] - tip[:, :1]
        norm = np.sqrt((gap * gap).sum(axis=-1, keepdims=True))
        direction = np.where(norm > 1e-6, gap / np.maximum(norm, 1e-12), pinch_dir)
        return (gap - direction * pinch_dist[:, None]) * pinch_w[:, None]

    def _costs(
        self, q, tip, goal, pinch_w, pinch_dist, pinch_dir, prev, pinch_res=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cost per candidate and finger (K, 5), and the pinch cost per candidate (K,), of joints
        q (K, 20) whose fingertips are `tip` (K, 5, 3)."""
        err = tip - goal
        cost = (err * err).sum(axis=-1) + (q @ self._coupling.T) ** 2
        if prev is not None:
            cost = cost + self._smooth2 * ((q - prev) ** 2).reshape(-1, 5, 4).sum(axis=-1)
        if not pinch_w.any():
            return cost, np.zeros(len(q))
        pinch = (
            self._pinch_residual(tip, pinch_w, pinch_dist, pinch_dir)
            if pinch_res is None
            else pinch_res
        )
        return cost, (pinch * pinch).sum(axis=(1, 2))

    def solve(self, targets, prev=None, init=None) -> np.ndarray:
        """Joints (20,) for human fingertips (5, 3) in the wrist frame, metres, thumb first.

        `prev` (20,) adds the smoothness term; `init` (20,) replaces the initial guess.
        """
        human = check_fingertips(targets)
        goal = human * self.scale[:, None]
        pinch_w, pinch_dist, pinch_dir = self._pinch(human)
        pinching = bool(pinch_w.any())
        hess_lin, blocks, rhs_lin = self._hess_prior, self._blocks_prior, self._zeros
        if prev is not None:
            prev = np.asarray(prev, dtype=float)
            if prev.shape != (20,) or not np.isfinite(prev).all():
                raise HandRetargetError(
                    f"prev must be 20 finite joint values, got shape {prev.shape}"
                )
            hess_lin, blocks, rhs_lin = self._hess_smooth, self._blocks_smooth, self._smooth2 * prev
        if init is None:
            if pinching:
                q = self._initial_guesses(
                    self._pinch_goal(goal, pinch_w, pinch_dist, pinch_dir),
                    self._pinch_share(pinch_w),
                )
            else:
                q = self._initial_guesses(goal)
        else:
            q = np.asarray(init, dtype=float)
            if q.shape != (20,) or not np.isfinite(q).all():
                raise HandRetargetError(f"init must be 20 finite joint values, got shape {q.shape}")
            q = np.clip(q, self.lower, self.upper)[None]
        k = len(q)
        # Without pinch terms the fingers do not interact: five 4x4 systems per candidate
        # (shape (K, 5, 4)) replace one 20x20 system (shape (K, 20)).
        shape = (k, 20) if pinching else (k, 5, 4)
        q = q.reshape(shape)
        lower, upper = self.lower.reshape(shape[1:]), self.upper.reshape(shape[1:])
        rhs = rhs_lin.reshape(shape[1:])
        diag = np.arange(shape[-1])
        max_step, tolerance = self.config.max_step, self.config.tolerance
        iterations = self.config.max_iterations_pinch if pinching else self.config.max_iterations
        # Levenberg-Marquardt: a move that raises the cost (of a finger, or of the hand when
        # pinch terms couple the fingers) is taken back and retried with 10x the damping; an
        # accepted one lowers the damping 3x. So the cost never rises.
        # the last accepted iterate (all set together after the first iteration) and the damping
        unset: Any = None
        cost_prev = tip_prev = jac_prev = q_prev = damping = pinch_res_prev = unset
        grow, shrink = 10.0, 1.0 / 3.0
        converged = False
        for iteration in range(iterations + 1):
            q20 = q.reshape(k, 20)
            tip, jac = self.kinematics.fingertips_and_jacobian(q20)
            if pinching:  # (K,): the pinch couples the fingers
                pinch_res = self._pinch_residual(tip, pinch_w, pinch_dist, pinch_dir)
                finger_cost, pinch_cost = self._costs(
                    q20, tip, goal, pinch_w, pinch_dist, pinch_dir, prev, pinch_res
                )
                cost = finger_cost.sum(axis=1) + pinch_cost
            else:  # (K, 5): each finger on its own
                err = tip - goal
                cost = (err * err).sum(axis=-1) + (q20 @ self._coupling.T) ** 2
                if prev is not None:
                    cost += self._smooth2 * ((q - prev.reshape(5, 4)) ** 2).sum(axis=-1)
            if cost_prev is None:
                damping = np.full(cost.shape, self.config.damping_start)
            else:
                worse = cost > cost_prev
                if worse.any():
                    q = np.where(_expand(worse, q.ndim), q_prev, q)
                    tip = np.where(_expand(worse, 3), tip_prev, tip)
                    jac = np.where(_expand(worse, 4), jac_prev, jac)
                    if pinching:
                        pinch_res = np.where(_expand(worse, 3), pinch_res_prev, pinch_res)
                    cost = np.where(worse, cost_prev, cost)
                    converged = False
                damping = np.maximum(damping * np.where(worse, grow, shrink), self.config.damping)
            q_prev, tip_prev, jac_prev, cost_prev = q, tip, jac, cost
            if pinching:
                pinch_res_prev = pinch_res
            if converged or iteration == iterations:
                break
            if pinching:
                hess, grad = self._dense_system(
                    q, tip, jac, goal, hess_lin, pinch_w, pinch_dist, pinch_res
                )
            else:
                jt = np.swapaxes(jac, -1, -2)
                hess = jt @ jac + blocks
                grad = (jt @ (tip - goal)[..., None] + blocks @ q[..., None])[..., 0]
            grad -= rhs
            hess[..., diag, diag] += damping[..., None]
            # Bounds: a joint at its limit whose gradient pushes outward stays there this step.
            at_lower, at_upper = q <= lower, q >= upper
            if at_lower.any() or at_upper.any():
                held = (at_lower & (grad > 0)) | (at_upper & (grad < 0))
                free = ~held
                hess = hess * (free[..., :, None] & free[..., None, :])
                hess[..., diag, diag] += held
                grad *= free
            new_step = np.linalg.solve(hess, -grad[..., None])[..., 0]
            if np.abs(new_step).max() > max_step:  # scale long steps, keeping their direction
                largest = np.abs(new_step).max(axis=-1, keepdims=True)
                new_step *= np.minimum(1.0, max_step / np.maximum(largest, 1e-12))
            moved = np.minimum(np.maximum(q + new_step, lower), upper)
            step = moved - q  # what the bounds let through
            converged = np.abs(step).max() < tolerance
            q = moved
        q = q.reshape(k, 20)
        if k == 1:
            return q[0]
        if pinching:  # the pinch couples thumb and fingers: keep one whole candidate
            return q[int(np.argmin(cost))]
        best = cost.argmin(axis=0)  # fingers are independent: the better branch per finger
        return q.reshape(k, 5, 4)[best, self._fingers].reshape(20)

    def _dense_system(self, q, tip, jac, goal, hess_lin, pinch_w, pinch_dist, pinch_res):
        """Normal equations of the whole hand, (K, 20, 20) and (K, 20), with the pinch terms
        that couple the thumb and the pinching fingers."""
        k = len(q)
        dense = np.zeros((k, 5, 3, 5, 4))
        dense[:, self._fingers, :, self._fingers, :] = np.swapaxes(jac, 0, 1)
        jd = dense.reshape(k, 15, 20)
        jdt = np.swapaxes(jd, 1, 2)
        hess = jdt @ jd + hess_lin
        grad = (jdt @ (tip - goal).reshape(k, 15, 1))[..., 0] + q @ hess_lin
        # Residual r = u (|g| - d) of the thumb->finger vector g = |g| u: its Jacobian is
        # (I - d / |g| (I - u u^T)) dg, the tangential part shrunk by the target distance.
        gap = tip[:, 1:] - tip[:, :1]
        norm = np.sqrt((gap * gap).sum(axis=-1))[..., None, None]  # (K, 4, 1, 1)
        u = gap[..., :, None] / np.maximum(norm, 1e-9)
        shrink = np.minimum(pinch_dist[:, None, None] / np.maximum(norm, 1e-9), 1.0)
        project = self._eye3 - shrink * (self._eye3 - u * np.swapaxes(u, -1, -2))  # (K, 4, 3, 3)
        jg = (dense[:, 1:] - dense[:, :1]) * pinch_w[:, None, None, None]  # (K, 4, 3, 5, 4)
        jp = (project @ jg.reshape(k, 4, 3, 20)).reshape(k, 12, 20)
        ep = pinch_res.reshape(k, 12, 1)
        jpt = np.swapaxes(jp, 1, 2)
        return hess + jpt @ jp, grad + (jpt @ ep)[..., 0]

    def residuals(self, q, targets, prev=None) -> np.ndarray:
        """The residual vector whose squared norm `solve` minimises (relative to the position
        weight) for joints q (20,) and human fingertips (5, 3): for checks and other solvers."""
        human = check_fingertips(targets)
        q = np.asarray(q, dtype=float).reshape(1, 20)
        pinch_w, pinch_dist, pinch_dir = self._pinch(human)
        tip = self.kinematics.fingertips(q)
        parts = [
            (tip - human * self.scale[:, None]).ravel(),
            self._pinch_residual(tip, pinch_w, pinch_dist, pinch_dir).ravel(),
            (q @ self._coupling.T).ravel(),
        ]
        if prev is not None:
            parts.append(np.sqrt(self._smooth2) * (q.ravel() - np.asarray(prev, dtype=float)))
        return np.concatenate(parts)

    def solve_many(self, targets, progress: bool = False) -> np.ndarray:
        """Joints (T, 20) for fingertips (T, 5, 3), each frame independently from the fixed guess."""
        frames = check_fingertips(targets, batch=True)
        out = np.empty((len(frames), 20))
        iterator = range(len(frames))
        if progress:
            from tqdm import tqdm

            iterator = tqdm(iterator, desc="hand optimizer", unit="frame")
        for t in iterator:
            out[t] = self.solve(frames[t])
        return out

    # -- run time ----------------------------------------------------------------------------
    def retarget(self, fingertips: np.ndarray) -> np.ndarray:
        q = self.solve(fingertips, prev=self._prev)
        self._prev = q
        return q

    def reset(self) -> None:
        self._prev = None
