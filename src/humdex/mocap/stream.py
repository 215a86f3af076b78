"""What the vendor-stream sources (Xsens MVN, Noitom Axis, Rokoko Studio) share.

Each vendor module only decodes bytes: `decode(data) -> Decoded` (global segment poses already in
humdex's frame: Z-up, right-handed, metres, facing +X; quaternions wxyz), raising `StreamError`
with a short reason for anything it cannot use. `StreamSource` runs the socket (UDP bound here,
or a TCP client of the vendor's server), counts every fault by reason in `health.errors` (the
teleop summary and `--stats` carry them), and never lets one bad datagram stop the stream.
`segments_to_frame` maps segments onto the canonical joints through a skeleton `Profile`, and
`mediapipe_hand` turns a stream's finger joints into `mediapipe21` hand keypoints, delivered by
the source's `hands` child (the CLI's `--hands body`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import socket
import time
from dataclasses import dataclass, field

import numpy as np

from humdex.errors import HumdexError
from humdex.frames import (
    CANONICAL_JOINTS,
    JOINT_INDEX,
    REQUIRED_JOINTS,
    HandKeypoints,
    HumanFrame,
)
from humdex.mocap.base import MocapSource, SocketReceiverSource
from humdex.mocap.skeletons import Profile

log = logging.getLogger("humdex.mocap")

MAX_DATAGRAM = 65535
#: a TCP text stream that grows past this without a frame separator is garbage: dropped
MAX_TCP_BUFFER = 1 << 20


class StreamError(ValueError):
    """A datagram (or text frame) a decoder cannot use; `str(exc)` is the reason counted."""


@dataclass
class Decoded:
    """One decoded sample: segment name -> (position (3,), quaternion wxyz (4,)) in humdex's
    frame; `hands`: side -> (21, 3) mediapipe21 points when the stream carries fingers;
    `complete` False for a part of a frame split over several datagrams. Bad finger data drops
    the hands only: a glove fault must not cost the body its frame."""

    segments: dict[str, tuple[np.ndarray, np.ndarray]]
    hands: dict[str, np.ndarray] = field(default_factory=dict)
    complete: bool = True
    #: why the finger data was dropped while the body was kept (counted as "hands: ...")
    hand_fault: str | None = None


def check_pose(position, quaternion, what: str = "segment") -> None:
    """StreamError unless the position is finite and the rotation a unit quaternion (within
    0.5..1.5: float32 senders are never that far off, garbage almost always is)."""
    x, y, z = position
    w, i, j, k = quaternion
    n2 = w * w + i * i + j * j + k * k
    if not math.isfinite(x + y + z + n2):
        raise StreamError("non-finite number")
    if not 0.25 < n2 < 2.25:
        raise StreamError(f"{what} rotation is not a unit quaternion")


def _unit(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q)


def segments_to_frame(
    segments: dict[str, tuple[np.ndarray, np.ndarray]], profile: Profile, timestamp: float
) -> HumanFrame:
    """The HumanFrame of decoded global segment poses: each canonical joint takes the pose of
    the first segment its profile names that is present; StreamError('incomplete skeleton')
    when a required joint has none."""
    n = len(CANONICAL_JOINTS)
    positions = np.full((n, 3), np.nan)
    quats = np.full((n, 4), np.nan)
    present = np.zeros(n, dtype=bool)
    for i, joint in enumerate(CANONICAL_JOINTS):
        for name in profile.joints.get(joint, ()):
            pose = segments.get(name)
            if pose is not None:
                positions[i], quats[i] = pose[0], _unit(pose[1])
                present[i] = True
                break
    if not all(present[JOINT_INDEX[j]] for j in REQUIRED_JOINTS):
        raise StreamError("incomplete skeleton")
    return HumanFrame(timestamp, positions, quats, present)


#: mediapipe21 order of the five fingers (thumb first) in the vendor modules' finger tables
FINGERS = ("thumb", "index", "middle", "ring", "little")


def mediapipe_hand(wrist, chains: list[list], tip_extension: float = 0.8) -> np.ndarray:
    """(21, 3) mediapipe21 points from the wrist and five chains (thumb first) of joint
    positions from the finger's base outward. A chain of 4 is (base, 2nd, 3rd, tip); a chain of
    3 has no tip: it is extrapolated from the last bone by `tip_extension` of its length (what
    a distal phalanx measures against the middle one, on average)."""
    out = [np.asarray(wrist, dtype=float)]
    for chain in chains:
        pts = [np.asarray(p, dtype=float) for p in chain]
        if len(pts) == 3:
            pts.append(pts[2] + tip_extension * (pts[2] - pts[1]))
        if len(pts) != 4:
            raise ValueError("a finger chain has 3 or 4 points")
        out.extend(pts)
    return np.stack(out)


class HandChild(MocapSource):
    """The finger data of a body stream as a hand source (`--hands body`): fed by its parent's
    receiver thread, so it opens no socket of its own."""

    kind = "hands"

    def __init__(self, parent: StreamSource) -> None:
        super().__init__()
        self.parent = parent
        self.name = f"{parent.name}-hands"

    def feed(self, hands: dict[str, np.ndarray], now: float) -> None:
        self._deliver({s: HandKeypoints(now, s, "mediapipe21", p) for s, p in hands.items()}, now)


class StreamSource(SocketReceiverSource):
    """A body source reading a vendor stream: UDP datagrams bound at (host, port), or a TCP
    client of the vendor's server (`tcp=True`, data split by `split_stream`). Subclasses set
    `name`, `profile` and implement `decode`."""

    kind = "body"
    profile: Profile

    def __init__(self, host: str, port: int, tcp: bool = False) -> None:
        super().__init__()
        self.host, self.port, self.tcp = host, port, tcp
        self.datagrams = 0
        self.superseded = 0  #: TCP frames skipped for a newer one that arrived with them
        self.disconnects = 0  #: TCP connections the server closed (the source reconnects)
        self.hands = HandChild(self)
        self._buffer = b""

    # --- to override --------------------------------------------------------------------------
    def decode(self, data: bytes) -> Decoded | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def split_stream(self, buffer: bytes) -> tuple[list[bytes], bytes]:
        """(complete messages, rest) of a TCP byte stream (only TCP subclasses need it)."""
        raise NotImplementedError

    # --- sockets ------------------------------------------------------------------------------
    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname() if self._sock else (self.host, self.port)

    def _connect(self) -> socket.socket:
        sock = socket.create_connection((self.host, self.port), timeout=5.0)
        sock.settimeout(0.2)  # so stop() is seen while the server is quiet
        return sock

    def _start(self) -> None:
        if self.tcp:
            try:
                sock = self._connect()
            except OSError as exc:
                raise HumdexError(
                    f"cannot connect to the {self.name} server at "
                    f"{self.host}:{self.port}: {exc.strerror or exc}"
                ) from None
        else:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            try:
                sock.bind((self.host, self.port))
            except OSError as exc:
                sock.close()
                raise HumdexError(
                    f"cannot listen for {self.name} on {self.host}:{self.port}: "
                    f"{exc.strerror or exc}"
                ) from None
            sock.settimeout(0.2)
        self._launch(sock, f"{self.name}-receiver")

    def _run(self) -> None:
        halt = self._halt
        while not halt.is_set():
            sock = self._sock
            try:
                data = sock.recv(MAX_DATAGRAM)
            except TimeoutError:
                continue
            except OSError:
                data = b""
                if not self.tcp:
                    return
            if not self.tcp:
                self.handle_datagram(data)
            elif data:
                self.handle_stream_bytes(data)
            elif not self._reconnect():
                return

    def _reconnect(self) -> bool:
        """The vendor's server closed the connection (restarted, stopped broadcasting): count
        it, then try again every half second until it is back (True) or the source stops."""
        self.disconnects += 1
        log.warning("%s: connection to %s:%d lost; reconnecting", self.name, self.host, self.port)
        self._buffer = b""
        with contextlib.suppress(OSError):
            self._sock.close()
        while not self._halt.wait(0.5):
            try:
                self._sock = self._connect()
                return True
            except OSError:
                continue
        return False

    def handle_stream_bytes(self, data: bytes) -> int:
        """Feed TCP bytes; returns the number of frames delivered (0 or 1). Of the frames that
        arrive in one read only the newest is decoded: the older ones are stale already, and
        decoding a backlog would only make the receiver fall further behind."""
        self._buffer += data
        messages, self._buffer = self.split_stream(self._buffer)
        if len(self._buffer) > MAX_TCP_BUFFER:
            self._buffer = b""
            self._count_malformed("oversized frame")
        messages = [m for m in messages if m.strip()]
        self.superseded += max(len(messages) - 1, 0)
        return int(self.handle_datagram(messages[-1])) if messages else 0

    def handle_datagram(self, data: bytes, receive_time: float | None = None) -> bool:
        """Decode one datagram (or TCP message); True when a frame was delivered. Any fault is
        counted by reason, never raised."""
        self.datagrams += 1
        now = time.monotonic() if receive_time is None else receive_time
        try:
            decoded = self.decode(data)
            if decoded is None or not decoded.complete:
                return False
            frame = segments_to_frame(decoded.segments, self.profile, now)
        except StreamError as exc:
            self._count_malformed(str(exc))
            return False
        except (ValueError, TypeError, KeyError, IndexError, OverflowError) as exc:
            # a decoder bug or a case it did not foresee must not kill the receiver either
            self._count_malformed(f"undecodable ({type(exc).__name__})")
            return False
        if decoded.hand_fault:
            self._count_malformed(f"hands: {decoded.hand_fault}")
        delivered = self._deliver(frame, now)
        if delivered and decoded.hands:
            self.hands.feed(decoded.hands, now)
        return delivered

    def _stop(self) -> None:
        self._halt.set()
        with contextlib.suppress(OSError):
            if self._sock is not None and self.tcp:
                self._sock.shutdown(socket.SHUT_RDWR)
        super()._stop()


def vendor_segments(
    frame: HumanFrame, table: dict[str, tuple[str, str, float]]
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """What a vendor stream would carry for a canonical frame (the replay tool's encoders):
    `table` maps each vendor segment to (joint a, joint b, t): the position t of the way from a
    to b, the orientation of a. A joint the frame lacks falls back to its parent's pose."""
    from humdex.mocap.body_model import PARENTS

    def pose(joint: str) -> tuple[np.ndarray, np.ndarray]:
        i = JOINT_INDEX[joint]
        while not frame.present[i] and (parent := PARENTS[CANONICAL_JOINTS[i]]) is not None:
            i = JOINT_INDEX[parent]
        return np.asarray(frame.positions[i], dtype=float), np.asarray(
            frame.quaternions[i], dtype=float
        )

    out = {}
    for name, (a, b, t) in table.items():
        pa, qa = pose(a)
        pb = pose(b)[0]
        out[name] = (pa + t * (pb - pa), qa)
    return out


__all__ = [
    "Decoded",
    "HandChild",
    "StreamError",
    "StreamSource",
    "check_pose",
    "mediapipe_hand",
    "segments_to_frame",
    "vendor_segments",
]
