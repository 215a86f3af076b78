"""35-D command builder: round trip on TWIST2's G1 reference motions, yaw wrapping, resampling,
one rate filter offline and live, held in the trained range."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import shared_path
from humdex.geometry import roll_pitch_yaw as root_euler
from humdex.geometry import wrap_angle
from humdex.retarget.command import (
    RATE_TAU_S,
    TRAINED_RATES,
    CommandBuilder,
    CommandError,
    CommandStream,
    build_commands,
    command_smoothness,
    integrate_commands,
    resample,
)

CLIPS = ["0807_yanjie_walk_001", "0807_yanjie_walk_006", "accad_A3___Swing_t2"]


def load_clip(name: str) -> tuple[np.ndarray, np.ndarray]:
    data = np.load(shared_path("assets", "twist2", f"{name}.npz"))
    quat = data["root_rot_xyzw"] / np.linalg.norm(data["root_rot_xyzw"], axis=1, keepdims=True)
    qpos = np.concatenate([data["root_pos"], quat[:, [3, 0, 1, 2]], data["dof_pos"]], axis=1)
    return qpos, np.arange(len(qpos)) / float(data["fps"])


@pytest.mark.parametrize("clip", CLIPS)
def test_commands_integrate_back_to_the_reference_path(clip):
    qpos, t = load_clip(clip)
    times, cmd = build_commands(qpos, t, bounded=False)
    assert cmd.shape == (len(qpos), 35) and np.isfinite(cmd).all()
    yaw = np.unwrap(root_euler(qpos[:, 3:7])[:, 2])
    xy, yaw_back = integrate_commands(cmd, times, qpos[0, :2], yaw[0], scheme="backward")
    # the filtered rates integrate to the path about two time constants late, without drift
    late = np.clip(times - 2 * RATE_TAU_S, times[0], None)
    ref_xy = np.stack([np.interp(late, t, qpos[:, i]) for i in (0, 1)], axis=1)
    path = np.linalg.norm(np.diff(qpos[:, :2], axis=0), axis=1).sum()
    assert np.abs(xy - ref_xy).max() < 0.02 + 0.01 * path
    yaw_error = np.abs(wrap_angle(yaw_back - np.interp(late, t, yaw)))
    # no drift; where the walks turn fast (0.5 rad between their first two frames) a delay is
    # only an approximation of the filter
    assert yaw_error[5:].max() < 0.2 and np.median(yaw_error) < 0.02 and yaw_error[-1] < 0.03
    assert np.allclose(cmd[:, 2], qpos[:, 2]) and np.allclose(cmd[:, 6:], qpos[:, 7:])
    roll_pitch = Rotation.from_quat(qpos[:, [4, 5, 6, 3]]).as_euler("ZYX")[:, [2, 1]]
    assert np.allclose(cmd[:, 3:5], roll_pitch, atol=1e-9)


def test_real_timestamps_not_an_assumed_rate():
    qpos, t = load_clip(CLIPS[0])
    keep = np.sort(np.random.default_rng(0).choice(len(t), len(t) // 2, replace=False))
    _, full = build_commands(qpos, t)
    _times, sparse = build_commands(qpos[keep], t[keep])
    # dropped frames change the spacing, not the velocity scale
    assert np.median(np.abs(sparse[:, 0] - full[keep, 0])) < 0.05 * np.abs(full[:, 0]).max()


def test_yaw_rate_through_plus_minus_pi_has_no_spike():
    t = np.arange(0, 4, 0.01)
    yaw = wrap_angle(2.5 + 2.5 * t)  # crosses +-pi several times
    qpos = np.zeros((len(t), 36))
    qpos[:, 3], qpos[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    _, cmd = build_commands(qpos, t)
    settled = t > 20 * RATE_TAU_S
    assert np.allclose(cmd[settled, 5], 2.5, atol=1e-6)
    assert np.all(np.diff(cmd[:, 5]) >= -1e-12)  # a smooth rise, no spike at any crossing
    stream = CommandStream()
    rates = [stream.update(ti, q)[5] for ti, q in zip(t, qpos, strict=True)]
    assert np.allclose(rates, cmd[:, 5], atol=1e-12)


def test_resampling_to_the_policy_rate():
    qpos, t = load_clip(CLIPS[2])
    times, cmd = build_commands(qpos, t, resample_hz=50.0)
    assert np.allclose(np.diff(times), 0.02)
    assert times[-1] <= t[-1] + 1e-9 and t[-1] - times[-1] < 0.02
    assert np.allclose(cmd[:, 6:], resample(qpos, t, 50.0)[1][:, 7:])
    yaw = root_euler(qpos[:, 3:7])[:, 2]
    xy, _ = integrate_commands(cmd, times, qpos[0, :2], yaw[0])
    assert (
        np.abs(xy[-1] - np.array([np.interp(times[-1], t, qpos[:, i]) for i in (0, 1)])).max()
        < 0.05
    )


def test_stream_is_exactly_invertible_and_rejects_nan():
    qpos, t = load_clip(CLIPS[1])
    t = t + np.random.default_rng(1).uniform(0, 0.004, len(t))  # jittered ticks
    stream = CommandStream(tau_s=0.0, bounded=False)  # raw differences: exactly invertible
    cmd = np.array([stream.update(ti, q) for ti, q in zip(t, qpos, strict=True)])
    yaw = root_euler(qpos[:, 3:7])[:, 2]
    xy, yaw_back = integrate_commands(cmd, t, qpos[0, :2], yaw[0], scheme="backward")
    assert np.abs(xy - qpos[:, :2]).max() < 1e-9
    assert np.abs(wrap_angle(yaw_back - yaw)).max() < 1e-9
    bad = qpos[0].copy()
    bad[10] = np.nan
    with pytest.raises(CommandError):
        stream.update(t[-1] + 0.02, bad)
    with pytest.raises(CommandError):
        build_commands(qpos, t[::-1])


def test_builder_offers_both_forms():
    qpos, t = load_clip(CLIPS[2])
    builder = CommandBuilder()
    _, batch = builder.build(qpos, t)
    live = np.array([builder.update(ti, q) for ti, q in zip(t, qpos, strict=True)])
    np.testing.assert_allclose(live, batch, atol=1e-12)  # one filter offline and live


def _swaying_walk(rate_hz: float = 120.0, seconds: float = 6.0):
    """A root walking straight at 1 m/s with the pelvis's own sway and mocap noise."""
    rng = np.random.default_rng(3)
    t = np.arange(0, seconds, 1 / rate_hz)
    yaw = 0.08 * np.sin(2 * np.pi * 1.8 * t) + rng.normal(0, 0.01, len(t))
    qpos = np.zeros((len(t), 36))
    qpos[:, 0] = t + rng.normal(0, 0.002, len(t))
    qpos[:, 1] = 0.03 * np.sin(2 * np.pi * 0.9 * t)
    qpos[:, 2] = 0.78
    qpos[:, 3], qpos[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    return qpos, t


def test_the_rate_filter_removes_frame_to_frame_spikes_and_keeps_the_speed():
    qpos, t = _swaying_walk()
    _, raw = build_commands(qpos, t, tau_s=0.0, bounded=False)
    _, smooth = build_commands(qpos, t)
    before, after = command_smoothness(raw, t), command_smoothness(smooth, t)
    for rate in ("vx", "yaw_rate"):
        assert after[rate]["max_step"] < before[rate]["max_step"] / 5, (before, after)
        assert after[rate]["jerk_rms"] < before[rate]["jerk_rms"] / 20, (before, after)
    steady = t > 1.0
    assert abs(smooth[steady, 0].mean() - 1.0) < 0.02  # the walking speed itself is kept


def test_rates_stay_in_the_range_twist2_was_trained_on():
    t = np.arange(0, 3, 0.01)
    yaw = wrap_angle(6.0 * t)  # a 6 rad/s spin and a 3 m/s sideways dash
    qpos = np.zeros((len(t), 36))
    qpos[:, 1] = 3.0 * t
    qpos[:, 3], qpos[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    _, cmd = build_commands(qpos, t)
    for col, name in ((0, "vx"), (1, "vy"), (5, "yaw_rate")):
        low, high = TRAINED_RATES[name]
        assert low <= cmd[:, col].min() and cmd[:, col].max() <= high
    assert np.isclose(cmd[-1, 5], TRAINED_RATES["yaw_rate"][1])
