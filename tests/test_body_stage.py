"""The teleop body stage keeps the robot's hands out of its torso (the IK's torso avoidance is on
for live teleop) and honours an explicit IK config."""

import mujoco
import numpy as np
import pytest

from conftest import shared_path
from humdex.teleop.retargeting import BodyStage

BOW = ("data", "mocap", "bandai1_bow_active_001.bvh")
HANDS = ("left_wrist_pitch_link", "right_wrist_pitch_link", "left_elbow_link", "right_elbow_link")


def _torso_clearance(stage: BodyStage, qpos: np.ndarray) -> float:
    """Smallest distance of an elbow or wrist to the torso axis (torso origin -> mid-shoulders)."""
    model = stage.ik.model
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    pos = {
        name: data.xpos[model.body(name).id]
        for name in (*HANDS, "torso_link", "left_shoulder_pitch_link", "right_shoulder_pitch_link")
    }
    base = pos["torso_link"]
    axis = 0.5 * (pos["left_shoulder_pitch_link"] + pos["right_shoulder_pitch_link"]) - base
    out = np.inf
    for name in HANDS:
        t = np.clip((pos[name] - base) @ axis / (axis @ axis), 0.0, 1.0)
        out = min(out, float(np.linalg.norm(pos[name] - (base + t * axis))))
    return out


def _bow_clearances(stage: BodyStage) -> np.ndarray:
    from humdex.mocap.replay import BvhReplay

    replay = BvhReplay(shared_path(*BOW))
    motion = replay.motion
    stage.calibrate(replay.rest)
    out = []
    for i in range(0, len(motion), 2):
        frame = motion.frame(i)
        stage(frame)
        out.append(_torso_clearance(stage, stage.last_qpos))
    return np.asarray(out)


def test_live_stage_turns_torso_avoidance_on_unless_told_otherwise(tmp_path):
    assert BodyStage().ik.config.collision.enabled
    assert not BodyStage(torso_avoidance=False).ik.config.collision.enabled
    user = tmp_path / "ik.yaml"
    user.write_text(
        "segment_weight: 10.0\n"
    )  # a user's file that does not enable it: taken as written
    assert not BodyStage(user).ik.config.collision.enabled
    user.write_text("collision: {enabled: true, torso_radius: 0.12, margin: 0.01}\n")
    assert BodyStage(user).ik.config.collision.torso_radius == pytest.approx(0.12)


def test_bowing_operator_does_not_push_the_hands_into_the_torso():
    on = BodyStage()
    need = on.ik.config.collision.torso_radius + on.ik.config.collision.margin
    with_avoidance = _bow_clearances(on)
    without = _bow_clearances(BodyStage(torso_avoidance=False))
    assert without.min() < need - 0.02  # the bow really brings a hand into the torso capsule
    assert with_avoidance.min() > need - 0.01  # linearised constraint: within 1 cm of the capsule
