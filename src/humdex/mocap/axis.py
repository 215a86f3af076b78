"""Noitom Axis Neuron / Axis Studio BVH broadcasting: the channels of the Axis BVH skeleton,
one frame at a time, as text over TCP (`axis://HOST:PORT`, the software is the server; Axis
Neuron's default 7001) or binary over UDP (`axis+udp://HOST:PORT`, bound here; Axis Neuron's
default 7002, Axis Studio's advanced broadcast 7007).

Layout, after Noitom's public Axis Neuron user manual and the NeuronDataReader SDK header
(`BvhDataHeader`):

- text: frames separated by `||`; each is the avatar index, the avatar name, then the channel
  values (numbers separated by spaces), in BVH channel order (over TCP, `axis://`, which also
  reads binary frames when Axis sends those over TCP);
- binary: a 64-byte little-endian header (uint16 token 0xDDFF, 4 version bytes, uint16 value
  count, uint8 with-displacement, uint8 with-reference, uint32 avatar index, 32-byte avatar
  name, uint32 frame index, 12 reserved bytes, uint16 token 0xEEFF), then the float32 values.

The stream carries no hierarchy: the receiver needs the skeleton. By default it is Axis Neuron's
59-joint BVH skeleton (`AXIS_NEURON_JOINTS`: Hips, legs, Spine..Spine3, Neck, Head, arms, 19
finger joints a hand); `?skeleton=axis-studio` is Axis Studio's (Spine..Spine2, Neck, Neck1,
Head). Both have approximate offsets (cm, Y-up), with or without displacement (six channels per
joint, then the stream's positions replace the offsets) told apart by the value count; a "with
reference" stream's extra first six values are dropped. For any other skeleton (a changed
export, a different body size without displacement) pass a BVH exported by the same software
with the same settings: `?skeleton=FILE.bvh`. Canonical joints come from the skeleton profile
detected from the joint names (humdex.mocap.skeletons); fingers become `mediapipe21` keypoints,
the fingertips at the End Sites of the distal joints. Axis Studio's "advanced" broadcast (port
7007: gzip-compressed, a different framing) is not read.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from humdex.errors import ParseError
from humdex.mocap.bvh import Bvh, read_bvh, resolve_units, resolve_up, to_world
from humdex.mocap.skeletons import Profile, detect_profile
from humdex.mocap.stream import (
    FINGERS,
    Decoded,
    StreamError,
    StreamSource,
    mediapipe_hand,
)

TCP_PORT = 7001
UDP_PORT = 7002
HEADER = struct.Struct("<H4BHBBI32sI12sH")
assert HEADER.size == 64
TOKEN1, TOKEN2 = 0xDDFF, 0xEEFF
_TOKEN1_BYTES = struct.pack("<H", TOKEN1)
MAX_VALUES = 4096

_ROT = ("Yrotation", "Xrotation", "Zrotation")  # Axis Neuron's rotation order
_POS = ("Xposition", "Yposition", "Zposition")


def _side_table(s: str, x: float, chest: str) -> list[tuple[str, str, tuple, tuple | None]]:
    """(name, parent, offset cm, end-site offset or None) of one arm; x = +1 left, -1 right."""
    rows = [
        (f"{s}Shoulder", chest, (3 * x, 7 if chest == "Spine3" else 13, 0), None),
        (f"{s}Arm", f"{s}Shoulder", (14 * x, 0, 0), None),
        (f"{s}ForeArm", f"{s}Arm", (28 * x, 0, 0), None),
        (f"{s}Hand", f"{s}ForeArm", (25 * x, 0, 0), None),
        (f"{s}HandThumb1", f"{s}Hand", (2.5 * x, 0, 3), None),
        (f"{s}HandThumb2", f"{s}HandThumb1", (3 * x, 0, 2), None),
        (f"{s}HandThumb3", f"{s}HandThumb2", (3 * x, 0, 0), (2.5 * x, 0, 0)),
    ]
    for finger, z in (("Index", 2.0), ("Middle", 0.5), ("Ring", -1.0), ("Pinky", -2.5)):
        rows += [
            (f"{s}InHand{finger}", f"{s}Hand", (3 * x, 0, z), None),
            (f"{s}Hand{finger}1", f"{s}InHand{finger}", (6 * x, 0, 0), None),
            (f"{s}Hand{finger}2", f"{s}Hand{finger}1", (4 * x, 0, 0), None),
            (f"{s}Hand{finger}3", f"{s}Hand{finger}2", (2.5 * x, 0, 0), (2 * x, 0, 0)),
        ]
    return rows


_LEGS = (
    ("Hips", None, (0, 100, 0), None),
    ("RightUpLeg", "Hips", (-9, 0, 0), None),
    ("RightLeg", "RightUpLeg", (0, -43, 0), None),
    ("RightFoot", "RightLeg", (0, -41, 0), (0, -6, 12)),
    ("LeftUpLeg", "Hips", (9, 0, 0), None),
    ("LeftLeg", "LeftUpLeg", (0, -43, 0), None),
    ("LeftFoot", "LeftLeg", (0, -41, 0), (0, -6, 12)),
)
#: Axis Neuron's BVH skeleton in broadcast order: (name, parent, offset cm, end site)
AXIS_NEURON_JOINTS: tuple = (
    *_LEGS,
    ("Spine", "Hips", (0, 10, 0), None),
    ("Spine1", "Spine", (0, 10, 0), None),
    ("Spine2", "Spine1", (0, 10, 0), None),
    ("Spine3", "Spine2", (0, 8, 0), None),
    ("Neck", "Spine3", (0, 10, 0), None),
    ("Head", "Neck", (0, 9, 0), (0, 15, 0)),
    *_side_table("Right", -1.0, "Spine3"),
    *_side_table("Left", 1.0, "Spine3"),
)
#: Axis Studio's: the same count, but three spine joints and Neck1 (the arms hang from Spine2),
#: so the two cannot be told apart by their value count
AXIS_STUDIO_JOINTS: tuple = (
    *_LEGS,
    ("Spine", "Hips", (0, 8, 0), None),
    ("Spine1", "Spine", (0, 18, 0), None),
    ("Spine2", "Spine1", (0, 13, 0), None),
    ("Neck", "Spine2", (0, 19, 0), None),
    ("Neck1", "Neck", (0, 4, 0), None),
    ("Head", "Neck1", (0, 4, 0), (0, 15, 0)),
    *_side_table("Right", -1.0, "Spine2"),
    *_side_table("Left", 1.0, "Spine2"),
)
assert len(AXIS_NEURON_JOINTS) == len(AXIS_STUDIO_JOINTS) == 59
#: `?skeleton=` names of the built-in skeletons (approximate offsets, cm, Y-up)
BUILTIN_SKELETONS = {"axis-neuron": AXIS_NEURON_JOINTS, "axis-studio": AXIS_STUDIO_JOINTS}


def builtin_skeleton(displacement: bool, name: str = "axis-neuron") -> Bvh:
    """A built-in skeleton as a `Bvh` with no frames (channels with or without displacement)."""
    table = BUILTIN_SKELETONS[name]
    names = [j[0] for j in table]
    parents = np.array([-1 if j[1] is None else names.index(j[1]) for j in table])
    offsets = np.array([j[2] for j in table], dtype=float)
    channels = [(_POS + _ROT) if (displacement or i == 0) else _ROT for i in range(len(names))]
    starts = np.concatenate([[0], np.cumsum([len(c) for c in channels])[:-1]]).astype(int)
    ends = [(i, np.array(j[3], dtype=float)) for i, j in enumerate(table) if j[3]]
    return Bvh(
        name,
        names,
        parents,
        offsets,
        channels,
        starts,
        1 / 60,
        np.zeros((0, int(sum(len(c) for c in channels)))),
        ends,
    )


def bvh_text(bvh: Bvh, frames: np.ndarray | None = None) -> str:
    """`bvh` (its hierarchy, and `frames` or its own motion) written as a BVH file."""
    children: dict[int, list[int]] = {}
    for i, p in enumerate(bvh.parents):
        children.setdefault(int(p), []).append(i)
    ends = dict(bvh.end_sites)
    lines = ["HIERARCHY"]

    def joint(i: int, depth: int) -> None:
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if bvh.parents[i] < 0 else 'JOINT'} {bvh.names[i]}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET " + " ".join(f"{v:g}" for v in bvh.offsets[i]))
        lines.append(f"{pad}  CHANNELS {len(bvh.channels[i])} " + " ".join(bvh.channels[i]))
        for c in children.get(i, []):
            joint(c, depth + 1)
        if i in ends:
            lines.extend(
                [
                    f"{pad}  End Site",
                    f"{pad}  {{",
                    f"{pad}    OFFSET " + " ".join(f"{v:g}" for v in ends[i]),
                    f"{pad}  }}",
                ]
            )
        lines.append(pad + "}")

    for root in children.get(-1, []):
        joint(root, 0)
    motion = bvh.motion if frames is None else np.atleast_2d(frames)
    lines += ["MOTION", f"Frames: {len(motion)}", f"Frame Time: {bvh.frame_time:g}"]
    lines += [" ".join(f"{v:.5g}" for v in row) for row in motion]
    return "\n".join(lines) + "\n"


class _FramePlan:
    """Forward kinematics of one frame of a skeleton's channel values, vectorised over joints
    (the math of `Bvh.global_transforms`, which the tests compare it with): built once per
    skeleton, since a stream sends 60-120 frames a second of the same layout."""

    def __init__(self, bvh: Bvh) -> None:
        self.parents = bvh.parents.tolist()
        self.offsets = bvh.offsets
        self.pos_cols = [[] for _ in range(3)]  # per axis: (joint, column) pairs
        slots: list[list[tuple[int, int, int]]] = []  # k-th rotation: (joint, axis, column)
        for j, chans in enumerate(bvh.channels):
            k = 0
            for c, name in enumerate(chans):
                col = int(bvh.channel_start[j]) + c
                if name in _POSITION_AXES:
                    self.pos_cols[_POSITION_AXES[name]].append((j, col))
                elif name in _ROTATION_AXES:
                    if k == len(slots):
                        slots.append([])
                    slots[k].append((j, _ROTATION_AXES[name], col))
                    k += 1
        self.slots = [tuple(np.array(v) for v in zip(*slot, strict=True)) for slot in slots]
        self.n = len(self.parents)

    def transforms(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        local_t = self.offsets.copy()
        for axis, pairs in enumerate(self.pos_cols):
            if pairs:
                joints, cols = zip(*pairs, strict=True)
                local_t[list(joints), axis] = values[list(cols)]
        local_r = np.broadcast_to(np.eye(3), (self.n, 3, 3)).copy()
        for joints, axes, cols in self.slots:
            a = np.radians(values[cols])
            c, s = np.cos(a), np.sin(a)
            step = np.zeros((len(joints), 3, 3))
            for axis in range(3):
                sel = axes == axis
                i, k = [(1, 2), (2, 0), (0, 1)][axis]
                step[sel, axis, axis] = 1.0
                step[sel, i, i] = c[sel]
                step[sel, k, k] = c[sel]
                step[sel, i, k] = -s[sel]
                step[sel, k, i] = s[sel]
            local_r[joints] = local_r[joints] @ step
        pos = np.empty((self.n, 3))
        rot = np.empty((self.n, 3, 3))
        for j, p in enumerate(self.parents):
            if p < 0:
                pos[j], rot[j] = local_t[j], local_r[j]
            else:
                pos[j] = pos[p] + rot[p] @ local_t[j]
                rot[j] = rot[p] @ local_r[j]
        return pos, rot


_POSITION_AXES = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
_ROTATION_AXES = {"Xrotation": 0, "Yrotation": 1, "Zrotation": 2}


class AxisDecoder:
    """Axis text frames / binary datagrams -> `Decoded`, over a skeleton (built-in or a file)."""

    def __init__(self, skeleton: str | Path | None = None) -> None:
        builtin = str(skeleton or "axis-neuron")
        if builtin in BUILTIN_SKELETONS:
            self.layouts = {d: builtin_skeleton(d, builtin) for d in (False, True)}
        else:
            self.layouts = {None: read_bvh(skeleton)}
        first = next(iter(self.layouts.values()))
        self.names = first.names
        detected = detect_profile(self.names)
        mapping = detected.resolve(self.names)
        # the profile's names as this skeleton spells them (a "prefix:" namespace, other case)
        self.profile = Profile(
            detected.name, {c: (n,) for c, n in mapping.items()}, description=detected.description
        )
        if builtin in BUILTIN_SKELETONS:
            self.scale, self.up = 0.01, "y"
        else:
            self.scale, self.up = resolve_units("auto", first), resolve_up("auto", first, mapping)
        self.counts = {k: int(sum(len(c) for c in b.channels)) for k, b in self.layouts.items()}
        self._plans = {id(b): _FramePlan(b) for b in self.layouts.values()}
        self._hand_rows = self._finger_rows()

    def _finger_rows(self) -> dict[str, tuple[int, list[list[int]]]]:
        index = {n.lower(): i for i, n in enumerate(self.names)}
        out = {}
        for side, S in (("left", "Left"), ("right", "Right")):
            names = [f"{S}HandThumb1", f"{S}HandThumb2", f"{S}HandThumb3"]
            names += [
                f"{S}Hand{f}{k}" for f in ("Index", "Middle", "Ring", "Pinky") for k in (1, 2, 3)
            ]
            rows = [index.get(n.lower()) for n in [f"{S}Hand", *names]]
            if all(r is not None for r in rows):
                out[side] = (rows[0], [rows[1 + 3 * k : 4 + 3 * k] for k in range(5)])
        assert len(FINGERS) == 5
        return out

    # --- wire formats ---------------------------------------------------------------------------
    def decode_text(self, frame: bytes) -> Decoded | None:
        text = frame.strip()
        if not text:
            return None
        tokens = text.split()
        if len(tokens) < 3:
            raise StreamError("truncated frame")
        if len(tokens) > MAX_VALUES:
            raise StreamError("oversized frame")
        try:
            int(tokens[0])
            values = np.array([float(t) for t in tokens[2:]])
        except ValueError:
            raise StreamError("non-numeric value") from None
        return self.decode_values(values)

    def decode_binary(self, data: bytes) -> Decoded | None:
        if len(data) < HEADER.size:
            raise StreamError("truncated header")
        fields = HEADER.unpack_from(data)
        if fields[0] != TOKEN1 or fields[-1] != TOKEN2:
            raise StreamError("not an Axis BVH datagram")
        count, with_disp, with_ref = fields[5], fields[6], fields[7]
        if count > MAX_VALUES:
            raise StreamError("oversized datagram")
        size = HEADER.size + 4 * count
        if len(data) != size:
            raise StreamError("truncated payload" if len(data) < size else "trailing bytes")
        values = np.frombuffer(data, dtype="<f4", count=count, offset=HEADER.size).astype(float)
        expected = self._layout_count(bool(with_disp)) + (6 if with_ref else 0)
        if expected is not None and count != expected:
            raise StreamError("value count does not match the skeleton")
        return self.decode_values(values)

    def _layout_count(self, displacement: bool) -> int | None:
        return self.counts.get(displacement, self.counts.get(None))

    # --- values -> segments ---------------------------------------------------------------------
    def decode_values(self, values: np.ndarray) -> Decoded:
        layout = next((self.layouts[k] for k, n in self.counts.items() if n == len(values)), None)
        if layout is None:
            ref = next(
                (self.layouts[k] for k, n in self.counts.items() if n + 6 == len(values)), None
            )
            if ref is None:
                raise StreamError("value count does not match the skeleton")
            layout, values = ref, values[6:]  # a "with reference" stream: drop the reference node
        if not np.isfinite(values).all():
            raise StreamError("non-finite number")
        if np.abs(values).max(initial=0.0) > 1e6:
            raise StreamError("value out of range")
        pos, rot = self._plans[id(layout)].transforms(values)
        world_p, world_q = to_world(pos, rot, self.scale, self.up)
        segments = {n: (world_p[i], world_q[i]) for i, n in enumerate(self.names)}
        return Decoded(segments, self._hands(layout, pos, rot, world_p))

    def _hands(self, bvh: Bvh, pos, rot, world_p) -> dict[str, np.ndarray]:
        if not self._hand_rows:
            return {}
        ends = dict(bvh.end_sites)
        tips = sorted(
            {
                chain[-1]
                for _, chains in self._hand_rows.values()
                for chain in chains
                if chain[-1] in ends
            }
        )
        # the End Sites, placed as the skeleton's own kinematics place them, in one conversion
        local = np.array([pos[t] + rot[t] @ ends[t] for t in tips]).reshape(-1, 3)
        world_tips = dict(
            zip(
                tips,
                to_world(local, np.broadcast_to(np.eye(3), (len(tips), 3, 3)), self.scale, self.up)[
                    0
                ],
                strict=True,
            )
        )
        out = {}
        for side, (wrist, chains) in self._hand_rows.items():
            pts = [
                [world_p[r] for r in chain]
                + ([world_tips[chain[-1]]] if chain[-1] in world_tips else [])
                for chain in chains
            ]
            out[side] = mediapipe_hand(world_p[wrist], pts)
        return out


class AxisSource(StreamSource):
    """`axis://HOST:PORT` (text, TCP client of Axis) or `axis+udp://HOST:PORT` (binary, bound
    here); `?skeleton=axis-studio` or `?skeleton=FILE.bvh` when it is not Axis Neuron's."""

    name = "axis"

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int | None = None,
        udp: bool = False,
        skeleton: str | Path | None = None,
    ) -> None:
        super().__init__(host, port or (UDP_PORT if udp else TCP_PORT), tcp=not udp)
        if skeleton and str(skeleton) not in BUILTIN_SKELETONS and not Path(skeleton).is_file():
            raise ParseError(
                f"Axis skeleton {skeleton}: not a file, nor one of {', '.join(BUILTIN_SKELETONS)}"
            )
        self.decoder = AxisDecoder(skeleton)
        self.profile = self.decoder.profile

    def decode(self, data: bytes) -> Decoded | None:
        if self.tcp and not data.startswith(_TOKEN1_BYTES):
            return self.decoder.decode_text(data)
        return self.decoder.decode_binary(data)

    def split_stream(self, buffer: bytes) -> tuple[list[bytes], bytes]:
        """Text frames end at `||`; binary ones (Axis can send those over TCP too) are as long
        as their header says."""
        buffer = buffer.lstrip()  # the line ends a text frame may leave before the next one
        if not buffer.startswith(_TOKEN1_BYTES):
            *frames, rest = buffer.split(b"||")
            return frames, rest
        frames = []
        while len(buffer) >= HEADER.size and buffer.startswith(_TOKEN1_BYTES):
            count = struct.unpack_from("<H", buffer, 6)[0]
            size = HEADER.size + 4 * count
            if count > MAX_VALUES:  # garbage: hand the header on to be counted, skip past it
                frames.append(buffer[: HEADER.size])
                buffer = buffer[HEADER.size :]
                continue
            if len(buffer) < size:
                break
            frames.append(buffer[:size])
            buffer = buffer[size:]
        return frames, buffer


# --- encoding (the replay tool and the tests) ------------------------------------------------


def encode_text(values, avatar: int = 0, name: str = "Avatar00") -> bytes:
    return (f"{avatar} {name} " + " ".join(f"{v:.4f}" for v in values) + " ||\n").encode()


def encode_binary(
    values,
    frame_index: int = 0,
    displacement: bool = False,
    reference: bool = False,
    avatar: int = 0,
    name: str = "Avatar00",
) -> bytes:
    values = np.asarray(values, dtype="<f4")
    head = HEADER.pack(
        TOKEN1,
        0,
        0,
        0,
        1,
        len(values),
        int(displacement),
        int(reference),
        avatar,
        name.encode()[:32],
        frame_index & 0xFFFFFFFF,
        b"\0" * 12,
        TOKEN2,
    )
    return head + values.tobytes()


__all__ = [
    "AXIS_NEURON_JOINTS",
    "AXIS_STUDIO_JOINTS",
    "BUILTIN_SKELETONS",
    "TCP_PORT",
    "UDP_PORT",
    "AxisDecoder",
    "AxisSource",
    "builtin_skeleton",
    "bvh_text",
    "encode_binary",
    "encode_text",
]
