"""The optimization hand retargeter: reachable targets, limits, pinch, priors, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from humdex.config import load_config
from humdex.errors import ConfigError, HumdexError
from humdex.retarget.hand.base import HandRetargeter, HandRetargetError
from humdex.retarget.hand.kinematics import WujiHandKinematics
from humdex.retarget.hand.optimizer import (
    HandOptimizer,
    HandOptimizerConfig,
    finger_scales,
    robot_finger_reach,
)

RATIOS = (1.0, 0.7, 0.7, 0.7, 0.7)


def coupled_poses(side: str, n: int, seed: int) -> np.ndarray:
    """Random robot poses within limits that follow the coupling prior (joint4 = ratio * joint3)."""
    kin = WujiHandKinematics(side)
    q = np.random.default_rng(seed).uniform(kin.lower, kin.upper, size=(n, 20))
    for f, ratio in enumerate(RATIOS):
        q[:, 4 * f + 3] = np.clip(
            ratio * q[:, 4 * f + 2], kin.lower[4 * f + 3], kin.upper[4 * f + 3]
        )
    return q


def exact(**overrides) -> HandOptimizerConfig:
    """Targets in robot size (scale 1) and no pinch term: a known pose must be recovered."""
    return HandOptimizerConfig(finger_scale=[1.0] * 5, pinch_weight=0.0, **overrides)


@pytest.mark.parametrize("side", ["left", "right"])
def test_recovers_known_robot_poses_to_a_millimetre(side):
    opt = HandOptimizer(side, exact())
    assert isinstance(opt, HandRetargeter) and opt.side == side
    poses = coupled_poses(side, 60, seed=11 if side == "left" else 12)
    targets = opt.kinematics.fingertips(poses)
    solved = opt.solve_many(targets)
    error = np.linalg.norm(opt.kinematics.fingertips(solved) - targets, axis=-1)
    assert error.max() < 1e-3
    lower, upper = opt.joint_limits
    assert ((solved >= lower) & (solved <= upper)).all()


def test_numpy_and_mujoco_kinematics_give_the_same_solution():
    human = (
        HandOptimizer("right").kinematics.fingertips(coupled_poses("right", 1, seed=21)[0]) / 1.1
    )
    q_mujoco = HandOptimizer("right").solve(human)
    q_numpy = HandOptimizer("right", HandOptimizerConfig(kinematics="numpy")).solve(human)
    np.testing.assert_allclose(q_mujoco, q_numpy, atol=1e-8)


def test_fixed_initial_guess_is_one_guess_and_labels_depend_on_input_only():
    opt = HandOptimizer("right", exact(init_mode="fixed", max_iterations=30))
    targets = opt.kinematics.fingertips(coupled_poses("right", 20, seed=3))
    first = opt.solve_many(targets)
    again = np.array([opt.solve(t) for t in targets[::-1]])[::-1]  # other order, other history
    np.testing.assert_array_equal(first, again)
    error = np.linalg.norm(opt.kinematics.fingertips(first) - targets, axis=-1)
    assert np.median(error) < 1e-4


def test_coupling_prior_fixes_the_fourth_joint():
    opt = HandOptimizer("right", exact())
    pose = coupled_poses("right", 1, seed=5)[0]
    pose[4:] = np.tile([0.6, 0.1, 0.8, 0.56], 4)  # fingers 2-5 away from their limits
    q = opt.solve(opt.kinematics.fingertips(pose))
    np.testing.assert_allclose(q[7::4], 0.7 * q[6::4], atol=0.02)


def test_unreachable_targets_stay_within_limits_and_finite():
    opt = HandOptimizer("left")
    rng = np.random.default_rng(2)
    targets = rng.uniform([-0.1, -0.15, -0.05], [0.2, 0.15, 0.3], size=(40, 5, 3))
    solved = opt.solve_many(targets)
    lower, upper = opt.joint_limits
    assert np.isfinite(solved).all() and ((solved >= lower) & (solved <= upper)).all()


def _pinch_targets(opt: HandOptimizer, human_gap: float) -> np.ndarray:
    """Human fingertips whose thumb-index gap is `human_gap`, from a pose with the two close."""
    pose = np.array(
        [
            0.9,
            0.5,
            0.5,
            0.5,
            0.9,
            0.0,
            0.6,
            0.42,
            0.3,
            0.0,
            0.3,
            0.21,
            0.3,
            0.0,
            0.3,
            0.21,
            0.3,
            0.0,
            0.3,
            0.21,
        ]
    )
    human = opt.kinematics.fingertips(pose) / opt.scale[:, None]
    mid = (human[0] + human[1]) / 2
    direction = (human[1] - human[0]) / np.linalg.norm(human[1] - human[0])
    human[0], human[1] = mid - direction * human_gap / 2, mid + direction * human_gap / 2
    return human


def test_pinch_term_closes_the_gap():
    with_pinch = HandOptimizer("right")
    without = HandOptimizer("right", HandOptimizerConfig(pinch_weight=0.0))
    for gap in (0.012, 0.006):
        human = _pinch_targets(with_pinch, gap)
        tips = with_pinch.kinematics.fingertips(with_pinch.solve(human))
        loose = without.kinematics.fingertips(without.solve(human))
        robot_gap = np.linalg.norm(tips[1] - tips[0])
        assert robot_gap < 0.01 and robot_gap < gap
        # Scaling alone would keep the fingers apart: the closure is the pinch term's doing.
        assert np.linalg.norm(loose[1] - loose[0]) > robot_gap + 0.002
    # Far from a pinch the term is off: the result equals the solution without it.
    human = _pinch_targets(with_pinch, 0.05)
    np.testing.assert_allclose(with_pinch.solve(human), without.solve(human))


def test_smoothness_pulls_towards_previous_only_through_its_weight():
    base = HandOptimizer("right", exact())
    targets = base.kinematics.fingertips(coupled_poses("right", 1, seed=8)[0])
    q = base.solve(targets)
    prev = np.clip(q + 0.3, *base.joint_limits)
    nudged = base.solve(targets, prev=prev)
    # A small weight: closer to prev (it may pick the other branch of a finger), same fingertips.
    assert np.linalg.norm(nudged - prev) < np.linalg.norm(q - prev)
    error = np.linalg.norm(
        base.kinematics.fingertips(nudged) - targets * base.scale[:, None], axis=-1
    )
    reference = np.linalg.norm(
        base.kinematics.fingertips(q) - targets * base.scale[:, None], axis=-1
    )
    assert error.max() < reference.max() + 1e-3
    stiff = HandOptimizer("right", exact(smooth_weight=10.0))
    np.testing.assert_allclose(stiff.solve(targets, prev=prev), prev, atol=0.02)


def test_run_time_call_keeps_history_and_reset_forgets_it():
    opt = HandOptimizer("right")
    poses = coupled_poses("right", 2, seed=9)
    a, b = opt.kinematics.fingertips(poses)
    opt(a)
    second = opt(b)
    np.testing.assert_allclose(second, opt.solve(b, prev=opt.solve(a)))
    opt.reset()
    np.testing.assert_allclose(opt(b), opt.solve(b))


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.full((5, 3), np.nan), "NaN"),
        (np.array([[0, 0, np.inf]] * 5), "NaN or infinite"),
        (np.zeros((4, 3)), r"shape \(5, 3\)"),
        (np.zeros(15), "shape"),
        ("five fingertips", "numbers"),
    ],
)
def test_bad_targets_are_rejected_with_one_line(bad, message):
    opt = HandOptimizer("right")
    for entry in (opt.solve, opt):
        with pytest.raises(HandRetargetError, match=message) as info:
            entry(bad)
        assert isinstance(info.value, HumdexError) and "\n" not in str(info.value)
    with pytest.raises(HandRetargetError, match="prev"):
        opt.solve(np.full((5, 3), 0.1), prev=np.full(20, np.nan))


def test_scales_and_config(tmp_path):
    reach = robot_finger_reach("right")
    assert reach.shape == (5,) and (reach > 0.12).all() and (reach < 0.25).all()
    np.testing.assert_allclose(finger_scales("right", reach / 2), np.full(5, 2.0))
    path = tmp_path / "opt.yaml"
    path.write_text("pinch_weight: 8.0\nhuman_reach: [0.13, 0.17, 0.18, 0.17, 0.14]\n")
    config = load_config(HandOptimizerConfig, path)
    opt = HandOptimizer("left", config)
    np.testing.assert_allclose(opt.scale, robot_finger_reach("left") / np.array(config.human_reach))
    path.write_text("pinch_wieght: 8.0\n")
    with pytest.raises(ConfigError, match="pinch_wieght"):
        load_config(HandOptimizerConfig, path)
    with pytest.raises(HumdexError, match="pinch_full"):
        HandOptimizer("left", HandOptimizerConfig(pinch_full=0.04))


def test_converged_solution_is_a_local_minimum_of_the_documented_cost():
    """Jacobians, pinch terms and priors agree with `residuals`: a general bounded solver
    started at our converged solution cannot lower the cost."""
    from scipy.optimize import least_squares

    opt = HandOptimizer(
        "right", HandOptimizerConfig(max_iterations=60, max_iterations_pinch=60, tolerance=1e-10)
    )
    loose = opt.kinematics.fingertips(coupled_poses("right", 1, seed=4)[0]) / opt.scale[:, None]
    pinched = _pinch_targets(opt, 0.008)
    for human in (loose * 1.05, pinched):
        q = opt.solve(human)
        cost = np.sum(opt.residuals(q, human) ** 2)
        better = least_squares(
            lambda x, human=human: opt.residuals(x, human),
            q,
            bounds=opt.joint_limits,
            xtol=1e-12,
            ftol=1e-12,
            gtol=1e-12,
        )
        assert 2 * better.cost > cost * (1 - 1e-4)
