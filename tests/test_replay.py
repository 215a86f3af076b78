"""`humdex replay`: a recorded episode played on a robot over a real redis-server through
teleop's safety (start from the measured pose, ramp, rate limits, e-stop key), and motions."""

from __future__ import annotations

import json
import os
import signal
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
from humdex.runtime.command import IDLE_BODY
from humdex.teleop.playback import load_playback

JOINT = 6 + 18  # the left elbow's entry in the 35-D command
FPS = 30.0


def _episode(path, seconds: float = 3.0, target: float = 1.0) -> np.ndarray:
    body = IDLE_BODY.copy()
    body[JOINT] = target
    writer = EpisodeWriter(path, {"fps": FPS, "task": "reach", "mode": "robot"})
    for _ in range(int(seconds * FPS)):
        writer.add_frame({"action_body": body.tolist(), "t_action": 0, "stale": []})
    writer.close()
    return body


def test_an_episode_plays_from_the_measured_pose_ramped_limited_and_e_stopped(
    tmp_path, redis_server
):
    episode = tmp_path / "episode_0000"
    wanted = _episode(episode, seconds=10.0)  # still playing when the e-stop comes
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
        [
            sys.executable,
            "-m",
            "humdex",
            "replay",
            str(episode),
            "--robot",
            redis_server.url,
            "--follow",
            "--seconds",
            "14",
            "--config",
            str(tmp_path / "teleop.yaml"),
            "--key-device",
            str(fifo),
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    pedal = os.open(fifo, os.O_WRONLY)  # blocks until the replay has opened its key device
    try:
        deadline = time.monotonic() + 30
        while (
            time.monotonic() < deadline
            and child.poll() is None
            and not any(abs(b[JOINT] - wanted[JOINT]) < 1e-6 for b in list(sent.values()))
        ):
            time.sleep(0.02)
        assert child.poll() is None, child.stderr.read()
        time.sleep(0.3)
        os.write(pedal, struct.pack("llHHi", 0, 0, 1, 57, 1))  # KEY_SPACE: e-stop
        time.sleep(0.5)
        child.send_signal(signal.SIGTERM)  # ends like Ctrl-C: the summary is still printed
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
    assert summary["fell"] is False and summary["robot_states_seen"] > 50  # teleop over Redis
    assert "playing episode episode_0000: 300 actions, 10.0 s" in err
    stamps = sorted(sent)
    elbow = np.array([sent[s][JOINT] for s in stamps])
    # the first command is where the arm is, then a ramp without a step beyond the rate limit
    assert abs(elbow[0] - measured[JOINT]) < 0.05
    assert np.isclose(elbow, wanted[JOINT], atol=1e-6).any()
    reached = int(np.argmax(np.isclose(elbow, wanted[JOINT], atol=1e-6)))
    dt = np.diff(np.array(stamps[: reached + 1], dtype=float)) / 1000
    assert np.all(np.abs(np.diff(elbow[: reached + 1])) <= 4.0 * np.maximum(dt, 0.01) + 0.02)
    # the pedal's e-stop sends the default pose at once (no ramp), as in teleop
    assert summary["loop"]["faults"].get("estop") == 1
    assert np.isclose(elbow[-1], IDLE_BODY[JOINT], atol=1e-6)
    after = np.flatnonzero(np.isclose(elbow, IDLE_BODY[JOINT], atol=1e-6))
    assert after.size and after[0] > reached
    assert np.isclose(elbow[after[0] - 1], wanted[JOINT], atol=1e-6)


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
    res = subprocess.run(
        [sys.executable, "-m", "humdex", "replay", str(tmp_path / "nothing")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert res.returncode == 2 and res.stderr.startswith("humdex: error: nothing to replay")


def test_bus_outcome_sees_a_fall_and_the_tracking_error(redis_server):
    from humdex.frames import RobotCommand
    from humdex.robots.outcome import BusOutcome

    bus = RedisBus.from_url(redis_server.url)
    outcome = BusOutcome(RedisBus.from_url(redis_server.url))
    assert outcome.summary()["fell"] is None  # no robot state seen: unknown, not "stood"
    command = IDLE_BODY.copy()
    bus.publish_command(RobotCommand(time.time(), command))
    state = np.concatenate([[0, 0, 0], [0.0, 0.0], command[6:] + 0.1])  # 0.1 rad behind
    for _ in range(3):
        bus.publish_state(RobotState(time.time(), state, {}))
        outcome.sample()
    assert outcome.summary()["fell"] is False
    state[4] = 1.3  # pitched forward past the tilt limit
    bus.publish_state(RobotState(time.time(), state, {}))
    outcome.sample()
    summary = outcome.summary()
    assert summary["fell"] is True and summary["robot_states_seen"] == 4
    assert np.isclose(summary["joint_tracking_error_rad"]["mean"], 0.1, atol=1e-6)
    bus.publish_state(
        RobotState(time.time() - 5, state, {}), stamp_ms=int(time.time() * 1000) - 5000
    )
    outcome.sample()  # a stale state is not the robot now
    assert outcome.summary()["robot_states_seen"] == 4
    bus.close()
    outcome.bus.close()
