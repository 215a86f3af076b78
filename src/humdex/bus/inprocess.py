"""An in-memory bus with the exact semantics of the Redis one (same JSON strings, same checks),
for the demo and for tests of code that only needs the contract, not a server."""

from __future__ import annotations

import threading
from collections.abc import Sequence

from humdex.bus import keys
from humdex.bus.base import Bus


class InProcessBus(Bus):
    """Thread-safe dict of key → string; share one instance between producer and consumer."""

    def __init__(self, robot: str = keys.ROBOT_KEY):
        super().__init__(robot)
        self._store: dict[str, str] = {}
        self._lock = threading.Lock()

    def _get_many(self, names: Sequence[str]) -> list[str | bytes | None]:
        with self._lock:
            return [self._store.get(n) for n in names]

    def _set_many(self, values: dict[str, str]) -> None:
        with self._lock:
            self._store.update(values)

    def set_raw(self, name: str, value: str) -> None:
        """Write an arbitrary string (tests use it to inject malformed values)."""
        with self._lock:
            self._store[name] = value
