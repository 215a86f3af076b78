"""Xsens MVN (Analyze / Animate) network streamer: UDP datagrams, default port 9763.

Layout, after Xsens' public "MVN real-time network streaming protocol specification" (document
MV0305P; big-endian throughout). A 24-byte header: the ID string "MXTP" + two ASCII digits of
message type, int32 sample counter, uint8 datagram counter (bit 7 set on the last datagram of
a sample, the low bits its index), uint8 number of items, int32 time code (ms), uint8 character
ID, uint8 body segments, uint8 props, uint8 finger-tracking segments (these three from MVN 2019;
zero before), 2 reserved bytes, uint16 payload size. Then the items:

- type 02, pose as quaternions (the one to choose): int32 segment ID, position x y z (m),
  rotation q1..q4 (re, i, j, k), in MVN's Z-up right-handed frame, which is humdex's own;
- type 01, pose as Euler angles (for MotionBuilder): ID, x y z in centimetres, rotation x y z
  in degrees, Y-up right-handed: positions turn as (x, y, z) -> (z, x, y) like a Y-up BVH; the
  angles compose as R = Ry Rx Rz (z first, then x, then y), the order Xsens' own Unity
  live plugin applies them in (Unity's `Quaternion.Euler`);
- type 03, positions only: ID, x y z (Z-up); orientations are then unknown (identity);
- types 12 (character meta data, "key:value" text lines) and 13 (scaling) are read for the
  character name and otherwise ignored, as are all other types (counted in `ignored`).

Body segments are MVN's 23 in their fixed order (IDs 1..23, `SEGMENTS`); finger-tracking
segments follow the body segments and props, 20 per hand, left first (`FINGER_SEGMENTS`), and
become `mediapipe21` keypoints (segment origins are joints: the carpus origin is the wrist, a
first metacarpal's the thumb CMC; MVN sends no fingertips, they are extrapolated).
"""

from __future__ import annotations

import struct

import numpy as np

from humdex.frames import HumanFrame
from humdex.mocap.skeletons import Profile
from humdex.mocap.stream import (
    Decoded,
    StreamError,
    StreamSource,
    check_pose,
    mediapipe_hand,
    vendor_segments,
)

DEFAULT_PORT = 9763
HEADER = struct.Struct(">6sIBBIBBBBHH")
assert HEADER.size == 24

SEGMENTS = (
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
)
_FINGER_PARTS = (
    "Carpus",
    "FirstMetacarpal",
    "FirstProximalPhalange",
    "FirstDistalPhalange",
    *(
        f"{n}{p}"
        for n in ("Second", "Third", "Fourth", "Fifth")
        for p in ("Metacarpal", "ProximalPhalange", "MiddlePhalange", "DistalPhalange")
    ),
)
FINGER_SEGMENTS = tuple(f"{side}{part}" for side in ("Left", "Right") for part in _FINGER_PARTS)
assert len(FINGER_SEGMENTS) == 40

#: the MVN segments (by their origin, a joint) that carry each canonical joint
MVN_PROFILE = Profile(
    "xsens-mvn",
    {
        "pelvis": ("Pelvis",),
        "spine": ("L3",),
        "chest": ("T8",),
        "neck": ("Neck",),
        "head": ("Head",),
        **{
            f"{s}_{j}": (f"{S}{seg}",)
            for s, S in (("left", "Left"), ("right", "Right"))
            for j, seg in (
                ("shoulder", "UpperArm"),
                ("elbow", "ForeArm"),
                ("wrist", "Hand"),
                ("hip", "UpperLeg"),
                ("knee", "LowerLeg"),
                ("ankle", "Foot"),
                ("toe", "Toe"),
            )
        },
    },
    description="Xsens MVN network stream, 23 segments (Pelvis, L5, L3, T12, T8, ..., LeftToe)",
)

#: what the replay tool sends for each MVN segment: (joint a, joint b, fraction from a to b)
_FROM_CANONICAL = {
    "Pelvis": ("pelvis", "pelvis", 0.0),
    "L5": ("pelvis", "spine", 0.5),
    "L3": ("spine", "spine", 0.0),
    "T12": ("spine", "chest", 0.5),
    "T8": ("chest", "chest", 0.0),
    "Neck": ("neck", "neck", 0.0),
    "Head": ("head", "head", 0.0),
    **{
        f"{S}{seg}": (f"{s}_{j}", f"{s}_{j}", 0.0)
        for s, S in (("left", "Left"), ("right", "Right"))
        for j, seg in (
            ("shoulder", "UpperArm"),
            ("elbow", "ForeArm"),
            ("wrist", "Hand"),
            ("hip", "UpperLeg"),
            ("knee", "LowerLeg"),
            ("ankle", "Foot"),
            ("toe", "Toe"),
        )
    },
    "RightShoulder": ("chest", "right_shoulder", 0.3),
    "LeftShoulder": ("chest", "left_shoulder", 0.3),
}

_ITEM = {"01": struct.Struct(">i6f"), "02": struct.Struct(">i7f"), "03": struct.Struct(">i3f")}
_Y_UP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # (x, y, z) -> (z, x, y)


def _euler_yup_to_ours(position, degrees) -> tuple[np.ndarray, np.ndarray]:
    from humdex.geometry import axis_rotation, matrix_to_quat

    r_x, r_y, r_z = (axis_rotation(axis, a) for axis, a in enumerate(np.radians(degrees)))
    rot = _Y_UP @ (r_y @ r_x @ r_z) @ _Y_UP.T
    return _Y_UP @ (0.01 * np.asarray(position, dtype=float)), matrix_to_quat(rot)


class MvnDecoder:
    """MXTP datagrams -> `Decoded` (one per complete sample of the chosen character)."""

    def __init__(self, character: int = 0) -> None:
        self.character = character
        self.meta: dict[str, str] = {}
        self.ignored: dict[str, int] = {}
        self._pending: tuple[int, dict, dict] | None = None  # (sample, body, fingers)
        self._finger_fault: str | None = None

    def decode(self, data: bytes) -> Decoded | None:
        if len(data) < HEADER.size:
            mxtp = data.startswith(b"MXTP") or (data and b"MXTP".startswith(data))
            raise StreamError("truncated header" if mxtp else "not an MXTP datagram")
        (
            ident,
            sample,
            dgram,
            items,
            _time_ms,
            character,
            n_body,
            n_props,
            n_fingers,
            _r,
            payload,
        ) = HEADER.unpack_from(data)
        if ident[:4] != b"MXTP" or not ident[4:].isdigit():
            raise StreamError("not an MXTP datagram")
        kind = ident[4:].decode()
        if payload and payload != len(data) - HEADER.size:
            raise StreamError("payload size mismatch")
        if kind == "12":
            self._read_meta(data[HEADER.size :])
            return None
        item = _ITEM.get(kind)
        if item is None:
            self.ignored[kind] = self.ignored.get(kind, 0) + 1
            return None
        if character != self.character:
            return None
        body_size = len(data) - HEADER.size
        if body_size != items * item.size:
            raise StreamError(
                "truncated payload" if body_size < items * item.size else "trailing bytes"
            )
        body, fingers = self._items(data, kind, item, items, n_body, n_props, n_fingers)
        last = bool(dgram & 0x80)
        if self._pending is not None and self._pending[0] == sample:
            body, fingers = {**self._pending[1], **body}, {**self._pending[2], **fingers}
        elif self._pending is not None:
            self._pending = None
            if not last or dgram & 0x7F:
                raise StreamError("incomplete sample")
        if not last:
            self._pending = (sample, body, fingers)
            return Decoded({}, complete=False)
        self._pending = None
        if self._finger_fault:
            return Decoded(body, hand_fault=self._finger_fault)
        return Decoded(body, _hands(fingers) if len(fingers) == 40 else {})

    def _items(self, data, kind, item, items, n_body, n_props, n_fingers):
        body: dict = {}
        fingers: dict = {}
        if n_body == 0 and n_props == 0 and n_fingers == 0:  # pre-2019 sender: body only
            n_body = min(items, len(SEGMENTS))
        self._finger_fault = None
        for k, values in enumerate(item.iter_unpack(data[HEADER.size :])):
            seg_id, numbers = values[0], values[1:]
            if k >= n_body:  # props and fingers: a fault there drops the hands, not the body
                if k >= n_body + n_props and k - n_body - n_props < len(FINGER_SEGMENTS):
                    point = np.asarray(numbers[:3], float)
                    if np.isfinite(point).all():
                        fingers[FINGER_SEGMENTS[k - n_body - n_props]] = (
                            _Y_UP @ (0.01 * point) if kind == "01" else point
                        )
                    else:
                        self._finger_fault = "non-finite number"
                continue
            if kind == "02":
                pos, quat = numbers[:3], numbers[3:]
                check_pose(pos, quat)
            elif kind == "01":
                check_pose(numbers[:3], (1.0, 0.0, 0.0, 0.0))
                if not np.isfinite(numbers[3:]).all():
                    raise StreamError("non-finite number")
                pos, quat = _euler_yup_to_ours(numbers[:3], numbers[3:])
            else:
                pos, quat = numbers, (1.0, 0.0, 0.0, 0.0)
                check_pose(pos, quat)
            if not 1 <= seg_id <= len(SEGMENTS):
                raise StreamError("bad segment id")
            body[SEGMENTS[seg_id - 1]] = (np.asarray(pos, float), np.asarray(quat, float))
        return body, fingers

    def _read_meta(self, payload: bytes) -> None:
        text = payload.decode("utf-8", "replace")
        for line in text.splitlines():
            key, sep, value = line.partition(":")
            if sep and len(self.meta) < 64:
                self.meta[key.strip()[:64]] = value.strip()[:256]


def _hands(fingers: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = {}
    for side, word in (("left", "Left"), ("right", "Right")):
        f = {k[len(word) :]: v for k, v in fingers.items() if k.startswith(word)}
        chains = [[f["FirstMetacarpal"], f["FirstProximalPhalange"], f["FirstDistalPhalange"]]]
        chains += [
            [f[f"{n}ProximalPhalange"], f[f"{n}MiddlePhalange"], f[f"{n}DistalPhalange"]]
            for n in ("Second", "Third", "Fourth", "Fifth")
        ]
        out[side] = mediapipe_hand(f["Carpus"], chains)
    return out


class XsensSource(StreamSource):
    """`xsens://HOST:PORT`: MVN's network streamer, bound here (UDP); `?character=N` picks one
    character of a multi-person stream (default 0)."""

    name = "xsens"
    profile = MVN_PROFILE

    def __init__(
        self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, character: int = 0
    ) -> None:
        super().__init__(host, port)
        self.decoder = MvnDecoder(character)

    def decode(self, data: bytes) -> Decoded | None:
        return self.decoder.decode(data)


# --- encoding (the replay tool and the tests) ------------------------------------------------


def encode_header(
    kind: str,
    sample: int,
    items: int,
    payload: int,
    *,
    time_ms: int = 0,
    character: int = 0,
    body: int = 0,
    props: int = 0,
    fingers: int = 0,
    datagram: int = 0x80,
) -> bytes:
    return HEADER.pack(
        b"MXTP" + kind.encode(),
        sample & 0xFFFFFFFF,
        datagram,
        items,
        time_ms & 0xFFFFFFFF,
        character,
        body,
        props,
        fingers,
        0,
        payload,
    )


def encode_quaternion_pose(
    segments: dict[str, tuple],
    sample: int,
    time_ms: int = 0,
    character: int = 0,
    fingers: dict[str, np.ndarray] | None = None,
) -> bytes:
    """A type-02 datagram of the 23 body segments (name -> (position, wxyz)), optionally followed
    by the 40 finger-tracking segments (name -> position; identity rotations)."""
    item = _ITEM["02"]
    parts = [
        item.pack(i + 1, *segments[name][0], *segments[name][1]) for i, name in enumerate(SEGMENTS)
    ]
    if fingers:
        parts += [
            item.pack(24 + k, *fingers[name], 1.0, 0.0, 0.0, 0.0)
            for k, name in enumerate(FINGER_SEGMENTS)
        ]
    payload = b"".join(parts)
    return (
        encode_header(
            "02",
            sample,
            len(parts),
            len(payload),
            time_ms=time_ms,
            character=character,
            body=len(SEGMENTS),
            fingers=len(FINGER_SEGMENTS) if fingers else 0,
        )
        + payload
    )


def frame_to_segments(frame: HumanFrame) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The 23 MVN segment poses the replay tool sends for a canonical frame."""
    return vendor_segments(frame, _FROM_CANONICAL)


def fingers_from_mediapipe(hands: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The 40 finger-segment origins of mediapipe21 hands (both sides): the carpus at the wrist,
    a metacarpal's origin halfway from the wrist to its MCP (the thumb's at the CMC); MVN has
    no fingertips, so those are left out."""
    out = {}
    for side, word in (("left", "Left"), ("right", "Right")):
        p = np.asarray(hands[side], dtype=float)
        out[f"{word}Carpus"] = p[0]
        out[f"{word}FirstMetacarpal"], out[f"{word}FirstProximalPhalange"] = p[1], p[2]
        out[f"{word}FirstDistalPhalange"] = p[3]
        for k, n in enumerate(("Second", "Third", "Fourth", "Fifth")):
            mcp = 5 + 4 * k
            out[f"{word}{n}Metacarpal"] = 0.5 * (p[0] + p[mcp])
            out[f"{word}{n}ProximalPhalange"] = p[mcp]
            out[f"{word}{n}MiddlePhalange"] = p[mcp + 1]
            out[f"{word}{n}DistalPhalange"] = p[mcp + 2]
    return out


def encode_frame(
    frame: HumanFrame, sample: int, hands: dict[str, np.ndarray] | None = None
) -> list[bytes]:
    """Replay: one canonical frame (and optionally mediapipe21 hands, both sides) as MVN
    datagrams (type 02)."""
    return [
        encode_quaternion_pose(
            frame_to_segments(frame),
            sample,
            time_ms=int(frame.timestamp * 1000),
            fingers=fingers_from_mediapipe(hands) if hands else None,
        )
    ]


__all__ = [
    "DEFAULT_PORT",
    "FINGER_SEGMENTS",
    "MVN_PROFILE",
    "SEGMENTS",
    "MvnDecoder",
    "XsensSource",
    "encode_frame",
    "encode_header",
    "encode_quaternion_pose",
]
