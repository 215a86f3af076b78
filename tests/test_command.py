"""35-D command builder: round trip on TWIST2's G1 reference motions, yaw wrapping, resampling."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path
from scipy.spatial.transform import Rotation

from humdex.retarget.command import (
    CommandBuilder, CommandError, CommandStream, _root_euler_one, build_commands, integrate_commands, resample,
    root_euler, wrap_angle,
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
    times, cmd = build_commands(qpos, t)
    assert cmd.shape == (len(qpos), 35) and np.isfinite(cmd).all()
    yaw = root_euler(qpos[:, 3:7])[:, 2]
    xy, yaw_back = integrate_commands(cmd, times, qpos[0, :2], yaw[0])
    path = np.linalg.norm(np.diff(qpos[:, :2], axis=0), axis=1).sum()
    assert np.abs(xy - qpos[:, :2]).max() < 0.02 + 0.01 * path
    yaw_error = np.abs(wrap_angle(yaw_back - yaw))
    # no drift; the walks turn up to 0.5 rad between their first two frames, which central
    # differences spread over frame 1, so that frame alone is off
    assert yaw_error[2:].max() < 0.05 and np.median(yaw_error) < 0.005 and yaw_error[-1] < 0.02
    assert np.allclose(cmd[:, 2], qpos[:, 2]) and np.allclose(cmd[:, 6:], qpos[:, 7:])
    roll_pitch = Rotation.from_quat(qpos[:, [4, 5, 6, 3]]).as_euler("ZYX")[:, [2, 1]]
    assert np.allclose(cmd[:, 3:5], roll_pitch, atol=1e-9)


def test_real_timestamps_not_an_assumed_rate():
    qpos, t = load_clip(CLIPS[0])
    keep = np.sort(np.random.default_rng(0).choice(len(t), len(t) // 2, replace=False))
    _, full = build_commands(qpos, t)
    times, sparse = build_commands(qpos[keep], t[keep])
    # dropped frames change the spacing, not the velocity scale
    assert np.median(np.abs(sparse[:, 0] - full[keep, 0])) < 0.05 * np.abs(full[:, 0]).max()


def test_yaw_rate_through_plus_minus_pi_has_no_spike():
    t = np.arange(0, 4, 0.01)
    yaw = wrap_angle(2.5 + 3.0 * t)  # crosses +-pi several times
    qpos = np.zeros((len(t), 36))
    qpos[:, 3], qpos[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    _, cmd = build_commands(qpos, t)
    assert np.allclose(cmd[:, 5], 3.0, atol=1e-6)
    stream = CommandStream()
    rates = [stream.update(ti, q)[5] for ti, q in zip(t, qpos)]
    assert np.allclose(rates[1:], 3.0, atol=1e-6)


def test_resampling_to_the_policy_rate():
    qpos, t = load_clip(CLIPS[2])
    times, cmd = build_commands(qpos, t, resample_hz=50.0)
    assert np.allclose(np.diff(times), 0.02)
    assert times[-1] <= t[-1] + 1e-9 and t[-1] - times[-1] < 0.02
    assert np.allclose(cmd[:, 6:], resample(qpos, t, 50.0)[1][:, 7:])
    yaw = root_euler(qpos[:, 3:7])[:, 2]
    xy, _ = integrate_commands(cmd, times, qpos[0, :2], yaw[0])
    assert np.abs(xy[-1] - np.array([np.interp(times[-1], t, qpos[:, i]) for i in (0, 1)])).max() < 0.05


def test_stream_is_exactly_invertible_and_rejects_nan():
    qpos, t = load_clip(CLIPS[1])
    t = t + np.random.default_rng(1).uniform(0, 0.004, len(t))  # jittered ticks
    stream = CommandStream()
    cmd = np.array([stream.update(ti, q) for ti, q in zip(t, qpos)])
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


def test_the_stream_s_scalar_euler_is_the_vectorised_one():
    quats = Rotation.random(500, random_state=7).as_quat()[:, [3, 0, 1, 2]] * 1.7  # not unit length
    quats[:3] = [[1, 0, 0, 0], [0.5, 0.5, 0.5, 0.5], [np.sqrt(0.5), 0, np.sqrt(0.5), 0]]  # pitch +90 deg
    scalar = np.array([_root_euler_one(*q) for q in quats])
    np.testing.assert_allclose(scalar, root_euler(quats), atol=1e-12)


def test_builder_offers_both_forms():
    qpos, t = load_clip(CLIPS[2])
    builder = CommandBuilder()
    _, batch = builder.build(qpos, t)
    live = np.array([builder.update(ti, q) for ti, q in zip(t, qpos)])
    assert np.allclose(batch[:, 2:5], live[:, 2:5]) and np.allclose(batch[:, 6:], live[:, 6:])
    assert np.corrcoef(batch[5:, 0], live[5:, 0])[0, 1] > 0.9  # central vs backward differences
