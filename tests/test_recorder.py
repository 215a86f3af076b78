"""The recorder against a real redis-server and a real ZMQ camera stream: the 30 Hz sampler,
robot and human modes, key control, a real SIGKILL of a recorder child process, a full disk."""

from __future__ import annotations

import errno
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zmq
from PIL import Image

from conftest import free_port
from humdex.bus.camera_codec import encode_camera_message
from humdex.bus.redis_bus import RedisBus
from humdex.frames import RobotCommand, RobotState
from humdex.record import episode as ep
from humdex.record.cameras import CameraError, FileCamera, open_camera
from humdex.record.episode import DiskFullError, episode_state, list_episode_dirs, load_episode
from humdex.record.lerobot import LeRobotDataset, export_lerobot
from humdex.record.recorder import Recorder, RecorderConfig
from humdex.record.repair import repair_recording

W, H = 160, 120


def _jpeg(i: int) -> bytes:
    buf = io.BytesIO()
    Image.new("RGB", (W, H), (i % 256, (3 * i) % 256, 90)).save(buf, format="JPEG", quality=80)
    return buf.getvalue()


class Publishers:
    """The robot side: state/commands on Redis at 100 Hz, JPEGs on a ZMQ PUB socket at 30 Hz."""

    def __init__(self, redis_url: str, robot: bool = True):
        self.bus = RedisBus.from_url(redis_url)
        self.endpoint = f"tcp://127.0.0.1:{free_port()}"
        self.sock = zmq.Context.instance().socket(zmq.PUB)
        self.sock.bind(self.endpoint)
        self.sent: set[bytes] = set()
        self.robot = robot
        self.stop = threading.Event()
        self.threads = [
            threading.Thread(target=self._bus, daemon=True),
            threading.Thread(target=self._camera, daemon=True),
        ]
        for t in self.threads:
            t.start()

    def _bus(self):
        k = 0
        while not self.stop.is_set():
            body = np.full(35, 0.001 * k)
            hands = {"left": np.full(20, 0.01), "right": np.full(20, -0.01)}
            self.bus.publish_command(RobotCommand(0.0, body, hands))
            if self.robot:
                self.bus.publish_state(RobotState(0.0, np.full(34, 0.002 * k), hands))
            self.bus.set_raw(
                "hand_tracking_left_unitree_g1_with_hands",
                json.dumps({"is_active": True, "timestamp": int(time.time() * 1000)}),
            )
            k += 1
            time.sleep(0.01)

    def _camera(self):
        i, t0 = 0, time.monotonic()
        while not self.stop.is_set():
            jpeg = _jpeg(i)
            self.sent.add(jpeg)
            self.sock.send(encode_camera_message(W, H, jpeg))
            i += 1
            time.sleep(max(0.0, t0 + i / 30 - time.monotonic()))

    def close(self):
        self.stop.set()
        for t in self.threads:
            t.join(2)
        self.sock.close()
        self.bus.close()


@pytest.fixture
def publishers(redis_server):
    pubs = Publishers(redis_server.url)
    time.sleep(0.2)
    yield pubs
    pubs.close()


def _recorder(tmp_path, redis_url, camera, mode="robot"):
    config = RecorderConfig(
        mode=mode, redis=redis_url, out=str(tmp_path / "rec"), task="wave", input={"kind": "none"}
    )
    return Recorder(config, RedisBus.from_url(redis_url), camera, status_stream=io.StringIO())


def test_robot_mode_30hz_episodes_with_every_stamp(tmp_path, redis_server, publishers):
    camera = open_camera(publishers.endpoint)
    try:
        summary = _recorder(tmp_path, redis_server.url, camera).run(episodes=2, episode_seconds=1.0)
    finally:
        camera.close()
    assert [p.name for p in summary.saved] == ["episode_0000", "episode_0001"]
    episode = load_episode(summary.saved[1])
    assert len(episode) == 30 and episode.task == "wave"
    first = episode.frames[0]
    for name in (
        "t_img",
        "t_record_ms",
        "state_body",
        "t_state",
        "action_body",
        "t_action",
        "state_wuji_hand_left",
        "t_state_wuji_hand_right",
        "action_wuji_qpos_target_right",
        "t_action_wuji_hand_left",
        "hand_tracking_left",
        "t_hand_tracking_left",
    ):
        assert first[name] is not None, name
    assert first["hand_tracking_right"] is None  # never published: recorded as absent
    assert episode.vector("state_body").shape == (30, 34)
    assert episode.vector("action_neck").shape == (30, 2)  # HumDex's converter reads it
    # record times on the 30 Hz deadline grid (generous bounds: the CI machine is shared)
    dt = np.diff(episode.stamps("t_record_mono_ms"))
    assert abs(np.median(dt) - 1000 / 30) < 2.0 and dt.max() < 1000 / 30 + 25
    assert episode.info["recorder"]["dropped_ticks"] == 0
    # JPEG bytes stored as they arrived, no re-encode; staleness auditable from the stamps
    for i in range(30):
        assert episode.image_bytes(i) in publishers.sent
    age = episode.stamps("t_record_ms") - episode.stamps("t_state")
    assert (age >= 0).all() and np.median(age) < 100


def test_human_mode_raw_camera_is_encoded_off_thread_and_exports(tmp_path, redis_server):
    import av

    pubs = Publishers(redis_server.url, robot=False)
    video = tmp_path / "operator.mp4"
    with av.open(str(video), "w") as c:
        s = c.add_stream("libx264", rate=30)
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        for i in range(10):
            frame = av.VideoFrame.from_ndarray(np.full((H, W, 3), 20 * i, np.uint8), format="rgb24")
            for p in s.encode(frame):
                c.mux(p)
        for p in s.encode(None):
            c.mux(p)
    try:
        time.sleep(0.2)
        rec = _recorder(tmp_path, redis_server.url, FileCamera(video), mode="human")
        summary = rec.run(episodes=1, episode_seconds=0.5)
    finally:
        pubs.close()
    episode = load_episode(summary.saved[0])
    assert len(episode) == 15 and episode.info["mode"] == "human"
    assert "state_body" not in episode.frames[0]
    assert episode.image_bytes(0)[:2] == b"\xff\xd8"
    assert episode.vector("action_wuji_qpos_target_left").shape == (15, 20)
    export_lerobot(tmp_path / "rec", tmp_path / "ds", human=True, progress=False, log=lambda m: 0)
    assert LeRobotDataset(tmp_path / "ds").episode(0).length == 14


def _journal_lines(path: Path) -> int:
    try:
        return (path / ep.JOURNAL_FILE).read_bytes().count(b"\n") - 1
    except FileNotFoundError:
        return 0


def _wait(predicate, timeout=15.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError("timed out")


def test_keys_then_sigkill_leaves_saved_episodes_and_a_repairable_one(
    tmp_path, redis_server, publishers
):
    out = tmp_path / "rec"
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "humdex",
            "record",
            "--robot-data",
            "--redis",
            redis_server.url,
            "--camera",
            publishers.endpoint,
            "--out",
            str(out),
            "--task",
            "pick",
            "--quiet",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:

        def press(key: bytes):
            child.stdin.write(key)
            child.stdin.flush()

        _wait(lambda: out.exists() or child.poll() is not None, 30)  # the recorder is up
        assert child.poll() is None, child.stderr.read().decode()
        press(b"r")
        _wait(lambda: _journal_lines(out / "episode_0000") >= 10)
        press(b"r")  # stop: episode 0 complete
        _wait(lambda: episode_state(out / "episode_0000") == "complete")
        press(b"r")
        _wait(lambda: _journal_lines(out / "episode_0001") >= 3)
        press(b"d")  # discard
        _wait(lambda: not (out / "episode_0001").exists())
        press(b" ")  # teleop's e-stop key: never a recording key, only a hint
        press(b"r")
        _wait(lambda: len(list_episode_dirs(out)) == 2)
        started = list_episode_dirs(out)[-1]
        _wait(lambda: _journal_lines(started) >= 12)
        child.send_signal(signal.SIGKILL)
        child.wait(5)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    assert "teleop's e-stop, not a recording key" in child.stderr.read().decode()
    assert len(load_episode(out / "episode_0000")) >= 10
    assert episode_state(started) == "interrupted"
    results = {r.episode: r for r in repair_recording(out)}
    assert results[started.name].after == "complete" and results[started.name].frames >= 12
    assert len(load_episode(started)) >= 12


def test_full_disk_stops_recording_with_clear_message(
    tmp_path, redis_server, publishers, monkeypatch
):
    real = ep._os_write
    calls = {"n": 0}

    def filling(fd, data):
        calls["n"] += 1
        if calls["n"] > 40:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    camera = open_camera(publishers.endpoint)
    monkeypatch.setattr(ep, "_os_write", filling)
    try:
        with pytest.raises(DiskFullError, match=r"disk full .*episode_0000 \(\d+ frames kept\)"):
            _recorder(tmp_path, redis_server.url, camera).run(episodes=1, episode_seconds=5)
    finally:
        camera.close()
    monkeypatch.setattr(ep, "_os_write", real)
    path = tmp_path / "rec" / "episode_0000"
    kept = len(ep.read_journal(path).frames)
    assert kept >= 15
    assert repair_recording(tmp_path / "rec")[0].frames == kept


def test_bad_camera_and_unreachable_redis_are_one_line_errors(tmp_path, redis_server):
    with pytest.raises(CameraError, match="pyrealsense2"):
        open_camera("realsense")
    for args in (["--camera", "nowhere"], ["--redis", f"redis://127.0.0.1:{free_port()}/0"]):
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
                "--keys",
                "none",
                *args,
            ],
            capture_output=True,
            text=True,
            timeout=60,
            stdin=subprocess.DEVNULL,
        )
        assert res.returncode == 2, res.stderr
        assert res.stderr.startswith("humdex: error: ") and "Traceback" not in res.stderr


def test_sigterm_closes_the_running_episode(tmp_path, redis_server, publishers):
    out = tmp_path / "rec"
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "humdex",
            "record",
            "--redis",
            redis_server.url,
            "--camera",
            publishers.endpoint,
            "--out",
            str(out),
            "--episode-seconds",
            "60",
            "--quiet",
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        _wait(lambda: _journal_lines(out / "episode_0000") >= 10, 30)
        child.send_signal(signal.SIGTERM)
        assert child.wait(10) == 0
    finally:
        if child.poll() is None:
            child.kill()
    assert episode_state(out / "episode_0000") == "complete"
    assert len(load_episode(out / "episode_0000")) >= 10


class _PushedCamera:
    """A camera whose frames the test pushes (real FrameBuffer, real arrival stamps)."""

    def __init__(self):
        from humdex.bus.camera import FrameBuffer

        self.buffer = FrameBuffer(depth=8)
        self.jpeg = _jpeg(0)

    def push(self):
        return self.buffer.push(W, H, jpeg=self.jpeg)

    def latest(self):
        return self.buffer.latest()

    def next_after(self, seq):
        return self.buffer.next_after(seq)

    def wait_after(self, seq, timeout_s):
        return self.buffer.wait_after(seq, timeout_s)


def test_camera_paced_clock_records_each_frame_once_and_counts_stalls():
    from humdex.record.pacing import CameraPacedClock

    period = 1 / 30
    camera = _PushedCamera()
    clock = CameraPacedClock(camera, fps=30)
    camera.push()
    first = clock.wait()
    assert first.frame.seq == 1 and not first.stalled and first.slot == first.frame.t_mono
    # the recorder falls behind while three frames arrive on time: it catches up slot by slot
    # from the buffer, each frame in its own slot, none skipped or repeated
    for _ in range(3):
        time.sleep(period)
        camera.push()
    ticks = [clock.wait() for _ in range(3)]
    assert [t.frame.seq for t in ticks] == [2, 3, 4] and not any(t.stalled for t in ticks)
    slots = np.diff([first.slot] + [t.slot for t in ticks])
    assert np.allclose(slots, period, atol=0.03 * period + 1e-9)  # the grid, slewed <= 3%
    # the camera goes silent: stall ticks fill the slots, 3/4 period after each, last image
    stall1, stall2 = clock.wait(), clock.wait()
    assert stall1.stalled and stall2.stalled and stall1.frame.seq == stall2.frame.seq == 4
    assert stall1.t_trigger == pytest.approx(stall1.slot + 0.75 * period)
    assert stall2.slot - stall1.slot == pytest.approx(period)
    # the camera comes back: the grid re-anchors on the new frame's arrival
    threading.Timer(0.01, camera.push).start()  # before the next stall deadline
    back = clock.wait()
    assert back.frame.seq == 5 and not back.stalled
    assert back.t_trigger == pytest.approx(camera.latest().t_mono)
    # a burst of two frames, then a gap: the second fills the next slot, no stall, no skip
    camera.push()
    camera.push()
    burst = [clock.wait(), clock.wait()]
    assert [t.frame.seq for t in burst] == [6, 7] and not any(t.stalled for t in burst)


def test_a_recorder_woken_late_grants_the_camera_a_grace_before_a_stall():
    """A pause of the whole machine holds up the recorder and the camera's frame alike: a frame
    stamped after the stall deadline but found when the recorder wakes (late) fills its slot; a
    camera that really is silent still stalls, `grace` after the late wake-up."""
    from humdex.record.pacing import CameraPacedClock

    period = 1 / 30
    camera = _PushedCamera()
    clock = CameraPacedClock(camera, fps=30)
    camera.push()
    assert clock.wait().frame.seq == 1
    time.sleep(2.2 * period)  # past slot 2's stall deadline (1.75 periods after the first)
    camera.push()  # arrived after that deadline, before the recorder ran again
    tick = clock.wait()
    assert not tick.stalled and tick.frame.seq == 2
    time.sleep(2.2 * period)
    woke = time.monotonic()
    stall = clock.wait()
    assert stall.stalled and stall.frame.seq == 2
    assert time.monotonic() - woke >= 0.9 * clock.grace


def test_slow_camera_keeps_the_30hz_timebase_with_counted_stalls(tmp_path, redis_server):
    """A 20 Hz camera: slots stay 30 Hz (the dataset's timebase), each frame recorded once,
    the slots without a frame counted as camera stalls."""
    episode = _record_pushed(tmp_path, redis_server, camera_hz=20.0, seconds=1.5)
    stalled = np.array([f["camera_stalled"] for f in episode.frames])
    seqs = np.array([f["camera_seq"] for f in episode.frames])[~stalled]
    assert (np.diff(seqs) == 1).all()  # every camera frame once, in order
    assert 0.2 < stalled.mean() < 0.45  # about 1 slot in 3 has no frame
    info = episode.info["recorder"]
    assert info["camera_stall_ticks"] == stalled.sum() and info["duplicate_images"] == 0
    slots = np.diff(episode.stamps("t_slot_mono_ms"))
    assert np.allclose(slots, 1000 / 30, atol=0.04 * 1000 / 30)  # the grid, not 50 ms
    span = np.ptp(episode.stamps("t_record_mono_ms")) / (len(episode) - 1)
    assert abs(span - 1000 / 30) < 3  # record times: 30 per second on average


def _record_pushed(tmp_path, redis_server, camera_hz: float, seconds: float):
    bus = RedisBus.from_url(redis_server.url)
    hands = {"left": np.zeros(20), "right": np.zeros(20)}
    bus.publish_command(RobotCommand(0.0, np.zeros(35), hands))
    bus.publish_state(RobotState(0.0, np.zeros(34), hands))
    camera = _PushedCamera()
    stop = threading.Event()

    def stream():
        t0, k = time.monotonic(), 0
        while not stop.is_set():
            camera.push()
            k += 1
            time.sleep(max(0.0, t0 + k / camera_hz - time.monotonic()))

    feeder = threading.Thread(target=stream, daemon=True)
    feeder.start()
    try:
        summary = _recorder(tmp_path, redis_server.url, camera).run(
            episodes=1, episode_seconds=seconds
        )
    finally:
        stop.set()
        feeder.join(2)
        bus.close()
    return load_episode(summary.saved[0])


def test_drifting_camera_clock_is_recorded_without_duplicates_or_skips(tmp_path, redis_server):
    """A camera 1% fast (its own free-running clock): every frame is recorded exactly once."""
    episode = _record_pushed(tmp_path, redis_server, camera_hz=30.3, seconds=2.0)
    seqs = np.array([f["camera_seq"] for f in episode.frames])
    assert len(seqs) == 60 and (np.diff(seqs) == 1).all()
    info = episode.info["recorder"]
    assert info["duplicate_images"] == info["skipped_images"] == info["camera_stall_ticks"] == 0
    assert not any(f["camera_stalled"] for f in episode.frames)
    assert info["camera_fps_measured"] == pytest.approx(30.3, rel=0.05)


def test_frame_buffer_gives_the_oldest_new_frame_and_wakes_on_arrival():
    from humdex.bus.camera import FrameBuffer

    buffer = FrameBuffer(depth=3)
    assert buffer.latest() is None and buffer.wait_after(None, 0.0) is None
    for _ in range(4):
        buffer.push(W, H, jpeg=b"")
    assert buffer.next_after(1).seq == 2  # frame 1 fell out of the depth-3 buffer
    assert buffer.next_after(2).seq == 3 and buffer.next_after(3).seq == 4
    assert buffer.next_after(4).seq == 4  # nothing new: the latest again
    assert buffer.next_after(None).seq == 4 and buffer.latest().seq == 4
    t = time.monotonic()
    assert buffer.wait_after(4, 0.05) is None and time.monotonic() - t >= 0.05
    threading.Timer(0.02, lambda: buffer.push(W, H, jpeg=b"")).start()
    frame = buffer.wait_after(4, 5.0)
    assert frame.seq == 5 and frame.t_mono <= time.monotonic()
