"""Mocap sources against their real formats: synthetic operator, Manus ZMQ bridge, OpenXR hand
keys in a real redis-server, BVH / keypoint replay, VDMocap exports and adapter."""

import time

import numpy as np
import pytest

from humdex.frames import CANONICAL_JOINTS, JOINT_INDEX, REQUIRED_JOINTS
from humdex.mocap.synthetic import (
    CALIBRATION_SECONDS,
    PROGRAM_SECONDS,
    SyntheticOperator,
    hands_pose,
)

J = JOINT_INDEX


def test_synthetic_program_covers_the_motions():
    op = SyntheticOperator()
    tpose = op.frame_at(1.0)
    # calibration T-pose: arms horizontal and spread, standing upright
    for side in ("left", "right"):
        s, w = tpose.position(f"{side}_shoulder"), tpose.position(f"{side}_wrist")
        assert abs(w[2] - s[2]) < 1e-6 and abs(w[1]) > 0.6
    assert tpose.is_finite() and tpose.present[[J[n] for n in REQUIRED_JOINTS]].all()
    assert np.allclose(np.linalg.norm(tpose.quaternions, axis=1), 1)
    # left reach, right reach, bimanual
    assert op.frame_at(9.0).position("left_wrist")[0] > 0.45
    assert op.frame_at(9.0).position("right_wrist")[0] < 0.2
    assert op.frame_at(13.0).position("right_wrist")[0] > 0.45
    bi = op.frame_at(16.5)
    assert bi.position("left_wrist")[0] > 0.4 and bi.position("right_wrist")[0] > 0.4
    # squat lowers the pelvis, feet stay on the floor
    assert tpose.position("pelvis")[2] - op.frame_at(21.0).position("pelvis")[2] > 0.2
    assert abs(op.frame_at(21.0).position("left_ankle")[2] - tpose.position("left_ankle")[2]) < 1e-6

    # turning changes the heading, stepping lifts one foot at a time
    def yaw(f):
        return np.arctan2(*(f.position("left_hip") - f.position("right_hip"))[[0, 1]])

    assert yaw(op.frame_at(25.0)) < -0.5 and yaw(op.frame_at(27.0)) > 0.5
    lifts = [
        op.frame_at(t).position("left_ankle")[2] - op.frame_at(t).position("right_ankle")[2]
        for t in np.arange(30.0, 33.0, 0.05)
    ]
    assert max(lifts) > 0.08 and min(lifts) < -0.08
    # deterministic
    assert np.array_equal(op.frame_at(17.3).positions, SyntheticOperator().frame_at(17.3).positions)
    assert CALIBRATION_SECONDS == 3.0 and PROGRAM_SECONDS > 30


def test_synthetic_hands_open_close_and_pinch():
    def d(h, a, b):
        return np.linalg.norm(h.points[a] - h.points[b])

    open_, closed = hands_pose(4.6), hands_pose(5.5)
    for side in ("left", "right"):
        assert open_[side].format == "mediapipe21" and open_[side].points.shape == (21, 3)
        assert np.allclose(open_[side].points[0], 0)  # wrist at the origin
        assert d(closed[side], 0, 12) < d(open_[side], 0, 12) - 0.04  # middle tip curls in
    assert d(hands_pose(9.0)["left"], 4, 8) < 0.01  # thumb-index pinch
    assert d(hands_pose(13.0)["right"], 4, 12) < 0.01  # thumb-middle pinch
    assert d(hands_pose(4.6)["left"], 4, 8) > 0.05
    # the left hand mirrors the right (thumb on the other side)
    assert hands_pose(4.6)["left"].points[4, 1] < 0 < hands_pose(4.6)["right"].points[4, 1]


def test_synthetic_source_streams_body_and_hands():
    with SyntheticOperator(rate_hz=200) as op:
        deadline = time.monotonic() + 10
        while (op.latest() is None or op.latest().seq < 20) and time.monotonic() < deadline:
            time.sleep(0.01)
        body, hands = op.latest(), op.hands.latest()
    assert body is not None and hands is not None
    assert body.seq >= 20 and set(hands.value) == {"left", "right"}
    assert op.health.received == body.seq and op.health.dropped_nonfinite == 0
    assert len(body.value.positions) == len(CANONICAL_JOINTS)


# --- Manus over the ZMQ bridge ------------------------------------------------------------------


def _manus_record(serial: str, points: np.ndarray) -> str:
    fields = [serial]
    for p in points:
        fields += [f"{v:.6f}" for v in p] + ["0", "0", "0", "1"]  # qx qy qz qw
    return ",".join(fields)


def test_manus_pull_socket_receives_both_gloves():
    import zmq

    from conftest import free_port
    from humdex.mocap.manus import ManusSource

    port = free_port()
    src = ManusSource("127.0.0.1", port, serials={"GLV-L1": "left", "GLV-R7": "right"}).start()
    ctx = zmq.Context.instance()
    push = ctx.socket(zmq.PUSH)
    push.setsockopt(zmq.LINGER, 0)
    push.connect(f"tcp://127.0.0.1:{port}")
    rng = np.random.default_rng(0)
    left, right = rng.normal(size=(25, 3)) * 0.05, rng.normal(size=(25, 3)) * 0.05
    try:
        push.send(
            ("\n".join([_manus_record("GLV-L1", left), _manus_record("GLV-R7", right)])).encode()
        )
        push.send(b"GLV-R7,1,2,3")  # truncated record: counted
        deadline = time.monotonic() + 3
        while (src.health.received < 1 or src.health.malformed < 1) and time.monotonic() < deadline:
            time.sleep(0.005)
    finally:
        push.close()
        src.stop()
    hands = src.latest().value
    assert set(hands) == {"left", "right"} and hands["left"].format == "manus25"
    assert np.allclose(hands["left"].points, left, atol=1e-6)
    assert np.allclose(hands["right"].points, right, atol=1e-6)
    assert np.allclose(hands["right"].rotations, [1, 0, 0, 0])  # xyzw (0,0,0,1) -> wxyz
    assert src.health.malformed == 1


def test_manus_unknown_serials_take_free_sides():
    from humdex.mocap.manus import ManusSource

    src = ManusSource(serials={})
    pts = np.zeros((25, 3))
    assert src.handle_message(_manus_record("A", pts).encode())
    assert src.handle_message(_manus_record("B", pts).encode())
    assert not src.handle_message(_manus_record("C", pts).encode())
    assert src.serials == {"A": "left", "B": "right"}
    assert src.health.errors["unknown glove serial"] == 1


# --- OpenXR hand joints in Redis ---------------------------------------------------------------


def _openxr_message(side: str, points: np.ndarray, stamp: float, active: bool = True) -> str:
    import json

    from humdex.retarget.hand.keypoints import OPENXR26_JOINTS

    msg = {"is_active": active, "timestamp": stamp}
    for name, p in zip(OPENXR26_JOINTS, points, strict=True):
        msg[f"{side.capitalize()}Hand{name}"] = [list(map(float, p)), [1.0, 0.0, 0.0, 0.0]]
    return json.dumps(msg)


def test_openxr_redis_keys_are_read_as_humdex_publishes_them(redis_server):
    import redis

    from humdex.bus import keys
    from humdex.mocap.openxr_redis import OpenXRRedisSource

    client = redis.Redis.from_url(redis_server.url)
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(26, 3)) * 0.05
    client.set(keys.hand_tracking("left"), _openxr_message("left", pts, 1.0))
    client.set(keys.hand_tracking("right"), _openxr_message("right", pts, 1.0, active=False))
    src = OpenXRRedisSource(redis_server.url, rate_hz=200)
    src.start()
    try:
        deadline = time.monotonic() + 3
        while src.latest() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        first = src.latest()
        assert set(first.value) == {"left"} and first.value["left"].format == "openxr26"
        assert np.allclose(first.value["left"].points, pts)
        time.sleep(0.05)
        assert src.latest().seq == first.seq  # same timestamp: nothing new
        client.set(keys.hand_tracking("left"), _openxr_message("left", pts * 2, 2.0))
        client.set(keys.hand_tracking("right"), "{not json")
        deadline = time.monotonic() + 3
        while src.latest().seq == first.seq and time.monotonic() < deadline:
            time.sleep(0.005)
        assert np.allclose(src.latest().value["left"].points, pts * 2)
        time.sleep(0.05)
        assert src.health.malformed >= 1
    finally:
        src.stop()


# --- replay ------------------------------------------------------------------------------------


def test_bvh_replay_is_paced_in_real_time():
    from conftest import shared_path
    from humdex.mocap.replay import BvhReplay

    replay = BvhReplay(shared_path("data", "mocap", "cmu_01_01.bvh"))
    fps = 1.0 / np.median(np.diff(replay.motion.timestamps))
    replay.start()
    start = time.monotonic()
    time.sleep(0.5)
    n = replay.latest().seq
    elapsed = time.monotonic() - start
    replay.stop()
    assert 1 <= n <= elapsed * fps + 2  # paced by real time: it advances, never ahead
    frame = replay.latest().value
    assert frame.positions.shape == (len(CANONICAL_JOINTS), 3) and frame.is_finite()


def _wait_until(condition, timeout_s: float = 20.0) -> None:
    """Poll `condition` (a generous bound: the test checks what happens, not how fast)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.01)


def test_bvh_replay_loops_and_ends():
    from humdex.frames import HumanMotion
    from humdex.mocap.replay import BvhReplay

    op = SyntheticOperator()
    frames = [op.frame_at(t) for t in np.arange(0, 0.1, 0.01)]
    motion = HumanMotion(
        np.arange(10) * 0.01,
        np.stack([f.positions for f in frames]),
        np.stack([f.quaternions for f in frames]),
        frames[0].present,
    )
    once = BvhReplay(motion=motion, loop=False).start()
    _wait_until(lambda: once.finished)  # a loaded machine may take longer than the clip's 0.1 s
    time.sleep(0.05)
    last = once.latest()  # ends on the clip's last frame; late polls may skip, never repeat
    assert last.seq <= 10 and np.allclose(last.value.positions, frames[-1].positions)
    once.stop()
    looping = BvhReplay(motion=motion, loop=True).start()
    _wait_until(lambda: looping.latest() is not None and looping.latest().seq > 20)
    looping.stop()
    assert not looping.finished


def test_keypoint_replay_from_npy(tmp_path):
    from conftest import shared_path
    from humdex.errors import ParseError
    from humdex.mocap.replay import KeypointReplay

    path = shared_path("data", "hands", "mediapipe21_right_dexretargeting.npy")
    replay = KeypointReplay(path, rate_hz=100.0, side="right").start()
    start = time.monotonic()
    time.sleep(0.3)
    replay.stop()
    elapsed = time.monotonic() - start
    sample = replay.latest()
    assert 1 <= sample.seq <= elapsed * 100 + 2  # paced: never ahead of real time
    data = np.load(path)
    index = int(np.argmin(np.abs(data - sample.value["right"].points).sum(axis=(1, 2))))
    assert np.allclose(sample.value["right"].points, data[index])
    assert sample.seq - 1 <= index <= elapsed * 100 + 1  # late polls skip frames, never repeat
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((5, 3)))
    with pytest.raises(ParseError):
        KeypointReplay(bad)
    np.save(bad, np.zeros((7, 5, 3)))  # fingertips5 data read as mediapipe21: refused at open
    with pytest.raises(ParseError, match="21 points per hand, the file has 5"):
        KeypointReplay(bad, format="mediapipe21")
    with pytest.raises(ParseError, match="positive number of Hz"):
        KeypointReplay(path, rate_hz=float("nan"))
    bad.write_text("junk")
    with pytest.raises(ParseError, match=r"not a readable \.npy array") as info:
        KeypointReplay(bad)
    assert "allow_pickle" not in str(info.value)


# --- VDMocap / VDHand --------------------------------------------------------------------------


def test_vdhand_csv_export(tmp_path):
    from humdex.mocap.vdmocap import load_vdhand_csv

    rng = np.random.default_rng(3)
    pts = rng.normal(size=(4, 2, 20, 3))
    header = ["time"] + [f"{s}{i}_{a}" for s in "LR" for i in range(20) for a in "xyz"]
    rows = [",".join(header)] + [
        ",".join([str(0.01 * t)] + [f"{v:.9f}" for v in pts[t].ravel()]) for t in range(4)
    ]
    path = tmp_path / "glove.csv"
    path.write_text("\n".join(rows) + "\n")
    times, loaded = load_vdhand_csv(path)
    assert np.allclose(times, [0, 0.01, 0.02, 0.03]) and np.allclose(loaded, pts, atol=1e-8)


def test_vdmocap_sdk_needs_a_library(tmp_path):
    from humdex.errors import AssetError
    from humdex.mocap.vdmocap import VdSdkSource

    with pytest.raises(AssetError, match="vendor SDK"):
        VdSdkSource(None)
    with pytest.raises(AssetError, match="not found"):
        VdSdkSource(tmp_path / "libVDMocapSDK.so")
    not_a_lib = tmp_path / "libfake.so"
    not_a_lib.write_bytes(b"\x7fELF garbage")
    with pytest.raises(AssetError, match="cannot load"):
        VdSdkSource(not_a_lib)


def test_vdmocap_sdk_adapter_with_a_stand_in_library(tmp_path):
    """The ctypes path against a small C library with the adapter's expected entry points (the
    real SDK is not available here; see humdex.mocap.vdmocap)."""
    import shutil
    import subprocess

    from humdex.mocap.vdmocap import VdSdkSource

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("needs a C compiler to build the stand-in SDK library")
    src = tmp_path / "fake_sdk.c"
    src.write_text("""
static int frame = 0;
int VDMocap_Connect(void) { return 0; }
int VDMocap_GetFrame(float *out) {
    for (int i = 0; i < 120; i++) out[i] = 0.001f * (float)(i + frame);
    frame++;
    return 0;
}
int VDMocap_Disconnect(void) { return 0; }
""")
    lib = tmp_path / "libfakevd.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-o", str(lib), str(src)], check=True)
    source = VdSdkSource(lib, rate_hz=200).start()
    time.sleep(0.15)
    source.stop()
    sample = source.latest()
    assert sample.seq >= 5
    left, right = sample.value["left"], sample.value["right"]
    assert left.format == "vdhand20" and left.points.shape == (20, 3)
    k = sample.seq - 1  # the library's frame counter when this sample was read
    assert np.allclose(left.points.ravel(), 0.001 * (np.arange(60) + k), atol=1e-6)
    assert np.allclose(right.points.ravel(), 0.001 * (np.arange(60, 120) + k), atol=1e-6)


@pytest.mark.parametrize(
    "kind, uri, message",
    [
        (
            "hands",
            "keypoints:glove.npy?rate=abc",
            "expected a number of Hz",
        ),  # was a ValueError traceback
        ("hands", "keypoints:glove.npy?side=middle", "side must be left or right"),  # was ignored
        ("hands", "keypoints:glove.npy?rat=30", "unknown option rat"),  # a typo was ignored
        ("body", "bvh:walk.bvh?loop=maybe", "expected 1/0"),  # was read as "no"
    ],
)
def test_source_uri_options_are_checked(kind, uri, message):
    from humdex.errors import ConfigError
    from humdex.teleop.sources import open_body_source, open_hand_source

    opener = open_hand_source if kind == "hands" else open_body_source
    with pytest.raises(ConfigError, match=message):
        opener(uri, synthetic=SyntheticOperator())
