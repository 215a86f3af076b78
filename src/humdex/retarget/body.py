"""Pelvis-centric whole-body IK: a canonical human (HumanFrame) to G1 joint positions (qpos 36).

The formulation is mink's (a weighted sum of task errors, linearised, one QP per step with joint
position and velocity limits, solved by daqp), with the pelvis as the reference frame:

- the robot root is placed from the human pelvis (orientation through the calibrated offset,
  position scaled to the robot), so every task error is relative to the pelvis;
- limb-direction tasks: the 9 segments of the quality metric (upper arms, forearms, thighs,
  shins, pelvis to mid-shoulder) point where the human's do (the upper arms and thighs from the
  shoulder- and hip-roll links, about which they swing out);
- orientation tasks on every mapped link (`R_human_i(t) @ offset_i`, offsets from calibration);
- end-effector position tasks (hands, feet) relative to the pelvis, the human scaled per limb;
- a posture regulariser towards the standing pose and Levenberg-Marquardt damping;
- joint-position and velocity limits as bounds of the QP (from mink's limit objects, built once);
- root height from ground contact: the human foot nearer the floor (its lower of ankle and toe,
  above the floor level estimated from the clip) sets the height of that robot foot's lowest
  contact sphere, scaled, and no robot foot goes below the floor: feet neither float nor sink,
  and a jump stays a jump; the floor follows a capture whose root drifts over it, from its
  standing foot (humdex.retarget.floor, causal: the same offline and streamed).

Where this bypasses mink, and why: mink's `solve_ik` walks one Python task object per link, each
taking its Jacobian through `mj_jacBody`, then assembles and converts the QP in Python every step
(about 1 ms a frame with these tasks here, 5-8x the path below; bench/body_retarget.py measures
both in one run). Here the same tasks are stacked into one Jacobian computed from a single
`mj_kinematics` (joint axes and anchors: column j of a point's Jacobian is axis_j x (p - anchor_j)
for each ancestor joint, and the segment/end-effector point combinations are folded in before the
cross products), and daqp is called directly on the assembled QP with the limits as simple bounds
(taken once from mink's ConfigurationLimit / VelocityLimit objects), one step per frame
warm-started from the previous frame's solution. bench/mink_baseline.py runs the same targets
through plain mink (`solve_ik(..., limits=[...])`), the reference and the speed baseline.

Limb links (upper arms, forearms, thighs, shins) get orientation weight 0 by default: a straight
limb at calibration leaves its twist to the posture term, so its calibrated orientation can be
off by a twist about the bone and would pull the limb away from the human's direction (on the
shared clips even a weight of 0.02 doubles the limb-direction error). Their directions are the
limb-direction tasks' job; hands, feet and the torso keep orientation tasks.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import daqp
import numpy as np

from humdex.errors import HumdexError
from humdex.frames import JOINT_INDEX, HumanFrame, HumanMotion
from humdex.geometry import matrix_to_quat, quat_to_matrix, rotation_error, yaw_matrix
from humdex.retarget import calibration as cal
from humdex.retarget.body_config import BodyRetargetConfig, load_body_config
from humdex.retarget.floor import FloorTracker
from humdex.retarget.g1_kinematics import N_JOINTS, G1Kinematics
from humdex.retarget.metrics import KEYPOINT_INDEX, KEYPOINTS, SEGMENTS, segment_matrix, sole_geoms

#: TWIST2's q_default (its default_dof_pos): the standing pose the IK starts from and regularises towards.
Q_STAND = np.array(
    [-0.2, 0, 0, 0.4, -0.2, 0] * 2
    + [0, 0, 0]
    + [0, 0.4, 0, 1.2, 0, 0, 0]
    + [0, -0.4, 0, 1.2, 0, 0, 0],
    dtype=float,
)
PELVIS_STAND_Z = 0.793

#: where an end effector's position target is anchored (a keypoint fixed relative to the pelvis
#: or the torso), and which limb scale applies to the human vector from the anchor
_EE_ANCHOR = {
    "left_wrist": ("left_shoulder", "arm"),
    "right_wrist": ("right_shoulder", "arm"),
    "left_elbow": ("left_shoulder", "arm"),
    "right_elbow": ("right_shoulder", "arm"),
    "left_ankle": ("left_hip", "leg"),
    "right_ankle": ("right_hip", "leg"),
    "left_knee": ("left_hip", "leg"),
    "right_knee": ("right_hip", "leg"),
}


class RetargetError(HumdexError):
    """The retargeter was used wrongly (not calibrated, bad input shape)."""


@dataclass
class FrameTargets:
    """Per-frame IK targets, stacked over T frames (T may be 1 for streaming)."""

    root_quat: np.ndarray  # (T, 4) wxyz
    root_xy: np.ndarray  # (T, 2)
    root_pos: np.ndarray  # (T, 3) root during the solve: xy, and the standing height (tasks are
    # relative to the pelvis, so the final height is set afterwards by ground contact)
    root_z: np.ndarray  # (T,) scaled pelvis height (used when ground contact is off)
    segment_dirs: np.ndarray  # (T, 9, 3) unit vectors in the world, heading-corrected
    ee_vectors: np.ndarray  # (T, E, 3) scaled human vector anchor -> end effector, times its weight
    link_mats: np.ndarray  # (T, L, 3, 3) target orientations of the orientation links
    link_valid: np.ndarray  # (L,) bool: human joint present and calibrated (L: weighted links)
    foot_z: np.ndarray  # (T, 2) desired height of the robot's lowest sole point (left, right)
    foot_support: np.ndarray  # (T,) int: the foot nearer the floor in the human (0 left, 1 right)
    valid: np.ndarray  # (T,) bool: finite input


#: maps an axis a (row) to the 9 entries of its skew matrix: skew(a).ravel() = a @ _SKEW_BASIS
_SKEW_BASIS = np.array(
    [
        [0, 0, 0, 0, 0, -1, 0, 1, 0],
        [0, 0, 1, 0, 0, 0, -1, 0, 0],
        [0, -1, 0, 1, 0, 0, 0, 0, 0],
    ],
    dtype=float,
)
#: flat indices of R[2,1], R[0,2], R[1,0] and R[1,2], R[2,0], R[0,1]: vee(R - R^T) = R[A] - R[B]
_VEE_A = np.array([7, 2, 3])
_VEE_B = np.array([5, 6, 1])


def _non_finite(targets: FrameTargets, t: int) -> str:
    """': non-finite <fields>' naming the targets of frame t that hold a NaN/inf, or ''."""
    bad = [
        name
        for name in ("root_quat", "root_pos", "segment_dirs", "ee_vectors", "link_mats", "foot_z")
        if not np.isfinite(getattr(targets, name)[t]).all()
    ]
    return (
        f": non-finite {', '.join(bad)} (check the calibration pose and the skeleton's joints)"
        if bad
        else ""
    )


class BodyRetargeter:
    """Whole-body retargeting of a canonical human onto the G1.

    >>> rt = BodyRetargeter(load_body_config())
    >>> rt.calibrate(motion.rest)          # or any frame in a T-pose
    >>> qpos = rt.retarget_motion(motion)  # (T, 36)

    For streaming, call `retarget(frame)` once per frame (timestamps drive the velocity limits).
    The same input always gives the same output (no randomness; `reset()` restores the start).
    """

    def __init__(self, config: BodyRetargetConfig | None = None):
        import mink

        from humdex.assets import load_g1

        self.config = config or load_body_config()
        cfg = self.config
        self.model = copy.deepcopy(load_g1())
        for name in KEYPOINTS:
            if name not in cfg.keypoints:
                raise RetargetError(f"config keypoints lacks {name!r}")
        unknown = [
            j
            for j in list(cfg.orientation_links.values()) + list(cfg.end_effectors.values())
            if j not in JOINT_INDEX
        ]
        if unknown:
            raise RetargetError(f"config names unknown canonical joints: {', '.join(unknown)}")
        self.link_bodies = list(cfg.orientation_links)
        self.ee_bodies = list(cfg.end_effectors)
        self.ee_joints = [cfg.end_effectors[b] for b in self.ee_bodies]
        for j in self.ee_joints:
            if j not in _EE_ANCHOR:
                raise RetargetError(f"end effector {j!r}: only wrists, elbows, ankles, knees")
        self.ee_anchor = np.array(
            [KEYPOINT_INDEX[_EE_ANCHOR[j][0]] for j in self.ee_joints], dtype=int
        )
        point_bodies = [cfg.keypoints[k] for k in KEYPOINTS] + self.ee_bodies + ["torso_link"]
        try:
            self.kin = G1Kinematics(self.model, point_bodies, self.link_bodies)
        except KeyError as exc:
            raise RetargetError(f"config names a body the G1 does not have: {exc}") from exc
        n_kp = len(KEYPOINTS)
        self._kp = slice(0, n_kp)
        self._torso_point = n_kp + len(self.ee_bodies)
        self._shoulder_points = (KEYPOINT_INDEX["left_shoulder"], KEYPOINT_INDEX["right_shoulder"])
        self._limb_points = np.array(
            [KEYPOINT_INDEX[k] for k in ("left_elbow", "left_wrist", "right_elbow", "right_wrist")]
        )
        self._capsule_points = np.array([self._torso_point, *self._shoulder_points])
        self._seg_c = segment_matrix()

        # Limits, built once: mink's limit objects give the bounds; the QP uses them as boxes.
        self.configuration_limit = mink.ConfigurationLimit(self.model)
        self.velocity_limit = mink.VelocityLimit(
            self.model,
            {self.model.joint(i).name: cfg.max_joint_velocity for i in self.kin.joint_ids},
        )
        self.lower = np.asarray(self.configuration_limit.lower, dtype=float)[7:].copy()
        self.upper = np.asarray(self.configuration_limit.upper, dtype=float)[7:].copy()
        self.max_velocity = np.full(N_JOINTS, cfg.max_joint_velocity)

        w_link = np.array([cfg.orientation_weights.get(b, 1.0) for b in self.link_bodies])
        self._w_seg = np.sqrt(cfg.segment_weight)
        self._w_ee = np.sqrt(cfg.end_effector_weight)
        self._w_link = np.sqrt(w_link)
        # links with a zero weight still get calibrated offsets but cost no rows in the QP
        self._active = np.flatnonzero(self._w_link > 0)
        self.active_links = [self.link_bodies[i] for i in self._active]
        self._w_active = self._w_link[self._active]
        self._active_frame_ids = self.kin.frame_ids[self._active]
        self._active_mask = self.kin.frame_mask[self._active]
        self._kp_rows = np.array([JOINT_INDEX[k] for k in KEYPOINTS])
        self._rot_rows = np.array(
            [JOINT_INDEX["pelvis"]]
            + [JOINT_INDEX[cfg.orientation_links[b]] for b in self.active_links]
        )
        self._ee_rows = np.array([JOINT_INDEX[j] for j in self.ee_joints], dtype=int)
        self._ankle_kp = np.array([KEYPOINT_INDEX["left_ankle"], KEYPOINT_INDEX["right_ankle"]])
        self._toe_rows = np.array([JOINT_INDEX["left_toe"], JOINT_INDEX["right_toe"]])
        self._has_toes = False
        import mujoco

        self._mj = mujoco
        self._linear_operator()
        self._robot_geometry()
        self.floor = FloorTracker(cfg.floor_tracking)
        self.calibration: cal.Calibration | None = None
        #: where the calibration pose came from when retarget_motion chose it ("rest pose", "frame N")
        self.calibration_source: str | None = None
        self.reset()

    def _linear_operator(self) -> None:
        """Segment and end-effector rows as one weighted linear map of the task points.

        Row r's vector is sum_p M[r, p] x_p, so its Jacobian column j is
        a_j x (sum_p M[r, p] mask[p, j] x_p) - (sum_p M[r, p] mask[p, j]) (a_j x anchor_j):
        the point combination is folded in before the cross products (one matrix product per step).
        """
        n_kp, n_ee = len(KEYPOINTS), len(self.ee_bodies)
        n_points = len(self.kin.point_ids)
        m = np.zeros((len(SEGMENTS) + n_ee, n_points))
        m[: len(SEGMENTS), :n_kp] = self._seg_c
        for e, anchor in enumerate(self.ee_anchor):
            m[len(SEGMENTS) + e, n_kp + e] += 1.0
            m[len(SEGMENTS) + e, anchor] -= 1.0
        weights = np.r_[np.full(len(SEGMENTS), self._w_seg), np.full(n_ee, self._w_ee)]
        self._m_lin = m * weights[:, None]
        self._m_mask = self._m_lin[:, :, None] * self.kin.point_mask[None]
        # per row count n (all rows, or the segments alone): (P, 29 * n) and the (29, 1, n) sums
        self._m_flat = {}
        for rows in {len(weights), len(SEGMENTS)}:
            m_jpr = self._m_mask[:rows].transpose(2, 1, 0)  # (29, P, n)
            flat = np.ascontiguousarray(m_jpr.transpose(1, 0, 2).reshape(n_points, N_JOINTS * rows))
            self._m_flat[rows] = (flat, m_jpr.sum(axis=1)[:, None, :].copy())
        if not np.array_equal(self.kin.joint_ids, np.arange(1, N_JOINTS + 1)):
            raise RetargetError("expected the G1's 29 hinges right after its free joint")
        self._n_lin = len(weights) if self._w_ee > 0 else len(SEGMENTS)
        self._targets = np.zeros((len(weights), 3))
        self._link_cache: tuple = (None, None, None, None)
        self._regulariser = (self.config.posture_weight + self.config.damping) * np.eye(N_JOINTS)

    # ----------------------------------------------------------------- robot facts
    def _robot_geometry(self) -> None:
        """Hip keypoints in the pelvis frame, ankle height above the sole, the sole spheres."""
        import mujoco

        kin = self.kin
        kin.forward(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(N_JOINTS))
        pts = kin.points()
        self._hip_local = pts[[KEYPOINT_INDEX["left_hip"], KEYPOINT_INDEX["right_hip"]]].copy()
        ankle_body = self.model.body(self.config.keypoints["left_ankle"]).id
        foot = self.model.body("left_ankle_roll_link").id
        soles = [
            g
            for g in range(self.model.ngeom)
            if self.model.geom_bodyid[g] == foot
            and self.model.geom_contype[g]
            and self.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        ]
        d = kin.data
        mats = kin.frames()
        self._zero_mats = {b: mats[i].copy() for i, b in enumerate(self.link_bodies)}
        sole_z = (
            min(d.geom_xpos[g][2] - self.model.geom_size[g][0] for g in soles)
            if soles
            else d.xpos[foot][2]
        )
        self.ankle_height = float(d.xpos[ankle_body][2] - sole_z)
        try:
            self._sole_ids = sole_geoms(self.model)  # (2, spheres per foot)
        except ValueError as exc:
            raise RetargetError(str(exc)) from None
        self._sole_radii = self.model.geom_size[self._sole_ids, 0]

    def reset(self) -> None:
        """Forget the motion so far: the next frame starts from the standing pose."""
        self.q = Q_STAND.copy()
        self._last_time: float | None = None
        self._last_qpos: np.ndarray | None = None
        self.floor.reset()

    # ----------------------------------------------------------------- calibration
    def calibrate(
        self, rest: HumanFrame, floor_z: float | None = None, floor_toe_z: float | None = None
    ) -> cal.Calibration:
        """Compute the rotation offsets and scales from a calibration pose (see calibration.py).

        `floor_z` / `floor_toe_z` are the human ankle / toe heights (world z) with the foot flat
        on the floor; None estimates them from the motion (retarget_motion) or from the first
        streamed frame (the operator standing). Toes count only when the skeleton has them.
        """
        toes = bool(
            rest.present[JOINT_INDEX["left_toe"]] and rest.present[JOINT_INDEX["right_toe"]]
        )
        cal.check_calibration_pose(rest)
        cfg = self.config
        positions = np.asarray(rest.positions, dtype=float)
        h_kp = positions[[JOINT_INDEX[k] for k in KEYPOINTS]]
        yaw = float(cal.human_heading(positions))
        head = yaw_matrix(np.array(yaw))
        root_quat = matrix_to_quat(head)
        root_pos = np.array([0.0, 0.0, PELVIS_STAND_Z])
        seg = self._seg_c @ h_kp
        dirs = seg / np.linalg.norm(seg, axis=1, keepdims=True)

        # bone-directions-only IK, from the neutral pose, the posture term resolving the twists
        self.robot_segment_lengths = self._segment_lengths_at(Q_STAND)
        q = np.zeros(N_JOINTS)
        for _ in range(max(cfg.warm_start_iterations, 60)):
            q = self._step(
                root_pos,
                root_quat,
                q,
                dirs,
                None,
                None,
                None,
                self.lower,
                self.upper,
                posture_target=np.zeros(N_JOINTS),
                posture_weight=1e-3,
            )
        self.kin.forward(root_pos, root_quat, q)
        mats = self.kin.frames()
        human_quats = {
            b: rest.quaternions[JOINT_INDEX[j]]
            for b, j in cfg.orientation_links.items()
            if rest.present[JOINT_INDEX[j]] and np.isfinite(rest.quaternions[JOINT_INDEX[j]]).all()
        }
        robot_mats = {b: mats[i] for i, b in enumerate(self.link_bodies)}
        # feet: a straight rest leg leaves the foot's roll and yaw to the posture term, so take the
        # standing prior instead: at calibration the feet are flat and point along ankle -> toe
        for body in cfg.flat_at_calibration:
            if body in robot_mats:
                side = "left" if body.startswith("left") else "right"
                robot_mats[body] = (
                    yaw_matrix(np.array(cal.foot_yaw(rest, side, yaw))) @ self._zero_mats[body]
                )
        offsets = cal.compute_offsets(human_quats, robot_mats)
        pelvis_offset = quat_to_matrix(rest.quaternions[JOINT_INDEX["pelvis"]]).T @ head
        human_lengths = cal.human_segment_lengths(h_kp)
        self.robot_segment_lengths = self._segment_lengths_at(q)
        scale = cal.limb_scales(
            self.robot_segment_lengths,
            human_lengths,
            cfg.limb_scale.model_dump(),
            cfg.height,
            cfg.robot_height,
        )
        self.set_calibration(
            cal.Calibration(
                offsets,
                pelvis_offset,
                self.robot_segment_lengths.copy(),
                human_lengths,
                scale,
                q,
                floor_z,
                floor_toe_z,
                toes,
            )
        )
        return self.calibration

    def set_calibration(self, calibration: cal.Calibration) -> None:
        """Use a calibration computed earlier (e.g. by another retargeter of the same config)."""
        self.calibration = calibration
        self.robot_segment_lengths = calibration.robot_segment_lengths
        self._has_toes = calibration.toes
        self._cache_calibration()
        self.reset()

    def _segment_lengths_at(self, q: np.ndarray) -> np.ndarray:
        self.kin.forward(np.zeros(3), np.array([1.0, 0, 0, 0]), q)
        return np.linalg.norm(self._seg_c @ self.kin.points()[self._kp], axis=1)

    # ----------------------------------------------------------------- targets
    def prepare(
        self,
        positions: np.ndarray,
        quaternions: np.ndarray,
        present: np.ndarray,
        timestamps: np.ndarray | None = None,
    ) -> FrameTargets:
        """IK targets of T frames at once (vectorised): positions (T, J, 3), quaternions (T, J, 4).

        With `timestamps` (T,) the floor follows a drifting capture (humdex.retarget.floor),
        continuing from the frames prepared before since the last reset; without, it stays at
        its calibrated height."""
        c = self._require_calibration()
        positions = np.asarray(positions, dtype=float)
        quaternions = np.asarray(quaternions, dtype=float)
        valid = np.isfinite(positions[:, present]).all(axis=(1, 2)) & np.isfinite(
            quaternions[:, present]
        ).all(axis=(1, 2))
        if valid.all():
            pos, quat = positions, quaternions
        else:  # placeholders keep the arithmetic finite; those frames hold the previous pose
            pos = np.where(valid[:, None, None], positions, 0.0)
            quat = np.where(valid[:, None, None], quaternions, np.array([1.0, 0, 0, 0]))
        if c.floor_z is None or (c.floor_toe_z is None and self._has_toes):
            c.floor_z, c.floor_toe_z = estimate_floor(
                pos[valid] if valid.any() else pos, c.floor_z, self._has_toes
            )
        h_kp = pos[:, self._kp_rows]
        rot = quat[:, self._rot_rows]  # pelvis, then the links (fancy indexing: a copy)
        # a link whose joint the skeleton lacks (a torso with no chest) has a NaN quaternion and
        # weight 0; 0 * NaN is NaN, so give it the identity rather than poison the whole QP
        rot[:, self._rot_absent] = (1.0, 0.0, 0.0, 0.0)
        mats = quat_to_matrix(rot)
        r_pelvis = mats[:, 0] @ c.pelvis_offset
        if len(r_pelvis) == 1:  # streaming: MuJoCo's converter beats scipy's setup cost
            root_quat = np.empty((1, 4))
            self._mj.mju_mat2Quat(root_quat[0], r_pelvis[0].ravel())
            if root_quat[0, 0] < 0:  # same sign convention as matrix_to_quat (w >= 0)
                root_quat *= -1.0
        else:
            root_quat = matrix_to_quat(r_pelvis)
        # world-frame directions: the root already turns with the human pelvis (calibrated), and
        # on a skeleton the hips are fixed in the pelvis, so its hip line turns alike (within
        # 1 deg on the shared captures). No re-heading by the hip line: the G1's thighs start at
        # the hip-roll links, which swing 3 cm fore and aft with hip pitch, so a human made of
        # G1 keypoints would have its heading turned by every stride.
        seg = self._seg_c @ h_kp
        dirs = seg / np.maximum(np.sqrt(np.einsum("tsd,tsd->ts", seg, seg))[..., None], 1e-12)
        ee = (pos[:, self._ee_rows] - h_kp[:, self.ee_anchor]) * self._ee_gain[:, None]
        link_mats = mats[:, 1:] @ self._link_offsets
        s_leg = c.scale["leg"]
        ankles = h_kp[:, self._ankle_kp, 2]
        clearance = ankles - c.floor_z  # (T, 2): how far each human foot is off the floor
        if self._has_toes:
            clearance = np.minimum(clearance, pos[:, self._toe_rows, 2] - c.floor_toe_z)
        if timestamps is not None and self.config.floor_tracking.enabled:
            lower = clearance.min(axis=1)
            if len(lower) == 1:  # streaming: one frame, no array round trip
                offset = self.floor.update(
                    float(timestamps[0]), float(lower[0]) if valid[0] else np.nan
                )
            else:
                offset = self.floor.track(
                    np.asarray(timestamps, dtype=float), np.where(valid, lower, np.nan)
                )[:, None]
            clearance = clearance - offset
        return FrameTargets(
            root_quat=root_quat,
            root_xy=s_leg * h_kp[:, 0, :2],
            root_pos=np.concatenate(
                [s_leg * h_kp[:, 0, :2], np.full((len(h_kp), 1), PELVIS_STAND_Z)], axis=1
            ),
            root_z=self.ankle_height + s_leg * (h_kp[:, 0, 2] - c.floor_z),
            segment_dirs=dirs,
            ee_vectors=ee,
            link_mats=link_mats,
            link_valid=self._link_valid,
            foot_z=s_leg * clearance,
            foot_support=np.argmin(clearance, axis=1),
            valid=valid,
        )

    def _cache_calibration(self) -> None:
        """Arrays `prepare` reuses every frame, fixed once the calibration is known."""
        c = self.calibration
        self._link_valid = np.array([b in c.link_offsets for b in self.active_links], dtype=bool)
        self._rot_absent = np.r_[False, ~self._link_valid]
        self._link_offsets = np.stack(
            [c.link_offsets.get(b, np.eye(3)) for b in self.active_links] or [np.eye(3)]
        )[: len(self.active_links)]
        self._ee_gain = np.array([c.scale[_EE_ANCHOR[j][1]] for j in self.ee_joints]) * self._w_ee

    def _require_calibration(self) -> cal.Calibration:
        if self.calibration is None:
            raise RetargetError("retargeter is not calibrated: call calibrate(rest_frame) first")
        return self.calibration

    # ----------------------------------------------------------------- the solver
    def _step(
        self,
        root_pos,
        root_quat,
        q,
        dirs,
        ee_vectors,
        link_mats,
        link_valid,
        qlo,
        qhi,
        posture_target=Q_STAND,
        posture_weight=None,
        exact_rotation=False,
    ):
        """One Gauss-Newton step (one QP) of all tasks; returns the new joint positions.

        `ee_vectors` must already carry the end-effector weight (see `prepare`); None leaves the
        end effectors (and `link_mats` None the orientations) out, as calibration does.
        """
        kin = self.kin
        kin.forward(root_pos, root_quat, q)
        d = kin.data
        pts = d.xpos[kin.point_ids]
        n = self._n_lin if ee_vectors is not None else len(SEGMENTS)
        # linear rows (segments, end effectors), weighted: for joint j, row r's column is
        # a_j x sum_p M'[j, p, r] (x_p - anchor_j), one batched product over the 29 joints
        skews = (d.xaxis[1:] @ _SKEW_BASIS).reshape(N_JOINTS, 3, 3)
        m_flat, m_sum = self._m_flat[n]
        folded = (pts.T @ m_flat).reshape(3, N_JOINTS, n).transpose(1, 0, 2) - d.xanchor[
            1:, :, None
        ] * m_sum
        jac_lin = (skews @ folded).transpose(2, 1, 0)  # (R, 3, 29)
        vectors = self._m_lin[:n] @ pts
        targets = self._targets[:n]
        seg = vectors[: len(SEGMENTS)]
        lengths = np.sqrt((seg * seg).sum(axis=1))
        # direction only: a segment keeps its current length (the G1's shoulder and hip axes do
        # not meet in one point, so its segment lengths vary slightly with the pose)
        targets[: len(SEGMENTS)] = dirs * lengths[:, None]
        if n > len(SEGMENTS):
            targets[len(SEGMENTS) :] = ee_vectors
        parts_j = [jac_lin.reshape(-1, N_JOINTS)]
        parts_e = [(targets - vectors).ravel()]
        if link_mats is not None and len(self._active):
            if self._link_cache[0] is not link_valid:  # once per clip (the same array every frame)
                w = self._w_active * link_valid
                self._link_cache = (
                    link_valid,
                    (w[:, None] * self._active_mask)[:, None, :],
                    w[:, None],
                    0.5 * w[:, None],
                )
            _, w_mask, w_col, half_w_col = self._link_cache
            current = d.xmat[self._active_frame_ids].reshape(-1, 3, 3)
            if exact_rotation:
                err = rotation_error(link_mats, current)
                parts_e.append((err * w_col).ravel())
            else:  # sin(angle) * axis: same fixed point, fewer operations per frame
                rel = (link_mats @ current.transpose(0, 2, 1)).reshape(-1, 9)
                parts_e.append(((rel[:, _VEE_A] - rel[:, _VEE_B]) * half_w_col).ravel())
            parts_j.append((d.xaxis[1:].T[None] * w_mask).reshape(-1, N_JOINTS))
        jac = np.concatenate(parts_j)
        err = np.concatenate(parts_e)
        wp = self.config.posture_weight if posture_weight is None else posture_weight
        h = jac.T @ jac
        h += (
            self._regulariser
            if posture_weight is None
            else (wp + self.config.damping) * np.eye(N_JOINTS)
        )
        f = wp * (q - posture_target) - jac.T @ err
        lo = qlo - q
        hi = qhi - q
        if self.config.collision.enabled:
            a, bu, bl, sense = self._collision_rows(pts, hi, lo)
        else:
            a, bu, bl, sense = self._no_rows, hi, lo, self._no_sense
        dq, _, flag, _ = daqp.solve(h, f, a, bu, bl, sense)
        if flag < 1:
            dq = np.clip(np.linalg.solve(h, -f), lo, hi)
        return np.clip(q + dq, qlo, qhi)

    def _collision_rows(self, pts, hi, lo):
        """Bounds plus, when enabled, linearised 'stay outside the torso capsule' rows for the
        elbows and wrists within 5 cm of the capsule's margin. Vectorised over the four points;
        point Jacobians only for the capsule's points and the limbs that close."""
        col = self.config.collision
        if not col.enabled:
            return self._no_rows, hi, lo, self._no_sense
        base = pts[self._torso_point]
        top = 0.5 * (pts[self._shoulder_points[0]] + pts[self._shoulder_points[1]])
        axis = top - base
        limbs = pts[self._limb_points]  # (4, 3)
        # np.minimum/np.maximum: np.clip costs several times more on four values
        t = np.minimum(np.maximum((limbs - base) @ axis / (axis @ axis), 0.0), 1.0)
        delta = limbs - (base + t[:, None] * axis)
        dist = np.sqrt((delta * delta).sum(axis=1))
        need = col.torso_radius + col.margin
        near = (dist <= need + 0.05) & (dist >= 1e-6)
        if not near.any():
            return self._no_rows, hi, lo, self._no_sense
        t, delta, dist = t[near], delta[near], dist[near]
        # Jacobians of the torso point, the two shoulders and the near limbs only
        rows = np.concatenate((self._capsule_points, self._limb_points[near]))
        jv = self.kin.point_jacobians(pts[rows], rows)
        j_closest = (1 - t)[:, None, None] * jv[0] + (0.5 * t)[:, None, None] * (jv[1] + jv[2])
        normal = delta / dist[:, None]
        a = (normal[:, None, :] @ (jv[3:] - j_closest))[:, 0, :]
        sense = np.zeros(N_JOINTS + len(a), dtype=np.int32)
        return (
            a,
            np.concatenate([hi, np.full(len(a), 1e9)]),
            np.concatenate([lo, need - dist]),
            sense,
        )

    _no_rows = np.zeros((0, N_JOINTS))
    _no_sense = np.zeros(N_JOINTS, dtype=np.int32)

    def solve_frame(self, targets: FrameTargets, t: int, timestamp: float) -> np.ndarray:
        """qpos (36,) of frame t of `targets`, warm-started from the previous frame."""
        cfg = self.config
        if not targets.valid[t]:
            if self._last_qpos is None:
                raise RetargetError("the first frame is not finite: nothing to hold")
            return self._last_qpos.copy()
        first = self._last_time is None
        if first:
            qlo, qhi, iters = self.lower, self.upper, cfg.warm_start_iterations
        else:
            dt = max(timestamp - self._last_time, 1e-4)
            step = self.max_velocity * dt
            qlo = np.maximum(self.lower, self.q - step)
            qhi = np.minimum(self.upper, self.q + step)
            iters = cfg.iterations_per_frame
        root_quat = targets.root_quat[t]
        root_pos = targets.root_pos[t]
        q = self.q
        dirs, ee, mats = targets.segment_dirs[t], targets.ee_vectors[t], targets.link_mats[t]
        for _ in range(iters):
            q = self._step(
                root_pos,
                root_quat,
                q,
                dirs,
                ee,
                mats,
                targets.link_valid,
                qlo,
                qhi,
                exact_rotation=first,
            )
        if not np.isfinite(q).all():  # never hand on a NaN: hold the last good pose
            if self._last_qpos is None:
                raise RetargetError(
                    f"the IK produced a non-finite pose on the first frame{_non_finite(targets, t)}"
                )
            return self._last_qpos.copy()
        if cfg.ground_contact:
            # the foot nearer the floor in the human is as high as the human's (on the floor when
            # the human stands on it, so a jump stays a jump), and no foot goes below the floor
            self.kin.forward(root_pos, root_quat, q)
            soles = (self.kin.data.geom_xpos[self._sole_ids, 2] - self._sole_radii).min(axis=1)
            foot = targets.foot_support[t]
            root_z = PELVIS_STAND_Z + max(targets.foot_z[t, foot] - soles[foot], -soles.min())
        else:
            root_z = targets.root_z[t]
        qpos = np.empty(36)
        qpos[0:2] = root_pos[:2]
        qpos[2] = root_z
        qpos[3:7] = root_quat
        qpos[7:] = q
        self.q = q
        self._last_time = timestamp
        self._last_qpos = qpos
        return qpos

    # ----------------------------------------------------------------- public API
    def retarget(self, frame: HumanFrame) -> np.ndarray:
        """qpos (36,) for one streamed frame (root xyz, root quat wxyz, 29 joints)."""
        targets = self.prepare(
            frame.positions[None],
            frame.quaternions[None],
            frame.present,
            np.array([frame.timestamp], dtype=float),
        )
        return self.solve_frame(targets, 0, float(frame.timestamp))

    def retarget_motion(self, motion: HumanMotion, progress: bool = False) -> np.ndarray:
        """qpos (T, 36) of a whole motion, one row per input frame (non-finite frames hold)."""
        if self.calibration is None:
            frame, where = cal.choose_calibration_frame(motion)
            self.calibrate(frame)
            self.calibration_source = where
        self.reset()
        targets = self.prepare(
            motion.positions, motion.quaternions, motion.present, motion.timestamps
        )
        out = np.empty((len(motion), 36))
        frames = range(len(motion))
        if progress:
            from tqdm import tqdm

            frames = tqdm(frames, desc="retarget", unit="frame", leave=False)
        for t in frames:
            out[t] = self.solve_frame(targets, t, float(motion.timestamps[t]))
        return out


def estimate_floor(
    positions: np.ndarray, ankle_floor: float | None = None, toes: bool = False
) -> tuple[float, float | None]:
    """Human ankle (and toe) heights with a foot on the floor: a low percentile of the lower
    ankle's (toe's) z over the frames. A given `ankle_floor` is kept."""

    def low(rows: list[str]) -> float:
        z = positions[:, [JOINT_INDEX[r] for r in rows], 2]
        return float(np.percentile(z.min(axis=1), 2.0))

    ankle = ankle_floor if ankle_floor is not None else low(["left_ankle", "right_ankle"])
    return ankle, (low(["left_toe", "right_toe"]) if toes else None)


def joint_limit_violations(qpos: np.ndarray, tolerance: float = 1e-6) -> int:
    """Number of (frame, joint) entries outside the G1's position limits."""
    from humdex.assets import g1_joint_limits

    lower, upper = g1_joint_limits()
    q = np.asarray(qpos)[:, 7:]
    return int(np.sum((q < lower - tolerance) | (q > upper + tolerance)))
