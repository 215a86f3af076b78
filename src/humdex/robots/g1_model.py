"""The simulated robot's MuJoCo model: Menagerie G1 + two Wuji hands + floor + head camera.

Built with `mujoco.MjSpec` from the G1 of the PyPI data wheel so it loads offline:
- the 29 position actuators become torque motors (Menagerie's position servos have other gains than
  TWIST2's); in policy mode humdex.robots.sim turns them into TWIST2's own PD (gains, torque limits)
  on the loaded model, in kinematic mode they stay unpowered motors;
- physics timestep 1 ms (the PD rate); constraint-island discovery off (the robot and its hands
  touching the floor are one island, so discovering islands is pure overhead: ~5% of a step, same
  result to round-off);
- MuJoCo's explicit (semi-implicit Euler) integrator, as TWIST2's own sim2sim model (its XML sets
  none, so MuJoCo's default), instead of Menagerie's implicitfast: TWIST2's PD law is explicit, and
  under Euler MuJoCo's native actuators evaluate exactly that law inside one `mj_step(nstep=20)`
  (humdex.robots.sim), where implicitfast would damp the kd·q̇ term implicitly and change the
  trajectory; Euler also skips implicitfast's velocity-derivative factorization (~4% of a step);
  its implicit joint damping ("eulerdamp") is off too: only the hand joints are damped (0.002
  N·m·s/rad on ≥ 0.0005 kg·m² of armature, h·d/I = 0.004, far inside explicit stability), and
  integrating that implicitly cost a second factorization of the 75-DoF mass matrix per step (~5%);
- each Wuji hand (humdex.assets.wuji) replaces the rubber hand on the wrist-yaw link: its root sits
  at the rubber hand's mount point, 41.5 mm along the link's x axis (the forearm direction) and
  ±3 mm sideways, palm facing the body's midline (−y for the left hand, +y for the right),
  thumb up and fingers pointing along x (a handshake posture, like Unitree's own hands); the
  hand's own inertials (~0.5 kg) add its mass to the arm; its names are prefixed `left_hand/`,
  `right_hand/`; the rubber hand's visual mesh is hidden (group 5);
- a head camera where the G1's RealSense D435i sits (on the torso link, 0.058 m forward, 0.018 m
  left, 0.430 m up, pitched 0.83 rad down; 55° vertical field of view: the D435i colour sensor's
  69° horizontal at 4:3);
- offscreen rendering without shadows and multisampling (llvmpipe: 2-3x faster at 640x480);
- a floor plane and a light. Geom groups: 0 floor and hands, 1-2 robot visuals, 3 collision
  shapes, 4 decimated copies of the visuals the camera can see (humdex.robots.mesh_lod, ~8x
  fewer triangles); the camera renders groups 0 and 4 only (torso, pelvis and head, which it
  cannot see, have no copy). Viewers show groups 0-2: full-quality meshes.

The compiled model is cached as XML under `asset_dir()/models/` (keyed by this file and the hand
model's source) and can be exported for inspection with `humdex sim --export-xml FILE`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import sys
from pathlib import Path

import numpy as np

from humdex.errors import AssetError
from humdex.geometry import quat_mul

HEAD_CAMERA = "head_camera"
HEAD_CAMERA_POS = (0.0576235, 0.01753, 0.42987)
HEAD_CAMERA_PITCH = 0.8307767
HEAD_CAMERA_FOVY = 55.0
#: Geom groups the head camera renders: the floor and hands (0) and the decimated robot visuals (4).
CAMERA_GEOM_GROUPS = (0, 4)
#: Group of the decimated copies of the visual meshes (hidden in viewers, which show groups 0-2).
CAMERA_LOD_GROUP = 4
#: Mount point of a hand on its wrist-yaw link (the rubber hand's origin in Menagerie's G1).
HAND_MOUNT_POS = {"left": (0.0415, 0.003, 0.0), "right": (0.0415, -0.003, 0.0)}
PHYSICS_DT = 0.001
#: Visual meshes the head camera cannot see (verified: hiding them changes no pixel of its image);
#: together a third of the robot's triangles.
_BEHIND_HEAD_CAMERA = frozenset(
    {
        "torso_link",
        "pelvis",
        "pelvis_contour_link",
        "head_link",
        "logo_link",
        "waist_yaw_link",
        "waist_roll_link",
    }
)
#: Prefix of each attached hand's names (per side: the hands' default classes must not collide).
HAND_PREFIX = {"left": "left_hand/", "right": "right_hand/"}
#: Geom group that no camera renders (the rubber hands the Wuji hands replace).
HIDDEN_GROUP = 5


def wuji_available() -> bool:
    """True when the project's Wuji hand model is importable (it is built from its kinematic table)."""
    return importlib.util.find_spec("humdex.assets.wuji") is not None


def _head_camera_quat() -> np.ndarray:
    """Camera looking along the torso's +x (MuJoCo cameras look along their −z, y up), pitched down."""
    import mujoco

    base = np.zeros(4)
    # camera x = body −y (image right), camera y = body +z (image up), camera z = body −x (behind)
    mat = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    mujoco.mju_mat2Quat(base, mat.flatten())
    half = HEAD_CAMERA_PITCH / 2.0
    pitch = np.array([np.cos(half), 0.0, np.sin(half), 0.0])
    return quat_mul(pitch, base)


def hand_mount_quat(side: str) -> np.ndarray:
    """Orientation of the Wuji palm frame in the wrist-yaw link: a handshake posture.

    Wuji palm frame (humdex.assets.wuji): +z toward the fingertips, +x out of the palm, +y toward
    the thumb on the right hand (the little finger on the left). On the link: fingers along +x (the
    forearm), palm toward the midline (the left palm faces −y, the right +y), thumb up (+z).
    """
    import mujoco

    if side == "left":
        columns = ([0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0])
    else:
        columns = ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.array(columns).T.flatten())
    return quat


def hand_joint_names(side: str) -> tuple[str, ...]:
    """The 20 hand joints of `side` in the contract's order (thumb first, joint 1..4 per finger)."""
    from humdex.assets.wuji import WUJI_JOINT_NAMES

    return tuple(HAND_PREFIX[side] + name for name in WUJI_JOINT_NAMES[side])


def _mount_hands(spec, hand_specs: dict) -> None:
    for side, hand in hand_specs.items():
        wrist = spec.body(f"{side}_wrist_yaw_link")
        frame = wrist.add_frame(pos=list(HAND_MOUNT_POS[side]), quat=list(hand_mount_quat(side)))
        spec.attach(hand, frame=frame, prefix=HAND_PREFIX[side])
        # The Wuji hand replaces the rubber hand: hide its (massless, contact-free) visual mesh.
        # (Deleting the geom from the spec crashes MuJoCo 3.x/4.0 when specs are attached.)
        for geom in wrist.geoms:
            if geom.meshname == f"{side}_rubber_hand":
                geom.group = HIDDEN_GROUP


def build_g1_spec(hands: bool = True, camera: bool = True):
    """The MjSpec of the simulated robot (see the module docstring for every choice)."""
    import mujoco

    from humdex.assets.g1 import g1_xml_path

    xml = g1_xml_path()
    spec = mujoco.MjSpec.from_file(str(xml))
    spec.meshdir = str((xml.parent / (spec.meshdir or ".")).resolve())
    # Nothing reads MuJoCo's sensors (the state comes from qpos/qvel, as TWIST2's server reads it),
    # and an accelerometer makes every step run an extra dynamics pass (mj_rnePostConstraint) over
    # all 73 bodies: ~2-3% of a step. The gyros cost nothing and stay. (Deleted before the hands
    # are attached: deleting from a spec with attachments crashes MuJoCo 3.x/4.0.)
    for sensor in list(spec.sensors):
        if sensor.type == mujoco.mjtSensor.mjSENS_ACCELEROMETER:
            spec.delete(sensor)
    spec.modelname = "g1_wuji" if hands else "g1"
    spec.option.timestep = PHYSICS_DT
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_ISLAND
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    for actuator in spec.actuators:
        actuator.set_to_motor()
        actuator.ctrllimited = False  # the joints' actuatorfrcrange still bounds the torque

    for geom in spec.geoms:
        if geom.group == 2 and geom.meshname in _BEHIND_HEAD_CAMERA:
            geom.group = 1  # shown in viewers (groups 0-2), skipped by the head camera

    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    spec.visual.quality.shadowsize = 0
    # No multisampling offscreen: on CPU rendering (llvmpipe) 4x MSAA costs 2-3x the frame time.
    spec.visual.quality.offsamples = 0
    checker = spec.add_texture(
        name="floor_checker",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.32, 0.36, 0.40],
        rgb2=[0.22, 0.25, 0.28],
        width=256,
        height=256,
    )
    spec.add_material(name="floor", textures=["", checker.name], texrepeat=[8, 8], reflectance=0.0)
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], material="floor", group=0
    )
    spec.worldbody.add_light(
        name="sun",
        pos=[0, 0, 4],
        dir=[0, 0, -1],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        castshadow=0,
    )
    if hands:
        if not wuji_available():
            raise AssetError(
                "the Wuji hand model (humdex.assets.wuji) is not available: use hands=False"
            )
        from humdex.assets.wuji import wuji_hand_spec

        _mount_hands(spec, {side: wuji_hand_spec(side) for side in ("left", "right")})
    if camera:
        _add_camera_lod(spec)
        spec.body("torso_link").add_camera(
            name=HEAD_CAMERA,
            pos=list(HEAD_CAMERA_POS),
            quat=list(_head_camera_quat()),
            fovy=HEAD_CAMERA_FOVY,
        )
    return spec


def _add_camera_lod(spec) -> None:
    """Give every camera-visible visual geom a decimated twin in CAMERA_LOD_GROUP (see mesh_lod)."""
    from humdex.robots.mesh_lod import lod_mesh

    meshdir = Path(spec.meshdir)
    made: dict[str, str] = {}
    for geom in list(spec.geoms):
        if geom.group != 2 or not geom.meshname:
            continue
        mesh = spec.mesh(geom.meshname)
        if mesh is None or not mesh.file.lower().endswith(".stl"):
            continue
        if geom.meshname not in made:
            try:
                verts, faces = lod_mesh(meshdir / mesh.file)
            except (OSError, ValueError):
                continue  # keep the full mesh for the camera: slower, still correct
            lod = spec.add_mesh(
                name=f"{geom.meshname}_lod",
                uservert=verts.reshape(-1).tolist(),
                userface=faces.reshape(-1).tolist(),
            )
            lod.scale = mesh.scale
            made[geom.meshname] = lod.name
        twin = geom.parent.add_geom(
            type=geom.type,
            meshname=made[geom.meshname],
            pos=list(geom.pos),
            quat=list(geom.quat),
            group=CAMERA_LOD_GROUP,
            contype=0,
            conaffinity=0,
            density=0,
            material=geom.material,
            rgba=list(geom.rgba),
        )
        twin.mass = 0.0


def _cache_key(hands: bool, camera: bool) -> str:
    import humdex.geometry as geometry

    digest = hashlib.sha256(inspect.getsource(sys.modules[build_g1_spec.__module__]).encode())
    digest.update(inspect.getsource(geometry).encode())
    if hands:
        import humdex.assets.wuji as wuji

        digest.update(inspect.getsource(wuji).encode())
    import mujoco

    digest.update(f"{hands}{camera}{mujoco.__version__}".encode())
    return digest.hexdigest()[:16]


_XML_MEMO: dict[str, str] = {}


def model_cache_path(hands: bool = True, camera: bool = True) -> Path:
    from humdex.assets.cache import asset_dir

    name = "g1_wuji" if hands else "g1"
    return asset_dir() / "models" / f"{name}_{_cache_key(hands, camera)}.xml"


def load_g1_sim_model(hands: bool = True, camera: bool = True):
    """Compiled `mujoco.MjModel`, from the XML cache when present (a read-only cache is fine)."""
    import mujoco

    path = model_cache_path(hands, camera)
    memo = _XML_MEMO.get(path.name)
    if memo is not None:
        return mujoco.MjModel.from_xml_string(memo)
    if path.is_file():
        try:
            return mujoco.MjModel.from_xml_path(str(path))
        except ValueError:
            pass  # a stale or damaged cache entry is rebuilt below
    return _build_and_cache(hands, camera)[0]


def load_g1_sim_spec(hands: bool = True, camera: bool = True):
    """The robot's `mujoco.MjSpec` parsed from the cached XML (built once), for scenes that add
    objects around the robot (humdex.tasks) without rebuilding the robot."""
    import mujoco

    path = model_cache_path(hands, camera)
    xml = _XML_MEMO.get(path.name)
    if xml is None and path.is_file():
        xml = path.read_text()
    if xml is None:
        xml = _build_and_cache(hands, camera)[1]
    return mujoco.MjSpec.from_string(xml)


def _build_and_cache(hands: bool, camera: bool):
    path = model_cache_path(hands, camera)
    spec = build_g1_spec(hands, camera)
    model = spec.compile()
    xml = spec.to_xml()
    _XML_MEMO[path.name] = xml  # a read-only cache folder must not mean rebuilding per robot
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(xml)
        tmp.replace(path)
    except OSError:
        pass  # caching is an optimisation; the asset folder may be read-only (tests, CI)
    return model, xml


def export_xml(path: str | Path, hands: bool = True, camera: bool = True) -> Path:
    """Write the model as a standalone MJCF (absolute mesh paths) for inspection in MuJoCo's viewer."""
    path = Path(path)
    try:
        path.write_text(build_g1_spec(hands, camera).to_xml())
    except OSError as exc:
        raise AssetError(f"cannot write {path}: {exc}") from exc
    return path
