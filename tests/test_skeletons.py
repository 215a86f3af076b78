"""Skeleton profiles: detection from joint names, forced profiles and YAML mapping files."""

from __future__ import annotations

import random

import numpy as np
import pytest

from conftest import shared_path
from humdex.errors import SkeletonError
from humdex.frames import CANONICAL_JOINTS, REQUIRED_JOINTS
from humdex.mocap.bvh import load_bvh_motion, read_bvh
from humdex.mocap.skeletons import PROFILES, detect_profile, load_profile, resolve_profile
from test_bvh import bvh_text, human_joints, random_motion, write


def _both(*stems: str) -> list[str]:
    return [s.format(S=side) for s in stems for side in ("Left", "Right")]


CMU_NAMES = [
    "Hips",
    "LHipJoint",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "RHipJoint",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "LowerBack",
    "Spine",
    "Spine1",
    "Neck",
    "Neck1",
    "Head",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "LeftFingerBase",
    "LFingers",
    "LThumb",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "RightFingerBase",
    "RFingers",
    "RThumb",
]
LAFAN_NAMES = [
    "Hips",
    *_both("{S}UpLeg", "{S}Leg", "{S}Foot", "{S}Toe"),
    "Spine",
    "Spine1",
    "Spine2",
    "Neck",
    "Head",
    *_both("{S}Shoulder", "{S}Arm", "{S}ForeArm", "{S}Hand"),
]
MIXAMO_NAMES = [
    "mixamorig:" + n
    for n in [
        "Hips",
        "Spine",
        "Spine1",
        "Spine2",
        "Neck",
        "Head",
        "HeadTop_End",
        *_both(
            "{S}Shoulder",
            "{S}Arm",
            "{S}ForeArm",
            "{S}Hand",
            "{S}HandIndex1",
            "{S}UpLeg",
            "{S}Leg",
            "{S}Foot",
            "{S}ToeBase",
        ),
    ]
]
BANDAI_NAMES = ["joint_Root", "Hips", "Spine", "Chest", "Neck", "Head"] + [
    f"{stem}_{s}"
    for s in "LR"
    for stem in ("Shoulder", "UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot", "Toes")
]
MOCAPBANK_NAMES = [
    "Hips",
    "Chest",
    "Chest2",
    *_both("{S}Collar", "{S}Shoulder", "{S}Elbow", "{S}Wrist"),
    "Neck",
    "Head",
    *_both("{S}Hip", "{S}Knee", "{S}Ankle"),
]
UNITY_NAMES = [
    "Hips",
    *_both("{S}UpperLeg", "{S}LowerLeg", "{S}Foot", "{S}Toes"),
    "Spine",
    "Chest",
    "UpperChest",
    "Neck",
    "Head",
    *_both("{S}Shoulder", "{S}UpperArm", "{S}LowerArm", "{S}Hand"),
]
# The 23 nodes of VDMocap's SDK, and the LAFAN-like spelling of its BVH exports.
VDMOCAP_SDK_NAMES = [
    "Hips",
    *_both("{S}UpperLeg", "{S}LowerLeg", "{S}Foot", "{S}Toe"),
    "Spine",
    "Spine1",
    "Spine2",
    "Spine3",
    "Neck",
    "Head",
    *_both("{S}Shoulder", "{S}UpperArm", "{S}LowerArm", "{S}Hand"),
]
VDMOCAP_NAMES = [
    "Hips",
    *_both("{S}UpLeg", "{S}Leg", "{S}Foot", "{S}Toe"),
    "Spine",
    "Spine1",
    "Spine2",
    "Spine3",
    "Neck",
    "Neck1",
    "Head",
    *_both("{S}Shoulder", "{S}Arm", "{S}ForeArm", "{S}Hand"),
]
AXIS_NAMES = [
    "Hips",
    *_both("{S}UpLeg", "{S}Leg", "{S}Foot"),
    "Spine",
    "Spine1",
    "Spine2",
    "Spine3",
    "Neck",
    "Head",
    *_both(
        "{S}Shoulder",
        "{S}Arm",
        "{S}ForeArm",
        "{S}Hand",
        "{S}HandThumb1",
        "{S}InHandIndex",
        "{S}HandIndex1",
        "{S}InHandMiddle",
        "{S}InHandRing",
    ),
]
HUMANIK_NAMES = [
    "Reference",
    "Hips",
    *_both("{S}UpLeg", "{S}UpLegRoll", "{S}Leg", "{S}LegRoll", "{S}Foot", "{S}ToeBase"),
    "Spine",
    "Spine1",
    "Spine2",
    "Spine3",
    "Spine4",
    "Neck",
    "Neck1",
    "Head",
    *_both("{S}Shoulder", "{S}Arm", "{S}ArmRoll", "{S}ForeArm", "{S}ForeArmRoll", "{S}Hand"),
]
XSENS_NAMES = [
    "Pelvis",
    "L5",
    "L3",
    "T12",
    "T8",
    "Neck",
    "Head",
    *_both(
        "{S}Shoulder",
        "{S}UpperArm",
        "{S}ForeArm",
        "{S}Hand",
        "{S}UpperLeg",
        "{S}LowerLeg",
        "{S}Foot",
        "{S}Toe",
    ),
]

# (names, profile, a few canonical joints and the source joint expected for each)
CASES = {
    "cmu": (
        CMU_NAMES,
        {
            "left_shoulder": "LeftArm",
            "spine": "LowerBack",
            "chest": "Spine1",
            "left_toe": "LeftToeBase",
            "right_wrist": "RightHand",
        },
    ),
    "lafan1": (
        LAFAN_NAMES,
        {
            "left_shoulder": "LeftArm",
            "chest": "Spine2",
            "left_toe": "LeftToe",
            "right_knee": "RightLeg",
        },
    ),
    "mixamo": (
        MIXAMO_NAMES,
        {
            "left_shoulder": "mixamorig:LeftArm",
            "pelvis": "mixamorig:Hips",
            "left_toe": "mixamorig:LeftToeBase",
            "chest": "mixamorig:Spine2",
        },
    ),
    "bandai": (
        BANDAI_NAMES,
        {
            "pelvis": "Hips",
            "left_shoulder": "UpperArm_L",
            "right_elbow": "LowerArm_R",
            "left_ankle": "Foot_L",
            "right_toe": "Toes_R",
            "chest": "Chest",
        },
    ),
    "mocapbank": (
        MOCAPBANK_NAMES,
        {
            "left_shoulder": "LeftShoulder",
            "left_elbow": "LeftElbow",
            "right_wrist": "RightWrist",
            "left_hip": "LeftHip",
            "chest": "Chest2",
        },
    ),
    "unity": (
        UNITY_NAMES,
        {
            "left_shoulder": "LeftUpperArm",
            "chest": "UpperChest",
            "right_toe": "RightToes",
            "left_knee": "LeftLowerLeg",
        },
    ),
    "vdmocap": (
        VDMOCAP_NAMES,
        {"left_shoulder": "LeftArm", "chest": "Spine3", "spine": "Spine", "neck": "Neck"},
    ),
    "axis": (
        AXIS_NAMES,
        {
            "left_shoulder": "LeftArm",
            "chest": "Spine3",
            "left_wrist": "LeftHand",
            "right_ankle": "RightFoot",
        },
    ),
    "humanik": (
        HUMANIK_NAMES,
        {
            "left_shoulder": "LeftArm",
            "chest": "Spine4",
            "left_elbow": "LeftForeArm",
            "left_knee": "LeftLeg",
            "right_toe": "RightToeBase",
        },
    ),
    "xsens": (
        XSENS_NAMES,
        {
            "pelvis": "Pelvis",
            "left_shoulder": "LeftUpperArm",
            "chest": "T8",
            "spine": "L5",
            "right_knee": "RightLowerLeg",
            "left_toe": "LeftToe",
        },
    ),
}


def test_vdmocap_sdk_node_names():
    assert len(VDMOCAP_SDK_NAMES) == 23
    profile = detect_profile(VDMOCAP_SDK_NAMES)
    assert profile.name == "vdmocap"
    resolved = profile.resolve(VDMOCAP_SDK_NAMES)
    assert resolved["left_shoulder"] == "LeftUpperArm" and resolved["right_knee"] == "RightLowerLeg"
    assert resolved["chest"] == "Spine3" and resolved["left_toe"] == "LeftToe"


@pytest.mark.parametrize("expected", list(CASES))
def test_profiles_are_detected_and_map_the_anatomy(expected):
    names, mapping = CASES[expected]
    profile = detect_profile(names)
    assert profile.name == expected
    resolved = profile.resolve(names)
    for canonical, source in mapping.items():
        assert resolved[canonical] == source, canonical
    assert set(REQUIRED_JOINTS) <= set(resolved)
    # Deterministic: the order of the names does not matter.
    shuffled = list(names)
    random.Random(7).shuffle(shuffled)
    assert detect_profile(shuffled) is profile and profile.resolve(shuffled) == resolved


def test_clavicle_is_never_the_shoulder_joint():
    for expected, (names, _) in CASES.items():
        left = detect_profile(names).resolve(names)["left_shoulder"]
        if expected == "mocapbank":
            assert left == "LeftShoulder"  # Biovision style: LeftCollar is the clavicle
        else:
            assert left.split(":")[-1] != "LeftShoulder", expected


def test_any_namespace_prefix_and_case():
    for prefix in ("mixamorig1:", "Character1:", "rig:sub:"):
        names = [prefix + n for n in LAFAN_NAMES]
        resolved = detect_profile(names).resolve(names)
        assert resolved["left_wrist"] == prefix + "LeftHand"
    lower = [n.lower() for n in UNITY_NAMES]
    assert detect_profile(lower).name == "unity"


def test_xsens_names_use_the_biovision_profile_with_the_top_chest():
    names = [
        "Hips",
        "Chest",
        "Chest2",
        "Chest3",
        "Chest4",
        "Neck",
        "Head",
        *_both(
            "{S}Collar",
            "{S}Shoulder",
            "{S}Elbow",
            "{S}Wrist",
            "{S}Hip",
            "{S}Knee",
            "{S}Ankle",
            "{S}Toe",
        ),
    ]
    profile = detect_profile(names)
    assert profile.name == "mocapbank"
    resolved = profile.resolve(names)
    assert (
        resolved["chest"] == "Chest4"
        and resolved["spine"] == "Chest"
        and resolved["left_toe"] == "LeftToe"
    )


def test_unity_chest_falls_back_without_upper_chest():
    names = [n for n in UNITY_NAMES if n != "UpperChest"]
    assert detect_profile(names).resolve(names)["chest"] == "Chest"


def test_every_builtin_profile_covers_the_required_joints():
    for profile in PROFILES.values():
        assert set(profile.joints) <= set(CANONICAL_JOINTS)
        assert set(REQUIRED_JOINTS) <= set(profile.joints), profile.name
        assert load_profile(profile.name) is profile
        assert load_profile(profile.name.upper()) is profile


@pytest.mark.parametrize(
    "stem,expected",
    [
        ("cmu_01_01", "cmu"),
        ("bandai1_bow_active_001", "bandai"),
        ("freebvh_mixamo", "mixamo"),
        ("mocapbank", "mocapbank"),
    ],
)
def test_shared_files_are_detected(stem, expected):
    names = read_bvh(shared_path("data", "mocap", f"{stem}.bvh")).names
    assert detect_profile(names).name == expected


def test_unknown_skeleton_lists_what_is_missing_and_how_to_map():
    with pytest.raises(SkeletonError) as info:
        detect_profile(["base", "child1", "child2", "child3"])
    message = str(info.value)
    for joint in REQUIRED_JOINTS:
        assert joint in message
    assert "YAML" in message and "--profile FILE" in message
    # A nearly complete skeleton names only the joint it lacks.
    with pytest.raises(SkeletonError) as info:
        detect_profile([n for n in LAFAN_NAMES if n != "LeftHand"])
    assert "left_wrist" in str(info.value) and "right_wrist" not in str(info.value)


def test_forced_profile_must_fit():
    assert resolve_profile(MIXAMO_NAMES, load_profile("lafan1")).name == "lafan1"
    with pytest.raises(SkeletonError, match=r"profile unity does not fit.*left_shoulder"):
        resolve_profile(LAFAN_NAMES, load_profile("unity"))
    with pytest.raises(SkeletonError, match=r"unknown skeleton profile 'smpl'.*cmu"):
        load_profile("smpl")


# ------------------------------------------------------------------------------------------
# YAML mapping files on a skeleton no built-in profile knows

CUSTOM = {
    "Hips": "pelvis_jnt",
    "Spine": "spine_a",
    "Spine1": "spine_b",
    "Spine2": "ribs",
    "LeftArm": "l_upperarm",
    "LeftForeArm": "l_forearm",
    "LeftHand": "l_hand",
    "RightArm": "r_upperarm",
    "RightForeArm": "r_forearm",
    "RightHand": "r_hand",
    "LeftUpLeg": "l_thigh",
    "LeftLeg": "l_shin",
    "LeftFoot": "l_foot",
    "RightUpLeg": "r_thigh",
    "RightLeg": "r_shin",
    "RightFoot": "r_foot",
}
CUSTOM_MAP = {
    "pelvis": "pelvis_jnt",
    "chest": "ribs",
    "left_shoulder": "l_upperarm",
    "left_elbow": "l_forearm",
    "left_wrist": "l_hand",
    "right_shoulder": "r_upperarm",
    "right_elbow": "r_forearm",
    "right_wrist": "r_hand",
    "left_hip": "l_thigh",
    "left_knee": "l_shin",
    "left_ankle": "l_foot",
    "right_hip": "r_thigh",
    "right_knee": "r_shin",
    "right_ankle": "r_foot",
    "head": "Head",
}


def _yaml(tmp_path, mapping, name="map.yaml"):
    path = tmp_path / name
    path.write_text(
        "".join(f"{k}: {v}\n" for k, v in mapping.items()) if isinstance(mapping, dict) else mapping
    )
    return path


def test_yaml_mapping_file_maps_a_custom_skeleton(tmp_path):
    rng = np.random.default_rng(0)
    joints, ends = human_joints()
    motion = random_motion(joints, 4, rng, degrees=20.0)
    reference = load_bvh_motion(
        write(tmp_path, bvh_text(joints, motion, end_sites=ends), "ref.bvh")
    )
    custom_joints, _ = human_joints(CUSTOM)
    path = write(tmp_path, bvh_text(custom_joints, motion, end_sites=ends), "custom.bvh")
    with pytest.raises(SkeletonError, match="unknown skeleton"):
        load_bvh_motion(path)
    mapped = load_bvh_motion(path, profile=str(_yaml(tmp_path, CUSTOM_MAP)))
    assert mapped.source.endswith(":map")
    present = mapped.present
    assert (
        not present[CANONICAL_JOINTS.index("spine")]
        and not present[CANONICAL_JOINTS.index("left_toe")]
    )
    np.testing.assert_allclose(
        mapped.positions[:, present], reference.positions[:, present], atol=1e-12
    )
    np.testing.assert_allclose(
        mapped.quaternions[:, present], reference.quaternions[:, present], atol=1e-12
    )


@pytest.mark.parametrize(
    "content,match",
    [
        ({**CUSTOM_MAP, "left_thumb": "l_thumb"}, "unknown canonical joints left_thumb"),
        ({**CUSTOM_MAP, "left_wrist": "l_wrist"}, "not in the file: left_wrist \\(l_wrist\\)"),
        ({k: v for k, v in CUSTOM_MAP.items() if k != "right_knee"}, "does not fit.*right_knee"),
        ("- pelvis\n- chest\n", "expected a mapping"),
        ("pelvis: [a, b\n", "not valid YAML"),
        ({**CUSTOM_MAP, "pelvis": 3}, "expected a joint name"),
    ],
)
def test_yaml_mapping_errors_are_one_clear_line(tmp_path, content, match):
    custom_joints, ends = human_joints(CUSTOM)
    motion = random_motion(custom_joints, 2, np.random.default_rng(1))
    path = write(tmp_path, bvh_text(custom_joints, motion, end_sites=ends), "custom.bvh")
    with pytest.raises(SkeletonError, match=match) as info:
        load_bvh_motion(path, profile=str(_yaml(tmp_path, content)))
    assert "\n" not in str(info.value)


def test_missing_mapping_file_is_reported(tmp_path):
    with pytest.raises(SkeletonError, match="not found"):
        load_profile(tmp_path / "absent.yaml")
