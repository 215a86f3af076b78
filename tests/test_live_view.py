"""The live view: the page loads, the WebSocket pushes snapshots, and a headless Chromium
screenshot shows the operator and the robot."""

import base64
import json
import os
import shutil
import socket
import subprocess
import time
import urllib.request

import numpy as np
import pytest

from humdex.assets import g1_joint_limits
from humdex.mocap.synthetic import SyntheticOperator
from humdex.runtime.command import IDLE_BODY
from humdex.teleop.loop import LoopConfig, TeleopLoop
from humdex.viz.live import LiveView, websocket_accept

STAND = np.concatenate([[0, 0, 0.79, 1, 0, 0, 0], IDLE_BODY[6:]])


@pytest.fixture
def view():
    op = SyntheticOperator()
    lo, hi = g1_joint_limits()
    loop = TeleopLoop(
        body_source=op,
        hand_source=op.hands,
        body_retarget=lambda f: IDLE_BODY,
        hand_retarget={"left": lambda k: np.zeros(20), "right": lambda k: np.zeros(20)},
        publish=lambda c: None,
        joint_limits=(lo, hi),
        config=LoopConfig(auto_follow=True),
    )
    op._deliver(op.frame_at(9.0), time.monotonic())
    op.hands._deliver(op.hands_at(9.0), time.monotonic())
    v = LiveView(port=0, loop=loop, robot_qpos=lambda: STAND).start()
    v.update(loop.tick())
    yield v
    v.stop()


def test_websocket_accept_matches_rfc6455_example():
    assert websocket_accept("dGhlIHNhbXBsZSBub25jZQ==") == "s3pPLMBiTxaQ9kYGzzhZRbK+xOo="


def test_page_and_snapshot(view):
    html = urllib.request.urlopen(view.url, timeout=5).read().decode()
    assert '<canvas id="robot"' in html and "new WebSocket" in html
    state = json.loads(urllib.request.urlopen(view.url + "state.json", timeout=5).read())
    assert state["mode"] == "follow"
    assert len(state["operator"]) == 19 and len(state["robot"]) > 20
    assert set(state["hands"]) == {"left", "right"} and len(state["hands"]["left"]["points"]) == 21
    assert "Hz" in state["status"]


def test_websocket_pushes_json_snapshots(view):
    s = socket.create_connection(("127.0.0.1", view.port), timeout=5)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += s.recv(4096)
    head, buf = buf.split(b"\r\n\r\n", 1)
    assert b"101" in head.split(b"\r\n")[0]
    assert websocket_accept(key).encode() in head
    while len(buf) < 4:
        buf += s.recv(65536)
    assert buf[0] == 0x81
    n = buf[1] & 0x7F
    off = 2
    if n == 126:
        n, off = int.from_bytes(buf[2:4], "big"), 4
    elif n == 127:
        n, off = int.from_bytes(buf[2:10], "big"), 10
    while len(buf) < off + n:
        buf += s.recv(65536)
    s.close()
    assert json.loads(buf[off : off + n])["mode"] == "follow"


def test_headless_chromium_screenshot_shows_the_robot(view, tmp_path):
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("needs Debian's chromium (apt-get install chromium)")
    from PIL import Image

    shot = tmp_path / "view.png"
    subprocess.run(
        [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1200,620",
            f"--screenshot={shot}",
            "--virtual-time-budget=2000",
            view.url,
        ],
        capture_output=True,
        timeout=90,
        env=dict(os.environ, HOME=str(tmp_path)),
    )
    assert shot.is_file(), "chromium wrote no screenshot"
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    orange = np.abs(img - [255, 140, 0]).sum(axis=2) < 60  # robot segments
    green = np.abs(img - [61, 220, 132]).sum(axis=2) < 60  # operator bones
    cols = np.nonzero(orange.any(axis=0))[0]
    assert orange.sum() > 500 and green.sum() > 500
    assert cols.min() > 460  # the robot is drawn in its own panel, right of the operator


def test_port_in_use_is_one_clear_error():
    from humdex.errors import ConfigError

    holder = socket.socket()
    holder.bind(("127.0.0.1", 0))
    holder.listen()
    try:
        port = holder.getsockname()[1]
        with pytest.raises(ConfigError, match=f"127.0.0.1:{port}.*--viz-port"):
            LiveView(port=port).start()
    finally:
        holder.close()
