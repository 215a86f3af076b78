"""Offscreen pictures of a retargeting: the human skeleton beside the G1, for a few frames.

MuJoCo renders on a CPU through OSMesa or EGL (set MUJOCO_GL before mujoco is first imported;
the `humdex retarget body` command defaults it to egl). Shadows and reflections are off: the G1's
meshes make them cost about 3x.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from humdex.errors import HumdexError
from humdex.frames import JOINT_INDEX

#: bones of the human skeleton drawn as capsules (canonical joint pairs; absent joints skipped)
BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "spine"),
    ("spine", "chest"),
    ("chest", "neck"),
    ("neck", "head"),
    ("pelvis", "chest"),
    ("chest", "left_shoulder"),
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("chest", "right_shoulder"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("pelvis", "left_hip"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"),
    ("left_ankle", "left_toe"),
    ("pelvis", "right_hip"),
    ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
    ("right_ankle", "right_toe"),
)
HUMAN_RGBA = np.array([0.95, 0.45, 0.15, 1.0], dtype=np.float32)
FLOOR_RGBA = np.array([0.82, 0.84, 0.86, 1.0], dtype=np.float32)


class RenderError(HumdexError):
    """Offscreen rendering is unavailable or the output cannot be written."""


def pick_frames(n_frames: int, count: int) -> np.ndarray:
    """`count` frame indices spread evenly over the motion."""
    return np.unique(
        np.linspace(0, max(n_frames - 1, 0), max(1, min(count, n_frames))).round().astype(int)
    )


class SideBySideRenderer:
    """Draws the G1 at a qpos and the human (scaled to the robot) standing beside it."""

    def __init__(self, width: int = 480, height: int = 480, offset: float = 0.9):
        import copy

        import mujoco

        from humdex.assets import load_g1

        self._mj = mujoco
        self.model = copy.deepcopy(load_g1())
        self.model.vis.global_.offwidth = max(width, int(self.model.vis.global_.offwidth))
        self.model.vis.global_.offheight = max(height, int(self.model.vis.global_.offheight))
        self.data = mujoco.MjData(self.model)
        try:
            self.renderer = mujoco.Renderer(self.model, height=height, width=width)
        except Exception as exc:  # no GL backend: one clear line instead of a GL traceback
            raise RenderError(
                f"offscreen rendering unavailable ({exc}); install libosmesa6 or "
                "libegl-mesa0 and set MUJOCO_GL=osmesa or egl"
            ) from exc
        self.option = mujoco.MjvOption()
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = 3.2
        self.camera.elevation = -12.0
        self.offset = offset

    def render(
        self, qpos: np.ndarray, human_positions: np.ndarray, present: np.ndarray, scale: float = 1.0
    ) -> np.ndarray:
        """RGB image (H, W, 3) uint8. `human_positions` (J, 3) canonical joints in the world."""
        mj = self._mj
        self.data.qpos[:] = qpos
        mj.mj_kinematics(self.model, self.data)
        root = np.asarray(qpos[:3], dtype=float)
        yaw = 2.0 * np.arctan2(qpos[6], qpos[3])
        side = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        self.camera.lookat[:] = root + 0.5 * self.offset * side + np.array([0, 0, -0.15])
        self.camera.azimuth = float(np.degrees(yaw)) + 180.0
        self.renderer.update_scene(self.data, self.camera, self.option)
        scene = self.renderer.scene
        pelvis = human_positions[JOINT_INDEX["pelvis"]]
        shift = root + self.offset * side - scale * pelvis
        pts = {
            name: scale * human_positions[JOINT_INDEX[name]] + shift
            for name in JOINT_INDEX
            if present[JOINT_INDEX[name]] and np.isfinite(human_positions[JOINT_INDEX[name]]).all()
        }
        self._add_floor(scene, root)
        for a, b in BONES:
            if a in pts and b in pts and scene.ngeom < scene.maxgeom:
                g = scene.geoms[scene.ngeom]
                mj.mjv_initGeom(
                    g,
                    mj.mjtGeom.mjGEOM_CAPSULE,
                    np.zeros(3),
                    np.zeros(3),
                    np.eye(3).ravel(),
                    HUMAN_RGBA,
                )
                mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, 0.025, pts[a], pts[b])
                scene.ngeom += 1
        return self.renderer.render().copy()

    def _add_floor(self, scene, root: np.ndarray) -> None:
        mj = self._mj
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        mj.mjv_initGeom(
            g,
            mj.mjtGeom.mjGEOM_PLANE,
            np.array([3.0, 3.0, 0.05]),
            np.array([root[0], root[1], 0.0]),
            np.eye(3).ravel(),
            FLOOR_RGBA,
        )
        scene.ngeom += 1

    def close(self) -> None:
        self.renderer.close()


def label_panel(image: np.ndarray, text: str) -> np.ndarray:
    """`image` with `text` in a white box at its top-left corner (frame number and time)."""
    from PIL import Image, ImageDraw

    panel = Image.fromarray(image)
    draw = ImageDraw.Draw(panel)
    left, top, right, bottom = draw.textbbox((8, 6), text)
    draw.rectangle((left - 4, top - 3, right + 4, bottom + 3), fill=(255, 255, 255))
    draw.text((8, 6), text, fill=(0, 0, 0))
    return np.asarray(panel)


def render_side_by_side(
    path: str | Path,
    qpos: np.ndarray,
    human_positions: np.ndarray,
    present: np.ndarray,
    timestamps: np.ndarray,
    scale: float = 1.0,
    frames: int = 4,
    fps: float = 30.0,
    seconds: float | None = None,
    progress: bool = False,
) -> Path:
    """Write a PNG (a row of `frames` panels, each labelled with its frame and time) or an MP4
    (the whole motion at `fps`, or its first `seconds`), with a progress bar when asked.

    qpos (T, 36), human_positions (T, J, 3) world, timestamps (T,) seconds.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".png", ".mp4"):
        raise RenderError(f"{path}: --render writes .png or .mp4")
    renderer = SideBySideRenderer()
    try:
        if suffix == ".png":
            from PIL import Image

            idx = pick_frames(len(qpos), frames)
            panels = [
                label_panel(
                    renderer.render(qpos[i], human_positions[i], present, scale),
                    f"frame {i}  {timestamps[i] - timestamps[0]:.2f} s",
                )
                for i in idx
            ]
            Image.fromarray(np.concatenate(panels, axis=1)).save(path)
        else:
            _write_mp4(
                path,
                renderer,
                qpos,
                human_positions,
                present,
                timestamps,
                scale,
                fps,
                seconds,
                progress,
            )
    finally:
        renderer.close()
    return path


def _write_mp4(
    path,
    renderer,
    qpos,
    human_positions,
    present,
    timestamps,
    scale,
    fps,
    seconds: float | None = None,
    progress: bool = False,
) -> None:
    import av
    from tqdm import tqdm

    end = timestamps[-1] if seconds is None else min(timestamps[-1], timestamps[0] + seconds)
    times = np.arange(timestamps[0], end + 1e-9, 1.0 / fps)
    idx = np.clip(np.searchsorted(timestamps, times), 0, len(qpos) - 1)
    with av.open(str(path), "w") as container:
        codec = "libx264" if "libx264" in av.codecs_available else "mpeg4"
        stream = container.add_stream(codec, rate=round(fps))
        first = renderer.render(qpos[idx[0]], human_positions[idx[0]], present, scale)
        stream.height, stream.width = first.shape[:2]
        stream.pix_fmt = "yuv420p"
        bar = tqdm(total=len(idx), desc="render", unit="frame", disable=not progress)
        for n, i in enumerate(idx):
            image = (
                first if n == 0 else renderer.render(qpos[i], human_positions[i], present, scale)
            )
            bar.update(1)
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        bar.close()
        for packet in stream.encode():
            container.mux(packet)
