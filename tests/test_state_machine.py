"""State machine: modes, cosine ramps on every transition, e-stop without a ramp."""

import numpy as np
import pytest

from humdex.runtime.command import (
    IDLE_BODY,
    Q_DEFAULT,
    Command,
    StateMachine,
    cosine_weight,
)


def _live(offset: float) -> Command:
    body = IDLE_BODY.copy()
    body[6:] += offset
    return Command(body, {"left": np.full(20, offset), "right": np.full(20, -offset)})


def test_cosine_weight_shape():
    assert cosine_weight(0) == 0 and cosine_weight(1) == 1
    assert cosine_weight(0.5) == pytest.approx(0.5)
    assert cosine_weight(-1) == 0 and cosine_weight(2) == 1
    # zero slope at both ends, steepest in the middle
    assert cosine_weight(0.01) < 0.001 and 1 - cosine_weight(0.99) < 0.001


def test_idle_pose_is_twist2_default():
    assert IDLE_BODY.shape == (35,)
    assert IDLE_BODY[2] == 0.8 and np.all(IDLE_BODY[[0, 1, 3, 4, 5]] == 0)
    assert np.allclose(IDLE_BODY[6:], Q_DEFAULT)
    assert Q_DEFAULT[3] == 0.4 and Q_DEFAULT[18] == 1.2 and Q_DEFAULT[23] == -0.4


def test_follow_ramps_in_along_a_cosine_and_then_tracks():
    sm = StateMachine(ramp_s=1.0)
    assert sm.mode == "idle"
    sm.update(0.0)
    live = _live(0.5)
    sm.set_mode("follow", 0.0, "test")
    outs = [sm.update(t, live).body[6] - IDLE_BODY[6] for t in np.linspace(0, 1, 11)]
    expected = [0.5 * cosine_weight(s) for s in np.linspace(0, 1, 11)]
    assert np.allclose(outs, expected)
    assert not sm.ramping
    moved = _live(0.7)
    assert np.allclose(sm.update(1.1, moved).body, moved.body)  # tracks directly after the ramp
    assert np.allclose(sm.output.hands["left"], 0.7)


def test_hold_freezes_and_idle_ramps_back():
    sm = StateMachine(ramp_s=0.5)
    sm.set_mode("follow", 0.0)
    sm.update(0.6, _live(0.3))
    sm.update(0.7, _live(0.3))
    sm.set_mode("hold", 0.7)
    held = sm.update(0.8, _live(0.9)).body.copy()  # live input ignored while holding
    assert np.allclose(held, _live(0.3).body)
    assert np.allclose(sm.update(2.0, _live(-0.9)).body, held)
    sm.set_mode("idle", 2.0)
    mid = sm.update(2.25).body
    assert np.allclose(mid, held + 0.5 * (IDLE_BODY - held))
    assert np.allclose(sm.update(2.5).body, IDLE_BODY)


def test_ramp_is_continuous_when_interrupted():
    sm = StateMachine(ramp_s=1.0)
    sm.set_mode("follow", 0.0)
    before = sm.update(0.4, _live(1.0)).body.copy()
    sm.set_mode("idle", 0.4)  # interrupt the ramp half-way
    after = sm.update(0.4).body
    assert np.allclose(before, after)


def test_estop_reaches_default_immediately_and_logs():
    sm = StateMachine(ramp_s=1.0)
    sm.set_mode("follow", 0.0)
    sm.update(2.0, _live(0.4))
    sm.set_mode("default", 2.0, "e-stop")
    assert np.allclose(sm.update(2.0).body, sm.default.body)
    assert [(t.source, t.target) for t in sm.transitions] == [
        ("idle", "follow"),
        ("follow", "default"),
    ]
    assert sm.transitions[-1].time == 2.0 and sm.transitions[-1].reason == "e-stop"
    with pytest.raises(ValueError):
        sm.set_mode("dance", 3.0)
