"""The simulated head camera: renders the robot's view and streams it as the real robot's D435i does.

CPU rendering (Mesa llvmpipe) costs tens of milliseconds per frame, far more than a control tick,
so it runs in its own process: the physics loop only copies qpos into shared memory each tick and
never waits for a frame. The renderer draws only the geom groups the camera can see (floor, robot
visuals; the torso, pelvis and head meshes behind the lens are in group 1), with shadows and
reflections off. Frames go out as JPEG over ZMQ PUB in the TWIST2 message format.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import re
import time
from dataclasses import dataclass

import numpy as np

from humdex.bus.camera_codec import DEFAULT_CAMERA_ENDPOINT
from humdex.errors import ConfigError, HumdexError


@dataclass(frozen=True)
class CameraSpec:
    width: int = 640
    height: int = 480
    fps: float = 30.0

    @classmethod
    def parse(cls, text: str) -> CameraSpec:
        """`WIDTHxHEIGHT@FPS`, e.g. `640x480@30` (FPS optional, default 30)."""
        match = re.fullmatch(r"(\d+)x(\d+)(?:@(\d+(?:\.\d+)?))?", text.strip())
        if not match:
            raise ConfigError(f"camera must look like 640x480@30, got {text!r}")
        w, h, fps = int(match[1]), int(match[2]), float(match[3] or 30)
        if not (16 <= w <= 1280 and 16 <= h <= 960 and 0 < fps <= 120):
            raise ConfigError(f"camera {text!r} out of range (16..1280 x 16..960, 0 < fps <= 120)")
        return cls(w, h, fps)


class HeadCameraRenderer:
    """Offscreen renderer of the head camera for a model; `render(qpos)` → (H, W, 3) uint8."""

    def __init__(self, model, width: int, height: int):
        import mujoco

        from humdex.robots.g1_model import CAMERA_GEOM_GROUPS, HEAD_CAMERA

        self._mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        self.renderer = mujoco.Renderer(model, height, width)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 0
        for group in CAMERA_GEOM_GROUPS:
            self.option.geomgroup[group] = 1
        self.camera = HEAD_CAMERA

    def render(self, qpos: np.ndarray) -> np.ndarray:
        mj = self._mj
        self.data.qpos[:] = qpos
        mj.mj_kinematics(self.model, self.data)
        mj.mj_camlight(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera, scene_option=self.option)
        flags = self.renderer.scene.flags
        flags[mj.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mj.mjtRndFlag.mjRND_REFLECTION] = 0
        flags[mj.mjtRndFlag.mjRND_SKYBOX] = 0
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


def _camera_process(
    qpos,
    stats,
    errors,
    stop,
    hands: bool,
    spec: CameraSpec,
    endpoint: str,
    quality: int,
    scene=None,
):
    """Child process: render at `spec.fps` on a deadline schedule, publish, count frames.
    `scene`: (MJCF text, {model field: values}) of a larger scene than the bare robot (a task's)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco

        from humdex.bus.camera import CameraPublisher, encode_jpeg
        from humdex.robots.g1_model import load_g1_sim_model

        if scene is None:
            model = load_g1_sim_model(hands=hands, camera=True)
        else:
            model = mujoco.MjModel.from_xml_string(scene[0])
            for name, values in scene[1].items():  # run-time edits (materials, placements)
                getattr(model, name)[:] = values
        renderer = HeadCameraRenderer(model, spec.width, spec.height)
        publisher = CameraPublisher(endpoint, quality)
    except Exception as exc:  # noqa: BLE001 - whatever the renderer raises goes to the parent as one line
        errors.put(f"camera process failed to start: {exc}")
        return
    errors.put("ready")
    period = 1.0 / spec.fps
    next_time = time.monotonic()
    parent = os.getppid()
    try:
        while (
            not stop.is_set() and os.getppid() == parent
        ):  # the robot process died: stop streaming
            with qpos.get_lock():
                q = np.frombuffer(qpos.get_obj(), dtype=np.float64).copy()
            t0 = time.perf_counter()
            rgb = renderer.render(q)
            t1 = time.perf_counter()
            jpeg = encode_jpeg(rgb, quality)
            t2 = time.perf_counter()
            with (
                stats.get_lock()
            ):  # counted before sending, so a receiver never sees a frame not yet counted
                stats[0] += 1
                stats[1] += (t1 - t0) * 1e3
                stats[2] += (t2 - t1) * 1e3
            publisher.publish_jpeg(spec.width, spec.height, jpeg)
            next_time += period
            delay = next_time - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            else:
                next_time = time.monotonic()  # behind: skip the missed slots instead of bursting
    finally:
        publisher.close()
        renderer.close()


class CameraStream:
    """Owns the camera process; `update(qpos)` after each tick, `close()` at the end. `scene`:
    (MJCF text, {model field: values}) when the robot stands in a larger scene (a task's)."""

    def __init__(
        self,
        nq: int,
        hands: bool,
        spec: CameraSpec = CameraSpec(),
        endpoint: str = DEFAULT_CAMERA_ENDPOINT,
        quality: int = 80,
        start_timeout_s: float = 60.0,
        scene: tuple[str, dict] | None = None,
    ):
        ctx = mp.get_context("spawn")
        self.spec = spec
        self.endpoint = endpoint
        self._qpos = ctx.Array("d", nq)
        self._stats = ctx.Array("d", 3)
        self._errors = ctx.Queue()
        self._stop = ctx.Event()
        self._started = time.monotonic()
        self._process = ctx.Process(
            target=_camera_process,
            name="humdex-camera",
            daemon=True,
            args=(
                self._qpos,
                self._stats,
                self._errors,
                self._stop,
                hands,
                spec,
                endpoint,
                quality,
                scene,
            ),
        )
        self._process.start()
        try:
            message = self._errors.get(timeout=start_timeout_s)
        except queue.Empty:
            message = f"camera process did not start within {start_timeout_s:.0f} s"
        if message != "ready":
            self.close()
            raise HumdexError(message)
        self._started = time.monotonic()

    def update(self, qpos: np.ndarray) -> None:
        with self._qpos.get_lock():
            np.ctypeslib.as_array(self._qpos.get_obj())[:] = qpos

    def stats(self) -> dict:
        """Frames sent, achieved rate and mean render / encode time since start."""
        with self._stats.get_lock():
            frames, render_ms, encode_ms = self._stats[:]
        elapsed = max(time.monotonic() - self._started, 1e-9)
        n = max(frames, 1)
        return {
            "camera_frames": int(frames),
            "camera_hz": frames / elapsed,
            "camera_render_ms": render_ms / n,
            "camera_encode_ms": encode_ms / n,
            "camera_resolution": f"{self.spec.width}x{self.spec.height}",
            "camera_target_hz": self.spec.fps,
        }

    def close(self) -> None:
        self._stop.set()
        self._process.join(5)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(2)
