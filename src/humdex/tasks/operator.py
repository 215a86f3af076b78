"""A scripted human operator that solves a task in human space, watching the robot.

It is a person in a mocap suit and gloves: a skeleton at the operator's height (the synthetic
operator's body model) and MediaPipe-21 hand keypoints of the project's human hand. It never
writes robot joints. Each phase of a task script names where each *robot* grasp point should go
(a pose in the world, computed from the scene state as the person sees it) and how closed each
hand is; the operator moves its goals along minimum-jerk segments, with small tremor, and steers
its human wrists by what it sees: the error between the goal and the retargeted robot hand's
actual pose is integrated into the human wrist pose (position and orientation), as a person
corrects their arm while watching the robot. The arm itself is solved analytically (two-link,
elbow down and out) for each wrist target, so the IK downstream sees a plausible human arm.

Everything the operator produces goes through the unchanged body IK, hand retargeting, teleop
loop, safety and bus (humdex.tasks.episode).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from humdex.frames import JOINT_INDEX, HandKeypoints, HumanFrame
from humdex.geometry import matrix_to_quat, quat_to_matrix
from humdex.mocap.body_model import Skeleton
from humdex.mocap.synthetic import _TPOSE, hand_points, pose_from_params

SIDES = ("left", "right")
#: Robot grasp point in the Wuji palm frame (+x out of the palm, +y thumb side on the right hand,
#: +z toward the fingers): where the centre of a held object sits, in front of the palm.
GRASP_POINT = {"right": np.array([0.045, -0.020, 0.075]), "left": np.array([0.045, 0.020, 0.075])}
#: The robot wrist in the palm frame: the point the operator maps onto its own wrist (the palm
#: root sits 41.5 mm past the wrist-yaw link along the forearm, +z of the palm frame).
WRIST_IN_PALM = np.array([0.0, 0.0, -0.05])
#: Robot/human arm length ratio the operator assumes, shoulder to wrist (its feedback absorbs
#: the error).
ARM_SCALE = 0.6
POSITION_GAIN = 2.5  #: 1/s, integral feedback on the robot grasp point error
ROTATION_GAIN = 1.5  #: 1/s, on the robot palm orientation error
MAX_CORRECTION_M = 0.35  #: bound of the position correction (human space)
MAX_CORRECTION_RAD = 0.8  #: bound of the orientation correction
#: The robot follows with about this delay: the operator compares what it sees with where it
#: asked the hand to be this long ago (a person does not push harder on a lag).
LAG_S = 0.3
STANCE_GAIN = 1.5  #: 1/s: the operator walks back toward its spot when the robot drifts from it
MAX_WALK_MPS = 0.3
STANCE_DEADBAND_M = 0.02  #: drift the operator tolerates before stepping
MAX_STANCE_OFFSET_M = 0.3  #: the operator never wanders further than this from its own spot
TREMOR_M = 0.0015
MAX_RETRIES = 2  #: amplitude of the physiological tremor (8-11 Hz), metres


def min_jerk(s: float) -> float:
    """Minimum-jerk time scaling of a rest-to-rest segment, s in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


@dataclass
class HandGoal:
    """Where one robot hand should be: grasp point (world), palm orientation (world), closure 0..1."""

    pos: np.ndarray
    rot: np.ndarray
    grasp: float = 0.0


@dataclass
class Phase:
    """One step of a task script. `goals(op)` gives the hand goals (sides it names move, the others
    keep theirs), evaluated every tick so goals that follow an object follow it; `torso` gives
    target torso parameters (squat, yaw, lean, step) reached with the same time scaling."""

    name: str
    duration: float
    goals: Callable[[ScriptedOperator], dict[str, HandGoal]] | None = None
    torso: dict[str, float] = field(default_factory=dict)
    walk: tuple[float, float] | None = None  #: operator walking velocity (x, y) m/s in this phase
    #: watch until aligned: after `duration`, keep going (up to `max_wait` s more) until every
    #: robot grasp point named by `goals` is within `tolerance` metres of its goal
    tolerance: float | None = None
    max_wait: float = 2.0
    #: look and retry: when this phase ends and `redo[0](op)` is true, go back to the phase
    #: named `redo[1]` (at most MAX_RETRIES times per episode), as a person re-grasps
    redo: tuple[Callable[[ScriptedOperator], bool], str] | None = None


def _rot_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation matrix taking unit vector a to unit vector b."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -0.999999:
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


class ScriptedOperator:
    """Plays a task script; `step(t)` returns the operator's HumanFrame and hand keypoints at t.

    `eyes` is what the operator watches: `eyes.grasp_pose(side)` the robot's grasp point and palm
    rotation now (world), `eyes.shoulder(side)` the robot's shoulder position (world).
    """

    def __init__(
        self,
        phases: list[Phase],
        eyes,
        rng: np.random.Generator,
        height_m: float = 1.75,
        settle_s: float = 2.0,
    ) -> None:
        self.skeleton = Skeleton.from_height(height_m)
        self.robot_pose = eyes.grasp_pose
        self.robot_shoulder = eyes.shoulder
        self.robot_pelvis = eyes.pelvis
        self._home: np.ndarray | None = None  #: where the robot stood at lock-on (x, y)
        self.rng = rng
        jitter = rng.uniform(0.85, 1.15, size=len(phases))
        self.phases = [
            Phase(p.name, p.duration * j, p.goals, p.torso, p.walk, p.tolerance, p.max_wait, p.redo)
            for p, j in zip(phases, jitter, strict=True)
        ]
        self.retries = 0
        self.settle_s = settle_s
        off = self.skeleton.offsets
        self._upper = {s: float(np.linalg.norm(off[JOINT_INDEX[f"{s}_elbow"]])) for s in SIDES}
        self._fore = {s: float(np.linalg.norm(off[JOINT_INDEX[f"{s}_wrist"]])) for s in SIDES}
        self._rest_dir = {s: off[JOINT_INDEX[f"{s}_elbow"]] / self._upper[s] for s in SIDES}
        self._fore_dir = {s: off[JOINT_INDEX[f"{s}_wrist"]] / self._fore[s] for s in SIDES}
        self._tremor_phase = rng.uniform(0, 2 * np.pi, size=(2, 3, 2))
        self._tremor_hz = rng.uniform(8.0, 11.0, size=(2, 3, 2))
        self.torso = {"squat": 0.0, "yaw": 0.0, "lean": 0.0}
        self.pelvis_xy = np.zeros(2)
        # per side: human wrist target (world) and orientation, feedback state
        self.wrist: dict[str, np.ndarray] = {}
        self.wrist_rot: dict[str, np.ndarray] = {}
        self.goal: dict[str, HandGoal] = {}
        self.start_goal: dict[str, HandGoal] = {}  #: the goals when the current phase began
        self.neutral_goal: dict[str, HandGoal] = {}  #: the goals at lock-on (the resting pose)
        self._start_torso = dict(self.torso)
        self._pos_offset: dict[str, np.ndarray] = {}
        self._rot_offset: dict[str, np.ndarray] = {}
        self._pos_corr = {s: np.zeros(3) for s in SIDES}
        self._rot_corr = {s: np.eye(3) for s in SIDES}
        self._history: list[tuple[float, dict[str, HandGoal]]] = []
        self._locked = False
        self._phase_index = -1
        self._phase_start = settle_s
        self._last_t: float | None = None
        self.phase_name = "settle"
        for s in SIDES:
            self.wrist[s] = self._neutral_wrist(s)
            self.wrist_rot[s] = None  # follows the forearm until the operator locks on
        self.grasp = dict.fromkeys(SIDES, 0.0)

    # ---- human kinematics ---------------------------------------------------------------
    def rest_frame(self) -> HumanFrame:
        """The operator's calibration T-pose."""
        return pose_from_params(dict(_TPOSE), 0.0, self.skeleton)[2]

    def _base_pose(self, t: float):
        p = dict(_TPOSE, squat=self.torso["squat"], yaw=self.torso["yaw"], lean=self.torso["lean"])
        local, root, frame = pose_from_params(p, t, self.skeleton)
        root = np.asarray(root, dtype=float)
        root[:2] += self.pelvis_xy
        return local, root, frame

    def _neutral_wrist(self, side: str) -> np.ndarray:
        frame = self._base_pose(0.0)[2]
        shoulder = frame.position(f"{side}_shoulder") + np.r_[self.pelvis_xy, 0.0]
        sign = 1.0 if side == "left" else -1.0
        return shoulder + np.array([0.02, 0.06 * sign, -0.50])

    def _arm(
        self,
        side: str,
        shoulder: np.ndarray,
        parent: np.ndarray,
        wrist: np.ndarray,
        wrist_rot: np.ndarray | None,
    ) -> tuple[list, list, list]:
        """Local (shoulder, elbow, wrist) rotations reaching `wrist`: the elbow down and out, or,
        given the hand's orientation, swivelled so the forearm points where the hand does."""
        l1, l2 = self._upper[side], self._fore[side]
        d_vec = wrist - shoulder
        d = float(np.linalg.norm(d_vec))
        d_clamped = min(max(d, abs(l1 - l2) + 1e-3), l1 + l2 - 1e-3)
        u = d_vec / max(d, 1e-9)
        sign = 1.0 if side == "left" else -1.0
        hint = np.array([0.0, 0.5 * sign, -1.0])
        if wrist_rot is not None:
            # swivel the elbow so the forearm lines up with the hand, as a person's does (the
            # wrist then stays near its neutral bend)
            along = wrist_rot @ self._fore_dir[side]
            hint = (wrist - l2 * along - shoulder) + 0.2 * hint
        v = hint - np.dot(hint, u) * u
        v /= max(np.linalg.norm(v), 1e-9)
        a = (l1 * l1 - l2 * l2 + d_clamped * d_clamped) / (2 * d_clamped)
        h = math.sqrt(max(l1 * l1 - a * a, 0.0))
        elbow = shoulder + a * u + h * v
        hand = shoulder + d_clamped * u
        g_sh = _rot_between(parent @ self._rest_dir[side], (elbow - shoulder) / l1) @ parent
        g_el = _rot_between(g_sh @ self._fore_dir[side], (hand - elbow) / l2) @ g_sh
        g_wr = g_el if wrist_rot is None else wrist_rot
        return (
            matrix_to_quat(parent.T @ g_sh).tolist(),
            matrix_to_quat(g_sh.T @ g_el).tolist(),
            matrix_to_quat(g_el.T @ g_wr).tolist(),
        )

    def frame(self, t: float) -> HumanFrame:
        local, root, frame = self._base_pose(t)
        j = JOINT_INDEX
        for side in SIDES:
            chest = quat_to_matrix(frame.quaternions[j["chest"]])
            shoulder = frame.positions[j[f"{side}_shoulder"]] + np.r_[self.pelvis_xy, 0.0]
            ls, le, lw = self._arm(
                side,
                shoulder,
                chest,
                self.wrist[side] + self._tremor(side, t),
                self.wrist_rot[side],
            )
            local[j[f"{side}_shoulder"]], local[j[f"{side}_elbow"]], local[j[f"{side}_wrist"]] = (
                ls,
                le,
                lw,
            )
        return self.skeleton.fk(local, root, t)

    def hands(self, t: float) -> dict[str, HandKeypoints]:
        return {
            s: HandKeypoints(t, s, "mediapipe21", hand_points(self.grasp[s], 0.0, 0.0, s))
            for s in SIDES
        }

    def _tremor(self, side: str, t: float) -> np.ndarray:
        k = SIDES.index(side)
        waves = np.sin(2 * np.pi * self._tremor_hz[k] * t + self._tremor_phase[k])
        return TREMOR_M * waves.mean(axis=1)

    # ---- the script -----------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self._phase_index >= len(self.phases)

    def _lock_on(self) -> None:
        """After settling: learn how the human wrist maps to the robot grasp point and palm."""
        for s in SIDES:
            pos, rot = self.robot_pose(s)
            human_rot = self.wrist_rot[s]
            if human_rot is None:  # the hand still follows the forearm
                _, _, frame = self._base_pose(0.0)
                shoulder = frame.position(f"{s}_shoulder") + np.r_[self.pelvis_xy, 0.0]
                human_rot = self._forearm_rot(s, shoulder, frame)
            self._rot_offset[s] = human_rot.T @ rot  # robot palm = human wrist @ offset
            self._pos_offset[s] = self.wrist[s] - self._human_from_robot(
                s, self._wrist_point(s, pos, rot)
            )
            self.goal[s] = HandGoal(pos.copy(), rot.copy(), 0.0)
            self.wrist_rot[s] = human_rot
        self.neutral_goal = {
            s: HandGoal(g.pos.copy(), g.rot.copy(), 0.0) for s, g in self.goal.items()
        }
        self._home = self.robot_pelvis()[:2].copy()
        self._locked = True

    def _forearm_rot(self, side: str, shoulder: np.ndarray, frame: HumanFrame) -> np.ndarray:
        chest = quat_to_matrix(frame.quaternions[JOINT_INDEX["chest"]])
        ls, le, _ = self._arm(side, shoulder, chest, self.wrist[side], None)
        return chest @ quat_to_matrix(ls) @ quat_to_matrix(le)

    @staticmethod
    def _wrist_point(side: str, grasp_pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """The robot wrist for a grasp point and palm rotation."""
        return grasp_pos + rot @ (WRIST_IN_PALM - GRASP_POINT[side])

    def _human_shoulder(self, side: str) -> np.ndarray:
        _, _, frame = self._base_pose(0.0)
        return frame.position(f"{side}_shoulder") + np.r_[self.pelvis_xy, 0.0]

    def _human_from_robot(self, side: str, p: np.ndarray) -> np.ndarray:
        """Feed-forward guess of the human wrist for a robot grasp point (shoulder-relative, scaled)."""
        return self._human_shoulder(side) + (p - self.robot_shoulder(side)) / ARM_SCALE

    def _phase_over(self, t: float) -> bool:
        if self._phase_index < 0:
            return True
        phase = self.phases[self._phase_index]
        elapsed = t - self._phase_start
        if elapsed < phase.duration:
            return False
        if phase.tolerance is None or elapsed >= phase.duration + phase.max_wait:
            return True
        sides = phase.goals(self) if phase.goals else {}
        return all(
            np.linalg.norm(self.robot_pose(s)[0] - g.pos) <= phase.tolerance
            for s, g in sides.items()
        )

    def _advance_phase(self, t: float) -> None:
        while not self.done and self._phase_over(t):
            if self._phase_index >= 0:
                self._phase_start = t
            redo = self.phases[self._phase_index].redo if self._phase_index >= 0 else None
            if redo is not None and self.retries < MAX_RETRIES and redo[0](self):
                self.retries += 1
                self._phase_index = [p.name for p in self.phases].index(redo[1]) - 1
            self._phase_index += 1
            self.start_goal = {
                s: HandGoal(g.pos.copy(), g.rot.copy(), g.grasp) for s, g in self.goal.items()
            }
            self._start_torso = dict(self.torso)
            self.phase_name = "done" if self.done else self.phases[self._phase_index].name

    def step(self, t: float) -> tuple[HumanFrame, dict[str, HandKeypoints]]:
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        if t >= self.settle_s and not self._locked:
            self._lock_on()
        if self._locked:
            self._advance_phase(t)
            if not self.done:
                phase = self.phases[self._phase_index]
                s = min_jerk((t - self._phase_start) / phase.duration)
                for key, target in phase.torso.items():
                    self.torso[key] = self._start_torso[key] + s * (target - self._start_torso[key])
                if phase.walk is not None:
                    self.pelvis_xy = self.pelvis_xy + dt * np.asarray(phase.walk)
                    self._home = self._home + dt * np.asarray(phase.walk)
                else:  # keep the robot on its spot, as a person stepping after a drifting robot
                    self._keep_stance(dt)
                targets = phase.goals(self) if phase.goals else {}
                for side, target in targets.items():
                    start = self.start_goal[side]
                    rel = Rotation.from_matrix(target.rot @ start.rot.T).as_rotvec()
                    self.goal[side] = HandGoal(
                        start.pos + s * (target.pos - start.pos),
                        Rotation.from_rotvec(s * rel).as_matrix() @ start.rot,
                        start.grasp + s * (target.grasp - start.grasp),
                    )
            self._steer(t, dt)
        return self.frame(t), self.hands(t)

    def _lagged_goal(self, t: float) -> dict[str, HandGoal]:
        self._history.append(
            (t, {s: HandGoal(g.pos.copy(), g.rot.copy(), g.grasp) for s, g in self.goal.items()})
        )
        while len(self._history) > 1 and self._history[1][0] <= t - LAG_S:
            self._history.pop(0)
        return self._history[0][1]

    def _keep_stance(self, dt: float) -> None:
        """Step toward the spot when the robot drifted from it (deadband, bounded speed and reach)."""
        err = self._home - self.robot_pelvis()[:2]
        n = float(np.linalg.norm(err))
        if n <= STANCE_DEADBAND_M:
            return
        vel = err * (STANCE_GAIN * (n - STANCE_DEADBAND_M) / n)
        speed = float(np.linalg.norm(vel))
        if speed > MAX_WALK_MPS:
            vel *= MAX_WALK_MPS / speed
        xy = self.pelvis_xy + dt * vel
        off = float(np.linalg.norm(xy))
        self.pelvis_xy = xy if off <= MAX_STANCE_OFFSET_M else xy * (MAX_STANCE_OFFSET_M / off)

    def _steer(self, t: float, dt: float) -> None:
        """Close the loop: integrate the robot's grasp point and palm errors (against the goal of
        LAG_S ago) into the human wrist."""
        lagged = self._lagged_goal(t)
        for s in SIDES:
            goal = self.goal[s]
            pos, rot = self.robot_pose(s)
            want = self._wrist_point(s, lagged[s].pos, lagged[s].rot)
            corr = (
                self._pos_corr[s]
                + POSITION_GAIN * dt * (want - self._wrist_point(s, pos, rot)) / ARM_SCALE
            )
            n = np.linalg.norm(corr)
            self._pos_corr[s] = corr if n <= MAX_CORRECTION_M else corr * (MAX_CORRECTION_M / n)
            err = Rotation.from_matrix(lagged[s].rot @ rot.T).as_rotvec()
            vec = Rotation.from_rotvec(ROTATION_GAIN * dt * err) * Rotation.from_matrix(
                self._rot_corr[s]
            )
            rv = vec.as_rotvec()
            n = np.linalg.norm(rv)
            self._rot_corr[s] = Rotation.from_rotvec(
                rv if n <= MAX_CORRECTION_RAD else rv * (MAX_CORRECTION_RAD / n)
            ).as_matrix()
            self.wrist[s] = (
                self._human_from_robot(s, self._wrist_point(s, goal.pos, goal.rot))
                + self._pos_offset[s]
                + self._pos_corr[s]
            )
            self.wrist_rot[s] = self._rot_corr[s] @ goal.rot @ self._rot_offset[s].T
            self.grasp[s] = float(np.clip(goal.grasp, 0.0, 1.0))
