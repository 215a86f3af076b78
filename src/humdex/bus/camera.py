"""The camera stream of TWIST2/HumDex (JPEG frames over ZMQ PUB/SUB, message format in
camera_codec) and the one frame type every camera source in the project hands out.

The robot side binds a PUB socket (127.0.0.1 by default: exposing a camera on the network is an
explicit choice) and subscribers connect, exactly like TWIST2's vision client, so a subscriber
written for the real robot's RealSense stream reads the simulator's unchanged.

`CameraSubscriber` reads the socket on a background thread into a `FrameBuffer` of the last few
frames, each stamped with its arrival time and a sequence number. Readers pick what they need:
`latest()` (the policy: only the newest matters), `next_after(seq)` / `wait_after(seq, timeout)`
(the recorder: every frame once, oldest first, waking on arrival), `receive(timeout)` (a simple
reader's own cursor). Nothing is conflated in ZMQ: a frame is lost only when a reader falls more
than the buffer's depth behind, and the sequence numbers show it.
"""

from __future__ import annotations

import io
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from humdex.bus.camera_codec import (
    DEFAULT_CAMERA_ENDPOINT,
    decode_camera_message,
    encode_camera_message,
)
from humdex.errors import HumdexError, ParseError


class CameraStreamError(HumdexError):
    """The camera endpoint cannot be bound or connected."""


def encode_jpeg(rgb: np.ndarray, quality: int = 80) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 RGB image (Pillow's libjpeg-turbo)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).save(
        buffer, format="JPEG", quality=quality
    )
    return buffer.getvalue()


def decode_jpeg(jpeg: bytes) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of JPEG bytes; ParseError when they are not a JPEG."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(jpeg)) as image:
            return np.asarray(image.convert("RGB"))
    except UnidentifiedImageError:  # its message names a BytesIO object, not the problem
        raise ParseError("camera frame is not a valid JPEG (no image format recognised)") from None
    except OSError as exc:  # a truncated or damaged JPEG
        raise ParseError(f"camera frame is not a valid JPEG: {exc}") from exc


@dataclass
class CameraFrame:
    """One image and when it arrived: `jpeg` bytes as the source sent them (stored without a
    re-encode), or `rgb` (H, W, 3) uint8 from sources that give raw pixels."""

    seq: int  #: 1, 2, ... per source, in arrival order (a gap = a frame nobody read)
    t_ms: int  #: wall-clock ms at arrival (the TWIST2 stream carries no capture stamp)
    width: int
    height: int
    jpeg: bytes | None = None
    rgb: np.ndarray | None = None
    t_mono: float | None = None  #: monotonic seconds at arrival (None: no real arrival)

    def image(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB; ParseError when the JPEG does not match the header's size."""
        if self.rgb is None and self.jpeg is None:
            raise ParseError(f"camera frame {self.seq} has neither pixels nor a JPEG")
        rgb = self.rgb if self.rgb is not None else decode_jpeg(self.jpeg or b"")
        if rgb.shape[:2] != (self.height, self.width):
            raise ParseError(
                f"camera header says {self.width}x{self.height}, "
                f"image is {rgb.shape[1]}x{rgb.shape[0]}"
            )
        return rgb


class FrameBuffer:
    """The last `depth` frames a receiver thread delivered, and a condition to wait on them."""

    def __init__(self, depth: int = 8):
        self._frames: deque[CameraFrame] = deque(maxlen=depth)
        self._cond = threading.Condition()
        self._seq = 0

    def push(
        self, width: int, height: int, jpeg: bytes | None = None, rgb: np.ndarray | None = None
    ) -> CameraFrame:
        """Stamp a new frame with its arrival time and sequence number; wake waiting readers."""
        with self._cond:
            self._seq += 1
            frame = CameraFrame(
                self._seq,
                int(time.time() * 1000),
                width,
                height,
                jpeg=jpeg,
                rgb=rgb,
                t_mono=time.monotonic(),
            )
            self._frames.append(frame)
            self._cond.notify_all()
        return frame

    def latest(self) -> CameraFrame | None:
        with self._cond:
            return self._frames[-1] if self._frames else None

    def _oldest_after(self, seq: int | None) -> CameraFrame | None:
        if seq is None:
            return self._frames[-1] if self._frames else None
        for frame in self._frames:
            if frame.seq > seq:
                return frame
        return None

    def next_after(self, seq: int | None) -> CameraFrame | None:
        """The oldest buffered frame newer than `seq` (a reader that fell behind catches up
        without skipping), else the latest; `seq=None`: the latest."""
        with self._cond:
            frame = self._oldest_after(seq)
            return frame if frame is not None else (self._frames[-1] if self._frames else None)

    def wait_after(self, seq: int | None, timeout_s: float) -> CameraFrame | None:
        """The oldest frame newer than `seq`, waiting up to `timeout_s` for one to arrive;
        None when none came (`seq=None`: any frame, the newest)."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        with self._cond:
            while True:
                frame = self._oldest_after(seq)
                remaining = deadline - time.monotonic()
                if frame is not None or remaining <= 0:
                    return frame
                self._cond.wait(remaining)


class CameraSource:
    """A camera as readers see it; every source in the project (ZMQ stream, RealSense, files)
    implements this, so the recorder and the policy take any of them."""

    def latest(self) -> CameraFrame | None:
        """The newest frame (None before the first)."""
        raise NotImplementedError

    def next_after(self, seq: int | None) -> CameraFrame | None:
        """The oldest buffered frame newer than `seq`, else the latest."""
        raise NotImplementedError

    def wait_after(self, seq: int | None, timeout_s: float) -> CameraFrame | None:
        """The oldest frame newer than `seq`, waiting up to `timeout_s`; None if none came."""
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class BufferedCamera(CameraSource):
    """A source whose device is read by a background thread (`_receive`) into a FrameBuffer."""

    def _start_receiver(self, name: str, depth: int = 8) -> None:
        self.buffer = FrameBuffer(depth)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, name=name, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        raise NotImplementedError

    def latest(self) -> CameraFrame | None:
        return self.buffer.latest()

    def next_after(self, seq: int | None) -> CameraFrame | None:
        return self.buffer.next_after(seq)

    def wait_after(self, seq: int | None, timeout_s: float) -> CameraFrame | None:
        return self.buffer.wait_after(seq, timeout_s)

    def close(self) -> None:
        if not self._stop.is_set():
            self._stop.set()
            self._thread.join(2.0)
            self._close_device()

    def _close_device(self) -> None:
        raise NotImplementedError


class CameraPublisher:
    """Binds a ZMQ PUB socket and sends frames in the TWIST2 message format."""

    def __init__(self, endpoint: str = DEFAULT_CAMERA_ENDPOINT, quality: int = 80):
        import zmq

        self.endpoint = endpoint
        self.quality = quality
        self._context: zmq.Context = zmq.Context.instance()
        self._socket = self._context.socket(zmq.PUB)
        self._socket.setsockopt(zmq.SNDHWM, 2)
        self._socket.setsockopt(zmq.LINGER, 0)
        try:
            self._socket.bind(endpoint)
        except zmq.ZMQError as exc:
            self._socket.close()
            raise CameraStreamError(f"cannot bind the camera stream on {endpoint}: {exc}") from exc
        self.frames_sent = 0

    def publish(self, rgb: np.ndarray) -> int:
        """Encode and send one RGB frame; returns the message size in bytes."""
        height, width = rgb.shape[:2]
        return self.publish_jpeg(width, height, encode_jpeg(rgb, self.quality))

    def publish_jpeg(self, width: int, height: int, jpeg: bytes) -> int:
        import zmq

        message = encode_camera_message(width, height, jpeg)
        try:
            self._socket.send(message, flags=zmq.NOBLOCK)
        except zmq.Again:
            return 0  # no room: drop the frame rather than stall the robot
        self.frames_sent += 1
        return len(message)

    def close(self) -> None:
        self._socket.close()


class CameraSubscriber(BufferedCamera):
    """Subscriber of a camera PUB endpoint; a receiver thread buffers the last `depth` frames.

    `conflate=True` makes `receive` return the newest frame (a slow reader never gets a
    backlog); `conflate=False` returns every frame once, oldest first.
    """

    def __init__(
        self, endpoint: str = DEFAULT_CAMERA_ENDPOINT, conflate: bool = True, depth: int = 8
    ):
        import zmq

        self.endpoint = endpoint
        self.conflate = conflate
        self._socket: zmq.Socket = zmq.Context.instance().socket(zmq.SUB)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.RCVHWM, 2 * depth)
        self._socket.setsockopt(zmq.SUBSCRIBE, b"")
        try:
            self._socket.connect(endpoint)
        except zmq.ZMQError as exc:
            self._socket.close()
            raise CameraStreamError(
                f"cannot connect to the camera stream {endpoint}: {exc}"
            ) from exc
        self.malformed = 0
        self._cursor: int | None = 0
        self._start_receiver("camera-rx", depth)

    def _receive(self) -> None:
        import zmq

        poller = zmq.Poller()
        poller.register(self._socket, zmq.POLLIN)
        while not self._stop.is_set():
            if not poller.poll(100):
                continue
            message = self._socket.recv()
            try:
                width, height, jpeg = decode_camera_message(message)
            except ParseError:
                self.malformed += 1
                continue
            self.buffer.push(width, height, jpeg=jpeg)

    def receive(self, timeout_s: float = 1.0) -> CameraFrame | None:
        """The next well-formed frame this reader has not had, within `timeout_s` (0: only
        what is already there); malformed messages are counted in `malformed` and skipped."""
        frame = self.buffer.wait_after(self._cursor, timeout_s)
        if frame is None:
            return None
        if self.conflate:
            frame = self.buffer.latest() or frame
        self._cursor = frame.seq
        return frame

    def _close_device(self) -> None:
        self._socket.close()
