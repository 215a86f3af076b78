"""Camera sources for the recorder: the latest frame, with the time it arrived.

- `ZmqJpegCamera`: the TWIST2/HumDex stream (ZMQ SUB, `struct("iii") + jpeg`); a receiver
  thread keeps only the newest message, so the sampler never waits and JPEG bytes are stored
  exactly as they arrived (no re-encode).
- `RealSenseCamera`: an Intel RealSense colour stream via `pyrealsense2` (the head-worn camera
  for human data); raw RGB, JPEG-encoded later by the writer thread, off the sampling thread.
- `FileCamera`: a folder of JPEGs or a video file played at its fps, for tests and replays.

`open_camera(spec)` picks one from a string: `tcp://host:port`, `realsense`, or a path.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humdex.errors import HumdexError


class CameraError(HumdexError):
    """A camera cannot be opened or stopped delivering frames."""


@dataclass
class CameraFrame:
    """One image: `jpeg` bytes when the source gives JPEG, else `rgb` (H, W, 3) uint8."""

    seq: int
    t_ms: int  # wall-clock ms when it arrived (the stream has no capture stamp)
    width: int
    height: int
    jpeg: bytes | None = None
    rgb: np.ndarray | None = None
    t_mono: float | None = None  # monotonic seconds of arrival (None: no real arrival time)


class CameraSource:
    """Base class: `latest()` returns the newest frame (or None before the first)."""

    def latest(self) -> CameraFrame | None:
        raise NotImplementedError

    def next_after(self, seq: int | None) -> CameraFrame | None:
        """The oldest buffered frame newer than `seq`, else the latest: a tick that comes late
        (two frames arrived since the last one) takes the older and the next tick the newer,
        instead of skipping one and recording the other twice."""
        return self.latest()

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _now_ms() -> int:
    return int(time.time() * 1000)


class _RecentFrames:
    """The last few frames a receiver thread delivered (appends and snapshots are atomic)."""

    def __init__(self, depth: int = 3):
        self.frames: deque[CameraFrame] = deque(maxlen=depth)

    def latest(self) -> CameraFrame | None:
        frames = list(self.frames)
        return frames[-1] if frames else None

    def next_after(self, seq: int | None) -> CameraFrame | None:
        frames = list(self.frames)
        if seq is not None:
            for frame in frames:
                if frame.seq > seq:
                    return frame
        return frames[-1] if frames else None


class _ReceiverCamera(CameraSource):
    """A source whose device is read by a background thread into the last few frames."""

    def _start_receiver(self, name: str) -> None:
        self._recent = _RecentFrames()
        self._seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, name=name, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        raise NotImplementedError

    def _deliver(self, width: int, height: int, jpeg: bytes | None = None,
                 rgb: np.ndarray | None = None) -> None:
        self._seq += 1
        self._recent.frames.append(CameraFrame(self._seq, _now_ms(), width, height, jpeg=jpeg,
                                               rgb=rgb, t_mono=time.monotonic()))

    def latest(self) -> CameraFrame | None:
        return self._recent.latest()

    def next_after(self, seq: int | None) -> CameraFrame | None:
        return self._recent.next_after(seq)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._close_device()

    def _close_device(self) -> None:
        raise NotImplementedError


class ZmqJpegCamera(_ReceiverCamera):
    """Subscriber of the TWIST2 camera stream; a background thread keeps the newest frames."""

    def __init__(self, endpoint: str = "tcp://127.0.0.1:5555"):
        import zmq

        self.endpoint = endpoint
        self._ctx = zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.SUB)
        self._sock.setsockopt(zmq.SUBSCRIBE, b"")
        self._sock.setsockopt(zmq.RCVHWM, 4)
        self._sock.setsockopt(zmq.LINGER, 0)
        try:
            self._sock.connect(endpoint)
        except zmq.ZMQError as exc:
            self._sock.close()
            raise CameraError(f"cannot connect to camera stream {endpoint}: {exc}") from exc
        self.bad_messages = 0
        self._start_receiver("camera-rx")

    def _receive(self) -> None:
        import zmq

        from humdex.bus.camera_codec import decode_camera_message
        from humdex.errors import ParseError

        poller = zmq.Poller()
        poller.register(self._sock, zmq.POLLIN)
        while not self._stop.is_set():
            if not poller.poll(100):
                continue
            message = self._sock.recv()
            try:
                width, height, jpeg = decode_camera_message(message)
            except ParseError:
                self.bad_messages += 1
                continue
            self._deliver(width, height, jpeg=jpeg)

    def _close_device(self) -> None:
        self._sock.close()


class RealSenseCamera(_ReceiverCamera):
    """Colour stream of an Intel RealSense (needs `pyrealsense2` and a connected device)."""

    def __init__(self, width: int = 640, height: int = 480, fps: int = 30, serial: str | None = None):
        try:
            import pyrealsense2 as rs
        except ImportError as exc:
            raise CameraError("the RealSense camera needs pyrealsense2: pip install pyrealsense2"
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
            self._deliver(rgb.shape[1], rgb.shape[0], rgb=rgb)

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

    def latest(self) -> CameraFrame:
        k = int((time.monotonic() - self._t0) * self.fps)
        n = len(self._jpegs) or len(self._rgb)
        width, height = self._size
        if self._jpegs:
            return CameraFrame(k + 1, _now_ms(), width, height, jpeg=self._jpegs[k % n])
        return CameraFrame(k + 1, _now_ms(), width, height, rgb=self._rgb[k % n])


def open_camera(spec: str, fps: float = 30.0) -> CameraSource:
    """A camera from its spec: `tcp://...` (ZMQ stream), `realsense[:SERIAL]`, or a path."""
    if spec.startswith(("tcp://", "ipc://", "inproc://")):
        return ZmqJpegCamera(spec)
    if spec == "realsense" or spec.startswith("realsense:"):
        serial = spec.split(":", 1)[1] if ":" in spec else None
        return RealSenseCamera(fps=int(fps), serial=serial)
    if Path(spec).exists():
        return FileCamera(spec, fps)
    raise CameraError(f"unknown camera {spec!r}: give tcp://HOST:PORT, realsense, or a path")
