"""`humdex replay`: a recorded episode played on a robot over a real redis-server through
teleop's safety (start from the measured pose, ramp, rate limits, e-stop key), and motions."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from humdex.bus.redis_bus import RedisBus
from humdex.errors import ParseError
from humdex.frames import RobotState
from humdex.record.episode import EpisodeWriter
from humdex.teleop.playback import load_playback
from humdex.teleop.state_machine import IDLE_BODY

JOINT = 6 + 18  # the left elbow's entry in the 35-D command
FPS = 30.0


def _episode(path, seconds: float = 3.0, target: float = 1.0) -> np.ndarray:
    body = IDLE_BODY.copy()
    body[JOINT] = target
    writer = EpisodeWriter(path, {"fps": FPS, "task": "reach", "mode": "robot"})
    for i in range(int(seconds * FPS)):
        writer.add_frame({"action_body": body.tolist(), "t_action": 0, "stale": []})
    writer.close()
    return body


def test_an_episode_plays_from_the_measured_pose_ramped_limited_and_e_stopped(
        tmp_path, redis_server):
    episode = tmp_path / "episode_0000"
    wanted = _episode(episode)
    measured = IDLE_BODY.copy()
    measured[JOINT] = -0.3  # the robot's arm is somewhere else when the replay starts
    fifo = tmp_path / "pedal"
    os.mkfifo(fifo)
    (tmp_path / "teleop.yaml").write_text("loop:\n  ramp_s: 0.5\n")
    bus = RedisBus.from_url(redis_server.url)
    stop = threading.Event()
    sent: dict[int, np.ndarray] = {}

    def robot():  # a robot that stays where it is and reports it; and a tap on the commands
        state = np.concatenate([[0, 0, 0], measured[3:5], measured[6:]])
        while not stop.is_set():
            bus.publish_state(RobotState(time.time(), state, {}))
            sample = bus.read_command()
            if sample.body is not None:
                sent.setdefault(sample.body_stamp_ms, sample.body)
            time.sleep(0.002)

    tap = threading.Thread(target=robot, daemon=True)
    tap.start()
    time.sleep(0.1)
    child = subprocess.Popen(
        [sys.executable, "-m", "humdex", "replay", str(episode), "--robot", redis_server.url,
         "--follow", "--seconds", "6", "--config", str(tmp_path / "teleop.yaml"),
         "--key-device", str(fifo)], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    pedal = os.open(fifo, os.O_WRONLY)  # blocks until the replay has opened its key device
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not any(
                abs(b[JOINT] - wanted[JOINT]) < 1e-6 for b in sent.values()):
            time.sleep(0.02)
        time.sleep(0.3)
        os.write(pedal, struct.pack("llHHi", 0, 0, 1, 57, 1))  # KEY_SPACE: e-stop
        out, err = child.communicate(timeout=30)
    finally:
        os.close(pedal)
        stop.set()
        tap.join(2)
        bus.close()
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["started_from"] == "robot state"
    assert "playing episode episode_0000: 90 actions, 3.0 s" in err
    stamps = sorted(sent)
    elbow = np.array([sent[s][JOINT] for s in stamps])
    # the first command is where the arm is, then a ramp without a step beyond the rate limit
    assert abs(elbow[0] - measured[JOINT]) < 0.05
    assert np.isclose(elbow, wanted[JOINT], atol=1e-6).any()
    reached = int(np.argmax(np.isclose(elbow, wanted[JOINT], atol=1e-6)))
    dt = np.diff(np.array(stamps[: reached + 1], dtype=float)) / 1000
    assert np.all(np.abs(np.diff(elbow[: reached + 1])) <= 4.0 * np.maximum(dt, 0.01) + 0.02)
    # the pedal's e-stop sends the default pose at once, as in teleop
    assert summary["loop"]["faults"].get("estop") == 1
    assert np.isclose(elbow[-1], IDLE_BODY[JOINT], atol=1e-6)
    after = np.flatnonzero(np.isclose(elbow, IDLE_BODY[JOINT], atol=1e-6))
    assert after.size and after[0] > reached


def test_replay_takes_retarget_output_and_refuses_what_it_cannot_play(tmp_path, shared):
    from humdex.cli import main

    bvh = shared("data", "mocap", "bandai1_bow_active_001.bvh")
    motion = tmp_path / "bow.npz"
    assert main(["retarget", "body", str(bvh), "--out", str(motion)]) == 0
    playback = load_playback(motion)
    assert playback.body.shape[1] == 35 and not playback.hands
    assert np.isclose(playback.seconds, np.load(motion)["timestamps"][-1])
    for bad in (tmp_path / "nothing", tmp_path / "empty"):
        if bad.name == "empty":
            bad.mkdir()
        with pytest.raises(ParseError):
            load_playback(bad)
    res = subprocess.run([sys.executable, "-m", "humdex", "replay", str(tmp_path / "nothing")],
                         capture_output=True, text=True, timeout=60, check=False)
    assert res.returncode == 2 and res.stderr.startswith("humdex: error: nothing to replay")
