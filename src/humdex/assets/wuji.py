"""The Wuji hand (20 DoF, left and right), built in the project from its kinematic table.

The numbers below are the kinematic facts of the official description
wuji-technology/wuji-hand-description (MIT, Copyright (c) 2025 Wuji Technology), commit bbc2f64,
read from `urdf/{left,right}.urdf`: per joint the origin (xyz, URDF roll-pitch-yaw) in its parent
link, the axis (always +-y of the joint frame), limits and effort, the child link's mass, and the
fixed `tip_link` frame of each finger. The meshes are not needed: `wuji_hand_spec` builds a MuJoCo
model with capsules per link, so it loads anywhere. A user with the official MJCF and meshes points
`HUMDEX_WUJI_MJCF_LEFT` / `HUMDEX_WUJI_MJCF_RIGHT` (or the `mjcf=` argument) at it instead.

Frames: the palm link frame has +z toward the fingertips and +y toward the thumb on the right hand
(toward the little finger on the left, i.e. mirrored), and +x out of the palm (the side the
fingers flex to). It is the wrist frame of `humdex.retarget.hand.keypoints`, so fingertip targets
and robot fingertips are expressed in the same frame.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from humdex.errors import AssetError
from humdex.geometry import matrix_to_quat, rpy_matrix

SIDES: tuple[str, ...] = ("left", "right")


class WujiJoint(NamedTuple):
    """One revolute joint: its frame in the parent link, axis +-y, limits, child link mass."""

    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis_sign: float
    lower: float
    upper: float
    effort: float
    mass: float


class WujiTip(NamedTuple):
    """The fixed fingertip frame in the last link (no rotation in the description)."""

    xyz: tuple[float, float, float]
    mass: float


_J = WujiJoint
_T = WujiTip

# Per side: 5 fingers (thumb first), each 4 joints (joint1..joint4) then the tip frame.
_RIGHT_TABLE = (
    (
        _J(
            (0.0084399, 0.020587, 0.028893),
            (-1.328, -0.37161, -0.7307),
            +1,
            0.0475,
            1.6033,
            0.4452,
            0.0075,
        ),
        _J(
            (-0.0047549, -0.0058191, 0.014132),
            (0.57428, 0.23677, -1.3382),
            +1,
            -0.1387,
            0.9324,
            0.4259,
            0.0248,
        ),
        _J(
            (-0.000266705, 0.0009915016, 0.03466562),
            (0.04904945, 0.01731124, 1.233052),
            +1,
            -0.4642,
            1.5623,
            0.1888,
            0.0165,
        ),
        _J((0.0, 0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4699, 1.5568, 0.1468, 0.0165),
        _T((-0.00105, -0.0002, 0.0313), 0.0041),
    ),
    (
        _J(
            (-0.0058701, 0.029434, 0.091917),
            (-0.11071, -0.071139, -0.21822),
            +1,
            -0.1585,
            1.5604,
            0.6188,
            0.0032,
        ),
        _J((0.0022, 0.0, 0.004000006), (0.0, 0.0, 1.570796), +1, -0.37, 0.37, 0.1822, 0.033),
        _J(
            (0.0, 0.004750282, 0.04361766),
            (0.0, 0.0, -1.571065),
            +1,
            -0.4777,
            1.5485,
            0.2251,
            0.0165,
        ),
        _J((0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4683, 1.5753, 0.217, 0.014),
        _T((-0.00105, 0.0002, 0.0267), 0.00318),
    ),
    (
        _J(
            (-0.01046, 0.0074615, 0.089544),
            (-5.0886e-05, -0.087266, 0.00058387),
            +1,
            -0.1644,
            1.5516,
            0.6494,
            0.0032,
        ),
        _J((0.0022, 0.0, 0.004000006), (0.0, 0.0, 1.570796), +1, -0.37, 0.37, 0.1827, 0.033),
        _J((0.0, 0.00475, 0.04361769), (0.0, 0.0, -1.571065), +1, -0.4739, 1.5512, 0.2078, 0.0165),
        _J((0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4684, 1.5745, 0.2018, 0.014),
        _T((-0.001049087, 0.0002010395, 0.0267), 0.00318),
    ),
    (
        _J(
            (-0.0076649, -0.013712, 0.084429),
            (0.090375, -0.083436, 0.047127),
            +1,
            -0.1554,
            1.5585,
            0.6389,
            0.0032,
        ),
        _J((0.002200001, 0.0, 0.004000005), (0.0, 0.0, 1.570796), +1, -0.37, 0.37, 0.1832, 0.033),
        _J(
            (0.0, 0.004749999, 0.04361769),
            (0.0, 0.0, -1.571065),
            +1,
            -0.4765,
            1.5487,
            0.2249,
            0.0165,
        ),
        _J((0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4777, 1.5634, 0.2044, 0.014),
        _T((-0.00105961, 0.0001904508, 0.0267), 0.00318),
    ),
    (
        _J(
            (-0.002268651, -0.03400111, 0.07428134),
            (0.1924837, -0.09251723, 0.1576728),
            +1,
            -0.1626,
            1.5585,
            0.6441,
            0.0032,
        ),
        _J((0.002200001, 0.0, 0.004000005), (0.0, 0.0, 1.570796), +1, -0.37, 0.37, 0.1798, 0.033),
        _J(
            (0.0, 0.004749999, 0.04361769),
            (0.0, 0.0, -1.571065),
            +1,
            -0.4768,
            1.549,
            0.2384,
            0.0165,
        ),
        _J((0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4683, 1.5735, 0.1866, 0.014),
        _T((-0.001044639, 0.0002113095, 0.0267), 0.00318),
    ),
)
_LEFT_TABLE = (
    (
        _J(
            (0.0084399, -0.020587, 0.028893),
            (1.328, -0.37161, 0.7307),
            +1,
            0.0475,
            1.6033,
            0.4452,
            0.0075,
        ),
        _J(
            (-0.0047549, 0.0058191, 0.014132),
            (0.57428, -0.23677, -1.8034),
            -1,
            -0.1387,
            0.9324,
            0.4259,
            0.0248,
        ),
        _J(
            (0.00026671, 0.0009915, 0.034666),
            (-0.049049, 0.017311, 1.9085),
            +1,
            -0.4642,
            1.5623,
            0.1888,
            0.0165,
        ),
        _J((0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4699, 1.5568, 0.1468, 0.0165),
        _T((-0.00105, 0.0002, 0.0313), 0.0041),
    ),
    (
        _J(
            (-0.0058701, -0.029434, 0.091917),
            (0.11071, -0.071139, 0.21822),
            +1,
            -0.1585,
            1.5604,
            0.6188,
            0.0032,
        ),
        _J((0.0022, 0.0, 0.004000006), (0.0, 0.0, 1.570796), +1, -0.37, 0.37, 0.1822, 0.033),
        _J(
            (0.0, 0.004749999, 0.04361769),
            (0.0, 0.0, -1.570528),
            +1,
            -0.4777,
            1.5485,
            0.2251,
            0.0165,
        ),
        _J((0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4683, 1.5753, 0.217, 0.014),
        _T((-0.0010521, 0.0002108692, 0.0267), 0.00318),
    ),
    (
        _J(
            (-0.01046, -0.0074615, 0.089544),
            (5.0894e-05, -0.087266, -0.00058387),
            +1,
            -0.1644,
            1.5516,
            0.6494,
            0.0032,
        ),
        _J((0.0022, 0.0, 0.004000006), (0.0, 0.0, 1.570796), +1, -0.37, 0.37, 0.1827, 0.033),
        _J(
            (0.0, 0.004749999, 0.04361769),
            (0.0, 0.0, -1.570528),
            +1,
            -0.4739,
            1.5512,
            0.2078,
            0.0165,
        ),
        _J((0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4684, 1.5745, 0.2018, 0.014),
        _T((-0.0010504, 0.0002026723, 0.0267), 0.00318),
    ),
    (
        _J(
            (-0.0076649, 0.013712, 0.084429),
            (-0.090375, -0.083436, -0.047127),
            +1,
            -0.1554,
            1.5585,
            0.6389,
            0.0032,
        ),
        _J((0.0022, 0.0, 0.004000005), (0.0, 0.0, 1.570796), +1, -0.37, 0.37, 0.1832, 0.033),
        _J(
            (0.0, 0.004749999, 0.04361769),
            (0.0, 0.0, -1.570528),
            +1,
            -0.4765,
            1.5487,
            0.2249,
            0.0165,
        ),
        _J((0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4777, 1.5634, 0.2044, 0.014),
        _T((-0.001049983, 0.0002025572, 0.0267), 0.00318),
    ),
    (
        _J(
            (-0.002268651, 0.03400111, 0.07428134),
            (-0.1924837, -0.09251723, -0.1576728),
            +1,
            -0.1626,
            1.5585,
            0.6441,
            0.0032,
        ),
        _J((0.002200001, 0.0, 0.004000005), (0.0, 0.0, 1.570796), +1, -0.37, 0.37, 0.1798, 0.033),
        _J((0.0, 0.00475, 0.04361769), (0.0, 0.0, -1.570528), +1, -0.4768, 1.549, 0.2384, 0.0165),
        _J((0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), +1, -0.4683, 1.5735, 0.1866, 0.014),
        _T((-0.001050407, 0.0002010472, 0.0267), 0.00318),
    ),
)

#: Palm link mass (URDF inertial), both sides.
_PALM_MASS = 0.16914

#: The kinematic table: WUJI_TABLE[side][finger] = (joint1, joint2, joint3, joint4, tip).
WUJI_TABLE: dict[str, tuple] = {"right": _RIGHT_TABLE, "left": _LEFT_TABLE}

#: The 20 joint names per side in the SDK order: finger1 (thumb) .. finger5 (little) x joint1..4.
WUJI_JOINT_NAMES: dict[str, tuple[str, ...]] = {
    side: tuple(f"{side}_finger{i}_joint{j}" for i in range(1, 6) for j in range(1, 5))
    for side in SIDES
}
#: Names of the fingertip sites of the built model (the URDF `tip_link` frames), thumb first.
WUJI_TIP_SITES: dict[str, tuple[str, ...]] = {
    side: tuple(f"{side}_finger{i}_tip" for i in range(1, 6)) for side in SIDES
}
#: Name of the palm (root) body.
WUJI_PALM_BODY: dict[str, str] = {side: f"{side}_palm_link" for side in SIDES}

# Position servo gains per joint index (joint1..4), of the order of the official MJCF's.
_KP = (0.4, 0.45, 0.24, 0.2)
_KV_PER_KP = 0.05
_ARMATURE = 0.0005
# Collision capsule radius per finger (thumb .. little), metres; palm box half sizes.
_LINK_RADIUS = (0.0085, 0.008, 0.008, 0.0075, 0.007)
_PALM_HALF = (0.011, 0.041, 0.042)
_PALM_CENTRE = (-0.003, 0.0, 0.043)


def check_side(side: str) -> str:
    """Return `side` if it is "left" or "right", else raise an AssetError."""
    if side not in SIDES:
        raise AssetError(f"hand side must be 'left' or 'right', got {side!r}")
    return side


def _quat(rpy) -> np.ndarray:
    return matrix_to_quat(rpy_matrix(rpy))


def wuji_joint_limits(side: str) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) limits of the 20 joints in WUJI_JOINT_NAMES order, radians."""
    table = WUJI_TABLE[check_side(side)]
    lower = np.array([j.lower for finger in table for j in finger[:4]])
    upper = np.array([j.upper for finger in table for j in finger[:4]])
    return lower, upper


def wuji_mjcf_override(side: str) -> Path | None:
    """The user's official MJCF for `side` from HUMDEX_WUJI_MJCF_{LEFT,RIGHT}, if set."""
    value = os.environ.get(f"HUMDEX_WUJI_MJCF_{check_side(side).upper()}")
    return Path(value) if value else None


def wuji_hand_spec(
    side: str, mjcf: str | Path | None = None, actuators: bool = True, builtin: bool = False
):
    """A `mujoco.MjSpec` of one Wuji hand, rooted at its palm body, fingertip sites included.

    Built from the kinematic table unless `mjcf` (or the HUMDEX_WUJI_MJCF_<SIDE> variable) names
    an official MJCF: that one is loaded, its joint names validated, tip sites added if missing.
    `builtin=True` ignores both (the table's model, e.g. for kinematics).
    """
    check_side(side)
    if builtin:
        return _build_spec(side, actuators)
    path = Path(mjcf) if mjcf is not None else wuji_mjcf_override(side)
    if path is not None:
        return _load_official(side, path)
    return _build_spec(side, actuators)


def wuji_hand_model(
    side: str, mjcf: str | Path | None = None, actuators: bool = True, builtin: bool = False
):
    """A compiled `mujoco.MjModel` of one Wuji hand (see `wuji_hand_spec`)."""
    spec = wuji_hand_spec(side, mjcf, actuators, builtin)
    try:
        return spec.compile()
    except ValueError as exc:
        raise AssetError(f"Wuji {side} hand model does not compile: {exc}") from exc


def _build_spec(side: str, actuators: bool):
    import mujoco

    spec = mujoco.MjSpec()
    spec.modelname = f"wuji_{side}_hand"
    spec.compiler.autolimits = True
    spec.compiler.degree = False  # the table is in radians (MjSpec defaults to degrees)
    palm = spec.worldbody.add_body(name=WUJI_PALM_BODY[side])
    palm.add_geom(
        name=f"{side}_palm_collision",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=_PALM_HALF,
        pos=_PALM_CENTRE,
        mass=_PALM_MASS,
        rgba=(0.9, 0.92, 0.93, 1),
    )
    for i, finger in enumerate(WUJI_TABLE[side]):
        joints, tip = finger[:4], finger[4]
        parent, radius = palm, _LINK_RADIUS[i]
        bodies = []
        for k, joint in enumerate(joints):
            name = f"{side}_finger{i + 1}_link{k + 1}"
            body = parent.add_body(name=name, pos=joint.xyz, quat=_quat(joint.rpy))
            spec_joint = body.add_joint(
                name=WUJI_JOINT_NAMES[side][4 * i + k],
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=(0, joint.axis_sign, 0),
                range=(joint.lower, joint.upper),
                armature=_ARMATURE,
                damping=0.002,
            )
            spec_joint.actfrcrange = (-joint.effort, joint.effort)
            end = np.array(joints[k + 1].xyz if k < 3 else tip.xyz)
            mass = joint.mass + (tip.mass if k == 3 else 0.0)
            _add_link_geom(body, f"{name}_collision", end, radius, mass, shorten=k == 3)
            if k == 3:
                body.add_site(name=WUJI_TIP_SITES[side][i], pos=tip.xyz, size=(0.003, 0, 0))
            bodies.append(body)
            parent = body
        # Capsules of one finger overlap at their joints, and the palm is welded to the world so
        # MuJoCo's parent-child filter does not apply to it: exclude those pairs explicitly.
        chain = [palm, *bodies]
        for a in range(len(chain)):
            for b in range(a + 1, len(chain)):
                if a > 0 or b <= 2:
                    spec.add_exclude(bodyname1=chain[a].name, bodyname2=chain[b].name)
        if actuators:
            for k, joint in enumerate(joints):
                name = WUJI_JOINT_NAMES[side][4 * i + k]
                act = spec.add_actuator(
                    name=f"{name}_actuator",
                    target=name,
                    trntype=mujoco.mjtTrn.mjTRN_JOINT,
                    ctrlrange=(joint.lower, joint.upper),
                    forcerange=(-joint.effort, joint.effort),
                )
                act.set_to_position(kp=_KP[k], kv=_KP[k] * _KV_PER_KP)
    return spec


def _add_link_geom(body, name: str, end: np.ndarray, radius: float, mass: float, shorten: bool):
    """A capsule from the joint to the next joint (or short of the tip by its radius)."""
    import mujoco

    length = float(np.linalg.norm(end))
    if shorten and length > 2 * radius:
        end = end * (1.0 - radius / length)
        length -= radius
    if length < radius:  # the tiny MCP link of fingers 2-5: a sphere
        body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=(radius * 0.8, 0, 0),
            pos=end / 2,
            mass=mass,
            rgba=(0.7, 0.7, 0.7, 1),
        )
        return
    body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=(radius, 0, 0),
        fromto=(0, 0, 0, *end),
        mass=mass,
        rgba=(0.6, 0.8, 0.9, 1),
    )


def _load_official(side: str, path: Path):
    import mujoco

    if not path.is_file():
        raise AssetError(f"Wuji {side} MJCF not found: {path}")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:
        raise AssetError(f"cannot read Wuji {side} MJCF {path}: {exc}") from exc
    names = {j.name for j in spec.joints}
    missing = [n for n in WUJI_JOINT_NAMES[side] if n not in names]
    if missing:
        raise AssetError(f"{path} is not a Wuji {side} hand: joints missing, e.g. {missing[0]}")
    for i, finger in enumerate(WUJI_TABLE[side]):
        site = WUJI_TIP_SITES[side][i]
        if spec.site(site) is None:
            link4 = spec.body(f"{side}_finger{i + 1}_link4")
            if link4 is None:
                raise AssetError(f"{path}: body {side}_finger{i + 1}_link4 missing")
            link4.add_site(name=site, pos=finger[4].xyz, size=(0.003, 0, 0))
    return spec
