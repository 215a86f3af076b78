"""Play a BVH file as a vendor suit's live stream (`humdex mocap replay FILE --as URI`), so a
setup can be checked without the suit, and the sources' tests have a real sender.

- `xsens://HOST:PORT`: MVN type-02 (quaternion) datagrams of the file's canonical joints;
- `rokoko://HOST:PORT`: Rokoko Studio JSON v3 datagrams of the same;
- `axis://HOST:PORT`: the file's own channel values as Axis text frames, served over TCP (the
  replayer listens, as Axis does; one receiver at a time);
- `axis+udp://HOST:PORT`: the same values as Axis binary datagrams.

Senders send to HOST:PORT (127.0.0.1 unless told otherwise); the Axis TCP server binds there.
Before the motion the replayer holds the file's rest (zero-rotation) pose for `tpose_s` seconds,
so a receiver calibrating on a T-pose (`humdex teleop`) can calibrate, as an operator would.
Frames are paced at the file's Frame Time divided by `speed`. `hands` adds glove data to the
`xsens://` and `rokoko://` streams: mediapipe21 keypoints from a .npy file, placed at the streamed
wrists (translated only: hand retargeting reads the fingers in the hand's own frame).
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humdex.errors import ConfigError, HumdexError
from humdex.frames import HumanFrame

SCHEMES = ("xsens", "rokoko", "axis", "axis+udp")


def _target(uri: str) -> tuple[str, str, int]:
    from humdex.teleop.sources import _host_port

    scheme = uri.partition(":")[0]
    if scheme not in SCHEMES or "://" not in uri:
        raise ConfigError(
            f"--as {uri!r}: expected one of " + ", ".join(f"{s}://HOST:PORT" for s in SCHEMES)
        )
    if "?" in uri:
        raise ConfigError(
            f"--as {uri!r}: the replayer takes no ?options (they belong to the receiver)"
        )
    from humdex.mocap import axis, rokoko, xsens

    default = {
        "xsens": xsens.DEFAULT_PORT,
        "rokoko": rokoko.DEFAULT_PORT,
        "axis": axis.TCP_PORT,
        "axis+udp": axis.UDP_PORT,
    }[scheme]
    host, port = _host_port(uri, default)
    return scheme, host, port


@dataclass
class ReplayStats:
    frames: int = 0  #: motion frames sent (the T-pose lead-in not counted)
    lead_in: int = 0  #: rest-pose frames sent first
    datagrams: int = 0
    bytes: int = 0
    receivers: int = 0  #: TCP receivers served (axis://)
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "frames": self.frames,
            "lead_in": self.lead_in,
            "datagrams": self.datagrams,
            "bytes": self.bytes,
            "receivers": self.receivers,
            **self.extra,
        }


class StreamReplayer:
    """Sends a BVH file to a receiver as one of the vendor streams (see the module docstring)."""

    def __init__(
        self,
        path: str | Path,
        uri: str,
        loop: bool = False,
        speed: float = 1.0,
        tpose_s: float = 2.0,
        hands: str | Path | None = None,
        hand_side: str = "right",
        profile: str = "auto",
    ) -> None:
        if not (np.isfinite(speed) and speed > 0):
            raise ConfigError(f"--speed must be a positive number, got {speed}")
        if not (np.isfinite(tpose_s) and tpose_s >= 0):
            raise ConfigError(f"--tpose must be a number of seconds >= 0, got {tpose_s}")
        self.scheme, self.host, self.port = _target(uri)
        self.loop, self.speed, self.tpose_s = loop, speed, tpose_s
        self.stats = ReplayStats()
        self._stop = threading.Event()
        self._server: socket.socket | None = None
        if self.scheme.startswith("axis"):
            from humdex.mocap.bvh import read_bvh

            bvh = read_bvh(path)
            self.frame_time = bvh.frame_time
            self.rows = bvh.motion
            self.rest_row = self._axis_rest(bvh)
            self.displacement = all(len(c) == 6 for c in bvh.channels)
        else:
            from humdex.mocap.bvh import load_bvh_motion

            motion = load_bvh_motion(path, profile=profile)
            self.frame_time = (
                float(np.median(np.diff(motion.timestamps))) if len(motion) > 1 else 1 / 60
            )
            self.frames = [motion.frame(i) for i in range(len(motion))]
            self.rest_frame = motion.rest if motion.rest is not None else self.frames[0]
        if self._count() == 0:
            raise HumdexError(f"{path}: no frames to replay")
        self.hands = None if hands is None else self._load_hands(hands, hand_side)

    def _load_hands(self, path: str | Path, side: str) -> dict[str, np.ndarray]:
        """mediapipe21 keypoints to send with the body, wrist-relative: (T, 2, 21, 3) left and
        right, or (T, 21, 3) for `side` (the other hand then mirrors it)."""
        if self.scheme.startswith("axis"):
            raise ConfigError(
                "--hands is for xsens:// and rokoko:// replays; an Axis stream "
                "carries the BVH file's own finger joints"
            )
        if side not in ("left", "right"):
            raise ConfigError(f"--hand-side must be left or right, got {side!r}")
        from humdex.mocap.replay import KeypointReplay

        loaded = KeypointReplay(path, format="mediapipe21", side=side)  # checks the file
        points = loaded.points - loaded.points[:, :, :1]  # (T, sides, 21, 3), wrist-relative
        by_side = dict(zip(loaded.sides, np.moveaxis(points, 1, 0), strict=True))
        other = "left" if side == "right" else "right"
        if other not in by_side:
            by_side[other] = by_side[side] * np.array([1.0, -1.0, 1.0])
        return by_side

    def _hands_at(self, frame: HumanFrame, k: int) -> dict[str, np.ndarray] | None:
        if self.hands is None:
            return None
        return {
            s: frame.position(f"{s}_wrist") + pts[k % len(pts)] for s, pts in self.hands.items()
        }

    @staticmethod
    def _axis_rest(bvh) -> np.ndarray:
        """Frame 0 with every rotation channel zero: the skeleton's rest pose where it stands."""
        row = bvh.motion[0].copy()
        for j, chans in enumerate(bvh.channels):
            for k, name in enumerate(chans):
                if name.endswith("rotation"):
                    row[bvh.channel_start[j] + k] = 0.0
        return row

    def _count(self) -> int:
        return len(self.rows) if self.scheme.startswith("axis") else len(self.frames)

    # --- encoding ---------------------------------------------------------------------------------
    def _encode(self, i: int | None, seq: int) -> list[bytes]:
        """Datagrams (or text frames) of motion frame i; None is the rest pose."""
        if self.scheme.startswith("axis"):
            from humdex.mocap.axis import encode_binary, encode_text

            values = self.rest_row if i is None else self.rows[i]
            if self.scheme == "axis":
                return [encode_text(values)]
            return [encode_binary(values, seq, displacement=self.displacement)]
        frame = self.rest_frame if i is None else self.frames[i]
        frame = HumanFrame(seq * self.frame_time, frame.positions, frame.quaternions, frame.present)
        if self.scheme == "xsens":
            from humdex.mocap.xsens import encode_frame
        else:
            from humdex.mocap.rokoko import encode_frame
        return encode_frame(frame, seq, self._hands_at(frame, seq))

    # --- running ----------------------------------------------------------------------------------
    def stop(self) -> None:
        self._stop.set()
        if self._server is not None:
            with contextlib.suppress(OSError):
                self._server.close()

    def run(self, seconds: float | None = None) -> ReplayStats:
        """Send until the file ends (or forever with `loop`), `seconds` pass or `stop()`."""
        deadline = None if seconds is None else time.monotonic() + seconds
        if self.scheme == "axis":
            self._serve_tcp(deadline)
        else:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                self._play(lambda b: sock.sendto(b, (self.host, self.port)), deadline)
            finally:
                sock.close()
        return self.stats

    def _serve_tcp(self, deadline: float | None) -> None:
        server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            server.bind((self.host, self.port))
        except OSError as exc:
            server.close()
            raise HumdexError(
                f"cannot serve Axis frames on {self.host}:{self.port}: {exc.strerror or exc}"
            ) from None
        server.listen(1)
        server.settimeout(0.2)
        self._server = server
        try:
            while not self._stop.is_set() and (deadline is None or time.monotonic() < deadline):
                try:
                    conn, _ = server.accept()
                except TimeoutError:
                    continue
                except OSError:
                    return
                self.stats.receivers += 1
                with conn:
                    try:
                        finished = self._play(conn.sendall, deadline)
                    except OSError:  # the receiver went away: wait for the next one
                        continue
                if finished:
                    return
        finally:
            server.close()

    def _play(self, send, deadline: float | None) -> bool:
        """Lead-in, then the motion; True when it ended by itself (file end, not a stop)."""
        period = self.frame_time / self.speed
        lead_in = round(self.tpose_s / self.frame_time)
        start = time.monotonic()
        k = 0
        n = self._count()
        while True:
            if self._stop.is_set() or (deadline is not None and time.monotonic() >= deadline):
                return False
            motion_k = k - lead_in
            if motion_k >= n and not self.loop:
                return True
            index = None if motion_k < 0 else motion_k % n
            for data in self._encode(index, k):
                send(data)
                self.stats.datagrams += 1
                self.stats.bytes += len(data)
            if index is None:
                self.stats.lead_in += 1
            else:
                self.stats.frames += 1
            k += 1
            delay = start + k * period - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)


def receiver_uri(uri: str, path: str | Path) -> str:
    """The `--body` URI that receives what `--as uri` sends (Axis needs the file's skeleton)."""
    scheme, host, port = _target(uri)
    base = f"{scheme}://{host}:{port}"
    if scheme.startswith("axis"):
        return f"{base}?skeleton={path}"
    return base


__all__ = ["SCHEMES", "ReplayStats", "StreamReplayer", "receiver_uri"]
