"""Camera sources for the recorder, all giving `humdex.bus.camera.CameraFrame`s.

- the TWIST2/HumDex stream: `humdex.bus.camera.CameraSubscriber` (ZMQ SUB, `struct("iii") +
  jpeg`; JPEG bytes stored exactly as they arrived, no re-encode).
- `RealSenseCamera`: an Intel RealSense colour stream via `pyrealsense2` (the head-worn camera
  for human data); raw RGB, JPEG-encoded later by the writer thread, off the sampling thread.
- `FileCamera`: a folder of JPEGs or a video file played at its fps, for tests and replays; its
  frames "arrive" on their fps grid, so it paces the recorder like a live camera.

`open_camera(spec)` picks one from a string: `tcp://host:port`, `realsense`, or a path.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from humdex.bus.camera import BufferedCamera, CameraFrame, CameraSource, CameraSubscriber
from humdex.errors import HumdexError


class CameraError(HumdexError):
    """A camera cannot be opened or stopped delivering frames."""


def _now_ms() -> int:
    return int(time.time() * 1000)


class RealSenseCamera(BufferedCamera):
    """Colour stream of an Intel RealSense (needs `pyrealsense2` and a connected device)."""

    def __init__(
        self, width: int = 640, height: int = 480, fps: int = 30, serial: str | None = None
    ):
        try:
            import pyrealsense2 as rs
        except ImportError as exc:
            raise CameraError(
                "the RealSense camera needs pyrealsense2: pip install pyrealsense2"
            ) from exc
        self._rs = rs
        config = rs.config()
        if serial:
            config.enable_device(serial)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        self._pipeline = rs.pipeline()
        try:
            self._pipeline.start(config)
        except RuntimeError as exc:
            raise CameraError(f"no RealSense camera could be started: {exc}") from exc
        self._start_receiver("realsense-rx")

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                frames = self._pipeline.wait_for_frames(1000)
            except RuntimeError:
                continue
            color = frames.get_color_frame()
            if not color:
                continue
            rgb = np.asanyarray(color.get_data()).copy()
            self.buffer.push(rgb.shape[1], rgb.shape[0], rgb=rgb)

    def _close_device(self) -> None:
        self._pipeline.stop()


class FileCamera(CameraSource):
    """Frames of a JPEG folder (bytes kept as they are) or a video file, looped at `fps`."""

    def __init__(self, path: str | Path, fps: float = 30.0):
        self.path = Path(path)
        self.fps = fps
        self._jpegs: list[bytes] = []
        self._rgb: list[np.ndarray] = []
        if self.path.is_dir():
            files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in (".jpg", ".jpeg"))
            self._jpegs = [p.read_bytes() for p in files]
        elif self.path.is_file():
            self._rgb = self._decode_video(self.path)
        if not self._jpegs and not self._rgb:
            raise CameraError(f"no frames in {self.path} (a folder of .jpg or a video file)")
        self._size = self._first_size()
        self._t0 = time.monotonic()

    @staticmethod
    def _decode_video(path: Path) -> list[np.ndarray]:
        import av

        try:
            with av.open(str(path)) as container:
                return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
        except (av.FFmpegError, ValueError) as exc:
            raise CameraError(f"cannot read video {path}: {exc}") from exc

    def _first_size(self) -> tuple[int, int]:
        if self._rgb:
            return self._rgb[0].shape[1], self._rgb[0].shape[0]
        import io

        from PIL import Image

        with Image.open(io.BytesIO(self._jpegs[0])) as img:
            return img.size

    def _frame(self, seq: int) -> CameraFrame:
        """Frame `seq` (1, 2, ...), due at t0 + (seq - 1) / fps, the clip looped."""
        n = len(self._jpegs) or len(self._rgb)
        width, height = self._size
        due = self._t0 + (seq - 1) / self.fps
        wall_ms = _now_ms() - round((time.monotonic() - due) * 1000)
        if self._jpegs:
            return CameraFrame(
                seq, wall_ms, width, height, jpeg=self._jpegs[(seq - 1) % n], t_mono=due
            )
        return CameraFrame(seq, wall_ms, width, height, rgb=self._rgb[(seq - 1) % n], t_mono=due)

    def _latest_seq(self) -> int:
        return int((time.monotonic() - self._t0) * self.fps) + 1

    def latest(self) -> CameraFrame:
        return self._frame(self._latest_seq())

    def next_after(self, seq: int | None) -> CameraFrame:
        newest = self._latest_seq()
        if seq is None or seq >= newest:
            return self._frame(newest)
        return self._frame(max(seq + 1, newest - 7))  # as deep as a receiver's buffer

    def wait_after(self, seq: int | None, timeout_s: float) -> CameraFrame | None:
        if seq is None or seq < self._latest_seq():
            return self.next_after(seq)
        due = self._t0 + seq / self.fps  # when frame seq + 1 arrives
        wait = due - time.monotonic()
        if wait > timeout_s:
            time.sleep(max(0.0, timeout_s))
            return None
        time.sleep(max(0.0, wait))
        return self._frame(seq + 1)


def open_camera(spec: str, fps: float = 30.0) -> CameraSource:
    """A camera from its spec: `tcp://...` (ZMQ stream), `realsense[:SERIAL]`, or a path."""
    if spec.startswith(("tcp://", "ipc://", "inproc://")):
        return CameraSubscriber(spec, conflate=False)
    if spec == "realsense" or spec.startswith("realsense:"):
        serial = spec.split(":", 1)[1] if ":" in spec else None
        return RealSenseCamera(fps=int(fps), serial=serial)
    if Path(spec).exists():
        return FileCamera(spec, fps)
    raise CameraError(f"unknown camera {spec!r}: give tcp://HOST:PORT, realsense, or a path")
