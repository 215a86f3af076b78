"""Manus gloves through the ZMQ bridge HumDex uses: a PULL socket on tcp port 8000.

Each message is text: per glove one CSV record `serial, x0, y0, z0, qx0, qy0, qz0, qw0, ...` with
the 25 nodes of the Manus raw skeleton (wrist, then thumb 4 and four fingers x 5 nodes; see
humdex.retarget.hand.keypoints, "manus25"), 176 fields; records of both gloves may share one
message, one per line. Which serial is which hand is configuration (`serials`), never
hard-coded; without it the first two serials seen are taken as left then right, said once in
the log. Positions are metres in the bridge's right-handed frame (the Manus SDK is set to it
there); only their wrist-relative shape matters to the hand retargeter.

Not tested here against a physical glove (no hardware): the tests drive the real socket with
records in this format.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from humdex.errors import HumdexError
from humdex.frames import HandKeypoints
from humdex.mocap.base import SocketReceiverSource

log = logging.getLogger("humdex.mocap")

DEFAULT_PORT = 8000
NODES = 25
FIELDS = 1 + NODES * 7


def parse_record(line: str) -> tuple[str, np.ndarray, np.ndarray]:
    """(serial, positions (25, 3), rotations (25, 4) wxyz) of one CSV record."""
    parts = [p.strip() for p in line.split(",")]
    if len(parts) != FIELDS:
        raise ValueError(f"expected {FIELDS} fields, got {len(parts)}")
    serial = parts[0]
    if not serial:
        raise ValueError("empty serial")
    values = np.array(parts[1:], dtype=float).reshape(NODES, 7)
    quats = values[:, [6, 3, 4, 5]]  # (qx, qy, qz, qw) -> wxyz
    return serial, values[:, :3].copy(), quats


class ManusSource(SocketReceiverSource):
    """Hand source: `{side: HandKeypoints("manus25")}` per message."""

    kind = "hands"
    name = "manus"

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        serials: Mapping[str, str] | None = None,
        connect: bool = False,
    ) -> None:
        """`serials` maps glove serial -> "left"/"right"; `connect` connects the PULL socket to a
        bridge that binds, instead of binding it here (the default)."""
        super().__init__()
        self.host, self.port, self.connect = host, port, connect
        self.serials = dict(serials or {})
        for side in self.serials.values():
            if side not in ("left", "right"):
                raise HumdexError(f"glove side must be left or right, got {side!r}")
        self._ctx: Any = None  # zmq.Context, imported when the source starts
        self._current: dict[str, HandKeypoints] = {}
        self.endpoint = f"tcp://{host}:{port}"

    def side_of(self, serial: str) -> str | None:
        side = self.serials.get(serial)
        if side is None:
            taken = set(self.serials.values())
            free = [s for s in ("left", "right") if s not in taken]
            if not free:
                return None
            side = self.serials[serial] = free[0]
            log.warning(
                "manus: glove %s taken as the %s hand (set serials to choose)", serial, side
            )
        return side

    def handle_message(self, payload: bytes, receive_time: float | None = None) -> bool:
        now = time.monotonic() if receive_time is None else receive_time
        try:
            text = payload.decode("ascii")
        except UnicodeDecodeError:
            self._count_malformed("not ASCII text")
            return False
        got = False
        for line in filter(None, (ln.strip() for ln in text.replace(";", "\n").splitlines())):
            try:
                serial, points, quats = parse_record(line)
            except ValueError as exc:
                self._count_malformed(str(exc).split(",")[0][:40])
                continue
            side = self.side_of(serial)
            if side is None:
                self._count_malformed("unknown glove serial")
                continue
            self._current[side] = HandKeypoints(now, side, "manus25", points, quats)
            got = True
        return self._deliver(dict(self._current), now) if got else False

    def _start(self) -> None:
        import zmq

        self._ctx = zmq.Context.instance()
        sock = self._ctx.socket(zmq.PULL)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVTIMEO, 200)
        try:
            (sock.connect if self.connect else sock.bind)(self.endpoint)
        except zmq.ZMQError as exc:
            sock.close()
            raise HumdexError(f"cannot open the Manus PULL socket {self.endpoint}: {exc}") from exc
        if not self.connect and self.port == 0:
            self.endpoint = sock.getsockopt_string(zmq.LAST_ENDPOINT)
        self._launch(sock, "manus-receiver")

    def _run(self) -> None:
        import zmq

        while not self._halt.is_set():
            try:
                payload = self._sock.recv()
            except zmq.Again:
                continue
            except zmq.ZMQError:
                return
            self.handle_message(payload)
