"""The pinch closure: gaps closed to the optimizer's pinch rule, nothing else moved, limits kept."""

import numpy as np
import pytest

from humdex.retarget.hand import evaluation as ev
from humdex.retarget.hand import human_hand as hh
from humdex.retarget.hand.keypoints import fingertips_in_wrist
from humdex.retarget.hand.kinematics import WujiHandKinematics
from humdex.retarget.hand.mlp import MLPRetargeter
from humdex.retarget.hand.pinch import PinchCloser

KIN = WujiHandKinematics("right")


def human_with_gaps(gaps_m: dict[int, float]) -> np.ndarray:
    """Human fingertips whose thumb -> finger f gap is gaps_m[f] (others 10 cm away)."""
    tips = np.tile([0.0, 0.0, 0.1], (5, 1))
    for f in range(1, 5):
        tips[f] = tips[0] + np.array([0.0, gaps_m.get(f, 0.1), 0.0])
    return tips


@pytest.fixture(scope="module")
def net() -> MLPRetargeter:
    return MLPRetargeter.from_file(ev.default_model_path("right"))


@pytest.fixture(scope="module")
def closer() -> PinchCloser:
    return PinchCloser("right")


def robot_gaps(q: np.ndarray) -> np.ndarray:
    tips = KIN.fingertips(q)
    return np.linalg.norm(tips[1:] - tips[0], axis=-1)


@pytest.mark.parametrize("finger", [1, 2, 3, 4])
def test_the_mlps_missed_pinches_are_closed_to_the_rule_and_only_the_pair_moves(
    net, closer, finger
):
    name = ["pinch_index", "pinch_middle", "pinch_ring", "pinch_little"][finger - 1]
    human = fingertips_in_wrist(hh.keypoints(hh.canonical_pose(name)), "mediapipe21", "right")
    q0 = np.clip(net.infer(human), *net.joint_limits)
    q = closer.close(q0, human)
    human_gap = np.linalg.norm(human[finger] - human[0])
    assert human_gap < closer.config.pinch_full  # a full-weight pinch: the rule applies whole
    want = human_gap**2 / closer.config.pinch_start
    assert robot_gaps(q)[finger - 1] == pytest.approx(want, abs=1e-3)
    moved = np.abs(q - q0).reshape(5, 4).max(axis=1) > 1e-12
    assert moved[0] and moved[finger]
    untouched = [
        f
        for f in range(1, 5)
        if f != finger and np.linalg.norm(human[f] - human[0]) > closer.config.pinch_start
    ]
    assert not moved[untouched].any()
    # Each moved finger keeps its coupling (joint4 - ratio * joint3 unchanged).
    ratio = np.asarray(closer.config.coupling_ratio)

    def coupling(x: np.ndarray) -> np.ndarray:
        return x.reshape(5, 4)[:, 3] - ratio * x.reshape(5, 4)[:, 2]

    np.testing.assert_allclose(coupling(q), coupling(q0), atol=1e-9)


def test_outside_the_zone_nothing_moves_and_at_its_edge_the_change_is_small(net, closer):
    q0 = np.clip(net.infer(human_with_gaps({1: 0.05})), *net.joint_limits)
    start = closer.config.pinch_start
    outside = human_with_gaps({1: start + 1e-4})
    assert not closer.pinching(outside)
    np.testing.assert_array_equal(closer.close(q0, outside), q0)
    edge = closer.close(q0, human_with_gaps({1: start - 1e-4}))  # share ~1e-7: continuous entry
    assert np.abs(edge - q0).max() < 1e-3
    deeper = closer.close(q0, human_with_gaps({1: (start + closer.config.pinch_full) / 2}))
    assert np.abs(deeper - q0).max() > 10 * np.abs(edge - q0).max()


def test_two_pinches_at_once_close_to_the_blend_and_limits_hold(net, closer):
    lower, upper = closer.lower, closer.upper
    rng = np.random.default_rng(3)
    for _ in range(20):
        q0 = rng.uniform(lower, upper)
        q = closer.close(q0, human_with_gaps({1: 0.004, 2: 0.006}))
        assert np.all(q >= lower) and np.all(q <= upper) and np.isfinite(q).all()
    # The thumb serves two pairs at once: index fully in the zone, middle partly (2 cm: the
    # smoothstep share s of the ramp from 3 to 1.5 cm), so the middle gap goes to
    # (1 - s) |start gap| + s d. The middle starts ~10 cm off (these gaps are not the pose's),
    # so the closer gets more steps than the default.
    human = fingertips_in_wrist(
        hh.keypoints(hh.canonical_pose("pinch_index")), "mediapipe21", "right"
    )
    gaps = {1: 0.004, 2: 0.02}
    q0 = np.clip(net.infer(human), lower, upper)
    far = PinchCloser("right", iterations=40)
    q = far.close(q0, human_with_gaps(gaps))
    cfg = far.config
    t = (cfg.pinch_start - gaps[2]) / (cfg.pinch_start - cfg.pinch_full)
    share = t * t * (3 - 2 * t)
    want = [
        gaps[1] ** 2 / cfg.pinch_start,
        (1 - share) * robot_gaps(q0)[1] + share * gaps[2] ** 2 / cfg.pinch_start,
    ]
    np.testing.assert_allclose(robot_gaps(q)[:2], want, atol=1e-3)
