"""The 3D live view on viser (a maintained web viewer whose client ships in its wheel, so it
works offline): the robot's own meshes posed by forward kinematics, the operator's skeleton and
hand keypoints beside it, the head camera image, a status line and joint timelines.

Off the loop's critical path: the loop only stores its last tick (`update`); a viewer thread
poses and sends at `hz`. Binds 127.0.0.1 unless told otherwise. Needs `pip install viser`
(the `viz` extra); the same `start` / `update` / `stop` / `url` as `humdex.viz.live.LiveView`.
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

from humdex.errors import ConfigError
from humdex.frames import JOINT_INDEX
from humdex.mocap.body_model import PARENTS

OPERATOR_OFFSET = np.array([0.0, 1.0, 0.0])  #: the operator stands 1 m to the robot's left
_BONES = [(JOINT_INDEX[p], JOINT_INDEX[c]) for c, p in PARENTS.items() if p]
TIMELINE_S = 10.0
#: (label, index in the 35-D body command) drawn as timelines
TIMELINES = (("yaw rate", 5), ("left elbow", 6 + 18), ("right elbow", 6 + 25), ("left knee", 6 + 3))


class RobotMeshes:
    """A MuJoCo model's mesh geoms as viser meshes, one scene frame per body, posed from a qpos
    by forward kinematics on a private MjData."""

    def __init__(self, scene, model, prefix: str = "/robot") -> None:
        import mujoco

        self._mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        self.frames: dict[int, object] = {}
        for g in range(model.ngeom):
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or model.geom_rgba[g][3] == 0:
                continue
            body, mesh = int(model.geom_bodyid[g]), int(model.geom_dataid[g])
            if body not in self.frames:
                self.frames[body] = scene.add_frame(f"{prefix}/body{body}", show_axes=False)
            v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
            rgba = model.geom_rgba[g]
            scene.add_mesh_simple(
                f"{prefix}/body{body}/geom{g}",
                np.asarray(model.mesh_vert[v0 : v0 + nv], dtype=np.float32),
                np.asarray(model.mesh_face[f0 : f0 + nf], dtype=np.uint32),
                color=tuple(int(c * 255) for c in rgba[:3]),
                position=tuple(model.geom_pos[g]),
                wxyz=tuple(model.geom_quat[g]),
            )

    def pose(self, qpos: np.ndarray) -> None:
        self.data.qpos[: len(qpos)] = qpos
        self._mj.mj_kinematics(self.model, self.data)
        for body, frame in self.frames.items():
            frame.position = self.data.xpos[body].copy()
            frame.wxyz = self.data.xquat[body].copy()


class LiveViewer:
    """`start()`, then `update(tick_result)` from the loop; `robot_qpos()` gives the robot's
    qpos (else the pose the loop sends), `camera()` the head camera's RGB (or None). `hz` 0:
    no viewer thread, the caller calls `refresh()`."""

    def __init__(
        self,
        port: int = 8765,
        host: str = "127.0.0.1",
        loop=None,
        robot_qpos=None,
        robot_model=None,
        camera=None,
        hz: float = 15.0,
    ) -> None:
        self.host, self.port = host, port
        self.loop = loop
        self.robot_qpos = robot_qpos
        self.camera = camera
        self.hz = hz
        self._model = robot_model
        self._last = None
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None
        self._history: deque = deque(maxlen=max(2, int(TIMELINE_S * max(hz, 1.0))))
        self.server = None

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def update(self, result) -> None:
        self._last = result

    def start(self) -> LiveViewer:
        try:
            import viser
        except ImportError as exc:
            raise ConfigError(
                "the 3D view needs viser: pip install viser (or the project's viz extra)"
            ) from exc
        import socket

        with socket.socket() as probe:  # a port in use is one clear line, not a traceback
            try:
                probe.bind((self.host, self.port))
                self.port = probe.getsockname()[1]
            except OSError as exc:
                raise ConfigError(
                    f"cannot serve the view on {self.host}:{self.port} "
                    f"({exc.strerror}); pass another --viz-port"
                ) from exc
        self.server = viser.ViserServer(host=self.host, port=self.port, verbose=False)
        scene, gui = self.server.scene, self.server.gui
        scene.add_grid("/floor", width=6.0, height=6.0, position=(0.0, 0.5, 0.0))
        if self._model is None:
            from humdex.assets import load_g1

            self._model = load_g1()
        self.robot = RobotMeshes(scene, self._model)
        self.status = gui.add_markdown("waiting for the first tick")
        self.image = gui.add_image(np.zeros((120, 160, 3), np.uint8), label="head camera")
        zeros = np.zeros(2)
        self.plot = gui.add_uplot(
            data=(zeros, *tuple(zeros for _ in TIMELINES)),
            series=(
                {"label": "t (s)"},
                *tuple(
                    {"label": label, "stroke": colour, "width": 2}
                    for (label, _), colour in zip(
                        TIMELINES, ("red", "blue", "green", "orange"), strict=True
                    )
                ),
            ),
            title="command",
            aspect=1.6,
        )
        if self.hz > 0:
            self._thread = threading.Thread(target=self._run, name="viewer", daemon=True)
            self._thread.start()
        return self

    def _run(self) -> None:
        while not self._halt.wait(1.0 / self.hz):
            try:
                self.refresh()
            except Exception:  # noqa: BLE001 - a browser hiccup never stops the session
                continue

    def _robot_pose(self) -> np.ndarray | None:
        if self.robot_qpos is not None:
            return self.robot_qpos()
        if self.loop is not None:
            return getattr(self.loop.body_retarget, "last_qpos", None)
        return None

    def refresh(self) -> None:
        """Pose and send everything once (the viewer thread's step)."""
        scene = self.server.scene
        qpos = self._robot_pose()
        if qpos is not None:
            self.robot.pose(np.asarray(qpos, dtype=float))
        r = self._last
        if r is not None and r.operator is not None:
            pos = np.asarray(r.operator.positions, dtype=float)
            keep = [(a, b) for a, b in _BONES if r.operator.present[a] and r.operator.present[b]]
            centre = pos[JOINT_INDEX["pelvis"]] * [1, 1, 0]
            points = np.array([[pos[a], pos[b]] for a, b in keep]) - centre + OPERATOR_OFFSET
            scene.add_line_segments(
                "/operator/skeleton",
                points.astype(np.float32),
                colors=(40, 200, 120),
                thickness=0.03,
            )
            for side, kp in r.hands.items():
                wrist = pos[JOINT_INDEX[f"{side}_wrist"]] - centre + OPERATOR_OFFSET
                pts = np.asarray(kp.points, dtype=float)
                scene.add_point_cloud(
                    f"/operator/{side}_hand",
                    (pts - pts[0] + wrist).astype(np.float32),
                    colors=(230, 120, 30),
                    point_size=0.015,
                )
        if self.camera is not None and (rgb := self.camera()) is not None:
            self.image.image = np.asarray(rgb, dtype=np.uint8)
        if r is not None:
            self._history.append((r.time, *(float(r.command.body[i]) for _, i in TIMELINES)))
            columns = np.array(self._history).T
            self.plot.data = (columns[0] - columns[0][-1], *tuple(columns[1:]))
            line = f"**{r.mode}**"
            if self.loop is not None:
                faults = sum(v for k, v in self.loop.faults.counts.items() if k != "transition")
                line = self.loop.stats.status_line(r.mode, faults, self.loop.bus.up)
            self.status.content = line

    def stop(self) -> None:
        self._halt.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self.server is not None:
            self.server.stop()
