"""Xsens MVN, Noitom Axis and Rokoko Studio streams: golden datagrams written here byte for byte
from the vendors' public descriptions (independent of the encoders in humdex), decoded into
canonical frames and hand keypoints, and fuzzed: a bad datagram is counted by reason and never
stops the stream."""

import json
import math
import socket
import struct
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from humdex.mocap.body_model import Skeleton
from humdex.mocap.synthetic import body_pose

# --- golden datagrams, from the public layouts -------------------------------------------------

MVN_SEGMENTS = [
    "Pelvis",
    "L5",
    "L3",
    "T12",
    "T8",
    "Neck",
    "Head",
    "RightShoulder",
    "RightUpperArm",
    "RightForeArm",
    "RightHand",
    "LeftShoulder",
    "LeftUpperArm",
    "LeftForeArm",
    "LeftHand",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
    "RightToe",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
    "LeftToe",
]
#: canonical joint whose pose each MVN segment carries in these datagrams (None: a made-up pose)
MVN_JOINT = {
    "Pelvis": "pelvis",
    "L3": "spine",
    "T8": "chest",
    "Neck": "neck",
    "Head": "head",
    **{
        f"{S}{seg}": f"{s}_{j}"
        for s, S in (("left", "Left"), ("right", "Right"))
        for seg, j in (
            ("UpperArm", "shoulder"),
            ("ForeArm", "elbow"),
            ("Hand", "wrist"),
            ("UpperLeg", "hip"),
            ("LowerLeg", "knee"),
            ("Foot", "ankle"),
            ("Toe", "toe"),
        )
    },
}


def mvn_header(
    kind: bytes,
    sample: int,
    items: int,
    payload: int,
    body=23,
    props=0,
    fingers=0,
    datagram=0x80,
    character=0,
) -> bytes:
    """24 bytes: 'MXTP'+type, int32 sample counter, uint8 datagram counter, uint8 items, int32
    time code, uint8 character, uint8 body segments, props, fingers, 2 reserved, uint16 size."""
    return (
        b"MXTP"
        + kind
        + struct.pack(">I", sample)
        + bytes([datagram, items])
        + struct.pack(">I", 1000 + sample)
        + bytes([character, body, props, fingers, 0, 0])
        + struct.pack(">H", payload)
    )


def mvn_quaternion_datagram(frame, sample=1, fingers=None, nan_at=None) -> bytes:
    records = b""
    for i, name in enumerate(MVN_SEGMENTS):
        joint = MVN_JOINT.get(name, "chest")
        p = frame.position(joint)
        q = frame.quaternion(joint)
        if nan_at == name:
            p = (math.nan, 0.0, 0.0)
        records += struct.pack(">i", i + 1) + struct.pack(">3f", *p) + struct.pack(">4f", *q)
    n = 23
    if fingers is not None:
        for k, point in enumerate(fingers):
            records += (
                struct.pack(">i", 24 + k)
                + struct.pack(">3f", *point)
                + struct.pack(">4f", 1, 0, 0, 0)
            )
        n += len(fingers)
    return (
        mvn_header(b"02", sample, n, len(records), fingers=0 if fingers is None else 40) + records
    )


def rokoko_datagram(frame, hands=None, actor="Actor", extra=None) -> bytes:
    """JSON v3: scene.actors[].body.JOINT.{position,rotation} in Unity axes (x right, y up, z
    forward; left-handed): ours (a, b, c) -> (-b, c, a), wxyz (w, x, y, z) -> (y, -z, -x, w)."""
    names = {
        "pelvis": "hip",
        "spine": "spine",
        "chest": "chest",
        "neck": "neck",
        "head": "head",
        **{
            f"{s}_{j}": f"{s}{seg}"
            for s in ("left", "right")
            for j, seg in (
                ("shoulder", "UpperArm"),
                ("elbow", "LowerArm"),
                ("wrist", "Hand"),
                ("hip", "UpLeg"),
                ("knee", "Leg"),
                ("ankle", "Foot"),
                ("toe", "Toe"),
            )
        },
    }

    def joint(p, q=(1.0, 0.0, 0.0, 0.0)):
        return {
            "position": {"x": -p[1], "y": p[2], "z": p[0]},
            "rotation": {"x": q[2], "y": -q[3], "z": -q[1], "w": q[0]},
        }

    body = {names[j]: joint(frame.position(j), frame.quaternion(j)) for j in names}
    for side, points in (hands or {}).items():
        for f, finger in enumerate(("Thumb", "Index", "Middle", "Ring", "Little")):
            for k, part in enumerate(("Proximal", "Medial", "Distal", "Tip")):
                body[f"{side}{finger}{part}"] = joint(points[1 + 4 * f + k])
    body.update(extra or {})
    doc = {
        "version": 3,
        "fps": 60,
        "scene": {
            "timestamp": 1.0,
            "actors": [{"name": actor, "meta": {"hasBody": True}, "body": body}],
        },
    }
    return json.dumps(doc).encode()


def axis_binary(values, displacement=False, reference=False, count=None) -> bytes:
    """64-byte little-endian BvhDataHeader, then float32 values."""
    values = np.asarray(values, dtype="<f4")
    head = (
        struct.pack("<H", 0xDDFF)
        + bytes([0, 0, 0, 1])
        + struct.pack("<HBBI", len(values) if count is None else count, displacement, reference, 0)
        + b"Avatar00".ljust(32, b"\0")
        + struct.pack("<I", 7)
        + b"\0" * 12
        + struct.pack("<H", 0xEEFF)
    )
    assert len(head) == 64
    return head + values.tobytes()


@pytest.fixture(scope="module")
def pose():
    return body_pose(2.0, Skeleton.from_height(1.75))


def _close_to(frame, reference, joints, atol=1e-5):
    for j in joints:
        np.testing.assert_allclose(frame.position(j), reference.position(j), atol=atol, err_msg=j)


# --- Xsens MVN ---------------------------------------------------------------------------------


def test_mvn_quaternion_datagram_gives_the_canonical_frame(pose):
    from humdex.mocap.xsens import XsensSource

    src = XsensSource("127.0.0.1", 0)
    assert src.handle_datagram(mvn_quaternion_datagram(pose))
    frame = src.latest().value
    _close_to(
        frame,
        pose,
        [
            "pelvis",
            "spine",
            "chest",
            "head",
            "left_wrist",
            "right_elbow",
            "left_ankle",
            "right_toe",
        ],
    )
    for j in ("left_shoulder", "right_knee"):  # the same orientation (or its antipode)
        assert abs(np.dot(frame.quaternion(j), pose.quaternion(j))) == pytest.approx(1, abs=1e-6)
    assert src.health.malformed == 0


def test_mvn_fingers_become_mediapipe_keypoints(pose):
    from humdex.mocap.xsens import XsensSource

    # per hand: carpus, thumb metacarpal/proximal/distal, then 4 x (metacarpal, proximal,
    # middle, distal) of the other fingers; points along +x, 1 cm apart per joint
    fingers = []
    for side_y in (0.5, -0.5):
        hand = [(0.0, side_y, 1.0)]
        hand += [(0.01 * (k + 1), side_y, 1.0) for k in range(3)]
        for f in range(4):
            hand += [(0.0, side_y + 0.01 * f, 1.0)] + [
                (0.01 * (k + 2), side_y + 0.01 * f, 1.0) for k in range(3)
            ]
        fingers += hand
    src = XsensSource("127.0.0.1", 0)
    assert src.handle_datagram(mvn_quaternion_datagram(pose, fingers=fingers))
    hands = src.hands.latest().value
    assert set(hands) == {"left", "right"} and hands["left"].format == "mediapipe21"
    left = hands["left"].points
    np.testing.assert_allclose(left[0], (0, 0.5, 1))  # the carpus origin is the wrist
    np.testing.assert_allclose(left[1:4], [(0.01, 0.5, 1), (0.02, 0.5, 1), (0.03, 0.5, 1)])
    np.testing.assert_allclose(left[4], (0.038, 0.5, 1), atol=1e-7)  # tip: 0.8 of the last bone
    np.testing.assert_allclose(left[5], (0.02, 0.5, 1))  # index MCP = the proximal phalanx origin
    assert hands["right"].points[0][1] == pytest.approx(-0.5)


def test_a_glove_fault_drops_the_hands_and_keeps_the_body(pose):
    from humdex.mocap.rokoko import RokokoSource
    from humdex.mocap.xsens import XsensSource

    fingers = [(0.0, 0.5, 1.0)] * 40
    fingers[7] = (math.nan, 0.0, 0.0)
    src = XsensSource("127.0.0.1", 0)
    assert src.handle_datagram(mvn_quaternion_datagram(pose, fingers=fingers))
    assert src.hands.latest() is None and src.latest() is not None
    assert src.health.errors == {"hands: non-finite number": 1}
    hand = np.zeros((21, 3))
    hand[5] = (math.inf, 0.0, 0.0)
    rk = RokokoSource("127.0.0.1", 0)
    assert rk.handle_datagram(
        rokoko_datagram(
            pose,
            hands={"left": hand},
            extra={
                "leftHand": {
                    "position": {"x": 0, "y": 1, "z": 0},
                    "rotation": {"x": 0, "y": 0, "z": 0, "w": 1},
                }
            },
        )
    )
    assert rk.hands.latest() is None and rk.health.errors == {"hands: non-finite number": 1}


def test_mvn_euler_and_position_types_and_split_samples(pose):
    from humdex.mocap.xsens import XsensSource

    src = XsensSource("127.0.0.1", 0)
    # type 01, Y-up centimetres: position (x, y, z) is ours (z, x, y) / 100; 90 deg about Y-up's
    # y is a yaw
    records = b"".join(
        struct.pack(">i6f", i + 1, 10.0, 100.0 + i, 20.0, 0.0, 90.0, 0.0) for i in range(23)
    )
    assert src.handle_datagram(mvn_header(b"01", 5, 23, len(records)) + records)
    frame = src.latest().value
    np.testing.assert_allclose(frame.position("pelvis"), (0.2, 0.1, 1.0), atol=1e-6)
    yaw = frame.quaternion("pelvis")
    assert abs(yaw[0]) == pytest.approx(math.cos(math.pi / 4), abs=1e-6)
    assert abs(yaw[3]) == pytest.approx(math.sin(math.pi / 4), abs=1e-6)
    # type 03: positions only, orientation identity
    records = b"".join(struct.pack(">i3f", i + 1, 0.0, 0.0, 0.05 * i) for i in range(23))
    assert src.handle_datagram(mvn_header(b"03", 6, 23, len(records)) + records)
    np.testing.assert_allclose(src.latest().value.quaternion("head"), (1, 0, 0, 0))
    # one sample in two datagrams: index 0 (not last), then index 1 with bit 7 set
    whole = mvn_quaternion_datagram(pose, sample=9)[24:]
    first, second = whole[: 12 * 32], whole[12 * 32 :]
    seq = src.seq
    assert not src.handle_datagram(mvn_header(b"02", 9, 12, len(first), datagram=0x00) + first)
    assert src.seq == seq
    assert src.handle_datagram(mvn_header(b"02", 9, 11, len(second), datagram=0x81) + second)
    _close_to(src.latest().value, pose, ["left_wrist", "right_ankle"])
    # meta data is read, other types are ignored without a fault, other characters skipped
    assert src.handle_datagram(mvn_header(b"12", 1, 0, 0) + b"name:Operator A\nsuit:S1\n") is False
    assert src.decoder.meta["name"] == "Operator A"
    assert not src.handle_datagram(mvn_header(b"25", 1, 0, 12) + b"00:00:01.000")
    assert not src.handle_datagram(
        mvn_quaternion_datagram(pose)[:16] + bytes([3]) + mvn_quaternion_datagram(pose)[17:]
    )
    assert src.health.malformed == 0 and src.decoder.ignored == {"25": 1}


def test_mvn_faults_are_counted_by_reason(pose):
    from humdex.mocap.xsens import XsensSource

    src = XsensSource("127.0.0.1", 0)
    good = mvn_quaternion_datagram(pose)
    cases = {
        "not an MXTP datagram": b"HELLO WORLD, NOT MVN AT ALL" + b"\0" * 8,
        "truncated header": good[:10],
        "truncated payload": mvn_header(b"02", 1, 23, 0) + good[24:-5],
        "trailing bytes": mvn_header(b"02", 1, 23, 0) + good[24:] + b"\0" * 32,
        "payload size mismatch": good[:22] + struct.pack(">H", 12) + good[24:],
        "non-finite number": mvn_quaternion_datagram(pose, nan_at="LeftHand"),
        "bad segment id": good[:24] + struct.pack(">i", 99) + good[28:],
    }
    zero_quat = bytearray(good)
    zero_quat[24 + 16 : 24 + 32] = struct.pack(">4f", 0, 0, 0, 0)
    cases["segment rotation is not a unit quaternion"] = bytes(zero_quat)
    for reason, data in cases.items():
        assert not src.handle_datagram(data), reason
        assert src.health.errors.get(reason) == 1, (reason, src.health.errors)
    assert src.handle_datagram(good)


# --- Rokoko ------------------------------------------------------------------------------------


def test_rokoko_json_gives_the_frame_and_the_gloves(pose):
    from humdex.mocap.rokoko import RokokoSource

    hand = np.array(
        [(0.3, 0.4, 1.0)]
        + [(0.3 + 0.01 * k, 0.4 + 0.02 * f, 1.0) for f in range(5) for k in range(1, 5)]
    )
    src = RokokoSource("127.0.0.1", 0)
    extra = {
        "leftHand": {
            "position": {"x": -hand[0][1], "y": hand[0][2], "z": hand[0][0]},
            "rotation": {"x": 0, "y": 0, "z": 0, "w": 1},
        }
    }
    assert src.handle_datagram(rokoko_datagram(pose, hands={"left": hand}, extra=extra))
    _close_to(
        src.latest().value,
        pose,
        ["pelvis", "chest", "left_elbow", "right_wrist", "left_knee", "right_toe"],
    )
    q = src.latest().value.quaternion("right_shoulder")
    assert abs(np.dot(q, pose.quaternion("right_shoulder"))) == pytest.approx(1, abs=1e-9)
    left = src.hands.latest().value["left"].points
    np.testing.assert_allclose(left, hand, atol=1e-12)  # all 21 points carried, tips included
    assert "right" not in src.hands.latest().value  # no right glove in this stream
    # the named actor only
    picky = RokokoSource("127.0.0.1", 0, actor="Someone")
    assert not picky.handle_datagram(rokoko_datagram(pose))
    assert picky.health.errors == {"actor not in the stream": 1}


def test_rokoko_faults_are_counted_by_reason(pose):
    from humdex.mocap.rokoko import LZ4_MAGIC, RokokoSource

    src = RokokoSource("127.0.0.1", 0)
    good = rokoko_datagram(pose)
    doc = json.loads(good)
    doc["scene"]["actors"][0]["body"]["hip"]["position"]["x"] = "1.0"
    wrong_type = json.dumps(doc).encode()
    doc["scene"]["actors"][0]["body"]["hip"]["position"]["x"] = float("nan")
    nan = json.dumps(doc).encode()  # Python writes NaN, which Studio never does
    del doc["scene"]["actors"][0]["body"]["leftHand"]
    doc["scene"]["actors"][0]["body"]["hip"]["position"]["x"] = 0.0
    missing = json.dumps(doc).encode()
    cases = {
        "not JSON": good[:-7],
        "wrong type": wrong_type,
        "non-finite number": nan,
        "incomplete skeleton": missing,
        "no scene.actors": b'{"version": 3}',
        "oversized datagram": b" " * (2 << 20),
    }
    try:
        import lz4.frame  # noqa: F401
    except ImportError:
        cases["lz4-compressed"] = LZ4_MAGIC + b"\x00" * 20
    for reason, data in cases.items():
        assert not src.handle_datagram(data), reason
        assert src.health.errors.get(reason) == 1, (reason, src.health.errors)
    assert src.handle_datagram(good)


# --- Noitom Axis -------------------------------------------------------------------------------


def test_axis_binary_and_text_frames_over_the_builtin_skeleton():
    from humdex.mocap.axis import AXIS_NEURON_JOINTS, AxisSource

    n = len(AXIS_NEURON_JOINTS)
    values = np.zeros(3 + 3 * n)  # no displacement: root xyz + yxz rotations of every joint
    values[:3] = (10.0, 95.0, -20.0)  # cm, Y-up
    left_arm = 3 + 3 * [j[0] for j in AXIS_NEURON_JOINTS].index("LeftArm")
    values[left_arm] = 90.0  # Yrotation of the left shoulder: the arm swings to face forward
    udp = AxisSource("127.0.0.1", 0, udp=True)
    assert udp.handle_datagram(axis_binary(values))
    frame = udp.latest().value
    np.testing.assert_allclose(frame.position("pelvis"), (-0.20, 0.10, 0.95), atol=1e-6)
    shoulder, elbow = frame.position("left_shoulder"), frame.position("left_elbow")
    np.testing.assert_allclose(elbow - shoulder, (-0.28, 0.0, 0.0), atol=1e-6)  # 90 deg about up
    hands = udp.hands.latest().value
    assert hands["left"].points.shape == (21, 3) and hands["right"].format == "mediapipe21"
    # the same values as a text frame ("avatar index, name, values ||") over the TCP framing
    tcp = AxisSource("127.0.0.1", 1, udp=False)
    text = b"0 Avatar00 " + b" ".join(b"%.4f" % v for v in values) + b" ||"
    assert tcp.handle_stream_bytes(text[:100]) == 0  # a frame split over reads waits
    assert tcp.handle_stream_bytes(text[100:] + b"\r\n") == 1
    np.testing.assert_allclose(tcp.latest().value.positions, frame.positions, atol=1e-5)
    # binary frames over TCP too, split anywhere between reads
    both = axis_binary(values) + axis_binary(values)
    assert tcp.handle_stream_bytes(both[:70]) == 0
    assert tcp.handle_stream_bytes(both[70:]) == 1 and tcp.superseded == 1
    np.testing.assert_allclose(tcp.latest().value.positions, frame.positions, atol=1e-6)
    # "with reference": six more values first, dropped
    assert udp.handle_datagram(
        axis_binary(np.concatenate([np.full(6, 5.0), values]), reference=True)
    )
    np.testing.assert_allclose(udp.latest().value.positions, frame.positions, atol=1e-6)
    # with displacement: 6 channels a joint, positions replace the offsets
    disp = np.zeros(6 * n)
    disp[:3] = (0.0, 100.0, 0.0)
    for j, row in enumerate(AXIS_NEURON_JOINTS[1:], start=1):
        disp[6 * j : 6 * j + 3] = row[2]
    disp[6 * 1 + 0] = -12.0  # a wider right hip than the built-in offset
    assert udp.handle_datagram(axis_binary(disp, displacement=True))
    assert udp.latest().value.position("right_hip")[1] == pytest.approx(-0.12)


def test_axis_faults_are_counted_by_reason():
    from humdex.mocap.axis import AxisSource

    udp = AxisSource("127.0.0.1", 0, udp=True)
    good = axis_binary(np.zeros(180))
    cases = {
        "truncated header": good[:40],
        "not an Axis BVH datagram": b"\0" * 64 + good[64:],
        "truncated payload": good[:-4],
        "trailing bytes": good + b"\0\0\0\0",
        "value count does not match the skeleton": axis_binary(np.zeros(100)),
        "non-finite number": axis_binary(np.r_[np.zeros(179), np.nan]),
        "oversized datagram": axis_binary(np.zeros(10), count=60000)[:64],
    }
    for reason, data in cases.items():
        assert not udp.handle_datagram(data), reason
        assert udp.health.errors.get(reason) == 1, (reason, udp.health.errors)
    tcp = AxisSource("127.0.0.1", 1)
    for frame, reason in (
        (b"0 Avatar00 1.0 abc ||", "non-numeric value"),
        (b"0 ||", "truncated frame"),
        (b"0 A " + b"1 " * 5000 + b"||", "oversized frame"),
    ):
        assert tcp.handle_stream_bytes(frame) == 0
        assert tcp.health.errors.get(reason) == 1, (reason, tcp.health.errors)
    assert udp.handle_datagram(good)


def test_axis_studio_skeleton_by_name():
    """Axis Studio's skeleton has the same value count as Axis Neuron's: the user names it."""
    from humdex.mocap.axis import AXIS_STUDIO_JOINTS, AxisSource
    from humdex.teleop.sources import open_body_source

    src = open_body_source("axis+udp://127.0.0.1:0?skeleton=axis-studio")
    assert (
        isinstance(src, AxisSource) and src.profile.resolve(src.decoder.names)["chest"] == "Spine2"
    )
    values = np.zeros(180)
    values[1] = 100.0
    assert src.handle_datagram(axis_binary(values))
    frame = src.latest().value
    names = [j[0] for j in AXIS_STUDIO_JOINTS]
    spine_top = sum(AXIS_STUDIO_JOINTS[names.index(n)][2][1] for n in ("Spine", "Spine1", "Spine2"))
    assert frame.position("chest")[2] == pytest.approx(1.0 + spine_top / 100)
    assert frame.position("neck")[2] == pytest.approx(1.0 + (spine_top + 19) / 100)
    with pytest.raises(Exception, match="axis-neuron, axis-studio"):
        AxisSource("127.0.0.1", 0, udp=True, skeleton="axis-pro")


def test_axis_skeleton_file_replaces_the_builtin(tmp_path):
    """A BVH from the same software gives the layout (here the built-in one, written out in
    depth-first order, which is the broadcast order) and its units and up axis are detected."""
    from humdex.mocap.axis import AxisSource, builtin_skeleton, bvh_text

    skel = builtin_skeleton(displacement=False)
    path = tmp_path / "studio.bvh"
    path.write_text(bvh_text(skel, np.zeros((1, 180))))
    src = AxisSource("127.0.0.1", 0, udp=True, skeleton=path)
    values = np.zeros(180)
    values[1] = 100.0
    assert src.handle_datagram(axis_binary(values))
    builtin = AxisSource("127.0.0.1", 0, udp=True)
    builtin.handle_datagram(axis_binary(values))
    np.testing.assert_allclose(
        src.latest().value.positions, builtin.latest().value.positions, atol=1e-9
    )
    with pytest.raises(Exception, match="not a file"):
        AxisSource("127.0.0.1", 0, udp=True, skeleton=tmp_path / "absent.bvh")


# --- fuzz: any bytes, any truncation, any mutation: counted, never raised, stream goes on --------


def _sources(pose):
    from humdex.mocap.axis import AxisSource
    from humdex.mocap.rokoko import RokokoSource
    from humdex.mocap.xsens import XsensSource

    return [
        (XsensSource("127.0.0.1", 0), mvn_quaternion_datagram(pose)),
        (RokokoSource("127.0.0.1", 0), rokoko_datagram(pose)),
        (AxisSource("127.0.0.1", 0, udp=True), axis_binary(np.r_[0, 100, 0, np.zeros(177)])),
    ]


_FUZZ = {
    "max_examples": 150,
    "deadline": None,
    "suppress_health_check": [HealthCheck.function_scoped_fixture],
}


@settings(**_FUZZ)
@given(data=st.data())
def test_fuzzed_datagrams_are_counted_and_never_stop_the_stream(pose, data):
    for src, good in _sources(pose):
        kind = data.draw(st.sampled_from(["random", "truncated", "mutated", "oversized"]))
        if kind == "random":
            bad = data.draw(st.binary(max_size=2048))
        elif kind == "truncated":
            bad = good[: data.draw(st.integers(0, len(good) - 1))]
        elif kind == "mutated":
            at = data.draw(st.integers(0, len(good) - 1))
            bad = good[:at] + bytes([data.draw(st.integers(0, 255))]) + good[at + 1 :]
        else:
            bad = good + data.draw(st.binary(min_size=1, max_size=4096))
        before = src.health.received + src.health.malformed + src.health.dropped_nonfinite
        delivered = src.handle_datagram(bad)
        after = src.health.received + src.health.malformed + src.health.dropped_nonfinite
        assert after - before <= 1
        if delivered:  # a mutation that still decodes must be a finite frame
            assert src.latest().value.is_finite()
        assert src.handle_datagram(good)  # the stream goes on


@settings(**_FUZZ)
@given(
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=5),
        st.none(),
        st.booleans(),
        st.lists(st.integers(), max_size=3),
        st.integers(min_value=-(2**70), max_value=2**70),
    )
)
def test_rokoko_fuzzed_json_values(pose, value):
    from humdex.mocap.rokoko import RokokoSource

    src = RokokoSource("127.0.0.1", 0)
    doc = json.loads(rokoko_datagram(pose))
    doc["scene"]["actors"][0]["body"]["leftHand"]["rotation"]["w"] = value
    ok = src.handle_datagram(json.dumps(doc).encode())
    assert ok == (src.health.malformed == 0)
    if ok:
        assert src.latest().value.is_finite()


def test_loopback_sockets_count_garbage_and_keep_delivering(pose):
    """The real receiver threads on loopback: garbage between good datagrams is counted by
    reason while every good one is delivered."""
    srcs = [s for s, _ in _sources(pose)]
    goods = [g for _, g in _sources(pose)]
    for s in srcs:
        s.start()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for _ in range(20):
            for s, g in zip(srcs, goods, strict=True):
                tx.sendto(g[: len(g) // 2], s.address)
                tx.sendto(g, s.address)
                time.sleep(0.002)
        deadline = time.monotonic() + 3
        while any(s.datagrams < 40 for s in srcs) and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        tx.close()
        for s in srcs:
            s.stop()
    for s in srcs:
        assert s.health.received == 20 and s.health.malformed == 20, (s.name, s.health.as_dict())
        assert sum(s.health.errors.values()) == 20


def test_axis_tcp_source_reconnects_when_the_server_restarts():
    """Axis Neuron closing the connection (restart, broadcast toggled) is counted and the
    source connects again, without the user restarting teleop."""
    from humdex.mocap.axis import AxisSource

    values = np.r_[0.0, 100.0, 0.0, np.zeros(177)]
    frame = b"0 Avatar00 " + b" ".join(b"%g" % v for v in values) + b" ||"
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    src = AxisSource("127.0.0.1", server.getsockname()[1])
    src.start()
    try:
        for k in range(2):
            conn, _ = server.accept()
            conn.sendall(frame)
            deadline = time.monotonic() + 3
            while src.health.received <= k and time.monotonic() < deadline:
                time.sleep(0.01)
            conn.close()
    finally:
        src.stop()
        server.close()
    assert src.health.received == 2 and src.disconnects >= 1 and src.health.malformed == 0


def test_uris_open_the_sources_and_refuse_bad_options():
    from humdex.errors import ConfigError
    from humdex.mocap.axis import AxisSource
    from humdex.mocap.rokoko import RokokoSource
    from humdex.mocap.xsens import XsensSource
    from humdex.teleop.sources import open_body_source, open_hand_source

    x = open_body_source("xsens://127.0.0.1:9999?character=2")
    assert isinstance(x, XsensSource) and x.port == 9999 and x.decoder.character == 2
    assert open_body_source("xsens://127.0.0.1").port == 9763
    assert isinstance(open_body_source("rokoko://127.0.0.1?actor=Bob"), RokokoSource)
    a = open_body_source("axis://127.0.0.1")
    assert isinstance(a, AxisSource) and a.tcp and a.port == 7001
    u = open_body_source("axis+udp://127.0.0.1")
    assert not u.tcp and u.port == 7002
    assert open_hand_source("body", body=x) is x.hands
    for uri in (
        "xsens://127.0.0.1?character=x",
        "xsens://127.0.0.1?actor=1",
        "rokoko://127.0.0.1:99999",
    ):
        with pytest.raises(ConfigError):
            open_body_source(uri)
    with pytest.raises(ConfigError, match="--hands body"):
        open_hand_source("body", body=None)
