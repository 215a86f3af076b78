"""Scene building blocks shared by the tasks: the robot's spec with contact settings for grasping,
a third-person camera, tables, boxes, free objects and run-time material switching.

The robot comes from the cached G1 + Wuji model (humdex.robots.g1_model) parsed back into an
`MjSpec`, so a task scene adds its objects without rebuilding the robot. Contacts follow what
keeps dexterous grasps stable in MuJoCo: elliptic friction cones with `impratio` > 1, condim 4
(torsional friction) on the fingers, condim 6 (torsional and rolling friction: a round item
does not rock or roll forever) on every object geom, and slightly soft object contacts
(`solref` 0.01 s).
Every material a variant may need is compiled in; variants switch `model.geom_matid` at run
time (no recompiling), and objects a variant does not use are parked out of sight on the
floor, far from the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Third-person camera: in front of the robot, to its right, looking back at the work space.
THIRD_PERSON_CAMERA = "third_person"
#: Where unused objects wait: on the floor, behind the third-person camera, outside the head
#: camera's view (each object its own slot along -y).
PARK_POSITION = (3.0, -6.0, 0.2)
#: Contact parameters of object geoms (see the module docstring).
OBJECT_CONDIM = 6  #: sliding, torsional and rolling friction (a rolling item comes to rest)
OBJECT_SOLREF = (0.01, 1.0)
OBJECT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
OBJECT_FRICTION = (1.0, 0.01, 0.002)
IMPRATIO = 10.0


def task_spec(camera: bool = True):
    """The simulated robot's spec with the task contact options and the third-person camera."""
    import mujoco

    from humdex.robots.g1_model import load_g1_sim_spec

    spec = load_g1_sim_spec(hands=True, camera=camera)
    spec.modelname = "g1_wuji_task"
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = IMPRATIO
    spec.compiler.degree = False
    # Fingers get torsional friction too (condim of a contact is the larger of the pair's).
    for geom in spec.geoms:
        if geom.name and "finger" in geom.name and geom.name.endswith("_collision"):
            geom.condim = 4
    spec.worldbody.add_camera(
        name=THIRD_PERSON_CAMERA,
        pos=[1.55, -1.05, 1.45],
        xyaxes=[0.56, 0.83, 0.0, -0.36, 0.24, 0.9],
        fovy=50.0,
    )
    return spec


def add_material(spec, name: str, rgb, texture: str | None = None, rgb2=None, repeat=(4, 4)) -> str:
    """A material, optionally with a generated (checker/gradient/flat) texture; returns its name."""
    import mujoco

    textures = [""] * 2
    if texture is not None:
        builtin = {
            "checker": mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            "gradient": mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
            "flat": mujoco.mjtBuiltin.mjBUILTIN_FLAT,
        }[texture]
        tex = spec.add_texture(
            name=f"{name}_tex",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=builtin,
            rgb1=list(rgb),
            rgb2=list(rgb2 if rgb2 is not None else rgb),
            width=128,
            height=128,
            mark=mujoco.mjtMark.mjMARK_EDGE if texture == "checker" else mujoco.mjtMark.mjMARK_NONE,
            markrgb=[1, 1, 1],
        )
        textures[1] = tex.name
        spec.add_material(name=name, textures=textures, texrepeat=list(repeat), reflectance=0.0)
    else:
        spec.add_material(name=name, rgba=[*rgb, 1.0], reflectance=0.0)
    return name


def add_static_box(parent, name: str, pos, half_size, material: str | None = None, rgba=None):
    """A fixed box geom (table top, shelf board, wall)."""
    import mujoco

    kwargs = {"material": material} if material else {"rgba": list(rgba or (0.6, 0.6, 0.6, 1))}
    return parent.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=list(pos),
        size=list(half_size),
        group=0,
        friction=list(OBJECT_FRICTION),
        **kwargs,
    )


def add_free_object(spec, name: str, geoms: list[dict], mass: float):
    """A free body at the park position made of primitive geoms (dicts of MjsGeom fields, each
    with `type` as a string: box, sphere, capsule, ellipsoid, cylinder); `mass` is shared by volume."""
    import mujoco

    body = spec.worldbody.add_body(name=name, pos=list(PARK_POSITION))
    body.add_freejoint(name=f"{name}_free")
    volumes = [_volume(g["type"], g["size"]) for g in geoms]
    for i, (g, vol) in enumerate(zip(geoms, volumes, strict=True)):
        g = dict(g)
        gtype = getattr(mujoco.mjtGeom, f"mjGEOM_{g.pop('type').upper()}")
        body.add_geom(
            name=g.pop("name", f"{name}_geom{i}"),
            type=gtype,
            group=0,
            condim=OBJECT_CONDIM,
            solref=list(OBJECT_SOLREF),
            solimp=list(OBJECT_SOLIMP),
            friction=list(OBJECT_FRICTION),
            mass=mass * vol / sum(volumes),
            **g,
        )
    return body


def _volume(gtype: str, size) -> float:
    s = list(size) + [0.0] * 3
    if gtype in ("box",):
        return 8 * s[0] * s[1] * s[2]
    if gtype == "sphere":
        return 4 / 3 * np.pi * s[0] ** 3
    if gtype == "ellipsoid":
        return 4 / 3 * np.pi * s[0] * s[1] * s[2]
    if gtype == "cylinder":
        return np.pi * s[0] ** 2 * 2 * s[1]
    if gtype == "capsule":
        return np.pi * s[0] ** 2 * (2 * s[1] + 4 / 3 * s[0])
    raise ValueError(f"unsupported geom type {gtype!r}")


@dataclass
class FreeBody:
    """Handles of a free object in a compiled model: body id, qpos and qvel addresses, geoms."""

    name: str
    body: int
    qadr: int
    vadr: int
    geoms: np.ndarray

    @classmethod
    def find(cls, model, name: str) -> FreeBody:
        body = model.body(name).id
        joint = model.body_jntadr[body]
        geoms = np.flatnonzero(model.geom_bodyid == body)
        return cls(name, body, int(model.jnt_qposadr[joint]), int(model.jnt_dofadr[joint]), geoms)

    def set_pose(self, data, pos, yaw: float = 0.0) -> None:
        data.qpos[self.qadr : self.qadr + 3] = pos
        data.qpos[self.qadr + 3 : self.qadr + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        data.qvel[self.vadr : self.vadr + 6] = 0.0

    def park(self, data, slot: int = 0) -> None:
        self.set_pose(data, np.asarray(PARK_POSITION) + (0.0, -0.5 * slot, 0.0))

    def position(self, data) -> np.ndarray:
        return data.xpos[self.body].copy()

    def rotation(self, data) -> np.ndarray:
        return data.xmat[self.body].reshape(3, 3).copy()


def set_material(model, geom_names, material: str) -> None:
    """Switch the material of geoms at run time (the renderer reads `geom_matid` every frame)."""
    mat = model.material(material).id
    for name in geom_names:
        model.geom_matid[model.geom(name).id] = mat


def hand_geoms(model) -> dict[str, np.ndarray]:
    """Geom ids of each Wuji hand (palm and fingers), for contact tests."""
    from humdex.robots.g1_model import HAND_PREFIX

    out = {}
    for side, prefix in HAND_PREFIX.items():
        bodies = [i for i in range(model.nbody) if model.body(i).name.startswith(prefix)]
        out[side] = np.flatnonzero(np.isin(model.geom_bodyid, bodies))
    return out


def robot_geoms(model, first_task_body: int) -> np.ndarray:
    """Geom ids of the robot (every body before the task's first body, the world excluded)."""
    return np.flatnonzero((model.geom_bodyid > 0) & (model.geom_bodyid < first_task_body))


def contacts_between(data, geoms_a: np.ndarray, geoms_b: np.ndarray) -> int:
    """How many active contacts touch one geom of each set."""
    n = data.ncon
    if n == 0:
        return 0
    g1 = data.contact.geom1[:n]
    g2 = data.contact.geom2[:n]
    a1, a2 = np.isin(g1, geoms_a), np.isin(g2, geoms_a)
    b1, b2 = np.isin(g1, geoms_b), np.isin(g2, geoms_b)
    return int(np.count_nonzero((a1 & b2) | (a2 & b1)))
