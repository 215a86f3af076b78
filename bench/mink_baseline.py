"""The body retargeter's targets through plain mink: the reference formulation and the speed
baseline of bench/body_retarget.py (tests/test_body_ik.py checks the two agree)."""

from __future__ import annotations

import numpy as np

from humdex.frames import HumanMotion
from humdex.geometry import quat_to_matrix
from humdex.retarget.body import N_JOINTS, PELVIS_STAND_Z, Q_STAND, BodyRetargeter, FrameTargets
from humdex.retarget.metrics import KEYPOINT_INDEX, KEYPOINTS


class MinkBodyIK:
    """The same targets through plain mink: one `FrameTask` per keypoint (position) and per
    weighted link (orientation), a pelvis `FrameTask`, a `PostureTask`, `solve_ik` with daqp and
    `limits=[ConfigurationLimit, VelocityLimit]` (built once), the floating base solved too.

    The reference formulation and the speed baseline of bench/body_retarget.py. Keypoint targets
    chain the robot's segment lengths along the human's directions from the placed pelvis.
    """

    def __init__(self, retargeter: BodyRetargeter):
        import mink

        self._mink = mink
        self.rt = retargeter
        cfg = retargeter.config
        model = retargeter.model
        self.configuration = mink.Configuration(model)
        self.limits = [retargeter.configuration_limit, retargeter.velocity_limit]
        pos_cost = float(np.sqrt(cfg.segment_weight))
        self.point_names = [k for k in KEYPOINTS if k != "pelvis"]
        self.point_tasks = [
            mink.FrameTask(cfg.keypoints[k], "body", position_cost=pos_cost, orientation_cost=0.0)
            for k in self.point_names
        ]
        self.link_ids = list(range(len(retargeter.active_links)))
        self.link_tasks = [
            mink.FrameTask(body, "body", position_cost=0.0, orientation_cost=float(w))
            for body, w in zip(retargeter.active_links, retargeter._w_active, strict=True)
        ]
        self.pelvis_task = mink.FrameTask(
            "pelvis", "body", position_cost=30.0, orientation_cost=30.0
        )
        self.posture_task = mink.PostureTask(
            model, cost=float(np.sqrt(max(cfg.posture_weight, 1e-6)))
        )
        self.tasks = [self.pelvis_task, self.posture_task, *self.point_tasks, *self.link_tasks]
        kin = retargeter.kin
        kin.forward(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(N_JOINTS))
        pts = kin.points()
        torso = kin.data.xmat[model.body("torso_link").id].reshape(3, 3)
        mid = 0.5 * (pts[KEYPOINT_INDEX["left_shoulder"]] + pts[KEYPOINT_INDEX["right_shoulder"]])
        self._shoulder_local = [
            torso.T @ (pts[KEYPOINT_INDEX[s]] - mid) for s in ("left_shoulder", "right_shoulder")
        ]
        self._torso_link = (
            retargeter.active_links.index("torso_link")
            if "torso_link" in retargeter.active_links
            else None
        )
        self.reset()

    def reset(self) -> None:
        q0 = np.zeros(self.rt.model.nq)
        q0[2], q0[3], q0[7:] = PELVIS_STAND_Z, 1.0, Q_STAND
        self.configuration.update(q0)
        self.posture_task.set_target(q0)
        self._last_time = None

    def _keypoint_targets(
        self, targets: FrameTargets, t: int, root: np.ndarray, r_root: np.ndarray
    ) -> dict:
        lengths = self.rt.robot_segment_lengths
        dirs = targets.segment_dirs[t]
        out = {}
        for side, sign in (("left", 0), ("right", 1)):
            hip = root + r_root @ self.rt._hip_local[sign]
            knee = hip + lengths[4 + 2 * sign] * dirs[4 + 2 * sign]
            out[f"{side}_hip"] = hip
            out[f"{side}_knee"] = knee
            out[f"{side}_ankle"] = knee + lengths[5 + 2 * sign] * dirs[5 + 2 * sign]
        mid = root + lengths[8] * dirs[8]
        r_torso = (
            targets.link_mats[t, self._torso_link] @ self.rt._zero_mats["torso_link"].T
            if (self._torso_link is not None)
            else r_root
        )
        for side, sign in (("left", 0), ("right", 1)):
            shoulder = mid + r_torso @ self._shoulder_local[sign]
            elbow = shoulder + lengths[2 * sign] * dirs[2 * sign]
            out[f"{side}_shoulder"] = shoulder
            out[f"{side}_elbow"] = elbow
            out[f"{side}_wrist"] = elbow + lengths[1 + 2 * sign] * dirs[1 + 2 * sign]
        return out

    def solve_frame(self, targets: FrameTargets, t: int, timestamp: float) -> np.ndarray:
        mink = self._mink
        root = np.array([targets.root_xy[t, 0], targets.root_xy[t, 1], targets.root_z[t]])
        r_root = quat_to_matrix(targets.root_quat[t])
        self.pelvis_task.set_target(
            mink.SE3.from_rotation_and_translation(mink.SO3(targets.root_quat[t]), root)
        )
        points = self._keypoint_targets(targets, t, root, r_root)
        for name, task in zip(self.point_names, self.point_tasks, strict=True):
            task.set_target(mink.SE3.from_translation(points[name]))
        for i, task in zip(self.link_ids, self.link_tasks, strict=True):
            task.set_target(mink.SE3.from_rotation(mink.SO3.from_matrix(targets.link_mats[t, i])))
        first = self._last_time is None
        dt = 0.02 if first else max(timestamp - self._last_time, 1e-4)
        for _ in range(
            self.rt.config.warm_start_iterations if first else self.rt.config.iterations_per_frame
        ):
            velocity = mink.solve_ik(
                self.configuration,
                self.tasks,
                dt,
                "daqp",
                damping=self.rt.config.damping,
                limits=None if first else self.limits,
            )
            self.configuration.integrate_inplace(velocity, dt)
        self._last_time = timestamp
        q = self.configuration.q.copy()
        q[7:] = np.clip(q[7:], self.rt.lower, self.rt.upper)
        return q

    def retarget_motion(self, motion: HumanMotion) -> np.ndarray:
        self.reset()
        self.rt.floor.reset()
        targets = self.rt.prepare(
            motion.positions, motion.quaternions, motion.present, motion.timestamps
        )
        return np.stack(
            [self.solve_frame(targets, t, float(motion.timestamps[t])) for t in range(len(motion))]
        )
