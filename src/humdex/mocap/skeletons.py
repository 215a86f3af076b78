"""Skeleton profiles: which source joint is which canonical joint (humdex.frames.CANONICAL_JOINTS).

A profile lists, per canonical joint, the source names that may carry it (first present wins).
Names are compared after dropping any namespace prefix ending with ':' (Mixamo's `mixamorig:`,
`mixamorig1:`, a Maya namespace) and ignoring case. The profile of a file is detected from its joint
names: every profile is scored and the best one that covers all REQUIRED_JOINTS is used.

Anatomy that the names hide: canonical `left_shoulder` is the glenohumeral joint, where the upper
arm starts. In CMU, LAFAN1, Mixamo, VDMocap and Unity "LeftShoulder" is the clavicle and the
shoulder joint is "LeftArm" / "LeftUpperArm"; in the mocapbank (Biovision) style the clavicle is
"LeftCollar" and "LeftShoulder" is the shoulder joint. `spine` is the first spine joint above the
pelvis and `chest` the spine joint the clavicles hang from (a three-bone torso, Hips-Spine-Head,
hangs them from its one Spine, which then plays both).

A user with another skeleton gives a YAML file `{canonical_name: source_joint_name}` as the profile.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from humdex.errors import SkeletonError
from humdex.frames import CANONICAL_JOINTS, REQUIRED_JOINTS


def normalize_name(name: str) -> str:
    """Comparison key of a joint name: namespace prefix (up to the last ':') dropped, lower case."""
    return name.rsplit(":", 1)[-1].strip().lower()


@dataclass(frozen=True)
class Profile:
    """A skeleton naming convention: canonical joint -> candidate source names, in preference order.

    `signature` names are typical of this skeleton without being canonical joints (CMU's
    `LHipJoint`, Mixamo's `HeadTop_End`); they break ties between profiles that map the same joints.
    """

    name: str
    joints: Mapping[str, tuple[str, ...]]
    signature: tuple[str, ...] = ()
    description: str = ""
    user_mapping: bool = field(default=False, compare=False)  # from a file: every name must exist

    def resolve(self, joint_names: Iterable[str]) -> dict[str, str]:
        """{canonical: source name as spelled in the file} for the canonical joints found."""
        names = list(joint_names)
        by_key: dict[str, str] = {}
        for n in names:
            by_key.setdefault(normalize_name(n), n)
        exact = set(names)
        found: dict[str, str] = {}
        for canonical, candidates in self.joints.items():
            for cand in candidates:
                match = cand if cand in exact else by_key.get(normalize_name(cand))
                if match is not None:
                    found[canonical] = match
                    break
        return found

    def missing(self, joint_names: Iterable[str]) -> list[str]:
        """REQUIRED_JOINTS this profile cannot find among `joint_names`."""
        found = self.resolve(joint_names)
        return [j for j in REQUIRED_JOINTS if j not in found]

    def score(self, joint_names: Iterable[str]) -> tuple[int, int, int]:
        """(required found, canonical found, signature names found): larger is a better fit."""
        names = list(joint_names)
        found = self.resolve(names)
        keys = {normalize_name(n) for n in names}
        sig = sum(normalize_name(s) in keys for s in self.signature)
        return (sum(j in found for j in REQUIRED_JOINTS), len(found), sig)


def _sided(template: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    """Expand '{S}'/'{s}' (Left/Right, L/R) in a template for both sides."""
    out: dict[str, tuple[str, ...]] = {}
    for canonical, candidates in template.items():
        if "{side}" not in canonical:
            out[canonical] = candidates
            continue
        for side, word, letter in (("left", "Left", "L"), ("right", "Right", "R")):
            out[canonical.format(side=side)] = tuple(c.format(S=word, s=letter) for c in candidates)
    return out


def _ordered(joints: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    return {j: joints[j] for j in CANONICAL_JOINTS if j in joints}


# CMU (as converted by fairmotion / the cgspeed BVH release): LHipJoint and LowerBack sit at the
# hip centre; the clavicles hang from Spine1.
CMU = Profile(
    "cmu",
    _ordered(
        _sided(
            {
                "pelvis": ("Hips",),
                "spine": ("LowerBack",),
                "chest": ("Spine1",),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("{S}Arm",),
                "{side}_elbow": ("{S}ForeArm",),
                "{side}_wrist": ("{S}Hand",),
                "{side}_hip": ("{S}UpLeg",),
                "{side}_knee": ("{S}Leg",),
                "{side}_ankle": ("{S}Foot",),
                "{side}_toe": ("{S}ToeBase",),
            }
        )
    ),
    signature=("LHipJoint", "RHipJoint", "LowerBack", "Neck1", "LFingers", "RThumb"),
    description="CMU motion capture database (LowerBack, LeftUpLeg, LeftArm, LeftForeArm, LeftHand)",
)

# LAFAN1 (Ubisoft La Forge): Hips, Spine, Spine1, Spine2, Neck, Head; LeftToe.
LAFAN1 = Profile(
    "lafan1",
    _ordered(
        _sided(
            {
                "pelvis": ("Hips",),
                "spine": ("Spine",),
                "chest": ("Spine2", "Spine1", "Spine"),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("{S}Arm",),
                "{side}_elbow": ("{S}ForeArm",),
                "{side}_wrist": ("{S}Hand",),
                "{side}_hip": ("{S}UpLeg",),
                "{side}_knee": ("{S}Leg",),
                "{side}_ankle": ("{S}Foot",),
                "{side}_toe": ("{S}Toe", "{S}ToeBase"),
            }
        )
    ),
    signature=("LeftToe", "RightToe"),
    description="LAFAN1-style (Hips, Spine..Spine2, LeftUpLeg, LeftLeg, LeftFoot, LeftToe, LeftArm)",
)

# Mixamo: every name carries a namespace ("mixamorig:"); Spine, Spine1, Spine2; HeadTop_End.
MIXAMO = Profile(
    "mixamo",
    _ordered(
        _sided(
            {
                "pelvis": ("Hips",),
                "spine": ("Spine",),
                "chest": ("Spine2", "Spine1", "Spine"),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("{S}Arm",),
                "{side}_elbow": ("{S}ForeArm",),
                "{side}_wrist": ("{S}Hand",),
                "{side}_hip": ("{S}UpLeg",),
                "{side}_knee": ("{S}Leg",),
                "{side}_ankle": ("{S}Foot",),
                "{side}_toe": ("{S}ToeBase", "{S}Toe"),
            }
        )
    ),
    signature=("HeadTop_End", "LeftHandIndex1", "RightHandIndex1", "LeftToe_End", "LeftToeBase"),
    description="Mixamo (mixamorig:Hips, mixamorig:LeftArm...; any 'prefix:' namespace)",
)

# VDMocap 23-node body. Its SDK's node list (NAMES_JOINT_BODY) is Hips, Right/Left UpperLeg,
# LowerLeg, Foot, Toe, Spine, Spine1, Spine2, Spine3, Neck, Head, Right/Left Shoulder (clavicle),
# UpperArm, LowerArm, Hand. Its BVH exports are assumed to use either those names or the
# LAFAN-like ones (LeftUpLeg, LeftLeg, LeftArm, LeftForeArm, Neck1); both are accepted.
VDMOCAP = Profile(
    "vdmocap",
    _ordered(
        _sided(
            {
                "pelvis": ("Hips",),
                "spine": ("Spine",),
                "chest": ("Spine3", "Spine2"),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("{S}UpperArm", "{S}Arm"),
                "{side}_elbow": ("{S}LowerArm", "{S}ForeArm"),
                "{side}_wrist": ("{S}Hand",),
                "{side}_hip": ("{S}UpperLeg", "{S}UpLeg"),
                "{side}_knee": ("{S}LowerLeg", "{S}Leg"),
                "{side}_ankle": ("{S}Foot",),
                "{side}_toe": ("{S}Toe", "{S}ToeBase"),
            }
        )
    ),
    signature=("Spine3", "Neck1", "Spine2", "Spine1"),
    description="VDMocap 23-node body (Hips, Spine..Spine3, Neck, Head, LeftShoulder, LeftUpperArm or LeftArm)",
)

# Bandai-Namco Research Motion dataset: joint_Root (world placement) above Hips; side suffix _L/_R.
BANDAI = Profile(
    "bandai",
    _ordered(
        _sided(
            {
                "pelvis": ("Hips",),
                "spine": ("Spine",),
                "chest": ("Chest",),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("UpperArm_{s}",),
                "{side}_elbow": ("LowerArm_{s}",),
                "{side}_wrist": ("Hand_{s}",),
                "{side}_hip": ("UpperLeg_{s}",),
                "{side}_knee": ("LowerLeg_{s}",),
                "{side}_ankle": ("Foot_{s}",),
                "{side}_toe": ("Toes_{s}",),
            }
        )
    ),
    signature=("joint_Root", "Shoulder_L", "Shoulder_R"),
    description="Bandai-Namco (joint_Root, Hips, Spine, Chest, UpperArm_L, LowerArm_L, Hand_L, UpperLeg_L)",
)

# Biovision / mocapbank style: Chest, Chest2, LeftCollar (clavicle), LeftShoulder (the shoulder
# joint), LeftElbow, LeftWrist, LeftHip, LeftKnee, LeftAnkle. Xsens MVN exports the same names
# with Chest..Chest4, so `chest` is the highest ChestN present.
MOCAPBANK = Profile(
    "mocapbank",
    _ordered(
        _sided(
            {
                "pelvis": ("Hips",),
                "spine": ("Chest",),
                "chest": ("Chest4", "Chest3", "Chest2", "Chest"),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("{S}Shoulder",),
                "{side}_elbow": ("{S}Elbow",),
                "{side}_wrist": ("{S}Wrist",),
                "{side}_hip": ("{S}Hip",),
                "{side}_knee": ("{S}Knee",),
                "{side}_ankle": ("{S}Ankle",),
                "{side}_toe": ("{S}Toe", "{S}Toes"),
            }
        )
    ),
    signature=("LeftCollar", "RightCollar", "Chest2"),
    description="Biovision/mocapbank/Xsens style (LeftCollar, LeftShoulder = shoulder joint, LeftElbow)",
)

# Unity HumanBodyBones, what SlimeVR and other VMC senders use. LeftShoulder is the clavicle.
UNITY = Profile(
    "unity",
    _ordered(
        _sided(
            {
                "pelvis": ("Hips",),
                "spine": ("Spine",),
                "chest": ("UpperChest", "Chest"),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("{S}UpperArm",),
                "{side}_elbow": ("{S}LowerArm",),
                "{side}_wrist": ("{S}Hand",),
                "{side}_hip": ("{S}UpperLeg",),
                "{side}_knee": ("{S}LowerLeg",),
                "{side}_ankle": ("{S}Foot",),
                "{side}_toe": ("{S}Toes",),
            }
        )
    ),
    signature=("UpperChest", "Chest", "LeftToes"),
    description="Unity HumanBodyBones, as sent over VMC by SlimeVR (LeftUpperArm, LeftLowerArm, LeftUpperLeg)",
)

# Noitom Axis Neuron / Axis Studio: Spine..Spine3 (Axis Studio: Spine2, Neck1), finger roots
# "LeftInHandIndex"...; Rokoko's BVH export (Mixamo preset) copies the same hand layout.
AXIS = Profile(
    "axis",
    _ordered(
        _sided(
            {
                "pelvis": ("Hips",),
                "spine": ("Spine",),
                "chest": ("Spine3", "Spine2", "Spine1", "Spine"),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("{S}Arm",),
                "{side}_elbow": ("{S}ForeArm",),
                "{side}_wrist": ("{S}Hand",),
                "{side}_hip": ("{S}UpLeg",),
                "{side}_knee": ("{S}Leg",),
                "{side}_ankle": ("{S}Foot",),
                "{side}_toe": ("{S}ToeBase", "{S}Toe"),
            }
        )
    ),
    signature=(
        "LeftInHandIndex",
        "RightInHandIndex",
        "LeftInHandMiddle",
        "RightInHandMiddle",
        "LeftInHandRing",
        "RightInHandRing",
    ),
    description="Noitom Axis Neuron / Axis Studio, Rokoko (LeftInHandIndex, Spine..Spine3, LeftArm, LeftUpLeg)",
)

# Autodesk MotionBuilder / Maya HumanIK: a Reference root above Hips, Spine..Spine9, roll bones
# (LeftArmRoll, LeftUpLegRoll...) between the limb joints. LeftShoulder is the clavicle.
HUMANIK = Profile(
    "humanik",
    _ordered(
        _sided(
            {
                "pelvis": ("Hips",),
                "spine": ("Spine",),
                "chest": (*tuple(f"Spine{i}" for i in range(9, 0, -1)), "Spine"),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("{S}Arm",),
                "{side}_elbow": ("{S}ForeArm",),
                "{side}_wrist": ("{S}Hand",),
                "{side}_hip": ("{S}UpLeg",),
                "{side}_knee": ("{S}Leg",),
                "{side}_ankle": ("{S}Foot",),
                "{side}_toe": ("{S}ToeBase",),
            }
        )
    ),
    signature=(
        "Reference",
        "LeftArmRoll",
        "RightArmRoll",
        "LeftForeArmRoll",
        "RightForeArmRoll",
        "LeftUpLegRoll",
        "RightUpLegRoll",
        "LeftLegRoll",
        "RightLegRoll",
    ),
    description="MotionBuilder/Maya HumanIK (Reference, Hips, LeftUpLeg, LeftArm, LeftArmRoll, Spine1..)",
)

# Xsens MVN Analyze segment names: Pelvis, L5, L3, T12, T8, Neck, Head; RightShoulder is the
# clavicle, RightUpperArm the shoulder joint. (Older MVN BVH exports use the Biovision names.)
XSENS = Profile(
    "xsens",
    _ordered(
        _sided(
            {
                "pelvis": ("Pelvis", "Hips"),
                "spine": ("L5", "L3"),
                "chest": ("T8", "T12"),
                "neck": ("Neck",),
                "head": ("Head",),
                "{side}_shoulder": ("{S}UpperArm",),
                "{side}_elbow": ("{S}ForeArm",),
                "{side}_wrist": ("{S}Hand",),
                "{side}_hip": ("{S}UpperLeg",),
                "{side}_knee": ("{S}LowerLeg",),
                "{side}_ankle": ("{S}Foot",),
                "{side}_toe": ("{S}Toe",),
            }
        )
    ),
    signature=("L5", "L3", "T12", "T8"),
    description="Xsens MVN (Pelvis, L5, L3, T12, T8, RightUpperArm, RightForeArm, RightUpperLeg)",
)

#: Built-in profiles by name; on equal scores the earlier one wins.
PROFILES: dict[str, Profile] = {
    p.name: p
    for p in (CMU, LAFAN1, MIXAMO, VDMOCAP, BANDAI, MOCAPBANK, UNITY, AXIS, HUMANIK, XSENS)
}


def detect_profile(joint_names: Iterable[str]) -> Profile:
    """The built-in profile that fits `joint_names` best; SkeletonError if none covers REQUIRED_JOINTS."""
    names = list(joint_names)
    best: Profile | None = None
    best_score: tuple[int, int, int] | None = None
    for profile in PROFILES.values():
        score = profile.score(names)
        if score[0] == len(REQUIRED_JOINTS) and (best_score is None or score > best_score):
            best, best_score = profile, score
    if best is None:
        raise _unknown_skeleton(names)
    return best


def _unknown_skeleton(names: list[str]) -> SkeletonError:
    closest = max(PROFILES.values(), key=lambda p: p.score(names))
    missing = closest.missing(names)
    shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
    return SkeletonError(
        f"unknown skeleton (joints: {shown}): no built-in profile ({', '.join(PROFILES)}) finds "
        f"{', '.join(missing)} (closest: {closest.name}); give a YAML mapping file "
        f"{{canonical_name: source_joint_name}} with --profile FILE / profile='map.yaml'"
    )


def load_profile(name_or_path: str | Path) -> Profile:
    """A built-in profile by name, or a YAML mapping file `{canonical_name: source_joint_name}`."""
    key = str(name_or_path)
    if key.lower() in PROFILES:
        return PROFILES[key.lower()]
    path = Path(key)
    if path.suffix.lower() not in (".yaml", ".yml") and not path.exists():
        raise SkeletonError(
            f"unknown skeleton profile {key!r}: expected one of {', '.join(PROFILES)}, 'auto' "
            "or a YAML mapping file"
        )
    return _profile_from_yaml(path)


def _profile_from_yaml(path: Path) -> Profile:
    import yaml

    if not path.is_file():
        raise SkeletonError(f"{path}: skeleton mapping file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise SkeletonError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict) or not data:
        raise SkeletonError(f"{path}: expected a mapping {{canonical_name: source_joint_name}}")
    unknown = [str(k) for k in data if k not in CANONICAL_JOINTS]
    if unknown:
        raise SkeletonError(
            f"{path}: unknown canonical joints {', '.join(unknown)}; expected some of "
            f"{', '.join(CANONICAL_JOINTS)}"
        )
    bad = [k for k, v in data.items() if not isinstance(v, str) or not v]
    if bad:
        raise SkeletonError(f"{path}: expected a joint name (string) for {', '.join(bad)}")
    joints = {j: (data[j],) for j in CANONICAL_JOINTS if j in data}
    return Profile(path.stem, joints, description=f"mapping file {path.name}", user_mapping=True)


def resolve_profile(joint_names: Iterable[str], profile: Profile | None = None) -> Profile:
    """`profile` checked against the file's joints (SkeletonError naming what is missing), or detected."""
    names = list(joint_names)
    if profile is None:
        return detect_profile(names)
    found = profile.resolve(names)
    absent = [f"{j} ({profile.joints[j][0]})" for j in profile.joints if j not in found]
    if profile.user_mapping and absent:
        raise SkeletonError(
            f"profile {profile.name}: source joints not in the file: {', '.join(absent)}"
        )
    missing = [j for j in REQUIRED_JOINTS if j not in found]
    if missing:
        raise SkeletonError(
            f"profile {profile.name} does not fit this skeleton: no {', '.join(missing)}; "
            "give a YAML mapping file {canonical_name: source_joint_name} as the profile"
        )
    return profile


__all__ = [
    "PROFILES",
    "Profile",
    "detect_profile",
    "load_profile",
    "normalize_name",
    "resolve_profile",
]
