"""The recorder never records a stale value as fresh, never waits silently for a camera, can be
driven by scripts, and shares one key scheme with teleop (real redis-server, real ZMQ)."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from humdex.bus.redis_bus import RedisBus
from humdex.errors import ConfigError
from humdex.record.cameras import CameraError
from humdex.record.episode import episode_state, list_episode_dirs, load_episode
from humdex.record.input import InputConfig, KeyboardInput
from humdex.record.pacing import Tick
from humdex.record.recorder import Recorder, RecorderConfig, control_key
from humdex.teleop.keys import ESTOP_TERMINAL, KeyConfig
from test_recorder import _journal_lines, _jpeg, _PushedCamera, _wait, publishers  # noqa: F401


def _now_ms() -> int:
    return int(time.time() * 1000)


def _publish(bus: RedisBus, action_age_ms: int = 0, state_age_ms: int = 0) -> None:
    now = _now_ms()
    bus.set_raw("action_body_unitree_g1_with_hands", json.dumps([0.0] * 35))
    bus.set_raw("t_action", json.dumps(now - action_age_ms))
    bus.set_raw("state_body_unitree_g1_with_hands", json.dumps([0.0] * 34))
    bus.set_raw("t_state", json.dumps(now - state_age_ms))


def _tick(camera: _PushedCamera, stalled: bool = False) -> Tick:
    if not stalled:
        camera.push()
    frame = camera.latest()
    now = time.monotonic()
    return Tick(now, now, 0.0, frame, stalled=stalled)


def _make(tmp_path, url, source, **config) -> tuple[Recorder, io.StringIO]:
    out = io.StringIO()
    cfg = RecorderConfig(redis=url, out=str(tmp_path / "rec"), input={"kind": "none"}, **config)
    return Recorder(cfg, RedisBus.from_url(url), source, status_stream=out), out


def test_stale_action_refuses_the_start_once_and_stale_slots_are_counted(tmp_path, redis_server):
    bus = RedisBus.from_url(redis_server.url)
    camera = _PushedCamera()
    recorder, said = _make(tmp_path, redis_server.url, camera)
    _publish(bus, action_age_ms=351_190)  # left by a teleop session that ended minutes ago
    recorder.request("start")
    for _ in range(5):
        recorder.tick(_tick(camera))
    assert not recorder.recording
    refusals = [line for line in said.getvalue().splitlines() if line.startswith("not starting")]
    assert len(refusals) == 1, said.getvalue()  # said once, not every tick
    assert "action_body is 351.2 s old (limit 500 ms)" in refusals[0]
    assert "action_body is 351" in recorder.status_line()

    _publish(bus)  # fresh values: the pending start goes ahead by itself
    recorder.tick(_tick(camera))
    assert recorder.recording
    for _ in range(4):
        _publish(bus)
        recorder.tick(_tick(camera))
    for _ in range(3):  # the robot's state stops updating mid-episode
        _publish(bus, state_age_ms=2_000)
        recorder.tick(_tick(camera))
    recorder.close()
    episode = load_episode(tmp_path / "rec" / "episode_0000")
    assert len(episode) == 8
    assert [f["stale"] for f in episode.frames] == [[]] * 5 + [["state_body"]] * 3
    assert episode.info["recorder"]["stale_frames"] == 3
    assert episode.info["recorder"]["stale_slots"] == {"state_body": 3}
    assert episode.info["camera"] == {"source": "tcp://127.0.0.1:5555", "role": "robot head camera"}
    bus.close()


def test_a_repeated_camera_image_goes_stale_like_any_value(tmp_path, redis_server):
    bus = RedisBus.from_url(redis_server.url)
    camera = _PushedCamera()
    recorder, _ = _make(tmp_path, redis_server.url, camera, max_age_ms=100)
    _publish(bus)
    recorder.request("start")
    recorder.tick(_tick(camera))
    time.sleep(0.25)
    _publish(bus)
    recorder.tick(_tick(camera, stalled=True))  # the last image again, 250 ms old
    recorder.close()
    episode = load_episode(tmp_path / "rec" / "episode_0000")
    assert [f["stale"] for f in episode.frames] == [[], ["camera"]]
    bus.close()


def test_no_camera_frame_warns_then_gives_up_keeping_the_episode(tmp_path, redis_server):
    bus = RedisBus.from_url(redis_server.url)
    _publish(bus)
    camera = _PushedCamera()
    stop = threading.Event()

    def stream():  # 20 frames, then the camera dies
        for _ in range(20):
            _publish(bus)
            camera.push()
            time.sleep(1 / 30)
        stop.set()

    feeder = threading.Thread(target=stream, daemon=True)
    recorder, said = _make(
        tmp_path, redis_server.url, camera, camera_warn_s=0.3, camera_timeout_s=1.0
    )
    feeder.start()
    with pytest.raises(
        CameraError,
        match=r"no frame from the robot head camera "
        r"tcp://127\.0\.0\.1:5555 for 1 s.*--camera",
    ):
        recorder.run(episodes=1, episode_seconds=30)
    feeder.join(2)
    assert "warning: no frame from the robot head camera" in said.getvalue()
    path = tmp_path / "rec" / "episode_0000"
    assert episode_state(path) == "complete" and len(load_episode(path)) >= 15
    bus.close()


def test_a_camera_that_never_delivers_is_named_not_waited_for(tmp_path, redis_server):
    recorder, said = _make(
        tmp_path,
        redis_server.url,
        _PushedCamera(),
        mode="human",
        camera="tcp://127.0.0.1:5999",
        camera_warn_s=0.2,
        camera_timeout_s=0.6,
    )
    with pytest.raises(CameraError, match=r"operator camera tcp://127\.0\.0\.1:5999"):
        recorder.run(episodes=1, episode_seconds=1)
    assert "warning: no frame from the operator camera" in said.getvalue()


def test_operator_and_robot_cameras_never_share_a_default(tmp_path, redis_server):
    robot, human = RecorderConfig(mode="robot"), RecorderConfig(mode="human")
    assert robot.camera_source() == "tcp://127.0.0.1:5555"
    assert human.camera_source() == "realsense"
    # human data without --camera asks for the operator's RealSense, never the robot's stream
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "humdex",
            "record",
            "--human-data",
            "--keys",
            "none",
            "--redis",
            redis_server.url,
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 2 and res.stderr.startswith("humdex: error: ")
    assert "RealSense" in res.stderr or "realsense" in res.stderr.lower()


def test_without_a_terminal_the_keyboard_mode_says_so(tmp_path, redis_server):
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "humdex",
            "record",
            "--redis",
            redis_server.url,
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 2, res.stderr
    assert res.stderr.startswith("humdex: error: no terminal for the record keys")
    assert "--keys none" in res.stderr and control_key() in res.stderr


def test_scripts_start_and_stop_episodes_by_redis_key_and_signal(
    tmp_path,
    redis_server,
    publishers,  # noqa: F811 - the fixture imported from test_recorder
):
    out = tmp_path / "rec"
    control = RedisBus.from_url(redis_server.url)
    control.client.rpush(control_key(), "start")  # left from before: not a request
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "humdex",
            "record",
            "--keys",
            "none",
            "--redis",
            redis_server.url,
            "--camera",
            publishers.endpoint,
            "--out",
            str(out),
            "--quiet",
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        _wait(lambda: out.exists() or child.poll() is not None, 30)
        time.sleep(1.0)
        assert not list_episode_dirs(out)
        control.client.rpush(control_key(), "stop", "start")
        _wait(lambda: _journal_lines(out / "episode_0000") >= 10, 30)
        control.client.rpush(control_key(), "stop")
        _wait(lambda: episode_state(out / "episode_0000") == "complete")
        child.send_signal(signal.SIGUSR1)
        _wait(lambda: _journal_lines(out / "episode_0001") >= 10)
        child.send_signal(signal.SIGUSR1)
        _wait(lambda: episode_state(out / "episode_0001") == "complete")
        control.client.rpush(control_key(), "quit")
        assert child.wait(15) == 0, child.stderr.read().decode()
    finally:
        if child.poll() is None:
            child.kill()
        control.close()
    assert len(list_episode_dirs(out)) == 2


def test_one_key_scheme_the_estop_key_is_never_a_recording_key():
    record_keys = {k for ks in InputConfig().keys.values() for k in ks}
    teleop = KeyConfig().terminal
    assert {k for k, a in teleop.items() if a == "estop"} >= ESTOP_TERMINAL
    assert not record_keys & ESTOP_TERMINAL
    assert not {k for k, a in teleop.items() if a == "estop"} & record_keys
    with pytest.raises(ConfigError, match="teleop e-stop keys"):
        InputConfig(keys={"toggle": [" "], "discard": ["d"], "quit": ["q"]})
    with pytest.raises(ConfigError, match="teleop e-stop keys"):
        InputConfig(codes={"toggle": ["KEY_SPACE"]})
    with pytest.raises(ConfigError, match="recording keys"):
        KeyConfig(terminal={"r": "estop", "q": "quit"})
    read, write = os.pipe()
    try:
        keys = KeyboardInput(InputConfig().keys, stream=os.fdopen(read, "rb", buffering=0))
        os.write(write, b" rdq")
        time.sleep(0.05)
        assert keys.poll() == ["estop_key", "toggle", "discard", "quit"]
    finally:
        os.close(write)
