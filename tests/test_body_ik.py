"""Whole-body IK: a known G1 pose presented as a human is recovered; limits, determinism, ground."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers import human_frame_from_robot
from humdex.frames import JOINT_INDEX, HumanMotion
from humdex.retarget.body import Q_STAND, BodyRetargeter, joint_limit_violations
from humdex.retarget.body_config import load_body_config
from humdex.retarget.metrics import human_keypoints, limb_direction_errors, robot_keypoints

#: skeleton conventions: each human joint's bone axes differ from the robot link's by a rotation
CONVENTIONS = {
    j: Rotation.from_euler("xyz", [0.3 * i, -0.2 * i, 0.5], degrees=False).as_matrix()
    for i, j in enumerate(
        [
            "pelvis",
            "chest",
            "left_shoulder",
            "left_elbow",
            "left_wrist",
            "right_shoulder",
            "right_elbow",
            "right_wrist",
            "left_hip",
            "left_knee",
            "left_ankle",
            "right_hip",
            "right_knee",
            "right_ankle",
        ]
    )
}


def _qpos(q: np.ndarray, yaw: float = 0.0, z: float = 0.76) -> np.ndarray:
    out = np.zeros(36)
    out[2] = z
    out[3:7] = Rotation.from_euler("z", yaw).as_quat()[[3, 0, 1, 2]]
    out[7:] = q
    return out


def lowest_sole(qpos: np.ndarray, foot: int) -> float:
    """Height of the lowest contact sphere under the left (0) or right (1) foot."""
    import mujoco

    from humdex.assets import load_g1

    model = load_g1()
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    body = model.body(("left", "right")[foot] + "_ankle_roll_link").id
    geoms = [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body
        and model.geom_contype[g]
        and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
    ]
    return min(data.geom_xpos[g][2] - model.geom_size[g][0] for g in geoms)


@pytest.fixture(scope="module")
def retargeter() -> BodyRetargeter:
    rt = BodyRetargeter()
    rest = human_frame_from_robot(_qpos(np.zeros(29), z=0.793), conventions=CONVENTIONS)
    rt.calibrate(rest, floor_z=float(rest.position("left_ankle")[2]))
    return rt


def _random_pose(rt: BodyRetargeter, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = Q_STAND + rng.normal(0.0, 0.35, 29)
    mid = 0.5 * (rt.lower + rt.upper)
    return np.clip(q, mid + 0.7 * (rt.lower - mid), mid + 0.7 * (rt.upper - mid))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_known_robot_pose_is_recovered(retargeter, seed):
    q = _random_pose(retargeter, seed)
    truth = _qpos(q, yaw=0.4 * seed)
    human = human_frame_from_robot(truth, conventions=CONVENTIONS)
    retargeter.reset()
    out = retargeter.retarget(human)
    errors = limb_direction_errors(
        human_keypoints(human.positions[None]), robot_keypoints(out[None])
    )
    assert errors.max() < 1.5, errors
    assert np.allclose(out[3:7], truth[3:7], atol=1e-9) or np.allclose(
        out[3:7], -truth[3:7], atol=1e-9
    )
    # the joints come back; upper-arm twist and forearm roll may trade a little (both turn the hand)
    twist = [17, 19, 24, 26]  # shoulder yaw, wrist roll of each arm
    others = np.setdiff1d(np.arange(29), twist)
    assert np.median(np.abs(out[7:] - q)) < 0.02
    assert np.abs(out[7:] - q)[others].max() < 0.1
    # ground contact: the support foot's lowest sole point is as far off the floor as the human's
    clearance = (
        np.array([human.position(f"{s}_ankle")[2] for s in ("left", "right")])
        - retargeter.calibration.floor_z
    )
    soles = np.array([lowest_sole(out, 0), lowest_sole(out, 1)])
    foot = int(np.argmin(clearance))
    on_human_height = abs(soles[foot] - clearance[foot]) < 1e-3 and soles.min() >= -1e-3
    lifted_off_floor = abs(soles.min()) < 1e-3 and soles[foot] >= clearance[foot] - 1e-3
    assert on_human_height or lifted_off_floor, (soles, clearance)


def test_deterministic_and_within_limits(retargeter):
    frames = []
    for t in range(30):
        q = Q_STAND + 1.6 * np.sin(np.arange(29) * 0.7 + t * 0.2)  # beyond the robot's limits
        frames.append(human_frame_from_robot(_qpos(q), conventions=CONVENTIONS, timestamp=t / 30))
    motion = HumanMotion(
        np.array([f.timestamp for f in frames]),
        np.stack([f.positions for f in frames]),
        np.stack([f.quaternions for f in frames]),
        frames[0].present,
    )
    a = retargeter.retarget_motion(motion)
    b = retargeter.retarget_motion(motion)
    assert np.array_equal(a, b)
    assert np.isfinite(a).all()
    assert joint_limit_violations(a) == 0


def test_velocity_limit_and_nan_frames_hold(retargeter):
    rt = BodyRetargeter(load_body_config(max_joint_velocity=2.0))
    rt.set_calibration(retargeter.calibration)
    first = rt.retarget(
        human_frame_from_robot(_qpos(Q_STAND), conventions=CONVENTIONS, timestamp=0.0)
    )
    far = _random_pose(rt, 7)
    second = rt.retarget(
        human_frame_from_robot(_qpos(far), conventions=CONVENTIONS, timestamp=0.01)
    )
    assert np.abs(second[7:] - first[7:]).max() <= 2.0 * 0.01 + 1e-9
    broken = human_frame_from_robot(_qpos(far), conventions=CONVENTIONS, timestamp=0.02)
    broken.positions[JOINT_INDEX["left_elbow"]] = np.nan
    held = rt.retarget(broken)
    assert np.array_equal(held, second)


def test_flat_feet_stand_on_the_floor(retargeter):
    """A human standing flat (the calibration pose itself) puts the robot's soles at z = 0."""
    stand = human_frame_from_robot(_qpos(np.zeros(29), z=0.793), conventions=CONVENTIONS)
    retargeter.reset()
    out = retargeter.retarget(stand)
    assert lowest_sole(out, 0) == pytest.approx(0.0, abs=1e-3)
    assert lowest_sole(out, 1) == pytest.approx(0.0, abs=3e-3)
    assert out[2] == pytest.approx(0.793, abs=3e-3)


def test_jump_stays_a_jump(retargeter):
    stand = human_frame_from_robot(_qpos(Q_STAND, z=0.82), conventions=CONVENTIONS, timestamp=0.0)
    up = human_frame_from_robot(_qpos(Q_STAND, z=1.02), conventions=CONVENTIONS, timestamp=0.5)
    retargeter.reset()
    z0 = retargeter.retarget(stand)[2]
    z1 = retargeter.retarget(up)[2]
    assert z1 - z0 == pytest.approx(0.2, abs=0.01)


def test_collision_avoidance_keeps_wrists_off_the_torso(retargeter):
    import mujoco

    from humdex.assets import load_g1

    q = Q_STAND.copy()
    q[15:22] = [0.0, -0.6, 0.0, 1.8, 0.0, 0.0, 0.0]  # left arm folded across the chest
    human = human_frame_from_robot(_qpos(q), conventions=CONVENTIONS)
    cfg = load_body_config(collision={"enabled": True, "torso_radius": 0.14, "margin": 0.0})
    rt = BodyRetargeter(cfg)
    rt.set_calibration(retargeter.calibration)
    out = rt.retarget(human)
    model = load_g1()
    data = mujoco.MjData(model)
    data.qpos[:] = out
    mujoco.mj_kinematics(model, data)
    wrist = data.xpos[model.body("left_wrist_pitch_link").id]
    base = data.xpos[model.body("torso_link").id]
    top = 0.5 * (
        data.xpos[model.body("left_shoulder_pitch_link").id]
        + data.xpos[model.body("right_shoulder_pitch_link").id]
    )
    axis = top - base
    t = np.clip((wrist - base) @ axis / (axis @ axis), 0, 1)
    assert np.linalg.norm(wrist - (base + t * axis)) >= 0.14 - 0.01


def test_plain_mink_reference_agrees(retargeter):
    """The fast path and plain mink (same targets) land on the same posture."""
    from conftest import bench_module

    mink_body_ik = bench_module("mink_baseline").MinkBodyIK

    frames = []
    for t in range(12):
        q = Q_STAND + 0.3 * np.sin(np.arange(29) * 0.9 + t * 0.1)
        frames.append(human_frame_from_robot(_qpos(q), conventions=CONVENTIONS, timestamp=t / 60))
    motion = HumanMotion(
        np.array([f.timestamp for f in frames]),
        np.stack([f.positions for f in frames]),
        np.stack([f.quaternions for f in frames]),
        frames[0].present,
    )
    fast = retargeter.retarget_motion(motion)
    reference = mink_body_ik(retargeter).retarget_motion(motion)
    human = human_keypoints(motion.positions)
    assert limb_direction_errors(human, robot_keypoints(fast)).mean() < 1.0
    assert limb_direction_errors(human, robot_keypoints(reference)).mean() < 4.0
    assert joint_limit_violations(reference) == 0


def test_operator_height_and_partial_config_file(tmp_path, retargeter):
    cfg_file = tmp_path / "body.yaml"
    cfg_file.write_text("height: 1.98\nlimb_scale: {arm: 1.1, leg: 1.0, torso: 1.0}\n")
    cfg = load_body_config(cfg_file)
    assert cfg.height == 1.98 and cfg.segment_weight == load_body_config().segment_weight
    rt = BodyRetargeter(cfg)
    rest = human_frame_from_robot(_qpos(np.zeros(29)), conventions=CONVENTIONS)
    scale = rt.calibrate(rest).scale
    assert scale["leg"] == pytest.approx(1.32 / 1.98) and scale["arm"] == pytest.approx(
        1.1 * 1.32 / 1.98
    )
    bad = tmp_path / "bad.yaml"
    bad.write_text("iterations_per_frame: 0\n")
    from humdex.errors import ConfigError

    with pytest.raises(ConfigError, match="iterations_per_frame"):
        load_body_config(bad)


def test_point_jacobians_match_mujoco(retargeter):
    import mujoco

    kin = retargeter.kin
    q = _random_pose(retargeter, 11)
    kin.forward(
        np.array([0.1, -0.2, 0.8]),
        Rotation.from_euler("xyz", [0.1, 0.2, 0.3]).as_quat()[[3, 0, 1, 2]],
        q,
    )
    ours = kin.point_jacobians(kin.points())
    mujoco.mj_comPos(kin.model, kin.data)  # mj_jacBody reads the com-based dofs
    jacp = np.zeros((3, kin.model.nv))
    for k, body in enumerate(kin.point_ids):
        mujoco.mj_jacBody(kin.model, kin.data, jacp, None, int(body))
        assert np.allclose(ours[k], jacp[:, 6:], atol=1e-9)


def test_streaming_matches_the_batch_path():
    from conftest import shared_path
    from humdex.mocap.bvh import load_bvh_motion
    from humdex.retarget.calibration import choose_calibration_frame

    motion = load_bvh_motion(shared_path("data", "mocap", "freebvh_mixamo.bvh"))
    rt = BodyRetargeter()
    frame, _ = choose_calibration_frame(motion)
    rt.calibrate(frame, floor_z=0.0)
    batch = rt.retarget_motion(motion)
    rt.reset()
    stream = np.stack([rt.retarget(motion.frame(t)) for t in range(len(motion))])
    assert np.allclose(stream, batch, atol=1e-6)
