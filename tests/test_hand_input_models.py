"""Glove and vision hand-input error models: their output statistics match their parameters, the
occlusion test sees what a headset would, and the vision jitter is the real recording's."""

from __future__ import annotations

import numpy as np
import pytest

from humdex.errors import ConfigError
from humdex.mocap.hand_input_models import (
    TIPS,
    GloveModel,
    HandView,
    VisionModel,
    finger_weights,
    input_model,
    measure_jitter,
    occluded_tips,
)
from humdex.mocap.synthetic import hand_points

OPEN = hand_points(0.0, 0.0, 0.0, "right")
FIST = hand_points(1.0, 0.0, 0.0, "right")
PALM = [0, 1, 5, 9, 13, 17]
BEHIND = HandView(np.array([-0.4, 0.0, 0.05]))  # the eye on the back of the hand
FRONT = HandView(np.array([0.4, 0.0, 0.05]))  # the eye facing the palm


def _errors(channel, n: int, dt: float, points=OPEN) -> np.ndarray:
    return np.stack([channel(points, k * dt) - points for k in range(n)])


def test_glove_jitter_grows_along_the_finger_and_spares_the_palm():
    model = GloveModel(jitter_m=0.001, drift_m=0.0, bias_m=0.0)
    err = _errors(model.channel("right", np.random.default_rng(0)), 3000, 0.01)
    assert np.allclose(err[:, PALM], 0.0)
    assert err[:, list(TIPS)].std() == pytest.approx(0.001, rel=0.05)
    w = finger_weights(OPEN)
    pip = 6  # index PIP sits part way along the finger
    assert 0.2 < w[pip] < 0.7
    assert err[:, pip].std() == pytest.approx(0.001 * w[pip], rel=0.08)
    # white: consecutive errors uncorrelated
    tip = err[:, 8].ravel()
    assert abs(np.corrcoef(err[1:, 8].ravel(), err[:-1, 8].ravel())[0, 1]) < 0.06 and tip.std() > 0


def test_glove_bias_is_per_operator_and_constant_in_time():
    model = GloveModel(jitter_m=0.0, drift_m=0.0, bias_m=0.005)
    per_op = np.stack(
        [
            model.channel("right", np.random.default_rng(s))(OPEN, 0.0)[list(TIPS)]
            - OPEN[list(TIPS)]
            for s in range(400)
        ]
    )
    assert per_op.std() == pytest.approx(0.005, rel=0.06)
    assert abs(per_op.mean()) < 0.0005
    one = model.channel("right", np.random.default_rng(1))
    assert np.allclose(one(OPEN, 0.0), one(OPEN, 50.0))


def test_glove_drift_is_slow_with_its_time_constant_and_stationary_size():
    tau, dt = 5.0, 0.1
    model = GloveModel(jitter_m=0.0, drift_m=0.003, drift_tau_s=tau, bias_m=0.0)
    err = _errors(model.channel("right", np.random.default_rng(2)), 20000, dt)[:, list(TIPS)]
    x = err.reshape(len(err), -1)
    assert x.std() == pytest.approx(0.003, rel=0.1)
    lag = int(tau / dt)
    ac = np.mean([np.corrcoef(x[lag:, i], x[:-lag, i])[0, 1] for i in range(x.shape[1])])
    assert ac == pytest.approx(np.exp(-1), abs=0.08)
    step = np.corrcoef(x[1:, 0], x[:-1, 0])[0, 1]
    assert step > 0.95  # slow: neighbouring samples nearly equal


def test_vision_jitter_on_fingers_and_palm_without_occlusion():
    model = VisionModel(loss_rate_hz=0.0)
    ch = model.channel("right", np.random.default_rng(3))
    err = _errors(ch, 3000, 1 / 30)
    assert np.allclose(err[:, 0], 0.0)
    assert err[:, list(TIPS)].std() == pytest.approx(model.jitter_m, rel=0.05)
    assert err[:, [1, 5, 9, 13, 17]].std() == pytest.approx(model.palm_jitter_m, rel=0.06)
    assert ch.counts["lost"] == ch.counts["frozen"] == 0


def test_vision_spontaneous_losses_match_their_rate_and_length():
    rate, mean, dt = 0.5, 0.3, 1 / 30
    ch = VisionModel(loss_rate_hz=rate, loss_mean_s=mean).channel("right", np.random.default_rng(4))
    lost = np.array([ch(OPEN, k * dt) is None for k in range(60000)])
    expected = rate * mean / (1 + rate * mean)  # on/off renewal process
    assert lost.mean() == pytest.approx(expected, rel=0.12)
    starts = np.count_nonzero(lost[1:] & ~lost[:-1])
    assert starts / (len(lost) * dt * (1 - lost.mean())) == pytest.approx(rate, rel=0.15)


def test_occlusion_from_the_headset_viewpoint():
    assert occluded_tips(FIST, BEHIND, "right").all()  # curled fingers behind the back of the hand
    assert not occluded_tips(FIST, FRONT, "right").any()
    assert not occluded_tips(OPEN, BEHIND, "right").any()  # open fingers reach past the palm
    # a held object between the fingers and the eye hides them too
    from humdex.retarget.hand.keypoints import keypoints_in_wrist

    tips = keypoints_in_wrist(OPEN, "mediapipe21", "right")[list(TIPS)]
    ball = HandView(np.array([0.0, 0.0, 0.6]), ((tips.mean(axis=0) + [0, 0, 0.08], 0.07),))
    assert occluded_tips(OPEN, ball, "right").sum() >= 3
    # the left hand is the mirror image: the same test holds with its own frame
    left_fist = hand_points(1.0, 0.0, 0.0, "left")
    assert occluded_tips(left_fist, BEHIND, "left").all()


def test_vision_freezes_then_loses_an_occluded_hand_and_recovers():
    model = VisionModel(loss_rate_hz=0.0, freeze_s=0.5)
    ch = model.channel("right", np.random.default_rng(5))
    dt = 1 / 30
    seen = ch(FIST, 0.0, FRONT)
    assert seen is not None
    out = [ch(FIST, (k + 1) * dt, BEHIND) for k in range(30)]
    frozen = [o for o in out if o is not None]
    assert len(frozen) == pytest.approx(0.5 / dt, abs=1.5)  # frozen for freeze_s ...
    assert all(np.array_equal(f, seen) for f in frozen)  # ... on the last seen pose
    assert out[-1] is None  # then lost
    back = ch(FIST, 2.0, FRONT)
    assert back is not None and not np.array_equal(back, seen)


def test_measure_jitter_recovers_known_noise():
    rng = np.random.default_rng(6)
    t = np.arange(900) / 30
    motion = 0.03 * np.sin(1.3 * t)[:, None, None] * np.ones((1, 5, 3))
    est = measure_jitter(motion + rng.normal(0.0, 0.002, motion.shape))
    assert est == pytest.approx([0.002] * 3, rel=0.08)


def test_vision_defaults_are_the_real_recordings_jitter(shared):
    rec = np.load(shared("data", "hands", "mediapipe21_right_dexretargeting.npy"))
    model = VisionModel()
    assert measure_jitter(rec[:, list(TIPS)]).mean() == pytest.approx(model.jitter_m, rel=0.1)
    assert measure_jitter(rec[:, [1, 5, 9, 13, 17]]).mean() == pytest.approx(
        model.palm_jitter_m, rel=0.2
    )
    glove = GloveModel()
    assert glove.jitter_m < model.jitter_m  # a glove's fused joint angles are much smoother


def test_input_model_by_name():
    assert input_model("glove", bias_m=0.0).bias_m == 0.0
    assert input_model("vision").name == "vision"
    with pytest.raises(ConfigError, match="unknown hand input 'gloves'"):
        input_model("gloves")
