"""Rokoko Studio live streaming ("Custom" target, JSON v3) over UDP; the port is set in Studio.

Layout, after Rokoko's public Studio live-streaming description and its open-source Unity /
Unreal live plugins, which read the same JSON: one datagram per frame,
`{"version": 3, "fps": F, "scene": {"timestamp": T, "actors": [{"name": ..., "meta": {...},
"body": {JOINT: {"position": {"x", "y", "z"}, "rotation": {"x", "y", "z", "w"}}, ...}}, ...]}}`.
Joints are world poses in Unity's frame (Y-up, left-handed, metres), named `hip`, `spine`,
`chest`, `neck`, `head`, `leftShoulder` (clavicle), `leftUpperArm`, `leftLowerArm`, `leftHand`,
`leftUpLeg`, `leftLeg`, `leftFoot`, `leftToe`, ... and, with Smartgloves, `leftThumbProximal`,
`leftThumbMedial`, `leftThumbDistal`, `leftThumbTip`, then Index, Middle, Ring and Little the
same way. Axes change as for VMC (humdex.mocap.vmc: (x, y, z) -> (z, -x, y)).

Studio can also compress the JSON with LZ4 (frame format); such datagrams are read when the
`lz4` package is installed, else counted as "lz4-compressed" (choose uncompressed JSON in
Studio). `?actor=NAME` picks an actor (default: the first).
"""

from __future__ import annotations

import json

import numpy as np

from humdex.frames import HumanFrame
from humdex.mocap.skeletons import Profile
from humdex.mocap.stream import (
    FINGERS,
    Decoded,
    StreamError,
    StreamSource,
    check_pose,
    mediapipe_hand,
    vendor_segments,
)
from humdex.mocap.vmc import unity_to_ours_quat, unity_to_ours_vector

DEFAULT_PORT = 14043
LZ4_MAGIC = b"\x04\x22\x4d\x18"
MAX_JSON_BYTES = 1 << 20

_SIDES = (("left", "left"), ("right", "right"))
ROKOKO_PROFILE = Profile(  # v3 names first; the Unity-style leg names some plugins use after
    "rokoko",
    {
        "pelvis": ("hip",),
        "spine": ("spine",),
        "chest": ("chest",),
        "neck": ("neck",),
        "head": ("head",),
        **{
            f"{s}_{j}": tuple(f"{s}{seg}" for seg in segs)
            for s, _ in _SIDES
            for j, segs in (
                ("shoulder", ("UpperArm",)),
                ("elbow", ("LowerArm",)),
                ("wrist", ("Hand",)),
                ("hip", ("UpLeg", "UpperLeg")),
                ("knee", ("Leg", "LowerLeg")),
                ("ankle", ("Foot",)),
                ("toe", ("Toe",)),
            )
        },
    },
    description="Rokoko Studio live JSON (hip, spine, chest, leftUpperArm, leftUpLeg, leftLeg)",
)
_FINGER_NAMES = {
    "thumb": "Thumb",
    "index": "Index",
    "middle": "Middle",
    "ring": "Ring",
    "little": "Little",
}
_PHALANGES = ("Proximal", "Medial", "Distal", "Tip")
_FROM_CANONICAL = {
    "hip": ("pelvis", "pelvis", 0.0),
    "spine": ("spine", "spine", 0.0),
    "chest": ("chest", "chest", 0.0),
    "neck": ("neck", "neck", 0.0),
    "head": ("head", "head", 0.0),
    **{
        f"{s}{seg}": (f"{s}_{j}", f"{s}_{j}", 0.0)
        for s, _ in _SIDES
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
    "leftShoulder": ("chest", "left_shoulder", 0.3),
    "rightShoulder": ("chest", "right_shoulder", 0.3),
}


def _number(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StreamError("wrong type")
    return float(value)


def _joint(entry) -> tuple[tuple, tuple]:
    """A joint's (position, wxyz) in humdex's frame from its Unity-frame JSON."""
    if not isinstance(entry, dict):
        raise StreamError("wrong type")
    p, r = entry.get("position"), entry.get("rotation")
    if not isinstance(p, dict) or not isinstance(r, dict):
        raise StreamError("joint without position and rotation")
    try:
        pos = unity_to_ours_vector([_number(p[k]) for k in "xyz"])
        quat = unity_to_ours_quat([_number(r[k]) for k in "xyzw"])
    except KeyError:
        raise StreamError("joint without position and rotation") from None
    check_pose(pos, quat, "joint")
    return pos, quat


def _load(data: bytes):
    if data.startswith(LZ4_MAGIC):
        try:
            import lz4.frame
        except ImportError:
            raise StreamError("lz4-compressed") from None
        try:
            data = lz4.frame.decompress(data)
        except RuntimeError:
            raise StreamError("bad lz4 frame") from None
    if len(data) > MAX_JSON_BYTES:
        raise StreamError("oversized datagram")
    try:
        return json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        raise StreamError("not JSON") from None


class RokokoDecoder:
    def __init__(self, actor: str | None = None) -> None:
        self.actor = actor

    def decode(self, data: bytes) -> Decoded | None:
        doc = _load(data)
        scene = doc.get("scene") if isinstance(doc, dict) else None
        actors = scene.get("actors") if isinstance(scene, dict) else None
        if not isinstance(actors, list):
            raise StreamError("no scene.actors")
        chosen = None
        for actor in actors:
            if isinstance(actor, dict) and (self.actor is None or actor.get("name") == self.actor):
                chosen = actor
                break
        if chosen is None:
            if self.actor is not None:
                raise StreamError("actor not in the stream")
            return None  # a scene with no actor yet: nothing to deliver, nothing wrong
        body = chosen.get("body")
        if not isinstance(body, dict):
            raise StreamError("actor without body")
        wanted = {n for names in ROKOKO_PROFILE.joints.values() for n in names}
        segments = {
            name: tuple(np.asarray(v, float) for v in _joint(body[name]))
            for name in wanted
            if name in body
        }
        try:
            return Decoded(segments, self._hands(body))
        except StreamError as exc:  # a glove fault drops the hands, not the body
            return Decoded(segments, hand_fault=str(exc))

    @staticmethod
    def _hands(body: dict) -> dict[str, np.ndarray]:
        out = {}
        for side, prefix in _SIDES:
            names = [f"{prefix}{_FINGER_NAMES[f]}{p}" for f in FINGERS for p in _PHALANGES]
            if f"{prefix}Hand" not in body or not all(n in body for n in names):
                continue
            pts = [_joint(body[n])[0] for n in names]
            chains = [pts[4 * k : 4 * k + 4] for k in range(5)]
            out[side] = mediapipe_hand(_joint(body[f"{prefix}Hand"])[0], chains)
        return out


class RokokoSource(StreamSource):
    """`rokoko://HOST:PORT`: Rokoko Studio's JSON stream, bound here (UDP)."""

    name = "rokoko"
    profile = ROKOKO_PROFILE

    def __init__(
        self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, actor: str | None = None
    ) -> None:
        super().__init__(host, port)
        self.decoder = RokokoDecoder(actor)

    def decode(self, data: bytes) -> Decoded | None:
        return self.decoder.decode(data)


# --- encoding (the replay tool and the tests) ------------------------------------------------


def _ours_to_unity(pos, quat) -> dict:
    a, b, c = (float(v) for v in pos)
    w, qx, qy, qz = (float(v) for v in quat)
    return {
        "position": {"x": -b, "y": c, "z": a},
        "rotation": {"x": qy, "y": -qz, "z": -qx, "w": w},
    }


def encode_scene(
    joints: dict[str, tuple], timestamp: float = 0.0, actor: str = "Actor", fps: int = 60
) -> bytes:
    """A JSON v3 datagram of one actor, joints given as name -> (position, wxyz) in humdex's
    frame (converted to Unity's)."""
    body = {name: _ours_to_unity(*pose) for name, pose in joints.items()}
    gloves = any(name.endswith("Tip") for name in joints)
    doc = {
        "version": 3,
        "fps": fps,
        "scene": {
            "timestamp": timestamp,
            "actors": [
                {"name": actor, "meta": {"hasBody": True, "hasGloves": gloves}, "body": body}
            ],
        },
    }
    return json.dumps(doc, separators=(",", ":")).encode()


def finger_joints(hands: dict[str, np.ndarray]) -> dict[str, tuple]:
    """Rokoko's glove joints (positions; identity rotations) of mediapipe21 hands."""
    out = {}
    for side, points in hands.items():
        for f, finger in enumerate(FINGERS):
            for k, part in enumerate(_PHALANGES):
                out[f"{side}{_FINGER_NAMES[finger]}{part}"] = (
                    points[1 + 4 * f + k],
                    (1.0, 0.0, 0.0, 0.0),
                )
    return out


def encode_frame(
    frame: HumanFrame, sample: int, hands: dict[str, np.ndarray] | None = None
) -> list[bytes]:
    """Replay: one canonical frame (and optionally mediapipe21 hands) as a Rokoko datagram."""
    joints = vendor_segments(frame, _FROM_CANONICAL)
    if hands:
        joints.update(finger_joints(hands))
    return [encode_scene(joints, frame.timestamp)]


__all__ = [
    "DEFAULT_PORT",
    "ROKOKO_PROFILE",
    "RokokoDecoder",
    "RokokoSource",
    "encode_frame",
    "encode_scene",
]
