"""Forward kinematics of the G1 and the Jacobians of chosen points, from one `mj_kinematics`.

Column j of a point's Jacobian is axis_j x (p - anchor_j) for each joint j above the point's
body, so the body retargeter gets all its Jacobians without a `mj_jacBody` call per body.
"""

from __future__ import annotations

import numpy as np

from humdex.assets.g1 import G1_JOINT_NAMES

N_JOINTS = len(G1_JOINT_NAMES)


class G1Kinematics:
    """MuJoCo forward kinematics of the G1 and the Jacobians of chosen points and links.

    Jacobians are taken with respect to the 29 joints only: the root is placed, not solved.
    """

    def __init__(self, model, point_bodies: list[str], frame_bodies: list[str]):
        import mujoco

        self._mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        self.point_ids = np.array([model.body(b).id for b in point_bodies], dtype=int)
        self.frame_ids = np.array([model.body(b).id for b in frame_bodies], dtype=int)
        self.joint_ids = np.arange(1, model.njnt)  # the 29 hinges after the free joint
        self.point_mask = self._ancestor_mask(self.point_ids)
        self.frame_mask = self._ancestor_mask(self.frame_ids)
        self.lower = model.jnt_range[self.joint_ids, 0].copy()
        self.upper = model.jnt_range[self.joint_ids, 1].copy()

    def _ancestor_mask(self, body_ids: np.ndarray) -> np.ndarray:
        """(K, 29) float: 1 where joint j moves body k."""
        m = self.model
        mask = np.zeros((len(body_ids), N_JOINTS))
        joint_body = m.jnt_bodyid[self.joint_ids]
        for k, b in enumerate(body_ids):
            chain = set()
            while b > 0:
                chain.add(int(b))
                b = m.body_parentid[b]
            mask[k] = [1.0 if jb in chain else 0.0 for jb in joint_body]
        return mask

    def forward(self, root_pos: np.ndarray, root_quat: np.ndarray, q: np.ndarray) -> None:
        d = self.data
        d.qpos[0:3] = root_pos
        d.qpos[3:7] = root_quat
        d.qpos[7:] = q
        self._mj.mj_kinematics(self.model, d)

    def points(self) -> np.ndarray:
        return self.data.xpos[self.point_ids]

    def frames(self) -> np.ndarray:
        return self.data.xmat[self.frame_ids].reshape(-1, 3, 3)

    def point_jacobians(self, points: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """(K, 3, 29) linear Jacobians of the given world points (one per point body; `rows`:
        which point bodies they are, when only some are given)."""
        axis = self.data.xaxis[self.joint_ids]  # (29, 3)
        r = points[:, None, :] - self.data.xanchor[self.joint_ids][None]  # (K, 29, 3)
        ax, ay, az = axis[:, 0], axis[:, 1], axis[:, 2]
        jac = np.empty((len(points), 3, N_JOINTS))
        jac[:, 0] = ay * r[..., 2] - az * r[..., 1]
        jac[:, 1] = az * r[..., 0] - ax * r[..., 2]
        jac[:, 2] = ax * r[..., 1] - ay * r[..., 0]
        jac *= (self.point_mask if rows is None else self.point_mask[rows])[:, None, :]
        return jac
