"""Scene mechanisms of Scan&Pack and HangTowel: a handheld barcode scanner with a sprung trigger
and a scan ray, a toy with a barcode patch, a hanger and its rod, a flexcomp towel, and their
predicates on plain state records (checkable on hand-built states).

Scanner (body frame: +x out of the nose, +z up, the grip below and behind the head): a head box,
a pistol grip tilted back by GRIP_TILT, and a trigger, a separate body on a hinge (axis +y) just
below the head in front of the grip, range [0, TRIGGER_RANGE] rad, held at 0 by a joint spring
(`stiffness`, spring reference 0) with damping. A finger pulling the trigger toward the grip
turns it positive. A scan happens while the trigger is past TRIGGER_THRESHOLD and the ray from the
nose site along +x hits a barcode geom within SCAN_RANGE_M (MuJoCo's mj_ray, the scanner's own
geoms excluded): the nose light shines red while a scan happens.

Hanger (body frame: the bar along +y, +z up): a hook on top (a stem, a top piece along +x and a
lip) that goes over the rod, two shoulders, and the horizontal bar below. The rod is a fixed
horizontal capsule along +y on two posts. The hanger hangs on the rod when its hook touches the
rod, no hand touches it, and it is at rest.

Towel: a flexcomp grid (TOWEL_COUNT vertices of TOWEL_SPACING, a stretch-only membrane without
bending stiffness: a thin cloth) built from its XML and attached to the task's spec.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRIP_TILT = 0.30  #: rad the grip leans back from vertical
GRIP_RADIUS = 0.017  #: the grip is a capsule (a rounded handle the fingers wrap)
GRIP_HALF_LENGTH = 0.045
HEAD_HALF_Z = 0.026
NOSE_X = 0.066  #: the nose (ray origin) in the scanner frame
#: the grip's centre (scanner frame): hanging from the back of the head, leaning back
GRIP_CENTRE = (
    -0.015 - GRIP_HALF_LENGTH * np.sin(GRIP_TILT),
    0.0,
    -HEAD_HALF_Z - GRIP_HALF_LENGTH * np.cos(GRIP_TILT),
)
#: height of the scanner's origin over a surface its grip stands on
SCANNER_REST_Z = -GRIP_CENTRE[2] + GRIP_HALF_LENGTH * np.cos(GRIP_TILT) + GRIP_RADIUS
TRIGGER_RANGE = 0.45  #: rad
TRIGGER_THRESHOLD = 0.20  #: rad: past this the trigger fires
TRIGGER_STIFFNESS = 0.08  #: N m / rad (the return spring: 0.016 N m, ~0.9 N at the finger, to fire)
TRIGGER_DAMPING = 0.002  #: N m s / rad
SCAN_RANGE_M = 0.45
SCANNER_MASS = 0.18
TOY_HALF = (0.035, 0.03, 0.04)  #: the toy's box (x, y, z half sizes)
TOY_MASS = 0.06
BARCODE_HALF = (0.001, 0.022, 0.018)  #: the patch on the toy's -x face (thin in x)
HANGER_HALF_WIDTH = 0.16  #: half length of the hanger's bar
HANGER_DROP = 0.09  #: how far the bar hangs below the hook's base
HOOK_REACH = 0.035  #: the hook's top piece along +x
HOOK_HEIGHT = 0.05
ROD_RADIUS = 0.01
TOWEL_COUNT = (5, 5)
TOWEL_SPACING = 0.075
TOWEL_MASS = 0.08
#: membrane (stretch-only) elasticity of the towel, Pa with a 2 mm thickness: edges stretch ~1 %
#: on average (5 % at most) when it hangs over a bar, like the inextensible-edge version (edge
#: equality constraints), at about half its cost per step (passive forces, no constraint rows)
TOWEL_YOUNG = 2.0e4


# ---- scanner -----------------------------------------------------------------------------
def add_scanner(spec, name: str = "scanner", free: bool = True, pos=None):
    """A scanner body (see the module docstring), free or fixed at `pos`; returns the body."""
    import mujoco

    from humdex.tasks.scene import (
        OBJECT_CONDIM,
        OBJECT_FRICTION,
        OBJECT_SOLIMP,
        OBJECT_SOLREF,
        PARK_POSITION,
    )

    box, capsule = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CAPSULE
    contact = {
        "condim": OBJECT_CONDIM,
        "friction": list(OBJECT_FRICTION),
        "solref": list(OBJECT_SOLREF),
        "solimp": list(OBJECT_SOLIMP),
    }
    body = spec.worldbody.add_body(name=name, pos=list(PARK_POSITION if pos is None else pos))
    if free:
        body.add_freejoint(name=f"{name}_free")
    dark = [0.15, 0.15, 0.17, 1]
    body.add_geom(
        name=f"{name}_head",
        type=box,
        size=[0.05, 0.024, HEAD_HALF_Z],
        pos=[0.015, 0, 0],
        rgba=dark,
        mass=SCANNER_MASS * 0.5,
        **contact,
    )
    body.add_geom(
        name=f"{name}_grip",
        type=capsule,
        size=[GRIP_RADIUS, GRIP_HALF_LENGTH, 0],
        pos=list(GRIP_CENTRE),
        quat=[np.cos(-GRIP_TILT / 2), 0, np.sin(-GRIP_TILT / 2), 0],
        rgba=[0.95, 0.75, 0.1, 1],
        mass=SCANNER_MASS * 0.45,
        **contact,
    )
    body.add_geom(
        name=f"{name}_light",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.008, 0, 0],
        pos=[NOSE_X - 0.001, 0, 0.012],
        rgba=[0.3, 0.05, 0.05, 1],
        contype=0,
        conaffinity=0,
        mass=0.001,
    )
    body.add_site(name=f"{name}_nose", pos=[NOSE_X, 0, 0], size=[0.004, 0, 0])
    trigger = body.add_body(name=f"{name}_trigger", pos=[0.008, 0, -HEAD_HALF_Z - 0.006])
    trigger.add_joint(
        name=f"{name}_trigger_hinge",
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=[0, 1, 0],
        range=[0.0, TRIGGER_RANGE],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        stiffness=TRIGGER_STIFFNESS,
        springref=0.0,
        damping=TRIGGER_DAMPING,
        armature=1e-5,
        solref_limit=[0.004, 1.0],
    )
    trigger.add_geom(
        name=f"{name}_trigger_geom",
        type=capsule,
        size=[0.006, 0.016, 0],
        pos=[0.004, 0, -0.018],
        rgba=[0.8, 0.1, 0.1, 1],
        mass=0.005,
        **contact,
    )
    # the trigger sits in its housing: it never collides with its own scanner (a scanner fixed to
    # the world would escape the parent-child filter)
    spec.add_exclude(bodyname1=name, bodyname2=f"{name}_trigger")
    return body


@dataclass
class Scanner:
    """Handles of a compiled scanner: trigger angle, nose ray, light."""

    body: int
    trigger_qadr: int
    nose: int
    light: int
    geoms: np.ndarray

    @classmethod
    def find(cls, model, name: str = "scanner") -> Scanner:
        body = model.body(name).id
        trig = model.body(f"{name}_trigger").id
        geoms = np.flatnonzero(np.isin(model.geom_bodyid, [body, trig]))
        return cls(
            body,
            int(model.jnt_qposadr[model.joint(f"{name}_trigger_hinge").id]),
            model.site(f"{name}_nose").id,
            model.geom(f"{name}_light").id,
            geoms,
        )

    def trigger(self, data) -> float:
        return float(data.qpos[self.trigger_qadr])

    def ray_hit(self, model, data) -> tuple[int, float]:
        """(geom id, distance) the nose ray hits first (-1, inf if none within SCAN_RANGE_M)."""
        import mujoco

        origin = data.site_xpos[self.nose].copy()
        direction = data.site_xmat[self.nose].reshape(3, 3)[:, 0].copy()
        geomid = np.array([-1], dtype=np.int32)
        dist = mujoco.mj_ray(model, data, origin, direction, None, 1, self.body, geomid)
        if geomid[0] < 0 or dist < 0 or dist > SCAN_RANGE_M:
            return -1, float("inf")
        return int(geomid[0]), float(dist)

    def update_light(self, model, scanning: bool) -> None:
        model.geom_rgba[self.light] = (1.0, 0.05, 0.05, 1.0) if scanning else (0.3, 0.05, 0.05, 1.0)


def scan_event(trigger_angle: float, hit_geom: int, barcode_geoms) -> bool:
    """A scan: the trigger past its threshold while the nose ray hits a barcode geom."""
    return trigger_angle > TRIGGER_THRESHOLD and hit_geom in {int(g) for g in barcode_geoms}


def add_toy(spec, name: str = "toy"):
    """A toy box with a barcode patch (a striped texture) on its -x face."""
    import mujoco

    from humdex.tasks.scene import add_free_object

    tex = spec.add_texture(
        name=f"{name}_barcode_tex",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.02, 0.02, 0.02],
        rgb2=[0.97, 0.97, 0.97],
        width=64,
        height=2,
    )
    spec.add_material(name=f"{name}_barcode_mat", textures=["", tex.name], texrepeat=[6, 1])
    body = add_free_object(
        spec,
        name,
        [
            {
                "type": "box",
                "size": list(TOY_HALF),
                "rgba": [0.2, 0.6, 0.9, 1],
                "name": f"{name}_box",
            },
        ],
        TOY_MASS,
    )
    body.add_geom(
        name=f"{name}_barcode",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(BARCODE_HALF),
        pos=[-TOY_HALF[0] - BARCODE_HALF[0], 0, 0],
        material=f"{name}_barcode_mat",
        contype=0,
        conaffinity=0,
        mass=0.0001,
    )
    return body


# ---- hanger and rod -------------------------------------------------------------------------
def _capsule(body, name: str, a, b, radius: float, rgba, **kw):
    import mujoco

    return body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[*a, *b],
        size=[radius, 0, 0],
        rgba=list(rgba),
        **kw,
    )


def add_hanger(spec, name: str = "hanger"):
    """A free hanger (see the module docstring): geoms `{name}_hook*`, `{name}_shoulder*`, `{name}_bar`."""
    from humdex.tasks.scene import (
        OBJECT_CONDIM,
        OBJECT_FRICTION,
        OBJECT_SOLIMP,
        OBJECT_SOLREF,
        PARK_POSITION,
    )

    kw = {
        "condim": OBJECT_CONDIM,
        "friction": list(OBJECT_FRICTION),
        "solref": list(OBJECT_SOLREF),
        "solimp": list(OBJECT_SOLIMP),
        "mass": 0.02,
    }
    body = spec.worldbody.add_body(name=name, pos=list(PARK_POSITION))
    body.add_freejoint(name=f"{name}_free")
    metal, wood = (0.7, 0.7, 0.75, 1), (0.6, 0.42, 0.25, 1)
    h, r = HOOK_HEIGHT, HOOK_REACH
    _capsule(body, f"{name}_hook_stem", (0, 0, 0), (0, 0, h), 0.004, metal, **kw)
    _capsule(body, f"{name}_hook_top", (0, 0, h), (r, 0, h), 0.004, metal, **kw)
    _capsule(body, f"{name}_hook_lip", (r, 0, h), (r, 0, h - 0.022), 0.004, metal, **kw)
    w, d = HANGER_HALF_WIDTH, HANGER_DROP
    _capsule(body, f"{name}_shoulder_l", (0, 0, 0), (0, w, -d), 0.007, wood, **kw)
    _capsule(body, f"{name}_shoulder_r", (0, 0, 0), (0, -w, -d), 0.007, wood, **kw)
    _capsule(body, f"{name}_bar", (0, -w, -d), (0, w, -d), 0.007, wood, **kw)
    return body


def add_rod(parent, name: str, centre, half_length: float, post_to: float) -> None:
    """A fixed horizontal rod along +y at `centre`, on two posts reaching down to height `post_to`."""
    import mujoco

    from humdex.tasks.scene import OBJECT_FRICTION

    cx, cy, cz = centre
    _capsule(
        parent,
        name,
        (cx, cy - half_length, cz),
        (cx, cy + half_length, cz),
        ROD_RADIUS,
        (0.5, 0.5, 0.55, 1),
        friction=list(OBJECT_FRICTION),
    )
    for i, sy in enumerate((-1, 1)):
        h = (cz - post_to) / 2
        parent.add_geom(
            name=f"{name}_post{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[cx, cy + sy * half_length, post_to + h],
            size=[0.012, 0.012, h],
            rgba=[0.4, 0.4, 0.45, 1],
        )


@dataclass
class HangerState:
    """What the hanger-on-rod predicate judges."""

    hook_rod_contacts: int
    hand_contacts: int
    speed: float  #: m/s of the hanger's body
    bar_below_rod: bool  #: the bar hangs below the rod (the hanger is upright on it)


def hanger_on_rod(s: HangerState, rest_speed: float = 0.05) -> bool:
    return (
        s.hook_rod_contacts > 0
        and s.hand_contacts == 0
        and s.speed < rest_speed
        and s.bar_below_rod
    )


def hanger_bar(model, data, name: str = "hanger") -> tuple[np.ndarray, np.ndarray]:
    """The hanger bar's centre and unit axis (world)."""
    g = model.geom(f"{name}_bar").id
    rot = data.geom_xmat[g].reshape(3, 3)
    return data.geom_xpos[g].copy(), rot[:, 2].copy()  # a capsule's axis is its local z


# ---- towel ---------------------------------------------------------------------------------
def towel_xml() -> str:
    """The towel's flexcomp, named `flex` (see TOWEL_YOUNG)."""
    nx, ny = TOWEL_COUNT
    return (
        f'<mujoco><worldbody><flexcomp name="flex" type="grid" count="{nx} {ny} 1" '
        f'spacing="{TOWEL_SPACING} {TOWEL_SPACING} {TOWEL_SPACING}" radius="0.005" dim="2" '
        f'mass="{TOWEL_MASS}" rgba="0.9 0.35 0.35 1"><edge damping="0.002"/>'
        f'<elasticity young="{TOWEL_YOUNG}" poisson="0.2" thickness="0.002" damping="0.001" elastic2d="stretch"/>'
        f'<contact condim="3" solref="0.01 1" selfcollide="none" friction="1.0 0.005 0.0001"/>'
        f"</flexcomp></worldbody></mujoco>"
    )


def add_towel(spec, pos, name: str = "towel") -> None:
    """Attach the towel (flex `{name}_flex`), centred at `pos`, lying flat in the xy plane."""
    import mujoco

    child = mujoco.MjSpec.from_string(towel_xml())
    frame = spec.worldbody.add_frame(pos=list(pos))
    spec.attach(child, frame=frame, prefix=f"{name}_")


def towel_vertices(model, data, name: str = "towel") -> np.ndarray:
    import mujoco

    f = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_FLEX, f"{name}_flex")
    a, n = model.flex_vertadr[f], model.flex_vertnum[f]
    return data.flexvert_xpos[a : a + n].copy()


def towel_on_bar(
    vertices: np.ndarray,
    bar_centre,
    bar_axis,
    bar_half_length: float,
    drop_m: float = 0.04,
    min_side: int = 4,
) -> bool:
    """Does the cloth drape over the bar: vertices rest on top of the bar within its length, and at
    least `min_side` vertices hang `drop_m` below it on each side?"""
    v = np.asarray(vertices, dtype=float) - np.asarray(bar_centre, dtype=float)
    axis = np.asarray(bar_axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    up = np.array([0.0, 0.0, 1.0])
    side = np.cross(up, axis)
    side /= max(np.linalg.norm(side), 1e-9)
    u, w, h = v @ axis, v @ side, v @ up
    on_top = (np.abs(u) < bar_half_length) & (np.abs(w) < 0.03) & (h > -0.01) & (h < 0.04)
    below = (np.abs(u) < bar_half_length + 0.05) & (np.abs(w) < 0.25) & (h < -drop_m)
    return bool(
        on_top.any()
        and np.count_nonzero(below & (w > 0)) >= min_side
        and np.count_nonzero(below & (w < 0)) >= min_side
    )
