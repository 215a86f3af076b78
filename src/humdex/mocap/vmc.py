"""SlimeVR (and any VMC protocol sender) over OSC/UDP, default 127.0.0.1:39539.

What SlimeVR sends, per frame, in one OSC bundle: `/VMC/Ext/T` (float seconds), `/VMC/Ext/OK`
(int), `/VMC/Ext/Root/Pos` ("root", px, py, pz, qx, qy, qz, qw), then one `/VMC/Ext/Bone/Pos`
per bone (Unity HumanBodyBones name, *local* position and *local* rotation x y z w relative to
the parent bone), in Unity's left-handed, Y-up frame (x right, y up, z forward).

Conversion to humdex's frame (Z-up right-handed, operator facing +X, left +Y): a vector
(x, y, z)_unity becomes (z, -x, y); this map M is a reflection (det -1), so a rotation's axis
turns as a pseudo-vector, -M axis, and its angle is kept: (x, y, z, w) -> (w, -z, x, -y).
Identity local rotations are the T-pose. Joint positions come from forward kinematics over a
`Skeleton` whose bone lengths come from a calibration (or the operator's height), so the
sender's avatar proportions do not leak into the retargeting; only the hips position (the
root's translation plus the Hips bone's local position) is taken from the data.

The OSC parser here is strict and allocation-light (a VMC bundle is ~25 messages, 200 per
second): every malformed datagram is counted by reason, never raised into the receiver loop.
A bundle is walked in one pass (`VmcDecoder.apply_bundle`): each `Bone/Pos` is checked (finite,
unit rotation) and stored as its raw seven floats, and the bundle's layout is learnt, so that the
next bundles (a sender repeats the same one with new numbers) are matched and read in two C calls
(`BundleLayout`); the change of axes and the forward kinematics run only when a consumer asks
for a frame (the loop reads 100 of SlimeVR's 200 frames a second).
"""

from __future__ import annotations

import contextlib
import math
import re
import socket
import struct
import threading
import time
from collections.abc import Sequence

import numpy as np

from humdex.frames import CANONICAL_JOINTS, JOINT_INDEX, HumanFrame
from humdex.geometry import quat_mul_scalar, quat_normalize_scalar, quat_rotate_scalar
from humdex.mocap.base import Sample, SocketReceiverSource
from humdex.mocap.body_model import PARENTS, Skeleton

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 39539
MAX_DATAGRAM = 65535
MAX_BUNDLE_DEPTH = 4

#: Our canonical joint <- the Unity bones whose local rotations compose into its local rotation
#: (UpperChest folds into chest, the clavicle into the shoulder joint).
UNITY_CHAINS: dict[str, tuple[str, ...]] = {
    "pelvis": ("Hips",),
    "spine": ("Spine",),
    "chest": ("Chest", "UpperChest"),
    "neck": ("Neck",),
    "head": ("Head",),
    "left_shoulder": ("LeftShoulder", "LeftUpperArm"),
    "left_elbow": ("LeftLowerArm",),
    "left_wrist": ("LeftHand",),
    "right_shoulder": ("RightShoulder", "RightUpperArm"),
    "right_elbow": ("RightLowerArm",),
    "right_wrist": ("RightHand",),
    "left_hip": ("LeftUpperLeg",),
    "left_knee": ("LeftLowerLeg",),
    "left_ankle": ("LeftFoot",),
    "left_toe": ("LeftToes",),
    "right_hip": ("RightUpperLeg",),
    "right_knee": ("RightLowerLeg",),
    "right_ankle": ("RightFoot",),
    "right_toe": ("RightToes",),
}
#: Bones a frame needs before it is delivered (the rest default to identity).
REQUIRED_BONES = (
    "Hips",
    "LeftUpperArm",
    "LeftLowerArm",
    "LeftHand",
    "RightUpperArm",
    "RightLowerArm",
    "RightHand",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
)
KNOWN_BONES = frozenset(b for chain in UNITY_CHAINS.values() for b in chain)
_BONE_BYTES = {b.encode(): b for b in KNOWN_BONES}


_BONE_HEAD = b"/VMC/Ext/Bone/Pos\0\0\0,sfffffff\0\0\0"  # address + type tags, padded
_SEVEN_FLOATS = struct.Struct(">7f")
_TIME_MESSAGE = b"/VMC/Ext/T\0\0,f\0\0"  # + one float: 20 bytes
_OK_MESSAGE = b"/VMC/Ext/OK\0,i\0\0"  # + one int: 20 bytes (tracking status, unused)
_SIZE = struct.Struct(">i")
_FLOAT = struct.Struct(">f")


class OscError(ValueError):
    """A datagram that is not valid OSC (the reason is counted by the receiver)."""


def unity_to_ours_vector(v) -> tuple[float, float, float]:
    x, y, z = v
    return (z, -x, y)


def unity_to_ours_quat(q_xyzw) -> tuple[float, float, float, float]:
    """Unity (x, y, z, w) rotation -> ours (w, x, y, z) (see the module docstring)."""
    x, y, z, w = q_xyzw
    return (w, -z, x, -y)


# --- OSC parsing -------------------------------------------------------------------------------


def _read_string(data: bytes, pos: int) -> tuple[str, int]:
    end = data.find(b"\0", pos)
    if end < 0:
        raise OscError("unterminated string")
    try:
        text = data[pos:end].decode("ascii")
    except UnicodeDecodeError as exc:
        raise OscError("non-ASCII string") from exc
    return text, (end + 4) & ~3


_ARG_SIZE = {"f": 4, "i": 4, "d": 8, "h": 8, "t": 8}


def parse_message(data: bytes) -> tuple[str, list]:
    """(address, arguments) of one OSC message; types s f i d h T F N supported."""
    address, pos = _read_string(data, 0)
    if not address.startswith("/"):
        raise OscError("address does not start with '/'")
    if pos >= len(data):
        return address, []
    tags, pos = _read_string(data, pos)
    if not tags.startswith(","):
        raise OscError("missing type tags")
    args: list = []
    for tag in tags[1:]:
        if tag == "s":
            value, pos = _read_string(data, pos)
            args.append(value)
        elif tag in _ARG_SIZE:
            size = _ARG_SIZE[tag]
            if pos + size > len(data):
                raise OscError("truncated argument")
            fmt = {"f": ">f", "i": ">i", "d": ">d", "h": ">q", "t": ">Q"}[tag]
            args.append(struct.unpack_from(fmt, data, pos)[0])
            pos += size
        elif tag in "TF":
            args.append(tag == "T")
        elif tag == "N":
            args.append(None)
        else:
            raise OscError(f"unsupported type tag {tag!r}")
    return address, args


def _parse_bone(data: bytes, start: int, end: int) -> tuple[str, list]:
    """Fast path for the message SlimeVR sends most: /VMC/Ext/Bone/Pos ,sfffffff."""
    pos = start + len(_BONE_HEAD)
    stop = data.find(b"\0", pos, end)
    if stop < 0:
        raise OscError("unterminated string")
    name = data[pos:stop].decode("ascii", "replace")
    pos = (stop - start + 4 & ~3) + start
    if pos + 28 != end:
        raise OscError("truncated argument" if pos + 28 > end else "trailing bytes")
    return "/VMC/Ext/Bone/Pos", [name, *_SEVEN_FLOATS.unpack_from(data, pos)]


def iter_messages(data: bytes, depth: int = 0):
    """Yield (address, args) for every message in a datagram (bundles flattened)."""
    if data[:8] == b"#bundle\0":
        if depth >= MAX_BUNDLE_DEPTH:
            raise OscError("bundles nested too deep")
        if len(data) < 16:
            raise OscError("truncated bundle header")
        pos = 16  # "#bundle\0" + 8-byte time tag
        n = len(data)
        while pos < n:
            if pos + 4 > n:
                raise OscError("truncated bundle element size")
            (size,) = struct.unpack_from(">i", data, pos)
            pos += 4
            if size <= 0 or size % 4 or pos + size > n:
                raise OscError("bad bundle element size")
            if data.startswith(_BONE_HEAD, pos):
                yield _parse_bone(data, pos, pos + size)
            else:
                yield from iter_messages(data[pos : pos + size], depth + 1)
            pos += size
        return
    if not data or data[:1] != b"/" or len(data) % 4:
        raise OscError("not an OSC packet")
    if data.startswith(_BONE_HEAD):
        yield _parse_bone(data, 0, len(data))
        return
    yield parse_message(data)


# --- VMC state -> HumanFrame ---------------------------------------------------------------------


def _finite(values) -> bool:
    """All numbers and finite (a NaN or inf anywhere makes the plain sum non-finite, +inf and
    -inf together make NaN; `math.fsum` would raise on those instead; OSC floats are float32, so
    a sum of seven cannot overflow)."""
    try:
        return math.isfinite(sum(values))
    except TypeError:  # a string where a number belongs
        return False


def _check_pose(
    address: str, x: float, y: float, z: float, qx: float, qy: float, qz: float, qw: float
) -> None:
    """Raise OscError unless the position is finite and the rotation a unit quaternion
    (a NaN or inf anywhere makes the sums non-finite or fails the range test)."""
    n2 = qx * qx + qy * qy + qz * qz + qw * qw
    if not math.isfinite(x + y + z + n2):
        raise OscError(f"{address} needs a name and 7 finite floats")
    if not 0.25 < n2 < 2.25:  # |q| within 0.5..1.5
        raise OscError(f"{address} rotation is not a unit quaternion")


#: FK order (every parent before its children): (joint index, parent index or -1, Unity bones)
_FK_PLAN = tuple(
    (JOINT_INDEX[j], -1 if (p := PARENTS[j]) is None else JOINT_INDEX[p], UNITY_CHAINS.get(j, ()))
    for j in CANONICAL_JOINTS
)
assert all(parent < i for i, parent, _ in _FK_PLAN)


def _root_pose(raw) -> tuple[tuple, tuple]:
    """The root's raw Unity (x, y, z, qx, qy, qz, qw) -> (position, unit quaternion) ours."""
    x, y, z, qx, qy, qz, qw = raw
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    return (z, -x, y), (qw / n, -qz / n, qx / n, -qy / n)


_POSE_TAGS = b",sfffffff\0\0\0"  # a name and 7 floats: Bone/Pos, Root/Pos, Hmd/Pos, ...


def _pose_numbers_at(message: bytes) -> int | None:
    """Offset of the 7 floats in a valid (already parsed) single OSC message typed ",sfffffff"
    (a name and 7 floats), or None for any other message."""
    if message[:1] != b"/":
        return None
    tags = (message.find(b"\0") + 4) & ~3
    if message[tags : tags + len(_POSE_TAGS)] != _POSE_TAGS:
        return None
    at = (message.find(b"\0", tags + len(_POSE_TAGS)) + 4) & ~3
    return at if at + 28 == len(message) else None


class BundleLayout:
    """Where the numbers sit in a sender's bundle, learnt from one fully parsed bundle.

    A sender repeats the same bundle every frame (same bones, order and names); only the time
    tag and the numbers change. A bundle whose other bytes equal the learnt ones (one regular
    expression match) has the structure already validated, and its numbers are read by one
    `struct` call instead of walking ~25 messages in Python. Any difference, or a number that
    fails its check, sends the bundle to the full parser, which counts the fault by reason and
    learns the new layout. (A numpy version needed fewer instructions but more CPU time: its
    many small calls run cold in a receiver that wakes 200 times a second.)"""

    def __init__(
        self,
        data: bytes,
        dynamic: list[tuple[int, int]],
        poses: list[tuple[int, str | None]],
        root: int | None,
        time_at: int | None,
    ) -> None:
        pieces, last = [], 0
        for start, end in sorted([(8, 16), *dynamic]):  # the time tag varies too
            pieces += [re.escape(data[last:start]), b".{%d}" % (end - start)]
            last = end
        pieces.append(re.escape(data[last:]))
        self.size = len(data)
        self.pattern = re.compile(b"".join(pieces), re.DOTALL)
        wanted = sorted(
            [(at, 7, "pose", name) for at, name in poses]
            + ([(root, 7, "root", None)] if root is not None else [])
            + ([(time_at, 1, "time", None)] if time_at is not None else [])
        )
        fmt, pos, index = ">", 0, 0
        self.fields: list[tuple[str, str | None, int]] = []  # (kind, bone, index in numbers)
        for at, count, kind, name in wanted:  # in bundle order, as the full parser goes
            fmt += f"{at - pos}x{count}f"
            pos = at + 4 * count
            self.fields.append((kind, name, index))
            index += count
        self.numbers = struct.Struct(fmt)
        self.has_time = time_at is not None
        self.has_pose = bool(poses) or root is not None

    def matches(self, data: bytes) -> bool:
        return len(data) == self.size and self.pattern.fullmatch(data) is not None


class VmcDecoder:
    """Accumulates VMC messages; `frame()` turns the latest bone rotations into a HumanFrame.

    Bones are kept as the sender's raw (x, y, z, qx, qy, qz, qw) in Unity axes (checked, not yet
    converted): converting 20 bones 200 times a second for frames nobody reads is wasted work."""

    def __init__(self, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        self.bones: dict[str, tuple] = {}  # name -> raw (x, y, z, qx, qy, qz, qw), Unity axes
        self.root: tuple[tuple, tuple] = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
        self.sender_time: float | None = None
        self.layout: BundleLayout | None = None
        self.layout_hits = 0  #: bundles read through the learnt layout

    def apply(self, address: str, args: list) -> bool:
        """Take one message; True when it changed the pose. Raises OscError when malformed."""
        if address in ("/VMC/Ext/Bone/Pos", "/VMC/Ext/Root/Pos"):
            if len(args) < 8 or not isinstance(args[0], str) or not _finite(args[1:8]):
                raise OscError(f"{address} needs a name and 7 finite floats")
            raw = tuple(args[1:8])
            _check_pose(address, *raw)
            if address == "/VMC/Ext/Root/Pos":
                self.root = _root_pose(raw)
            elif args[0] in KNOWN_BONES:  # other names must not grow the state without bound
                self.bones[args[0]] = raw
            return True
        if (
            address == "/VMC/Ext/T"
            and args
            and isinstance(args[0], float)
            and math.isfinite(args[0])
        ):
            self.sender_time = args[0]
        return False

    def apply_bundle(self, data: bytes) -> tuple[bool, bool]:
        """Take every message of a top-level OSC bundle: (pose changed, a `/VMC/Ext/T` seen).
        Through the learnt `BundleLayout` when the bundle has it, else parsed in full (which
        learns its layout). Raises OscError at the first malformed element."""
        layout = self.layout
        if layout is not None and layout.matches(data) and self._apply_layout(layout, data):
            self.layout_hits += 1
            return layout.has_pose, layout.has_time
        return self._parse_bundle(data)

    def _apply_layout(self, layout: BundleLayout, data: bytes) -> bool:
        """Store the numbers of a bundle that has `layout`, in bundle order; False at the first
        number that fails its check (the full parser then redoes the bundle and counts it)."""
        v = layout.numbers.unpack_from(data)
        if not math.isfinite(sum(v)):  # float32 numbers: a finite sum cannot overflow
            return False
        bones = self.bones
        for kind, name, i in layout.fields:
            if kind == "time":
                self.sender_time = v[i]
                continue
            qx, qy, qz, qw = v[i + 3 : i + 7]
            if not 0.25 < qx * qx + qy * qy + qz * qz + qw * qw < 2.25:  # as _check_pose
                return False
            if kind == "root":
                self.root = _root_pose(v[i : i + 7])
            elif name is not None:
                bones[name] = v[i : i + 7]
        return True

    def _parse_bundle(self, data: bytes) -> tuple[bool, bool]:
        """The full one-pass walk: `Bone/Pos`, `T` and `OK` parsed in place, any other element
        through the general parser; learns the bundle's layout when every element has a fixed
        one (a name and 7 floats, or T / OK)."""
        self.layout = None
        dynamic: list[tuple[int, int]] = []
        poses: list[tuple[int, str | None]] = []
        root = time_at = None
        fixed = True
        n = len(data)
        if n < 16:
            raise OscError("truncated bundle header")
        bones, head, head_len = self.bones, _BONE_HEAD, len(_BONE_HEAD)
        changed = saw_time = False
        pos = 16  # "#bundle\0" + 8-byte time tag
        while pos < n:
            if pos + 4 > n:
                raise OscError("truncated bundle element size")
            size = _SIZE.unpack_from(data, pos)[0]
            pos += 4
            end = pos + size
            if size <= 0 or size % 4 or end > n:
                raise OscError("bad bundle element size")
            if data.startswith(head, pos):  # ~20 per bundle: parsed inline
                stop = data.find(b"\0", pos + head_len, end)
                if stop < 0:
                    raise OscError("unterminated string")
                floats = ((stop - pos + 4) & ~3) + pos
                if floats + 28 != end:
                    raise OscError("truncated argument" if floats + 28 > end else "trailing bytes")
                raw = _SEVEN_FLOATS.unpack_from(data, floats)
                _check_pose("/VMC/Ext/Bone/Pos", *raw)
                name = _BONE_BYTES.get(data[pos + head_len : stop])
                if name is not None:
                    bones[name] = raw
                changed = True
                dynamic.append((floats, end))
                poses.append((floats, name))
            elif size == 20 and data.startswith(_TIME_MESSAGE, pos):
                t = _FLOAT.unpack_from(data, pos + 16)[0]
                if math.isfinite(t):
                    self.sender_time = t
                saw_time = True
                dynamic.append((pos + 16, end))
                time_at = pos + 16
            elif size == 20 and data.startswith(_OK_MESSAGE, pos):
                dynamic.append((pos + 16, end))  # the status number varies; unused
            else:
                element = data[pos:end]
                for address, args in iter_messages(element, 1):
                    changed |= self.apply(address, args)
                    saw_time |= address == "/VMC/Ext/T"
                at = _pose_numbers_at(element)
                if at is None:
                    fixed = False
                else:  # a name and 7 floats (Root/Pos, Hmd/Pos...): the numbers vary
                    dynamic.append((pos + at, end))
                    if element.startswith(b"/VMC/Ext/Root/Pos\0"):
                        root = pos + at
            pos = end
        if fixed:
            self.layout = BundleLayout(data, dynamic, poses, root, time_at)
        return changed, saw_time

    @property
    def complete(self) -> bool:
        return all(b in self.bones for b in REQUIRED_BONES)

    def pose(self) -> tuple[dict, tuple]:
        """A snapshot of the decoded pose (cheap: the entries are immutable tuples)."""
        return dict(self.bones), self.root

    def frame(self, timestamp: float, pose: tuple[dict, tuple] | None = None) -> HumanFrame:
        """The HumanFrame of `pose` (default: the current one), by FK over the skeleton.

        The change of axes, the composition of Unity bone chains into our joints and the
        forward kinematics are done in one pass over plain floats (the math of `Skeleton.fk`,
        which the tests compare it with): run 100 times a second, the per-joint numpy
        conversions and calls of the general path would cost more than parsing the bundles."""
        bones, (root_pos, root_quat) = pose if pose is not None else self.pose()
        offsets = self.skeleton.offsets.tolist()
        quats: list = [None] * len(_FK_PLAN)
        positions: list = [None] * len(_FK_PLAN)
        flat_q: list[float] = []
        flat_p: list[float] = []
        for i, parent, chain in _FK_PLAN:
            local: Sequence[float] | None = None
            for bone in chain:
                e = bones.get(bone)
                if e is not None:  # Unity (x, y, z, w) -> ours (w, -z, x, -y), unnormalised
                    r = (e[6], -e[5], e[3], -e[4])
                    local = r if local is None else quat_mul_scalar(local, r)
            if parent < 0:  # the pelvis: the root's pose, then the Hips bone's
                x, y, z = bones["Hips"][:3]
                o = quat_rotate_scalar(root_quat, (z, -x, y))
                p = [root_pos[0] + o[0], root_pos[1] + o[1], root_pos[2] + o[2]]
                q = root_quat if local is None else quat_mul_scalar(root_quat, local)
            else:
                qp, pp = quats[parent], positions[parent]
                o = quat_rotate_scalar(qp, offsets[i])
                p = [pp[0] + o[0], pp[1] + o[1], pp[2] + o[2]]
                q = qp if local is None else quat_mul_scalar(qp, local)
            q = quat_normalize_scalar(q)
            quats[i], positions[i] = q, p
            flat_q += q
            flat_p += p
        n = len(_FK_PLAN)
        return HumanFrame(
            timestamp,
            np.array(flat_p).reshape(n, 3),
            np.array(flat_q).reshape(n, 4),
            np.ones(n, dtype=bool),
        )


class VmcSource(SocketReceiverSource):
    """UDP receiver of VMC/OSC; one HumanFrame per bundle (or per `/VMC/Ext/T` when a sender
    does not bundle its messages).

    The receiver thread only decodes (every number checked) and stores a pose snapshot; the
    forward kinematics runs when a consumer asks for the frame (`latest`), once per frame, so
    bundles arriving faster than the loop reads them (SlimeVR: 200/s) cost no FK.
    """

    kind = "body"
    name = "vmc"

    def __init__(
        self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, skeleton: Skeleton | None = None
    ) -> None:
        super().__init__()
        self.host, self.port = host, port
        self.decoder = VmcDecoder(skeleton or Skeleton.from_height())
        self.datagrams = 0
        self._dirty = False
        self._fk_lock = threading.Lock()
        self._fk_cache: Sample | None = None

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname() if self._sock else (self.host, self.port)

    def _start(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            from humdex.errors import HumdexError

            raise HumdexError(f"cannot listen for VMC on {self.host}:{self.port}: {exc}") from exc
        self._launch(sock, "vmc-receiver")  # blocking: one syscall per datagram, no polling

    def _stop(self) -> None:
        self._halt.set()
        if self._sock is not None:  # wake the blocked recv with an empty datagram
            with contextlib.suppress(OSError):
                wake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                wake.sendto(b"", self._sock.getsockname())
                wake.close()
        super()._stop()

    def handle_datagram(self, data: bytes, receive_time: float | None = None) -> bool:
        """Decode one datagram; True when it completed a frame (delivered)."""
        self.datagrams += 1
        now = time.monotonic() if receive_time is None else receive_time
        changed = False
        end_of_frame = data[:8] == b"#bundle\0"
        try:
            if end_of_frame:
                changed = self.decoder.apply_bundle(data)[0]
            else:
                for address, args in iter_messages(data):
                    changed |= self.decoder.apply(address, args)
                    if address == "/VMC/Ext/T":
                        end_of_frame = True
        except OscError as exc:
            self._count_malformed(str(exc).split(" needs")[0])
            return False
        self._dirty |= changed
        if not (self._dirty and end_of_frame):
            return False
        self._dirty = False
        if not self.decoder.complete:
            self._count_malformed("incomplete skeleton")
            return False
        return self._deliver(self.decoder.pose(), now, validated=True)

    def latest(self) -> Sample | None:
        sample = super().latest()
        if sample is None:
            return None
        with self._fk_lock:
            cached = self._fk_cache
            if cached is None or cached.seq != sample.seq:
                frame = self.decoder.frame(sample.receive_time, sample.value)
                cached = self._fk_cache = Sample(frame, sample.receive_time, sample.seq)
        return cached

    def _run(self) -> None:
        sock = self._sock
        halt = self._halt
        while True:
            try:
                data = sock.recv(MAX_DATAGRAM)
            except OSError:
                return
            if halt.is_set():
                return
            self.handle_datagram(data)
