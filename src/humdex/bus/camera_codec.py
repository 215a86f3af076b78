"""The camera message of TWIST2/HumDex: `struct.pack("iii", width, height, len(jpeg)) + jpeg`,
sent over ZMQ PUB (default tcp://127.0.0.1:5555). Publisher and subscribers share this codec."""

from __future__ import annotations

import struct

from humdex.errors import ParseError

_HEADER = struct.Struct("iii")
HEADER_SIZE = _HEADER.size
DEFAULT_CAMERA_ENDPOINT = "tcp://127.0.0.1:5555"


def encode_camera_message(width: int, height: int, jpeg: bytes) -> bytes:
    return _HEADER.pack(int(width), int(height), len(jpeg)) + jpeg


def decode_camera_message(message: bytes) -> tuple[int, int, bytes]:
    """(width, height, jpeg bytes); a short or inconsistent message is a ParseError."""
    if len(message) < HEADER_SIZE:
        raise ParseError(f"camera message of {len(message)} bytes is shorter than its header")
    width, height, size = _HEADER.unpack_from(message)
    jpeg = message[HEADER_SIZE:]
    if size != len(jpeg) or width <= 0 or height <= 0:
        raise ParseError(
            f"camera message header says {width}x{height}, {size} bytes; got {len(jpeg)} bytes"
        )
    return width, height, bytes(jpeg)
