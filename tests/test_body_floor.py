"""Floor tracking: a capture whose root drifts over its own floor keeps the robot's feet on the
floor, and a real jump stays a jump, offline and streamed alike."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import human_frame_from_robot
from humdex.frames import HumanMotion
from humdex.retarget.body import PELVIS_STAND_Z, Q_STAND, BodyRetargeter
from humdex.retarget.body_config import load_body_config
from humdex.retarget.floor import FloorTracker
from humdex.retarget.metrics import sole_heights

RATE = 50.0
DRIFT = 0.03  # m/s: 30 cm over the 10 s walk
G = 9.81


def _qpos(q: np.ndarray, z: float = PELVIS_STAND_Z) -> np.ndarray:
    out = np.zeros(36)
    out[2], out[3], out[7:] = z, 1.0, q
    return out


def _step_in_place(t: float) -> np.ndarray:
    """Stepping in place, 1 s a cycle: each foot swings for 0.3 s while the other stands."""
    q = Q_STAND.copy()
    phase = t % 1.0
    for side, start in ((0, 0.0), (6, 0.5)):
        if start <= phase < start + 0.3:
            lift = np.sin(np.pi * (phase - start) / 0.3)
            q[side + 0] -= 0.5 * lift  # hip pitch
            q[side + 3] += 1.0 * lift  # knee
            q[side + 4] -= 0.5 * lift  # ankle pitch
    return q


def _motion(times: np.ndarray, pose, lift) -> HumanMotion:
    """The synthetic human of robot poses pose(t), every joint raised by lift(t) (drift, jumps)."""
    frames = [human_frame_from_robot(_qpos(pose(t)), timestamp=float(t)) for t in times]
    positions = np.stack([f.positions for f in frames])
    positions[..., 2] += np.array([lift(t) for t in times])[:, None]
    return HumanMotion(
        times, positions, np.stack([f.quaternions for f in frames]), frames[0].present
    )


def _calibrated(enabled: bool = True) -> BodyRetargeter:
    """Calibrated from a relaxed stance with the floor given (as a live session does)."""
    rt = BodyRetargeter(load_body_config(floor_tracking={"enabled": enabled}))
    rest = human_frame_from_robot(_qpos(np.zeros(29)))
    stand = human_frame_from_robot(_qpos(Q_STAND))
    rt.calibrate(
        rest, floor_z=float(min(stand.position("left_ankle")[2], stand.position("right_ankle")[2]))
    )
    return rt


def _jump(t: float, hang: float = 0.5, takeoffs: tuple[float, ...] = (1.0, 2.5)) -> float:
    """Ballistic flights of `hang` seconds (apex g·hang²/8 ≈ 0.31 m) from each takeoff time."""
    for t0 in takeoffs:
        if t0 <= t < t0 + hang:
            v = G * hang / 2
            return v * (t - t0) - 0.5 * G * (t - t0) ** 2
    return 0.0


def test_slow_root_drift_while_walking_keeps_the_feet_on_the_floor():
    times = np.arange(0.0, 10.0, 1.0 / RATE)
    motion = _motion(times, _step_in_place, lambda t: DRIFT * t)
    tracked = sole_heights(_calibrated().retarget_motion(motion)).min(axis=1)
    fixed = sole_heights(_calibrated(enabled=False).retarget_motion(motion)).min(axis=1)
    late = times > 0.5
    # without tracking the robot floats up with the capture's root; with it, it stays down
    assert np.percentile(fixed[times > 9.0], 50) > 0.2
    assert abs(np.median(tracked[late])) < 0.005
    assert np.abs(tracked[late]).max() < 0.015, np.abs(tracked[late]).max()


def test_a_jump_stays_a_jump_on_a_drifting_capture():
    times = np.arange(0.0, 4.5, 1.0 / RATE)
    motion = _motion(times, lambda t: Q_STAND, lambda t: DRIFT * t + _jump(t))
    rt = _calibrated()
    lower = sole_heights(rt.retarget_motion(motion)).min(axis=1)
    scale = rt.calibration.scale["leg"]
    for takeoff in (1.0, 2.5):
        apex = round((takeoff + 0.25) * RATE)
        assert lower[apex] == pytest.approx(scale * G * 0.5**2 / 8, abs=0.02)
        standing = (times > takeoff + 0.5 + 0.3) & (times < takeoff + 1.4)
        assert np.abs(lower[standing]).max() < 0.015


def test_streamed_frames_track_the_floor_like_the_whole_clip():
    times = np.arange(0.0, 4.5, 1.0 / RATE)
    motion = _motion(times, _step_in_place, lambda t: DRIFT * t + _jump(t, takeoffs=(2.0,)))
    offline = _calibrated().retarget_motion(motion)
    rt = _calibrated()
    live = np.stack([rt.retarget(motion.frame(t)) for t in range(len(motion))])
    assert np.allclose(live, offline, atol=1e-6)


def test_tracker_holds_while_airborne_and_ignores_bad_samples():
    cfg = load_body_config().floor_tracking
    tracker = FloorTracker(cfg)
    times = np.arange(0.0, 1.0, 0.01)
    offsets = tracker.track(times, np.full(len(times), 0.1))  # standing on a floor 10 cm up
    assert offsets[-1] == pytest.approx(0.1, abs=1e-3)
    # a rising foot holds its height only while within still_range: then the offset holds
    rising = tracker.track(times + 1.0, 0.1 + 0.5 * times)
    assert np.abs(rising - 0.1).max() <= cfg.still_range
    assert np.all(rising[10:] == rising[10])
    # NaN and a rewound clock change nothing
    offsets = rising
    assert tracker.update(2.5, float("nan")) == pytest.approx(offsets[-1])
    assert tracker.update(0.0, 0.5) == pytest.approx(offsets[-1])
