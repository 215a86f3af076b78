"""Whole-body retargeting of skeletons as real captures come: a relaxed stance maps to a relaxed
robot, a bare three-bone torso retargets, and the public captures of other exporters work."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from humdex.frames import JOINT_INDEX, HumanFrame
from humdex.mocap.bvh import load_bvh_motion
from humdex.retarget.body import BodyRetargeter, joint_limit_violations
from humdex.retarget.floor import FloorTracker
from humdex.retarget.metrics import robot_limb_errors, sole_heights, summarize
from test_bvh import bvh_text, human_joints

ROLL = {
    "left_hip_roll": 1,
    "right_hip_roll": 7,
    "left_shoulder_roll": 16,
    "right_shoulder_roll": 23,
}
DATA = Path(__file__).parent / "data" / "bvh"


def _set(joints, motion, name: str, channel: str, values) -> None:
    col = 0
    for joint_name, _, _, channels in joints:
        if joint_name == name:
            motion[:, col + channels.index(channel)] = values
            return
        col += len(channels)
    raise KeyError(name)


def _static_motion(joints, frames: int) -> np.ndarray:
    """Every joint at its zero rotation, the root at its offset."""
    rows = []
    for _, _, offset, channels in joints:
        rows += [offset["XYZ".index(c[0])] if c.endswith("position") else 0.0 for c in channels]
    return np.tile(np.array(rows), (frames, 1))


def test_relaxed_stance_maps_to_a_relaxed_robot(tmp_path):
    """Arms hanging at the sides, legs straight under the hips: the G1 is near its zero pose in
    hip and shoulder roll (arms free of the torso, knees not knocked in). Upper arms and thighs
    measured from the pitch links instead put the shoulder rolls 16 deg and the hip rolls 4 deg
    inward."""
    joints, ends = human_joints()  # Y-up T-pose, arms along +-X
    motion = _static_motion(joints, 60)
    _set(joints, motion, "LeftArm", "Zrotation", -90.0)  # arms down at the sides
    _set(joints, motion, "RightArm", "Zrotation", 90.0)
    path = tmp_path / "relaxed.bvh"
    path.write_text(bvh_text(joints, motion, frame_time=1 / 60, end_sites=ends))
    human = load_bvh_motion(path)
    rt = BodyRetargeter()
    rt.calibrate(human.rest)  # the T-pose
    qpos = rt.retarget_motion(human)
    roll = np.degrees(qpos[-1, 7:][list(ROLL.values())])
    assert np.all(np.abs(roll) < 3.0), dict(zip(ROLL, roll.round(2), strict=True))
    # and the pose is the human's: straight arms and legs, feet on the floor
    assert (
        summarize(robot_limb_errors(human.positions, qpos))["mean_limb_direction_error_deg"] < 2.0
    )
    assert np.abs(sole_heights(qpos[-1:])).min() < 2e-3


def simple_skeleton() -> list:
    """23 joints as a small demo capture has them: Hips, Spine, Head (no neck, no chest); per arm
    Shoulder, Arm, ForeArm, Hand with a thumb and an end joint; per leg UpLeg, Leg, Foot,
    ToeBase. Y-up, inches, a T-pose at zero rotation."""
    table = [
        ("Hips", None, (0, 37.4, 0)),
        ("Spine", "Hips", (0, 8, 0)),
        ("Head", "Spine", (0, 16, 0)),
    ]
    for side, sx in (("Left", 1), ("Right", -1)):
        table += [
            (f"{side}Shoulder", "Spine", (sx * 2, 13, 0)),
            (f"{side}Arm", f"{side}Shoulder", (sx * 5, 0, 0)),
            (f"{side}ForeArm", f"{side}Arm", (sx * 11, 0, 0)),
            (f"{side}Hand", f"{side}ForeArm", (sx * 10, 0, 0)),
            (f"{side}HandThumb1", f"{side}Hand", (sx, 0, 1)),
            (f"{side}HandEnd", f"{side}Hand", (sx * 3, 0, 0)),
        ]
    for side, sx in (("Left", 1), ("Right", -1)):
        table += [
            (f"{side}UpLeg", "Hips", (sx * 3.5, -2, 0)),
            (f"{side}Leg", f"{side}UpLeg", (0, -16.5, 0)),
            (f"{side}Foot", f"{side}Leg", (0, -16.5, 0)),
            (f"{side}ToeBase", f"{side}Foot", (0, -2.4, 4.7)),
        ]
    order = [name for name, _, _ in table]
    rot = ("Zrotation", "Xrotation", "Yrotation")
    return [
        (
            name,
            -1 if parent is None else order.index(parent),
            np.array(offset, dtype=float),
            ("Xposition", "Yposition", "Zposition", *rot) if parent is None else rot,
        )
        for name, parent, offset in table
    ]


def test_three_bone_torso_skeleton_retargets(tmp_path):
    """The capture that made the IK produce a non-finite first frame: its torso has no chest, so
    the torso's orientation target was NaN (with weight 0, still NaN in the QP)."""
    joints = simple_skeleton()
    assert len(joints) == 23
    t = np.arange(240) / 120.0  # 2 s at 120 Hz
    motion = _static_motion(joints, len(t))
    motion[:, 2] = 20.0 * t  # walking forward along Z, 20 inches a second
    _set(joints, motion, "LeftArm", "Zrotation", -80.0 + 10.0 * np.sin(6 * t))
    _set(joints, motion, "RightArm", "Zrotation", 80.0 - 10.0 * np.sin(6 * t))
    _set(joints, motion, "LeftForeArm", "Yrotation", 30.0 * np.sin(3 * t))
    _set(joints, motion, "LeftUpLeg", "Xrotation", 20.0 * np.sin(6 * t))
    _set(joints, motion, "RightUpLeg", "Xrotation", -20.0 * np.sin(6 * t))
    _set(joints, motion, "LeftLeg", "Xrotation", 30.0 * (1 + np.sin(6 * t)))
    path = tmp_path / "simple.bvh"
    name = {i: n for i, (n, _, _, _) in enumerate(joints)}
    ends = {
        i: np.array([0, 6.0, 0]) if n == "Head" else np.array([0, 0, 2.0])
        for i, n in name.items()
        if n in ("Head", "LeftHandThumb1", "RightHandThumb1", "LeftToeBase", "RightToeBase")
    }
    path.write_text(bvh_text(joints, motion, frame_time=1 / 120, end_sites=ends))
    human = load_bvh_motion(path)
    assert human.present[JOINT_INDEX["chest"]]  # the one Spine plays the chest too
    rt = BodyRetargeter()
    qpos = rt.retarget_motion(human)
    assert np.isfinite(qpos).all()
    assert joint_limit_violations(qpos) == 0
    s = summarize(robot_limb_errors(human.positions, qpos))
    assert s["mean_limb_direction_error_deg"] < 3.0 and s["p95_limb_direction_error_deg"] < 7.5, s
    # 40 inches of walk forward (the file's +Z is the robot's +X), scaled to the robot's legs
    walked = 40 * 0.0254 * rt.calibration.scale["leg"]
    assert (
        abs(qpos[-1, 0] - qpos[0, 0] - walked) < 0.02 * walked
        and abs(qpos[-1, 1] - qpos[0, 1]) < 0.01
    )
    assert -0.02 <= np.median(sole_heights(qpos).min(axis=1)) <= 0.03  # the lower foot on the floor


def test_an_absent_orientation_joint_never_reaches_the_qp_as_nan(tmp_path):
    """Whatever a profile maps, a link whose human joint is absent gets no NaN target."""
    joints = simple_skeleton()
    path = tmp_path / "still.bvh"
    path.write_text(bvh_text(joints, _static_motion(joints, 3), frame_time=1 / 120))
    human = load_bvh_motion(path)
    chest = JOINT_INDEX["chest"]
    present = human.present.copy()
    present[chest] = False
    quats = human.quaternions.copy()
    quats[:, chest] = np.nan
    rt = BodyRetargeter()
    rt.calibrate(HumanFrame(0.0, human.rest.positions, human.rest.quaternions, present))
    targets = rt.prepare(human.positions, quats, present)
    assert np.isfinite(targets.link_mats).all()
    assert np.isfinite(rt.solve_frame(targets, 0, 0.0)).all()


@pytest.mark.parametrize(
    "name,profile",
    [
        ("rokoko_jesse_dance", "axis"),
        ("fair1_zombie", "vdmocap"),
        ("cmu_daz_jumping_jacks", "mocapbank"),
    ],
)
def test_public_captures_of_other_exporters(name, profile):
    """Real captures from other exporters (tests/data/README.md): detected, calibrated on their
    own, and retargeted within the project's quality targets; the robot's lower foot is as high
    off the floor as the human's, scaled, above the floor the tracker follows (the Rokoko video
    capture's root drifts up 13 cm over its own floor and stays there: its feet stay down)."""
    human = load_bvh_motion(DATA / f"{name}.bvh")
    assert human.source.endswith(f":{profile}")
    rt = BodyRetargeter()
    qpos = rt.retarget_motion(human)
    assert joint_limit_violations(qpos) == 0 and np.isfinite(qpos).all()
    s = summarize(robot_limb_errors(human.positions, qpos))
    assert s["mean_limb_direction_error_deg"] <= 3.0 and s["p95_limb_direction_error_deg"] <= 7.5, s
    c = rt.calibration
    ankles = [JOINT_INDEX["left_ankle"], JOINT_INDEX["right_ankle"]]
    toes = [JOINT_INDEX["left_toe"], JOINT_INDEX["right_toe"]]
    clearance = human.positions[:, ankles, 2] - c.floor_z
    if c.toes:
        clearance = np.minimum(clearance, human.positions[:, toes, 2] - c.floor_toe_z)
    floor = FloorTracker(rt.config.floor_tracking).track(human.timestamps, clearance.min(axis=1))
    human_lower = c.scale["leg"] * (clearance.min(axis=1) - floor)
    robot_lower = sole_heights(qpos).min(axis=1)
    assert np.median(np.abs(robot_lower - human_lower)) < 0.01
    assert -0.02 <= np.median(robot_lower) <= 0.03
