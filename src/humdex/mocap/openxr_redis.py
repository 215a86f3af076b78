"""OpenXR-26 hand joints from the `hand_tracking_{left,right}_<robot>` Redis keys, so HumDex's
existing glove and headset publishers work unchanged.

Each value is JSON: `{"is_active": bool, "timestamp": ..., "<Side>HandWrist": [[x, y, z],
[qw, qx, qy, qz]], ...}` with the 26 XR_EXT_hand_tracking joints. The keys are polled (MGET, one
round trip for both hands) at `rate_hz`; a hand counts as new when its timestamp changes, and
inactive hands are skipped. A Redis outage is counted and retried, never raised.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np

from humdex.bus import keys
from humdex.errors import HumdexError
from humdex.frames import HandKeypoints
from humdex.mocap.base import MocapSource, PacedThread
from humdex.retarget.hand.keypoints import OPENXR26_JOINTS


def parse_hand_message(raw, side: str) -> tuple[object, HandKeypoints] | None:
    """(timestamp, HandKeypoints "openxr26") of one key's value; None when inactive."""
    msg = json.loads(raw)
    if not isinstance(msg, dict):
        raise ValueError("not a JSON object")
    if not msg.get("is_active", False):
        return None
    prefix = f"{side.capitalize()}Hand"
    points = np.empty((26, 3))
    quats = np.empty((26, 4))
    for i, joint in enumerate(OPENXR26_JOINTS):
        value = msg.get(prefix + joint)
        if not isinstance(value, list) or len(value) != 2:
            raise ValueError(f"{prefix + joint} missing")
        points[i] = np.asarray(value[0], dtype=float)
        quats[i] = np.asarray(value[1], dtype=float)
    stamp = msg.get("timestamp")
    return stamp, HandKeypoints(time.monotonic(), side, "openxr26", points, quats)


class OpenXRRedisSource(MocapSource):
    kind = "hands"
    name = "openxr-redis"

    def __init__(
        self,
        url: str = "redis://127.0.0.1:6379/0",
        robot: str = keys.ROBOT_KEY,
        rate_hz: float = 100.0,
        sides: tuple[str, ...] = ("left", "right"),
    ) -> None:
        super().__init__()
        from humdex.bus.redis_bus import parse_redis_url

        self._params = parse_redis_url(url)
        self.url = url
        self.sides = sides
        self.names = [keys.hand_tracking(s, robot) for s in sides]
        self.rate_hz = rate_hz
        self.redis_errors = 0
        self._stamps: dict[str, object] = {}
        self._current: dict[str, HandKeypoints] = {}
        self._client: Any = None  # redis.Redis, imported when the source starts
        self._thread: PacedThread | None = None

    def poll(self) -> bool:
        """Read both keys once; True when a new hand sample was delivered."""
        import redis

        try:
            raws = self._client.mget(self.names)
        except redis.RedisError:
            self.redis_errors += 1
            return False
        now = time.monotonic()
        got = False
        for side, raw in zip(self.sides, raws, strict=True):
            if raw is None:
                continue
            try:
                parsed = parse_hand_message(raw, side)
            except (ValueError, TypeError) as exc:
                self._count_malformed(str(exc)[:40])
                continue
            if parsed is None or parsed[0] == self._stamps.get(side):
                continue
            self._stamps[side] = parsed[0]
            parsed[1].timestamp = now
            self._current[side] = parsed[1]
            got = True
        return self._deliver(dict(self._current), now) if got else False

    def _start(self) -> None:
        import redis

        p = self._params
        self._client = redis.Redis(
            host=p["host"],
            port=p["port"],
            db=p["db"],
            password=p["password"],
            username=p["username"],
            socket_timeout=0.05,
            socket_connect_timeout=0.05,
        )
        try:
            self._client.ping()
        except redis.RedisError as exc:
            raise HumdexError(f"cannot reach Redis for hand tracking at {self.url}: {exc}") from exc
        self._thread = PacedThread(self.rate_hz, lambda k: self.poll() or True, "openxr-redis")
        self._thread.start()

    def _stop(self) -> None:
        if self._thread is not None:
            self._thread.stop()
        if self._client is not None:
            self._client.close()
