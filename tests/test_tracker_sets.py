"""The SlimeVR tracker-set model: exact with every segment tracked and no IMU faults, its noise
and drift have the statistics it is configured with, and untracked segments follow SlimeVR's
inference rules."""

import numpy as np
import pytest

from humdex.errors import ConfigError
from humdex.frames import JOINT_INDEX, HumanMotion
from humdex.geometry import quat_conjugate, quat_mul
from humdex.mocap.body_model import Skeleton
from humdex.mocap.synthetic import body_pose
from humdex.mocap.tracker_sets import (
    TRACKER_SEGMENT,
    TRACKER_SETS,
    TrackerSetModel,
    yaw_only,
)

CLEAN = {"drift_deg_per_min": 0.0, "walk_deg_per_sqrt_s": 0.0, "noise_deg": 0.0}


@pytest.fixture(scope="module")
def operator():
    """The synthetic operator's program (reaching, squatting, turning, stepping) at 20 Hz."""
    sk = Skeleton.from_height(1.75)
    times = np.arange(0.0, 60.0, 0.05)
    frames = [body_pose(t, sk) for t in times]
    rest = sk.fk(np.tile([1.0, 0.0, 0.0, 0.0], (19, 1)), frames[0].positions[0])
    return HumanMotion(
        times,
        np.stack([f.positions for f in frames]),
        np.stack([f.quaternions for f in frames]),
        frames[0].present,
        rest=rest,
    )


@pytest.fixture(scope="module")
def sparse(operator):
    """The same program at 1 Hz: the IMU-fault statistics need many sessions, not many frames."""
    every = slice(None, None, 20)
    return HumanMotion(
        operator.timestamps[every],
        operator.positions[every],
        operator.quaternions[every],
        operator.present,
        rest=operator.rest,
    )


def _measure(model, motion):
    """Tracker -> (T, 4) measured orientations over a motion, and the session's drift rates."""
    f = model.online(motion.rest)
    per_frame = [f.measure(motion.frame(i)) for i in range(len(motion))]
    return {k: np.stack([m[k] for m in per_frame]) for k in per_frame[0]}, f.drift_rates


def _angle(a, b):
    """Rotation angle between unit quaternions, row by row."""
    return 2 * np.arccos(np.clip(np.abs(np.sum(a * b, axis=-1)), 0, 1))


def test_sets_and_bad_configurations():
    assert {k: len(v) for k, v in TRACKER_SETS.items()} == {14: 14, 10: 10, 7: 7}
    assert set(TRACKER_SETS[7]) < set(TRACKER_SETS[10]) < set(TRACKER_SETS[14])
    with pytest.raises(ConfigError, match="no tracker set of 9"):
        TrackerSetModel.with_count(9)
    with pytest.raises(ConfigError, match="unknown trackers"):
        TrackerSetModel(("chest", "tail"))
    with pytest.raises(ConfigError, match="noise_deg"):
        TrackerSetModel(("chest",), noise_deg=float("nan"))


def test_every_segment_tracked_without_faults_is_the_motion_itself(operator):
    out = TrackerSetModel(tuple(TRACKER_SEGMENT), **CLEAN).apply(operator)
    tracked = [JOINT_INDEX[j] for j in TRACKER_SEGMENT.values()]
    np.testing.assert_allclose(out.positions, operator.positions, atol=1e-9)
    np.testing.assert_allclose(
        np.abs(np.sum(out.quaternions[:, tracked] * operator.quaternions[:, tracked], -1)),
        1,
        atol=1e-9,
    )


def test_fewer_trackers_lose_more_of_the_pose(operator):
    errors = {}
    for k in (14, 10, 7):
        out = TrackerSetModel.with_count(k, **CLEAN).apply(operator)
        errors[k] = float(np.mean(np.linalg.norm(out.positions - operator.positions, axis=-1)))
    assert errors[14] < errors[10] < errors[7]
    assert errors[14] < 0.005 and errors[7] > 0.003  # metres, mean over joints and frames


def test_white_noise_has_the_configured_spread(operator):
    sigma = 2.0
    model = TrackerSetModel(
        tuple(TRACKER_SEGMENT), drift_deg_per_min=0, walk_deg_per_sqrt_s=0, noise_deg=sigma, seed=3
    )
    measured, _ = _measure(model, operator)
    true = operator.quaternions[:, JOINT_INDEX["left_elbow"]]
    theta = _angle(measured["left_lower_arm"], true)
    # a rotation vector with N(0, s) components has E[angle^2] = 3 s^2
    assert np.mean(theta**2) == pytest.approx(3 * np.radians(sigma) ** 2, rel=0.12)
    # independent between trackers
    other = _angle(measured["right_lower_arm"], operator.quaternions[:, JOINT_INDEX["right_elbow"]])
    assert abs(np.corrcoef(theta, other)[0, 1]) < 0.1


def test_heading_drift_rates_and_random_walk_have_the_configured_statistics(sparse):
    operator = sparse
    rates = []
    for seed in range(40):
        model = TrackerSetModel(
            tuple(TRACKER_SEGMENT),
            drift_deg_per_min=3.0,
            walk_deg_per_sqrt_s=0.0,
            noise_deg=0.0,
            seed=seed,
        )
        measured, drift = _measure(model, operator)
        true = operator.quaternions[:, JOINT_INDEX["chest"]]
        err = quat_mul(measured["chest"], quat_conjugate(true))  # world-frame error: a pure yaw
        np.testing.assert_allclose(err[:, 1:3], 0, atol=1e-9)
        yaw = 2 * np.arctan2(err[:, 3], err[:, 0])
        t = operator.timestamps - operator.timestamps[0]
        np.testing.assert_allclose(yaw, drift["chest"] * t, atol=1e-9)
        rates += list(drift.values())
    assert np.degrees(np.std(rates)) * 60 == pytest.approx(3.0, rel=0.1)  # deg/min
    walks = []
    for seed in range(200):
        model = TrackerSetModel(
            ("hip",), drift_deg_per_min=0, walk_deg_per_sqrt_s=0.5, noise_deg=0, seed=seed
        )
        err = quat_mul(
            _measure(model, operator)[0]["hip"][-1], quat_conjugate(operator.quaternions[-1, 0])
        )
        walks.append(2 * np.arctan2(err[3], err[0]))
    span = operator.timestamps[-1] - operator.timestamps[0]
    assert np.degrees(np.std(walks)) == pytest.approx(0.5 * np.sqrt(span), rel=0.15)


def test_sets_share_their_random_numbers_and_the_online_filter_matches_apply(operator):
    """Same seed: a tracker worn in two sets has the same faults (paired comparison across K);
    the per-frame filter a closed-loop operator uses gives what `apply` gives."""
    m14, _ = _measure(TrackerSetModel.with_count(14, seed=5), operator)
    m7, _ = _measure(TrackerSetModel.with_count(7, seed=5), operator)
    np.testing.assert_allclose(m14["left_lower_arm"], m7["left_lower_arm"])
    model = TrackerSetModel.with_count(10, seed=2)
    whole = model.apply(operator)
    f = model.online(operator.rest)
    for i in range(50):
        frame = f(operator.frame(i))
        np.testing.assert_allclose(frame.positions, whole.positions[i])


def test_untracked_segments_follow_slimevrs_rules(operator):
    ten = TrackerSetModel.with_count(10, seed=1)
    measured, _ = _measure(ten, operator)
    out = ten.apply(operator)
    q = out.quaternions
    # no hand tracker: the hand takes its lower arm's measured rotation (drift included)
    np.testing.assert_allclose(q[:, JOINT_INDEX["left_wrist"]], measured["left_lower_arm"])
    # no foot tracker: the foot takes the shin's
    np.testing.assert_allclose(q[:, JOINT_INDEX["right_ankle"]], measured["right_lower_leg"])
    seven = TrackerSetModel.with_count(7, **CLEAN).apply(operator)
    knee = seven.quaternions[:, JOINT_INDEX["left_knee"]]
    np.testing.assert_allclose(
        knee, yaw_only(operator.quaternions[:, JOINT_INDEX["left_hip"]]), atol=1e-12
    )  # the shin hangs straight under the thigh's heading
    np.testing.assert_allclose(knee[:, 1:3], 0, atol=1e-12)
    # no hip tracker: the pelvis is between the chest and the thighs, closer than the chest alone
    pelvis_true = operator.quaternions[:, 0]
    inferred = _angle(seven.quaternions[:, 0], pelvis_true)
    chest_only = _angle(operator.quaternions[:, JOINT_INDEX["chest"]], pelvis_true)
    moving = chest_only > np.radians(5)
    assert moving.any() and np.mean(inferred[moving]) < np.mean(chest_only[moving])
