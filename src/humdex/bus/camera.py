"""The camera stream of TWIST2/HumDex: JPEG frames over ZMQ PUB/SUB (message format in camera_codec).

The robot side binds a PUB socket (127.0.0.1 by default: exposing a camera on the network is an
explicit choice) and subscribers connect, exactly like TWIST2's vision client, so a subscriber
written for the real robot's RealSense stream reads the simulator's unchanged. High-water marks
are tiny and the subscriber conflates: a slow reader gets the newest frame, never a backlog.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass

import numpy as np

from humdex.bus.camera_codec import DEFAULT_CAMERA_ENDPOINT, decode_camera_message, encode_camera_message
from humdex.errors import HumdexError, ParseError


class CameraStreamError(HumdexError):
    """The camera endpoint cannot be bound or connected."""


def encode_jpeg(rgb: np.ndarray, quality: int = 80) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 RGB image (Pillow's libjpeg-turbo)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()


def decode_jpeg(jpeg: bytes) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of JPEG bytes; ParseError when they are not a JPEG."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(jpeg)) as image:
            return np.asarray(image.convert("RGB"))
    except (UnidentifiedImageError, OSError) as exc:
        raise ParseError(f"camera frame is not a valid JPEG: {exc}") from exc


@dataclass
class CameraFrame:
    width: int
    height: int
    jpeg: bytes
    received_at: float

    def image(self) -> np.ndarray:
        rgb = decode_jpeg(self.jpeg)
        if rgb.shape[:2] != (self.height, self.width):
            raise ParseError(f"camera header says {self.width}x{self.height}, JPEG is {rgb.shape[1]}x{rgb.shape[0]}")
        return rgb


class CameraPublisher:
    """Binds a ZMQ PUB socket and sends frames in the TWIST2 message format."""

    def __init__(self, endpoint: str = DEFAULT_CAMERA_ENDPOINT, quality: int = 80):
        import zmq

        self.endpoint = endpoint
        self.quality = quality
        self._context = zmq.Context.instance()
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


class CameraSubscriber:
    """Connects to a camera PUB endpoint; `receive` returns the newest frame (or None on timeout)."""

    def __init__(self, endpoint: str = DEFAULT_CAMERA_ENDPOINT, conflate: bool = True):
        import zmq

        self._zmq = zmq
        self.endpoint = endpoint
        self._socket = zmq.Context.instance().socket(zmq.SUB)
        self._socket.setsockopt(zmq.LINGER, 0)
        if conflate:
            self._socket.setsockopt(zmq.CONFLATE, 1)
        self._socket.setsockopt(zmq.SUBSCRIBE, b"")
        try:
            self._socket.connect(endpoint)
        except zmq.ZMQError as exc:
            self._socket.close()
            raise CameraStreamError(f"cannot connect to the camera stream {endpoint}: {exc}") from exc
        self.malformed = 0

    def receive(self, timeout_s: float = 1.0) -> CameraFrame | None:
        """The next well-formed frame within `timeout_s`; malformed messages are counted and skipped."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = max(0.0, deadline - time.monotonic())
            if not self._socket.poll(int(remaining * 1000)):  # timeout 0: just check for a waiting frame
                return None
            message = self._socket.recv()
            try:
                width, height, jpeg = decode_camera_message(message)
            except ParseError:
                self.malformed += 1
                continue
            return CameraFrame(width, height, jpeg, time.time())

    def close(self) -> None:
        self._socket.close()
