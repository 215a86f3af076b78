"""Camera stream: ZMQ PUB/SUB on loopback in TWIST2's message format, and the rendered head camera."""

import struct
import time

import numpy as np
import pytest

from conftest import free_port
from humdex.bus.camera import (
    CameraPublisher,
    CameraStreamError,
    CameraSubscriber,
    decode_jpeg,
    encode_jpeg,
)
from humdex.errors import ConfigError, ParseError
from humdex.robots.sim_camera import CameraSpec


def _gradient(w=64, h=48):
    x = np.linspace(0, 255, w, dtype=np.uint8)
    img = np.zeros((h, w, 3), dtype=np.uint8)
    img[..., 0] = x
    img[..., 1] = np.linspace(0, 255, h, dtype=np.uint8)[:, None]
    return img


def _receive_after_join(pub, sub, send, timeout_s=5.0):
    """PUB drops messages until the SUB's subscription arrives: resend until one gets through."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        send()
        frame = sub.receive(timeout_s=0.1)
        if frame is not None:
            return frame
    return None


def test_subscriber_decodes_a_frame_of_the_right_size():
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    pub, sub = CameraPublisher(endpoint), CameraSubscriber(endpoint)
    try:
        img = _gradient()
        frame = _receive_after_join(pub, sub, lambda: pub.publish(img))
        assert frame is not None and (frame.width, frame.height) == (64, 48)
        rgb = frame.image()
        assert rgb.shape == (48, 64, 3)
        assert np.abs(rgb.astype(int) - img).mean() < 4  # JPEG, not bit-exact
    finally:
        pub.close()
        sub.close()


def test_wire_format_is_twist2s_header_plus_jpeg():
    import zmq

    endpoint = f"tcp://127.0.0.1:{free_port()}"
    pub = CameraPublisher(endpoint)
    raw = zmq.Context.instance().socket(zmq.SUB)
    raw.setsockopt(zmq.SUBSCRIBE, b"")
    raw.connect(endpoint)
    try:
        jpeg = encode_jpeg(_gradient(32, 16))
        deadline = time.monotonic() + 5
        message = None
        while message is None and time.monotonic() < deadline:
            pub.publish_jpeg(32, 16, jpeg)
            if raw.poll(100):
                message = raw.recv()
        assert message[:12] == struct.pack("iii", 32, 16, len(jpeg))
        assert message[12:] == jpeg and jpeg[:2] == b"\xff\xd8"
    finally:
        raw.close(0)
        pub.close()


def test_malformed_messages_are_skipped_and_counted():
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    pub, sub = CameraPublisher(endpoint), CameraSubscriber(endpoint, conflate=False)
    try:
        jpeg = encode_jpeg(_gradient())

        def send():
            pub._socket.send(b"garbage")
            pub.publish_jpeg(64, 48, jpeg)

        frame = _receive_after_join(pub, sub, send)
        assert frame is not None and frame.width == 64
        assert sub.malformed >= 1
    finally:
        pub.close()
        sub.close()


def test_bad_jpeg_and_bad_endpoint_are_one_line_errors():
    with pytest.raises(ParseError):
        decode_jpeg(b"not a jpeg")
    with pytest.raises(CameraStreamError):
        CameraPublisher("tcp://127.0.0.1:notaport")


def test_camera_spec_parsing():
    assert CameraSpec.parse("640x480@30") == CameraSpec(640, 480, 30.0)
    assert CameraSpec.parse("320x240") == CameraSpec(320, 240, 30.0)
    for bad in ("640*480", "0x480@30", "640x480@0", "99999x480"):
        with pytest.raises(ConfigError):
            CameraSpec.parse(bad)


def test_simulated_head_camera_streams_rendered_frames():
    from humdex.robots.sim import SimRobot
    from humdex.robots.sim_camera import CameraStream

    robot = SimRobot(mode="kinematic", hands=True, camera=True)
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    try:
        stream = CameraStream(robot.model.nq, True, CameraSpec(160, 120, 10), endpoint)
    except Exception as exc:  # noqa: BLE001 - no EGL/OSMesa here: whatever the renderer raises
        pytest.skip(f"offscreen rendering unavailable: {exc}")
    sub = CameraSubscriber(endpoint)
    try:
        stream.update(robot.data.qpos)
        frame = sub.receive(timeout_s=20)
        assert frame is not None and (frame.width, frame.height) == (160, 120)
        rgb = frame.image()
        assert rgb.shape == (120, 160, 3)
        assert rgb.std() > 5  # a real picture (floor checker, arms), not a blank buffer
        assert stream.stats()["camera_frames"] >= 1
    finally:
        sub.close()
        stream.close()


def test_subscriber_buffers_every_frame_in_order_and_knows_the_latest():
    """One subscriber for every reader: the recorder's oldest-first reads, the policy's latest."""
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    pub, sub = CameraPublisher(endpoint), CameraSubscriber(endpoint, conflate=False)
    try:
        jpeg = encode_jpeg(_gradient(16, 16))
        joined = _receive_after_join(pub, sub, lambda: pub.publish_jpeg(16, 16, jpeg))
        assert joined is not None
        while sub.receive(timeout_s=0.2) is not None:  # drain the join's extra copies
            pass
        for width in (17, 18, 19, 20):  # none read yet: the buffer keeps all, nothing conflated
            assert pub.publish_jpeg(width, 16, jpeg) > 0
            time.sleep(0.02)  # the publisher's own 2-message queue drops a burst
        got = [sub.receive(timeout_s=5) for _ in range(4)]
        assert [f.width for f in got] == [17, 18, 19, 20]
        assert np.diff([f.seq for f in got]).tolist() == [1, 1, 1]
        assert [f.t_mono for f in got] == sorted(f.t_mono for f in got)
        assert sub.latest().width == 20 and sub.next_after(got[1].seq).width == 19
        assert sub.receive(timeout_s=0) is None  # nothing new
    finally:
        pub.close()
        sub.close()
