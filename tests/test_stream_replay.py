"""`humdex mocap replay`: a BVH file played as each vendor stream over real loopback sockets,
received by the live sources (what a user does to check a setup without the suit), and a teleop
session driven through it end to end."""

import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import free_port
from humdex.mocap.axis import AXIS_NEURON_JOINTS, builtin_skeleton, bvh_text
from humdex.mocap.bvh import load_bvh_motion
from humdex.mocap.stream_replay import StreamReplayer, receiver_uri
from humdex.teleop.sources import open_body_source


def axis_motion_file(tmp_path, frames=120):
    """An Axis Neuron-skeleton BVH (rest pose = T-pose) whose arms and knees move."""
    names = [j[0] for j in AXIS_NEURON_JOINTS]
    skel = builtin_skeleton(displacement=False)
    t = np.arange(frames) / 60.0
    rows = np.zeros((frames, 180))
    rows[:, 1] = 95.0 + 2.0 * np.sin(t)
    for name, amp in (("LeftArm", 40.0), ("RightArm", -40.0), ("LeftForeArm", 30.0)):
        rows[:, 3 + 3 * names.index(name) + 2] = amp * np.sin(2 * t)  # Zrotation: raise/lower
    rows[:, 3 + 3 * names.index("LeftLeg") + 1] = 20.0 * (1 - np.cos(t))  # Xrotation: knee bend
    path = tmp_path / "axis_take.bvh"
    path.write_text(bvh_text(skel, rows))
    return path


def _receive(uri, path, seconds=1.5, speed=2.0):
    """Replay `path` as `uri` to a live source on loopback; (source, replay stats)."""
    replayer = StreamReplayer(path, uri, speed=speed, tpose_s=0.1)
    tcp = uri.startswith("axis://")
    thread = threading.Thread(target=replayer.run, kwargs={"seconds": seconds + 1}, daemon=True)
    src = open_body_source(receiver_uri(uri, path))
    if tcp:  # the replayer is the server, as Axis is: it listens first
        thread.start()
        time.sleep(0.2)
        src.start()
    else:
        src.start()
        thread.start()
    try:
        thread.join(seconds + 3)
        time.sleep(0.1)
    finally:
        replayer.stop()
        src.stop()
    return src, replayer.stats


@pytest.mark.parametrize("scheme", ["xsens", "rokoko", "axis+udp", "axis"])
def test_replayed_file_arrives_as_the_files_frames(tmp_path, scheme):
    path = axis_motion_file(tmp_path)
    motion = load_bvh_motion(path)
    uri = f"{scheme}://127.0.0.1:{free_port()}"
    src, stats = _receive(uri, path)
    assert stats.frames == len(motion) and stats.lead_in > 0
    assert src.health.malformed == 0, src.health.errors
    # UDP: all of them on an idle loopback; TCP: frames read together are superseded by the newest
    assert src.health.received >= (0.9 if scheme != "axis" else 0.2) * (
        stats.frames + stats.lead_in
    )
    last = src.latest().value
    both = last.present & motion.present
    np.testing.assert_allclose(last.positions[both], motion.positions[-1][both], atol=1e-5)
    if scheme.startswith("axis"):  # the Axis skeleton's fingers come along
        assert src.hands.latest().value["right"].points.shape == (21, 3)


@pytest.mark.parametrize("scheme", ["rokoko", "xsens"])
def test_replayed_glove_keypoints_arrive_at_the_wrists(tmp_path, scheme):
    """`--hands FILE.npy`: mediapipe21 points ride on the streamed wrists; Rokoko carries all 21,
    MVN has no fingertips (the receiver extrapolates them) and its metacarpals are not MCPs."""
    path = axis_motion_file(tmp_path, frames=60)
    rng = np.random.default_rng(0)
    keypoints = rng.normal(0.0, 0.04, (60, 21, 3))
    np.save(tmp_path / "right.npy", keypoints)
    uri = f"{scheme}://127.0.0.1:{free_port()}"
    replayer = StreamReplayer(path, uri, speed=2.0, tpose_s=0.0, hands=tmp_path / "right.npy")
    src = open_body_source(receiver_uri(uri, path))
    src.start()
    try:
        replayer.run(seconds=3)
        time.sleep(0.1)
    finally:
        src.stop()
    assert src.health.malformed == 0
    frame, hands = src.latest().value, src.hands.latest().value
    k = replayer.stats.frames - 1
    for side, mirror in (("right", 1.0), ("left", -1.0)):  # the missing left hand mirrors the right
        rel = keypoints[k] - keypoints[k][0]
        expected = frame.position(f"{side}_wrist") + rel * np.array([1.0, mirror, 1.0])
        got = hands[side].points
        kept = list(range(21)) if scheme == "rokoko" else [0, 1, 2, 3, 5, 6, 7, 9, 10, 11]
        np.testing.assert_allclose(got[kept], expected[kept], atol=1e-6)
    with pytest.raises(Exception, match="Axis stream"):
        StreamReplayer(path, "axis+udp://127.0.0.1:1", hands=tmp_path / "right.npy")


def test_a_recorded_cmu_take_replays_through_xsens(shared):
    path = shared("data", "mocap", "cmu_01_01.bvh")
    motion = load_bvh_motion(path)
    src, stats = _receive(f"xsens://127.0.0.1:{free_port()}", path, seconds=1.0, speed=1.0)
    assert src.health.malformed == 0 and src.health.received >= 0.9 * stats.datagrams
    frame = src.latest().value
    k = stats.frames - 1
    both = frame.present & motion.present
    np.testing.assert_allclose(frame.positions[both], motion.positions[k][both], atol=1e-5)


def _humdex(*args, timeout=60):
    return subprocess.run(
        [sys.executable, "-m", "humdex", *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=timeout,
    )


def test_a_namespaced_skeleton_file_serves_axis_streams(shared):
    """A Mixamo take ("mixamorig:" names) as the Axis skeleton: the profile's names are matched
    as the file spells them."""
    path = shared("data", "mocap", "freebvh_mixamo.bvh")
    src, stats = _receive(f"axis+udp://127.0.0.1:{free_port()}", path, seconds=1.0, speed=1.0)
    assert src.health.malformed == 0 and src.health.received > 0.8 * stats.datagrams
    motion = load_bvh_motion(path)
    frame = src.latest().value
    both = frame.present & motion.present
    np.testing.assert_allclose(
        frame.positions[both], motion.positions[stats.frames - 1][both], atol=1e-5
    )


def test_replay_cli_sends_and_refuses_bad_arguments(tmp_path):
    path = axis_motion_file(tmp_path, frames=30)
    port = free_port()
    proc = _humdex(
        "mocap",
        "replay",
        str(path),
        "--as",
        f"xsens://127.0.0.1:{port}",
        "--tpose",
        "0",
        "--speed",
        "4",
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["frames"] == 30
    assert f"--body xsens://127.0.0.1:{port}" in proc.stderr
    for bad in (
        ["--as", "vmc://127.0.0.1:1"],
        ["--as", "xsens://127.0.0.1:1?character=1"],
        ["--as", "xsens://127.0.0.1:1", "--speed", "0"],
        ["--as", "xsens://127.0.0.1:1", "--seconds", "nan"],
    ):
        proc = _humdex("mocap", "replay", str(path), *bad)
        assert proc.returncode == 2, (bad, proc.stderr)
        assert proc.stderr.strip().splitlines()[-1].startswith("humdex: error:"), proc.stderr
    proc = _humdex("mocap", "replay", str(tmp_path / "absent.bvh"), "--as", "rokoko://127.0.0.1:1")
    assert (
        proc.returncode == 2 and "humdex: error:" in proc.stderr and "Traceback" not in proc.stderr
    )


@pytest.mark.parametrize("scheme", ["xsens", "rokoko", "axis"])
def test_the_replay_lead_in_calibrates_a_t_pose(tmp_path, scheme):
    """What `humdex teleop` does first with a live suit: capture a T-pose from the stream."""
    from humdex.teleop.calibration import capture_tpose

    path = axis_motion_file(tmp_path)
    uri = f"{scheme}://127.0.0.1:{free_port()}"
    replayer = StreamReplayer(path, uri, tpose_s=20.0)
    thread = threading.Thread(target=replayer.run, kwargs={"seconds": 20}, daemon=True)
    src = open_body_source(receiver_uri(uri, path))
    if scheme == "axis":
        thread.start()
        time.sleep(0.2)
        src.start()
    else:
        src.start()
        thread.start()
    try:
        cal = capture_tpose(src, seconds=0.3, timeout_s=10.0)
    finally:
        replayer.stop()
        src.stop()
        thread.join(3)
    assert 1.4 < cal.height_m < 2.0  # the built-in Axis skeleton is about 1.7 m tall


@pytest.mark.parametrize("scheme", ["xsens", "axis"])
def test_teleop_follows_a_replayed_suit_stream(tmp_path, scheme):
    """`humdex teleop --body xsens://...` (or axis://) against the replay tool: the loop follows
    the streamed motion and the simulated G1 stays up; the summary (what --stats writes) counts
    the source, junk datagrams by reason. (The
    calibration is the file's rest pose, saved beforehand, so a slow start under load cannot
    miss the replay's T-pose lead-in; capturing it is the test above.)"""
    from humdex.teleop.calibration import TPoseCalibration
    from humdex.teleop.run import SessionOptions, run_session

    path = axis_motion_file(tmp_path, frames=240)
    calibration = tmp_path / "operator.json"
    TPoseCalibration.from_frame(load_bvh_motion(path).rest).save(calibration)
    uri = f"{scheme}://127.0.0.1:{free_port()}"
    replayer = StreamReplayer(path, uri, loop=True, tpose_s=0.5)
    thread = threading.Thread(target=replayer.run, kwargs={"seconds": 40}, daemon=True)
    thread.start()
    stop = threading.Event()

    def garbage():  # UDP only: a second sender's junk, among the suit's datagrams
        import socket

        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        while not stop.wait(0.1):
            tx.sendto(b"MXTP02" + b"\0" * 4, ("127.0.0.1", int(uri.rsplit(":", 1)[1])))
        tx.close()

    junk = threading.Thread(target=garbage, daemon=True)
    if scheme == "xsens":
        junk.start()
    time.sleep(0.2)
    try:
        summary = run_session(
            SessionOptions(
                body=receiver_uri(uri, path),
                hands="body",
                robot="sim",
                robot_mode="kinematic",
                seconds=4.0,
                follow=True,
                calibration=str(calibration),
            )
        )
    finally:
        stop.set()
        replayer.stop()
        thread.join(3)
        if junk.is_alive():
            junk.join(3)
    name = "xsens" if scheme == "xsens" else "axis"
    counts = summary["loop"]["sources"][name]
    assert counts["received"] > 50
    if scheme == "xsens":  # junk that arrived while the session listened: counted by reason
        assert counts["malformed"] > 0 and set(counts["errors"]) == {"truncated header"}
    else:
        assert counts["malformed"] == 0
    assert summary["transitions"][0]["to"] == "follow"
    assert summary["fell"] is False and summary["robot_steps"] > 50
