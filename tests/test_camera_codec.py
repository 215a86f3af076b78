import struct

import pytest

from humdex.bus.camera_codec import decode_camera_message, encode_camera_message
from humdex.errors import ParseError


def test_round_trip_matches_twist2_layout():
    msg = encode_camera_message(640, 480, b"\xff\xd8jpeg")
    assert msg[:12] == struct.pack("iii", 640, 480, 6)
    assert decode_camera_message(msg) == (640, 480, b"\xff\xd8jpeg")


@pytest.mark.parametrize(
    "bad",
    [
        b"",
        b"\x00" * 5,
        struct.pack("iii", 640, 480, 10) + b"abc",
        struct.pack("iii", 0, 480, 3) + b"abc",
    ],
)
def test_malformed_messages_are_parse_errors(bad):
    with pytest.raises(ParseError):
        decode_camera_message(bad)
