"""OpenDoor (the HumDex paper): press a lever handle down to unlatch a hinged door and push it open.

Scene (metres, world frame: the robot stands at the origin facing +x):
- a door frame (two jambs, a header, wall stubs) whose near face is DOOR_X in front of the robot;
- a door panel 0.8 x 2.0 x 0.04 m, 6 kg, on a vertical hinge at its far face on the robot's left
  (the door opens away from the robot, the hinge's range stops it from swinging back through
  the frame);
- a lever handle on the near face at HANDLE_Z, on a hinge across the panel: pressing the lever
  down turns it, a joint spring (with a preload against its upper stop) brings it back up;
- the latch, built from contacts alone: a bolt slides in the panel's free edge, coupled to the
  handle by a joint equality (it retracts BOLT_PER_RAD metres per radian of handle turn); while
  it sticks out it sits behind a strike plate on the latch-side jamb, so the door cannot open
  more than about a degree however hard it is pushed. Past UNLATCH_RAD of handle turn the bolt
  clears the plate.
Success: the door open more than 45 degrees. Sub-goals: grasped (hand contacts on the handle),
unlatched (the handle past the threshold, or the door already clear of the plate), opened.
Failures: fell (the robot), timeout.

The operator script uses the right hand palm down over the lever, fingers forward: it wraps the
lever, presses it down, leans the door ajar, then walks forward with its legs stepping
(`SteppingOperator`) holding the lever as it swings with the door.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from humdex.mocap.synthetic import _TPOSE, pose_from_params
from humdex.tasks.base import Task, Verdict
from humdex.tasks.operator import ScriptedOperator
from humdex.tasks.scene import THIRD_PERSON_CAMERA, add_static_box, contacts_between

DOOR_X = 0.42  #: near face of the closed door in front of the robot (`seen`)
DOOR_HALF = (0.02, 0.40, 1.00)  #: panel half sizes (thickness, width, height)
DOOR_MASS = 6.0
HINGE_Y = 0.45  #: the hinge (far face, left edge) in y, `seen`; the latch edge is at HINGE_Y - 0.8
HINGE_DAMPING = 1.0  #: N m s / rad
HINGE_FRICTION = 0.3  #: N m, dry friction of the hinge
OPEN_LIMIT = 1.75  #: rad, the door's stop
HANDLE_Z = 0.95  #: lever axis height
HANDLE_HUB_Y = 0.07  #: lever axis from the latch edge, toward the hinge
LEVER = (
    0.075,
    0.12,
)  #: lever stand-off from the panel (room for curled fingers) and length (metres)
GRIP_ALONG = 0.08  #: where a hand grips the lever, from its axis
HANDLE_RANGE = 0.8  #: rad, the lever's travel
HANDLE_STIFFNESS = 0.8  #: N m / rad, the return spring
HANDLE_PRELOAD = 0.3  #: rad: the spring's rest angle lies this far beyond the upper stop
BOLT_THROW = 0.025  #: how far the bolt sticks out of the panel's edge
BOLT_PER_RAD = 0.05  #: bolt retraction per radian of handle turn
STRIKE_GAP = 0.003  #: between the panel's edge and the strike plate
LATCH_SOLREF = (0.004, 1.0)  #: stiff bolt/plate contacts: a hard push must not wedge the bolt in
#: Handle turn at which the bolt clears the strike plate.
UNLATCH_RAD = (BOLT_THROW - STRIKE_GAP) / BOLT_PER_RAD
CLEAR_RAD = 0.05  #: a door open this far is past the plate (a 200 N push on the latched door opens it about 0.015 rad)
OPEN_RAD = np.deg2rad(45.0)
#: The `position` variant: the door's near face and hinge shifted by up to these (x, y).
POSITION_HALF = (0.06, 0.08)
SEEN_JITTER = 0.01
SEEN_RADIUS = 0.03  #: `unseen_position` keeps at least this far from the seen pose
JAMB_W = 0.06
# the scripted operator
PRESS_RAD = 0.65  #: how far it turns the lever (past UNLATCH_RAD)
PRESS_EXTRA_M = 0.04  #: it aims this much below the lever to keep pressing
PUSH_M = 0.06  #: it aims this far past the lever along the door's normal while pushing
GRIP = 0.8  #: hand closure on the lever
PRONATION_RAD = np.pi / 2  #: forearm turn from the handshake posture: palm down
WALK_MPS = 0.25  #: the operator's walking speed while pushing
BEHIND_M = -0.025  #: the grasp point this far before the lever (the fingertips clear the panel)
THIRD_PERSON_POS = (-1.1, -1.3, 1.7)  #: behind the robot, to its right


def _look_at(eye, target) -> np.ndarray:
    """The xyaxes (image right, image up) of a camera at `eye` looking at `target`, upright."""
    back = np.subtract(eye, target) / np.linalg.norm(np.subtract(eye, target))  # camera +z
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    return np.r_[right, np.cross(back, right)]


@dataclass
class DoorState:
    """What the OpenDoor predicate judges."""

    door_angle: float  #: rad, 0 closed, positive open (away from the robot)
    handle_angle: float  #: rad, 0 up, positive pressed down
    hand_contacts: int  #: contacts between the handle and either hand
    fell: bool


def grip_point(model, data) -> np.ndarray:
    """The lever's grip point in the world now (where the operator's hand goes)."""
    lever = model.body("door_handle").id
    rot = data.xmat[lever].reshape(3, 3)
    return data.xpos[lever] + rot @ np.array([-LEVER[0], GRIP_ALONG, 0.0])


class SteppingOperator(ScriptedOperator):
    """The scripted operator, whose legs step (in turn, knee up) while a phase walks: the robot's
    low-level policy tracks a stepping gait, not feet sliding over the floor."""

    def _base_pose(self, t: float):
        walking = (
            not self.done
            and self._phase_index >= 0
            and np.any(self.phases[self._phase_index].walk or (0.0, 0.0))
        )
        p = dict(
            _TPOSE,
            squat=self.torso["squat"],
            yaw=self.torso["yaw"],
            lean=self.torso["lean"],
            step=1.0 if walking else 0.0,
        )
        local, pelvis, frame = pose_from_params(p, t, self.skeleton)
        root = np.asarray(pelvis, dtype=float)
        root[:2] += self.pelvis_xy
        return local, root, frame


class OpenDoor(Task):
    name = "open_door"
    title = "OpenDoor"
    success_text = "the door is open more than 45 degrees (the handle pressed down to unlatch it)"
    variants: ClassVar[dict[str, str]] = {
        "seen": "the door at a fixed spot in front of the robot (1 cm jitter)",
        "position": f"the door shifted up to {POSITION_HALF[0] * 100:g} cm in depth and "
        f"{POSITION_HALF[1] * 100:g} cm sideways",
        "unseen_position": "positions in that range at least 3 cm from the seen spot",
    }
    subgoal_names = ("grasped", "unlatched", "opened")
    time_limit_s = 25.0
    hold_s = 0.0  #: the paper's criterion is the angle reached

    def operator(self, scene, rng: np.random.Generator) -> SteppingOperator:
        """The operator steps while it walks the door open (the base operator's feet only slide)."""
        return SteppingOperator(self.phases(scene), scene, rng)

    # ---- scene -------------------------------------------------------------------------
    def build(self, spec) -> None:
        import mujoco

        t, hw, hh = DOOR_HALF
        w = 2 * hw
        # the shared third-person camera would look at the door's far side: behind the robot instead
        cam = spec.camera(THIRD_PERSON_CAMERA)
        if cam is not None:
            cam.pos = list(THIRD_PERSON_POS)
            cam.alt.xyaxes = list(_look_at(THIRD_PERSON_POS, (0.45, 0.15, 0.8)))
        wood = (0.62, 0.45, 0.30, 1)
        frame_rgba = (0.85, 0.85, 0.82, 1)
        # the frame: its body origin is the hinge line on the floor (moved as one by the variants)
        frame = spec.worldbody.add_body(name="door_frame", pos=[DOOR_X + 2 * t, HINGE_Y, 0.0])
        y_latch = -w
        jamb_h = hh + 0.01
        add_static_box(
            frame,
            "door_jamb_latch",
            (-t, y_latch - 0.02 - JAMB_W / 2, jamb_h),
            (t, JAMB_W / 2, jamb_h),
            rgba=frame_rgba,
        )
        add_static_box(
            frame,
            "door_jamb_hinge",
            (-t, 0.005 + JAMB_W / 2, jamb_h),
            (t, JAMB_W / 2, jamb_h),
            rgba=frame_rgba,
        )
        add_static_box(
            frame,
            "door_header",
            (-t, -hw, 2 * jamb_h + 0.04),
            (t, hw + 0.02 + JAMB_W, 0.04),
            rgba=frame_rgba,
        )
        strike = add_static_box(
            frame,
            "door_strike",
            (0.01, y_latch - STRIKE_GAP - 0.025, HANDLE_Z),
            (0.01, 0.025, 0.04),
            rgba=(0.7, 0.7, 0.72, 1),
        )
        strike.solref = list(LATCH_SOLREF)
        for side, y in (("l", 0.005 + JAMB_W + 0.30), ("r", y_latch - 0.02 - JAMB_W - 0.30)):
            add_static_box(
                frame, f"door_wall_{side}", (-t, y, 1.1), (t, 0.30, 1.1), rgba=(0.9, 0.88, 0.8, 1)
            )
        # the panel on its hinge (the body's origin on the hinge line, the panel toward -x, -y)
        door = spec.worldbody.add_body(name="door", pos=[DOOR_X + 2 * t, HINGE_Y, 0.0])
        door.add_joint(
            name="door_hinge",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 0, 1],
            range=[0.0, OPEN_LIMIT],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=HINGE_DAMPING,
            frictionloss=HINGE_FRICTION,
            armature=0.01,
        )
        door.add_geom(
            name="door_panel",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[-t, -hw, 0.01 + hh],
            size=[t, hw, hh],
            rgba=list(wood),
            mass=DOOR_MASS,
        )
        # the lever handle: axis across the panel (-x: a positive turn presses the lever down)
        handle = door.add_body(name="door_handle", pos=[-2 * t, y_latch + HANDLE_HUB_Y, HANDLE_Z])
        handle.add_joint(
            name="door_handle_hinge",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[-1, 0, 0],
            range=[0.0, HANDLE_RANGE],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            stiffness=HANDLE_STIFFNESS,
            springref=-HANDLE_PRELOAD,
            damping=0.05,
            armature=0.002,
        )
        metal = [0.75, 0.75, 0.78, 1]
        handle.add_geom(
            name="door_handle_rose",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            pos=[-0.005, 0, 0],
            size=[0.025, 0.005, 0],
            quat=[0.7071, 0, 0.7071, 0],
            rgba=metal,
            mass=0.05,
        )
        handle.add_geom(
            name="door_handle_neck",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[-0.01, 0, 0, -LEVER[0], 0, 0],
            size=[0.01, 0, 0],
            rgba=metal,
            mass=0.05,
        )
        handle.add_geom(
            name="door_handle_lever",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[-LEVER[0], 0, 0, -LEVER[0], LEVER[1], 0],
            size=[0.011, 0, 0],
            rgba=metal,
            mass=0.15,
            friction=[1.0, 0.01, 0.002],
        )
        # the bolt in the latch edge, coupled to the handle
        bolt = door.add_body(name="door_bolt", pos=[-t, y_latch, HANDLE_Z])
        bolt.add_joint(
            name="door_bolt_slide",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0, 1, 0],
            range=[0.0, BOLT_PER_RAD * HANDLE_RANGE],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=0.01,
            damping=1.0,
        )
        bolt.add_geom(
            name="door_bolt",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[0, 0.02 - BOLT_THROW, 0],
            size=[0.008, 0.02, 0.01],
            rgba=metal,
            mass=0.05,
            solref=list(LATCH_SOLREF),
        )
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_JOINT,
            name="door_latch_link",
            name1="door_bolt_slide",
            name2="door_handle_hinge",
            data=[0.0, BOLT_PER_RAD, 0, 0, 0] + [0.0] * 7,
            solref=[0.005, 1.0],
        )

    def setup(self, model, data, variant: str, rng: np.random.Generator) -> dict:
        if variant == "position":
            dx, dy = rng.uniform(-1, 1, 2) * POSITION_HALF
        elif variant == "unseen_position":
            while True:
                dx, dy = rng.uniform(-1, 1, 2) * POSITION_HALF
                if np.hypot(dx, dy) >= SEEN_RADIUS:
                    break
        else:
            dx, dy = rng.uniform(-1, 1, 2) * SEEN_JITTER
        hinge = np.array([DOOR_X + 2 * DOOR_HALF[0] + dx, HINGE_Y + dy, 0.0])
        for body in ("door_frame", "door"):
            model.body_pos[model.body(body).id] = hinge
        for joint in ("door_hinge", "door_handle_hinge", "door_bolt_slide"):
            j = model.joint(joint)
            data.qpos[j.qposadr[0]] = 0.0
            data.qvel[j.dofadr[0]] = 0.0
        return {"door_x": round(float(DOOR_X + dx), 4), "hinge_y": round(float(HINGE_Y + dy), 4)}

    # ---- predicate -----------------------------------------------------------------------
    def observe(self, model, data, fell: bool) -> DoorState:
        from humdex.tasks.scene import hand_geoms

        if getattr(self, "_geoms", (None,))[0] is not model:
            handle = np.flatnonzero(model.geom_bodyid == model.body("door_handle").id)
            self._geoms = (model, np.concatenate(list(hand_geoms(model).values())), handle)
        _, hands, handle = self._geoms

        def q(name):
            return float(data.qpos[model.joint(name).qposadr[0]])

        return DoorState(
            q("door_hinge"), q("door_handle_hinge"), contacts_between(data, hands, handle), fell
        )

    def judge(self, s: DoorState, reached: dict[str, bool]) -> Verdict:
        opened = s.door_angle > OPEN_RAD
        unlatched = s.handle_angle >= UNLATCH_RAD or s.door_angle > CLEAR_RAD
        subgoals = {"grasped": s.hand_contacts >= 2, "unlatched": unlatched, "opened": opened}
        return Verdict(opened and not s.fell, subgoals, "fell" if s.fell else None)

    # ---- operator ------------------------------------------------------------------------
    def phases(self, scene) -> list:
        """Right hand palm down over the lever, fingers forward; wrap, press the lever down, push
        the door ajar holding it down, then walk forward keeping the hand on the lever (which now
        swings with the door) until the door is wide open."""
        from humdex.tasks.operator import HandGoal, Phase

        model, data = scene.model, scene.data
        door = model.body("door").id
        # the mounted handshake posture (fingers +x, palm toward +y, thumb up), turned palm-down
        # by PRONATION_RAD about the forearm
        c, s_ = np.cos(PRONATION_RAD), np.sin(PRONATION_RAD)
        handshake = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        palm_down = np.array([[1.0, 0.0, 0.0], [0.0, c, s_], [0.0, -s_, c]]) @ handshake
        start = grip_point(model, data)

        def door_yaw() -> np.ndarray:
            return data.xmat[door].reshape(3, 3)

        def at(offset, grasp, follow=True):
            def goals(op):
                base = (grip_point(model, data) if follow else start) + door_yaw() @ np.array(
                    [BEHIND_M, 0, 0]
                )
                return {
                    "right": HandGoal(
                        base + door_yaw() @ np.asarray(offset), door_yaw() @ palm_down, grasp
                    )
                }

            return goals

        drop = GRIP_ALONG * np.sin(PRESS_RAD)
        pressed = (0.0, -GRIP_ALONG * (1 - np.cos(PRESS_RAD)), -drop - PRESS_EXTRA_M)

        def pushing(op):  # hold the lever down and lean into the door along its normal
            pos = grip_point(model, data) + door_yaw() @ np.array([PUSH_M, 0.0, -PRESS_EXTRA_M])
            return {"right": HandGoal(pos, door_yaw() @ palm_down, GRIP)}

        return [
            Phase("raise", 2.5, at((0.0, 0.0, 0.10), 0.0, follow=False)),
            Phase("approach", 1.6, at((0.0, 0.0, 0.05), 0.0)),
            Phase("pre_grasp", 1.0, at((0.0, 0.0, 0.012), 0.0), tolerance=0.015, max_wait=2.0),
            Phase("grasp", 1.0, at((0.0, 0.0, 0.005), GRIP)),
            Phase("press", 1.2, at(pressed, GRIP, follow=False)),
            Phase("push_ajar", 1.5, pushing),
            Phase("walk", 5.0, pushing, walk=(WALK_MPS, 0.0)),
            Phase("hold", 3.0, pushing, walk=(0.0, 0.0)),  # stands where it walked to
        ]
