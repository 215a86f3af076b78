"""The viser 3D view, in headless Chromium: the robot's meshes drawn where it stands, the head
camera image in its panel, served on 127.0.0.1 only."""

from __future__ import annotations

import os
import shutil
import subprocess
import time

import numpy as np
import pytest

from humdex.runtime.command import IDLE_BODY

viser = pytest.importorskip("viser", reason="the 3D view needs viser (pip install viser)")

from humdex.viz.viewer import LiveViewer  # noqa: E402

STAND = np.concatenate([[0, 0, 0.79, 1, 0, 0, 0], IDLE_BODY[6:]])
CAMERA = np.zeros((120, 160, 3), np.uint8)
CAMERA[:, :80] = (0, 200, 0)


def _camera_pixels(image: np.ndarray) -> int:
    return int((np.abs(image - [0, 200, 0]).sum(axis=2) < 60).sum())  # the image's green half


def _screenshot(url: str, path, tmp_path, tries: int = 3) -> np.ndarray:
    """A screenshot of the page once it has everything (its camera panel is drawn): software
    WebGL on a loaded machine sometimes shoots before the last messages arrived."""
    from PIL import Image

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("needs Debian's chromium (apt-get install chromium)")
    image = np.zeros((1, 1, 3), int)
    for _ in range(tries):
        try:
            subprocess.run(
                [
                    exe,
                    "--headless=new",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--use-angle=swiftshader",
                    "--enable-unsafe-swiftshader",
                    "--window-size=1000,700",
                    "--virtual-time-budget=6000",
                    f"--screenshot={path}",
                    url,
                ],
                capture_output=True,
                timeout=90,
                env=dict(os.environ, HOME=str(tmp_path)),
            )
        except subprocess.TimeoutExpired:  # a stuck software-WebGL page: shoot it again
            continue
        image = np.asarray(Image.open(path).convert("RGB")).astype(int)
        if _camera_pixels(image) > 4000:
            break
    return image


def _loop():
    from humdex.assets import g1_joint_limits
    from humdex.mocap.synthetic import SyntheticOperator
    from humdex.teleop.loop import LoopConfig, TeleopLoop

    op = SyntheticOperator()
    loop = TeleopLoop(
        body_source=op,
        hand_source=op.hands,
        body_retarget=lambda f: IDLE_BODY,
        hand_retarget={"left": lambda k: np.zeros(20), "right": lambda k: np.zeros(20)},
        publish=lambda c: None,
        joint_limits=g1_joint_limits(),
        config=LoopConfig(auto_follow=True),
    )
    op._deliver(op.frame_at(9.0), time.monotonic())
    op.hands._deliver(op.hands_at(9.0), time.monotonic())
    return loop


def test_the_view_serves_on_loopback_and_poses_the_robot_from_real_ticks():
    loop = _loop()
    view = LiveViewer(
        port=0, loop=loop, robot_qpos=lambda: STAND, camera=lambda: CAMERA, hz=0
    ).start()
    try:
        listening = subprocess.run(["ss", "-ltn"], capture_output=True, text=True).stdout
        assert f"127.0.0.1:{view.port}" in listening and f"0.0.0.0:{view.port}" not in listening
        for _ in range(3):  # the operator, both hands and the timelines from real ticks
            view.update(loop.tick())
            view.refresh()
        assert len(view._history) == 3 and "Hz" in view.status.content
        assert len(view.robot.frames) > 20  # the G1's bodies that carry meshes
        pelvis = view.robot.frames[1]
        assert abs(pelvis.position[2] - 0.79) < 1e-6  # posed by forward kinematics
        assert view.image.image.shape == CAMERA.shape
    finally:
        view.stop()


@pytest.mark.skipif(
    os.environ.get("HUMDEX_BROWSER_TESTS") != "1",
    reason="headless Chromium's software WebGL sometimes shoots the page before it has drawn "
    "(a white page on a CI-like run): HUMDEX_BROWSER_TESTS=1 runs it",
)
def test_the_robot_and_the_camera_are_drawn(tmp_path):
    loop = _loop()
    view = LiveViewer(
        port=0, loop=loop, robot_qpos=lambda: STAND, camera=lambda: CAMERA, hz=0
    ).start()  # refreshed here: a page that stops changing, to shoot
    try:
        for _ in range(3):
            view.update(loop.tick())
            view.refresh()
        time.sleep(0.5)
        shown = _screenshot(view.url, tmp_path / "robot.png", tmp_path)
        for frame in view.robot.frames.values():
            frame.visible = False
        view.refresh()
        time.sleep(0.5)
        hidden = _screenshot(view.url, tmp_path / "hidden.png", tmp_path)
    finally:
        view.stop()
    # the robot stands at the origin, the middle of the default view: hiding its meshes
    # changes that spot, not the floor beside it (software WebGL differs a little per load)
    changed = np.abs(shown - hidden).sum(axis=2) > 100
    at_robot, beside = changed[200:420, 420:560].sum(), changed[200:420, 100:240].sum()
    assert at_robot > 1500 and at_robot > 5 * beside, (at_robot, beside)
    assert _camera_pixels(shown) > 4000  # the head camera panel holds the image
