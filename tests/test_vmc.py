"""SlimeVR VMC over OSC/UDP: bundles built byte for byte as the SlimeVR server sends them, sent
over loopback, decoded into HumanFrames through the Unity -> humdex frame conversion and FK."""

import socket
import struct
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from humdex.frames import JOINT_INDEX
from humdex.mocap.body_model import Skeleton
from humdex.mocap.synthetic import body_locals, body_pose
from humdex.mocap.vmc import (
    UNITY_CHAINS,
    OscError,
    VmcSource,
    iter_messages,
    unity_to_ours_quat,
    unity_to_ours_vector,
)

# --- OSC encoding, written out by hand (the OSC 1.0 spec), independent of the parser ---------


def _pad(b: bytes) -> bytes:
    b += b"\0"
    return b + b"\0" * (-len(b) % 4)


def osc_message(address: str, *args) -> bytes:
    tags, payload = ",", b""
    for a in args:
        if isinstance(a, str):
            tags += "s"
            payload += _pad(a.encode())
        elif isinstance(a, int):
            tags += "i"
            payload += struct.pack(">i", a)
        else:
            tags += "f"
            payload += struct.pack(">f", a)
    return _pad(address.encode()) + _pad(tags.encode()) + payload


def osc_bundle(*messages: bytes) -> bytes:
    out = b"#bundle\0" + struct.pack(">Q", 1)  # time tag "immediately", as JavaOSC sends
    for m in messages:
        out += struct.pack(">i", len(m)) + m
    return out


# --- our frame -> Unity, the inverse of the receiver's conversion ------------------------------


def ours_to_unity_vector(v):
    a, b, c = v
    return (-b, c, a)


def ours_to_unity_quat(q_wxyz):
    w, x, y, z = q_wxyz
    return (y, -z, -x, w)


def slimevr_bundle(local: np.ndarray, pelvis: np.ndarray, t: float) -> bytes:
    """One frame as SlimeVR sends it: T, OK, Root/Pos, then one Bone/Pos per bone (local)."""
    msgs = [
        osc_message("/VMC/Ext/T", float(t)),
        osc_message("/VMC/Ext/OK", 1),
        osc_message("/VMC/Ext/Root/Pos", "root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
    ]
    for joint, chain in UNITY_CHAINS.items():
        q = local[JOINT_INDEX[joint]]
        for i, bone in enumerate(chain):
            rot = ours_to_unity_quat(q if i == len(chain) - 1 else (1.0, 0.0, 0.0, 0.0))
            pos = ours_to_unity_vector(pelvis) if bone == "Hips" else (0.0, 0.1, 0.0)
            msgs.append(osc_message("/VMC/Ext/Bone/Pos", bone, *map(float, pos), *map(float, rot)))
    msgs.append(osc_message("/VMC/Ext/Hmd/Pos", "human://HEAD", 0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0))
    return osc_bundle(*msgs)


def test_encoding_matches_python_osc():
    from pythonosc.osc_message_builder import OscMessageBuilder

    b = OscMessageBuilder("/VMC/Ext/Bone/Pos")
    for a in ("LeftHand", 0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0):
        b.add_arg(a, "s" if isinstance(a, str) else "f")
    assert b.build().dgram == osc_message(
        "/VMC/Ext/Bone/Pos", "LeftHand", 0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0
    )


def test_unity_conversion_is_the_change_of_basis():
    m = np.array([[0, 0, 1], [-1, 0, 0], [0, 1, 0]], dtype=float)  # ours = M @ unity
    assert np.linalg.det(m) == pytest.approx(-1)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q_unity = Rotation.random(random_state=rng)
        r_ours = m @ q_unity.as_matrix() @ m.T  # the same physical rotation, our axes
        w, x, y, z = unity_to_ours_quat(q_unity.as_quat())
        assert np.allclose(Rotation.from_quat([x, y, z, w]).as_matrix(), r_ours, atol=1e-9)
        v = rng.normal(size=3)
        assert np.allclose(unity_to_ours_vector(v), m @ v)


def test_parser_reads_a_slimevr_bundle_and_rejects_garbage():
    sk = Skeleton.from_height(1.75)
    local, pelvis = body_locals(9.0, sk)
    msgs = list(iter_messages(slimevr_bundle(local, pelvis, 1.5)))
    assert msgs[0] == ("/VMC/Ext/T", [1.5]) and msgs[1] == ("/VMC/Ext/OK", [1])
    assert msgs[2][0] == "/VMC/Ext/Root/Pos" and msgs[2][1][0] == "root"
    bones = [a[0] for addr, a in msgs if addr == "/VMC/Ext/Bone/Pos"]
    assert "LeftUpperArm" in bones and "UpperChest" in bones
    for bad in (
        b"",
        b"garbage!",
        b"#bundle\0" + b"\0" * 4,
        osc_message("/a", 1.0)[:-2],
        b"#bundle\0" + struct.pack(">Q", 1) + struct.pack(">i", 400) + b"/abc",
        _pad(b"/x") + _pad(b",q"),
    ):
        with pytest.raises(OscError):
            list(iter_messages(bad))


def test_loopback_frames_match_the_operator_fk():
    sk = Skeleton.from_height(1.75)
    src = VmcSource("127.0.0.1", 0, skeleton=sk).start()
    host, port = src.address
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for t in (1.0, 9.0, 13.0, 16.5, 21.0, 25.5, 30.2):
            local, pelvis = body_locals(t, sk)
            before = src.health.received
            tx.sendto(slimevr_bundle(local, pelvis, t), (host, port))
            deadline = time.monotonic() + 2
            while src.health.received == before and time.monotonic() < deadline:
                time.sleep(0.002)
            frame = src.latest().value
            truth = body_pose(t, sk)
            assert np.allclose(frame.positions, truth.positions, atol=2e-5), t
            dots = np.abs(np.sum(frame.quaternions * truth.quaternions, axis=1))
            assert np.allclose(dots, 1, atol=1e-5)
    finally:
        tx.close()
        src.stop()
    assert src.health.malformed == 0 and src.health.received == 7


def test_bone_lengths_come_from_the_skeleton_not_the_sender():
    short = Skeleton.from_height(1.5)
    src = VmcSource("127.0.0.1", 0, skeleton=short)
    local, pelvis = body_locals(1.0, Skeleton.from_height(1.9))
    assert src.handle_datagram(slimevr_bundle(local, pelvis, 0.0))
    f = src.latest().value
    arm = np.linalg.norm(f.position("left_wrist") - f.position("left_shoulder"))
    assert arm == pytest.approx(0.32 * 1.5, rel=1e-3)


def test_unbundled_messages_and_counted_faults():
    sk = Skeleton.from_height(1.75)
    src = VmcSource("127.0.0.1", 0, skeleton=sk)
    local, pelvis = body_locals(5.0, sk)
    elements = list(iter_messages(slimevr_bundle(local, pelvis, 0.0)))
    # the same messages one per datagram: the frame completes at /VMC/Ext/T of the next frame
    for addr, args in elements[1:]:
        assert not src.handle_datagram(osc_message(addr, *args))
    assert src.handle_datagram(osc_message("/VMC/Ext/T", 0.1))
    assert np.allclose(src.latest().value.positions, body_pose(5.0, sk).positions, atol=2e-5)
    # a bone with NaN, an incomplete skeleton, junk: counted, never raised
    fresh = VmcSource("127.0.0.1", 0, skeleton=sk)
    assert not fresh.handle_datagram(
        osc_bundle(osc_message("/VMC/Ext/Bone/Pos", "Hips", 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    )
    assert not fresh.handle_datagram(
        osc_message("/VMC/Ext/Bone/Pos", "Hips", float("nan"), 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    )
    assert not fresh.handle_datagram(b"\x00\x01junk")
    assert fresh.health.malformed == 3 and set(fresh.health.errors) >= {"incomplete skeleton"}


def test_random_and_truncated_datagrams_never_crash():
    sk = Skeleton.from_height(1.75)
    src = VmcSource("127.0.0.1", 0, skeleton=sk).start()
    rng = np.random.default_rng(1)
    good = slimevr_bundle(*body_locals(9.0, sk), 0.0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 500
    try:
        for i in range(sent):
            if i % 2:
                data = good[: int(rng.integers(1, len(good)))]
            else:
                data = rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8).tobytes()
            tx.sendto(data, src.address)
        tx.sendto(good, src.address)
        deadline = time.monotonic() + 3
        while src.datagrams < sent + 1 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        tx.close()
        src.stop()
    assert src.datagrams == sent + 1
    assert src.health.malformed + src.health.received + src.health.dropped_nonfinite >= sent - 5
    assert src.latest() is not None  # the good bundle still got through


def test_bundle_fast_path_checks_every_bone_and_stop_wakes_the_blocked_receiver():
    sk = Skeleton.from_height(1.75)
    src = VmcSource("127.0.0.1", 0, skeleton=sk).start()
    local, pelvis = body_locals(9.0, sk)
    good = slimevr_bundle(local, pelvis, 0.0)
    hips = osc_message("/VMC/Ext/Bone/Pos", "Hips", 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    nan_bone = osc_message(
        "/VMC/Ext/Bone/Pos", "LeftHand", 0.0, float("inf"), 0.0, 0.0, 0.0, 0.0, 1.0
    )
    long_quat = osc_message("/VMC/Ext/Bone/Pos", "LeftHand", 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 2.0)
    try:
        for bad in (osc_bundle(hips, nan_bone), osc_bundle(hips, long_quat)):
            assert not src.handle_datagram(bad)
        assert src.health.errors == {
            "/VMC/Ext/Bone/Pos": 1,
            "/VMC/Ext/Bone/Pos rotation is not a unit quaternion": 1,
        }
        assert src.handle_datagram(good) and src.decoder.sender_time == 0.0
        assert np.allclose(src.latest().value.positions, body_pose(9.0, sk).positions, atol=2e-5)
    finally:
        t0 = time.monotonic()
        src.stop()
    assert time.monotonic() - t0 < 1.0 and not src._thread.is_alive()  # no recv timeout to wait


def test_learnt_bundle_layout_reads_the_same_and_falls_back_on_any_difference():
    sk = Skeleton.from_height(1.75)
    src = VmcSource("127.0.0.1", 0, skeleton=sk)
    for t in (1.0, 9.0, 13.0, 21.0, 30.2):  # the same layout every frame: read by the layout
        assert src.handle_datagram(slimevr_bundle(*body_locals(t, sk), t))
        assert np.allclose(src.latest().value.positions, body_pose(t, sk).positions, atol=2e-5)
        assert src.decoder.sender_time == pytest.approx(t)
    assert src.decoder.layout_hits == 4
    fresh = VmcSource("127.0.0.1", 0, skeleton=sk)  # full parse only: identical numbers
    fresh.handle_datagram(slimevr_bundle(*body_locals(30.2, sk), 30.2))
    assert fresh.decoder.bones == src.decoder.bones and fresh.decoder.root == src.decoder.root
    # the same layout with a NaN in a bone: the layout refuses it, the full parser counts it
    good = slimevr_bundle(*body_locals(9.0, sk), 0.5)
    at = good.index(b"LeftHand\0") + 12  # LeftHand's first float
    nan = good[:at] + struct.pack(">f", float("nan")) + good[at + 4 :]
    before = dict(src.decoder.bones)
    assert not src.handle_datagram(nan)
    assert src.health.errors == {"/VMC/Ext/Bone/Pos": 1} and src.decoder.layout is None
    assert src.decoder.bones["LeftHand"] == before["LeftHand"]  # the bad pose was not stored
    assert src.handle_datagram(good) and src.decoder.layout is not None  # relearnt
    long_quat = good[: at + 12] + struct.pack(">f", 2.0) + good[at + 16 :]  # LeftHand's qx = 2
    assert not src.handle_datagram(long_quat)
    assert src.health.errors["/VMC/Ext/Bone/Pos rotation is not a unit quaternion"] == 1
    # a different bone name in the same place (same size): not the layout, parsed in full
    assert src.handle_datagram(good)
    hits = src.decoder.layout_hits
    assert src.handle_datagram(good.replace(b"LeftToes\0", b"LeftToez\0"))
    assert src.decoder.layout_hits == hits and src.health.malformed == 2


def test_opposite_infinities_are_a_counted_fault_not_a_dead_receiver():
    sk = Skeleton.from_height(1.75)
    src = VmcSource("127.0.0.1", 0, skeleton=sk).start()
    inf = float("inf")
    root = osc_message("/VMC/Ext/Root/Pos", "root", inf, -inf, 0.0, 0.0, 0.0, 0.0, 1.0)
    bone = osc_message("/VMC/Ext/Bone/Pos", "Hips", inf, -inf, 0.0, 0.0, 0.0, 0.0, 1.0)
    good = slimevr_bundle(*body_locals(9.0, sk), 0.0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for data in (osc_bundle(root), bone, good):
            tx.sendto(data, src.address)
        deadline = time.monotonic() + 2
        while src.datagrams < 3 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert src._thread.is_alive() and src.health.malformed == 2
        assert src.health.received == 1
    finally:
        tx.close()
        src.stop()
