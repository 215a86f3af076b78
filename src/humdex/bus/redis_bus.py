"""The Redis client of the TWIST2/HumDex contract (see humdex.bus.keys and humdex.bus.base).

The same keys a real G1 running TWIST2's low-level server reads and writes, so every humdex tool
works against the simulator and the real robot alike. Configured by one URL,
`redis://[:password@]host:port/db` (default redis://127.0.0.1:6379/0). A Redis restart does not
end a session: a failed read returns nothing (counted in `connection_errors`) and the next call
reconnects.

The two calls of every control tick (MGET of the command keys, MSET of the state keys) go as
ready-made protocol bytes over one connection the bus holds: redis-py's per-command pool checkout,
retry wrapper and argument encoding cost several times the loopback round trip in CPU, which a
50 Hz loop running 8x real time pays 800 times a second. Between back-to-back ticks the state MSET
and the next MGET are pipelined (`publish_state_read_command`): one write and one wait instead of
two. What a round trip costs is mostly not the bytes but waking redis-server: on an otherwise idle
2-core VM one measured ~200 µs of wall time and ~100 µs of this thread's CPU (kernel time in the
send), against ~8 µs when the server is already awake; busy-polling the reply does not help.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from urllib.parse import urlparse

from humdex.bus import keys
from humdex.bus.base import Bus
from humdex.errors import ConfigError, HumdexError

log = logging.getLogger("humdex.bus")
DEFAULT_REDIS_URL = "redis://127.0.0.1:6379/0"


def resp_command(*parts: str) -> bytes:
    """One Redis command in the wire protocol (RESP arrays of bulk strings)."""
    out = [b"*%d\r\n" % len(parts)]
    for part in parts:
        data = part.encode()
        out += (b"$%d\r\n" % len(data), data, b"\r\n")
    return b"".join(out)


class BusConnectionError(HumdexError):
    """Redis cannot be reached (wrong host/port/password, or the server is down)."""


def parse_redis_url(url: str) -> dict:
    """host, port, db, password of a redis:// URL; a malformed URL is a ConfigError (one line)."""
    parsed = urlparse(url)
    if parsed.scheme != "redis" or not parsed.hostname:
        raise ConfigError(f"Redis URL must look like redis://[:password@]host:port/db, got {url!r}")
    try:
        port = parsed.port or 6379
        db = int(parsed.path.lstrip("/") or 0)
    except ValueError as exc:
        raise ConfigError(f"Redis URL {url!r}: bad port or db number") from exc
    return {
        "host": parsed.hostname,
        "port": port,
        "db": db,
        "password": parsed.password or None,
        "username": parsed.username or None,
    }


class RedisBus(Bus):
    """The contract over a real Redis server."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 6379,
        db: int = 0,
        password: str | None = None,
        username: str | None = None,
        robot: str = keys.ROBOT_KEY,
        timeout_s: float = 0.5,
    ):
        import redis
        from redis.backoff import NoBackoff
        from redis.retry import Retry

        super().__init__(robot)
        self._redis = redis
        self.address = f"{host}:{port}/{db}"
        # No internal retries with backoff (redis-py's default sleeps for seconds): a control loop
        # must not stall; a failed call returns at once and the next tick reconnects.
        self.client = redis.Redis(
            host=host,
            port=port,
            db=db,
            password=password,
            username=username,
            socket_timeout=timeout_s,
            socket_connect_timeout=timeout_s,
            health_check_interval=0,
            retry=Retry(NoBackoff(), 0),
        )
        self.connection_errors = 0
        self._connection = None  # held for the bus's life; reconnects by itself after a loss
        self._lock = threading.Lock()  # one request/response at a time on it, whatever the threads
        self._mget_packed: dict[tuple[str, ...], bytes] = {}  # the tick's key lists never change

    @classmethod
    def from_url(
        cls, url: str = DEFAULT_REDIS_URL, robot: str = keys.ROBOT_KEY, timeout_s: float = 0.5
    ) -> RedisBus:
        return cls(**parse_redis_url(url), robot=robot, timeout_s=timeout_s)

    def ping(self, option: str = "--redis") -> None:
        """Check the server now; BusConnectionError (one line) when unreachable, naming the
        command-line `option` that chooses the server."""
        try:
            self.client.ping()
        except self._redis.exceptions.AuthenticationError as exc:
            raise BusConnectionError(
                f"Redis at {self.address} refused the password: {exc}"
            ) from exc
        except self._redis.exceptions.RedisError as exc:
            raise BusConnectionError(
                f"cannot reach Redis at {self.address} ({exc}); start redis-server or pass {option} URL"
            ) from exc

    def _request(self, *packed: bytes) -> list:
        """Send packed commands on the held connection in one write; return their parsed replies."""
        with self._lock:
            if self._connection is None:
                self._connection = self.client.connection_pool.get_connection()
            self._connection.send_packed_command(list(packed), check_health=False)
            return [self._connection.read_response() for _ in packed]

    def _lost(self, exc: Exception) -> None:
        self.connection_errors += 1
        if self.connection_errors == 1 or self.connection_errors % 100 == 0:
            log.warning(
                "Redis at %s unreachable (%s); retrying on the next call (%d errors)",
                self.address,
                exc,
                self.connection_errors,
            )
        self.client.connection_pool.disconnect()
        if self._connection is not None:
            self._connection.disconnect()  # the next request connects again (AUTH, SELECT included)

    def _mget(self, names: Sequence[str]) -> bytes:
        key = tuple(names)
        packed = self._mget_packed.get(key)
        if packed is None:
            packed = self._mget_packed[key] = resp_command("MGET", *key)
        return packed

    @staticmethod
    def _mset(values: dict[str, str]) -> bytes:
        parts = ["MSET"]
        for name, value in values.items():
            parts += (name, value)
        return resp_command(*parts)

    def _get_many(self, names: Sequence[str]) -> list[bytes | None]:
        try:
            return list(self._request(self._mget(names))[0])
        except self._redis.exceptions.RedisError as exc:
            self._lost(exc)
            return [None] * len(names)

    def _set_many(self, values: dict[str, str]) -> None:
        if not values:
            return
        try:
            self._request(self._mset(values))
        except self._redis.exceptions.RedisError as exc:
            self._lost(exc)

    def _set_then_get(self, values: dict[str, str], names: Sequence[str]) -> list[bytes | None]:
        """MSET and MGET pipelined: one write, one wait; Redis runs them in order."""
        if not values:
            return self._get_many(names)
        try:
            return list(self._request(self._mset(values), self._mget(names))[1])
        except self._redis.exceptions.RedisError as exc:
            self._lost(exc)
            return [None] * len(names)

    def pop_list(self, name: str, most: int = 64) -> list[str]:
        """Take up to `most` entries off the head of the Redis list `name`, in order (scripts'
        requests, e.g. the recorder's control queue); [] when empty or unreachable."""
        try:
            reply = self._request(resp_command("LPOP", name, str(most)))[0]
        except self._redis.exceptions.RedisError as exc:
            self._lost(exc)
            return []
        return [
            v.decode(errors="replace") if isinstance(v, bytes) else str(v) for v in (reply or [])
        ]

    def set_raw(self, name: str, value: str) -> None:
        """Write an arbitrary string under `name` (tests inject malformed values with it)."""
        self.client.set(name, value)

    def close(self) -> None:
        with self._lock:
            if self._connection is not None:
                self._connection.disconnect()
                self.client.connection_pool.release(self._connection)
                self._connection = None
        self.client.close()
