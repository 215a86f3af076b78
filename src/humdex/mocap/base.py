"""The MocapSource base: one shape for every live input (suit, glove, replay, synthetic).

A source runs its own receiver (a thread, a socket) and keeps only the newest sample, stamped
with the monotonic time it was *received* here; the teleop loop polls `latest()` at its own rate
and retargets a sample only when its sequence number is new. Listeners (`add_listener`) are
called from the receiver thread after each delivery, so a loop can wake on a fresh sample at once
instead of finding it at its next tick. Health counters say what arrived,
what was dropped and why, so faults are counted rather than hidden.

Body sources deliver `HumanFrame`s; hand sources deliver `{"left": HandKeypoints, ...}`.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from humdex.frames import HandKeypoints, HumanFrame


@dataclass(frozen=True)
class Sample:
    """The newest value of a source with its receive time (time.monotonic()) and sequence."""

    value: Any
    receive_time: float
    seq: int


@dataclass
class SourceHealth:
    """Counters every source keeps (exported in the teleop summary)."""

    received: int = 0  #: samples delivered
    dropped_nonfinite: int = 0  #: samples with a NaN/inf anywhere, dropped at the source
    malformed: int = 0  #: packets/messages that did not parse
    errors: dict[str, int] = field(default_factory=dict)  #: malformed packets by reason
    last_receive: float | None = None

    def as_dict(self) -> dict:
        return {
            "received": self.received,
            "dropped_nonfinite": self.dropped_nonfinite,
            "malformed": self.malformed,
            "errors": dict(self.errors),
        }


def sample_is_finite(value: Any) -> bool:
    """True when a HumanFrame / hand dict / array holds only finite numbers."""
    if isinstance(value, HumanFrame):
        return value.is_finite()
    if isinstance(value, HandKeypoints):
        ok = bool(np.isfinite(value.points).all())
        return ok and (value.rotations is None or bool(np.isfinite(value.rotations).all()))
    if isinstance(value, dict):
        return all(sample_is_finite(v) for v in value.values())
    return bool(np.isfinite(np.asarray(value, dtype=float)).all())


class MocapSource:
    """Base of live sources. Subclasses override `_start`/`_stop` and call `_deliver`."""

    #: "body" (HumanFrame) or "hands" ({side: HandKeypoints})
    kind: str = "body"
    #: a short description for logs and the status line
    name: str = "source"

    def __init__(self) -> None:
        self.health = SourceHealth()
        self._lock = threading.Lock()
        self._sample: Sample | None = None
        self._seq = 0
        self._running = False
        self._listeners: tuple = ()

    # --- lifecycle ------------------------------------------------------------------------
    def start(self) -> MocapSource:
        if not self._running:
            self._start()
            self._running = True
        return self

    def stop(self) -> None:
        if self._running:
            self._running = False
            self._stop()

    def __enter__(self) -> MocapSource:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _start(self) -> None:  # pragma: no cover - trivial default
        pass

    def _stop(self) -> None:  # pragma: no cover - trivial default
        pass

    # --- data -----------------------------------------------------------------------------
    @property
    def seq(self) -> int:
        """Sequence number of the newest sample (0 before the first): a cheap freshness check
        that, unlike `latest()`, never builds the sample's value."""
        return self._seq

    def add_listener(self, callback) -> None:
        """Call `callback()` (from the receiver thread; keep it short, e.g. `Event.set`) after
        every delivered sample."""
        self._listeners = (*self._listeners, callback)

    def remove_listener(self, callback) -> None:
        self._listeners = tuple(c for c in self._listeners if c != callback)

    def latest(self) -> Sample | None:
        """The newest sample, or None before the first one arrived."""
        with self._lock:
            return self._sample

    def _deliver(
        self, value: Any, receive_time: float | None = None, validated: bool = False
    ) -> bool:
        """Store a new sample unless it holds a non-finite number (then count and drop it);
        `validated`: the source already checked every number (skip the check)."""
        now = time.monotonic() if receive_time is None else receive_time
        if not validated and not sample_is_finite(value):
            with self._lock:
                self.health.dropped_nonfinite += 1
            return False
        with self._lock:
            self._seq += 1
            self._sample = Sample(value, now, self._seq)
            self.health.received += 1
            self.health.last_receive = now
        for callback in self._listeners:
            callback()
        return True

    def _count_malformed(self, reason: str) -> None:
        with self._lock:
            self.health.malformed += 1
            self.health.errors[reason] = self.health.errors.get(reason, 0) + 1


class SocketReceiverSource(MocapSource):
    """A source that reads one socket in a background thread (`_run`, until `_halt` is set);
    subclasses open the socket in `_start` and hand it to `_launch`."""

    def __init__(self) -> None:
        super().__init__()
        self._sock: Any = None
        self._thread: threading.Thread | None = None
        self._halt = threading.Event()

    def _launch(self, sock: Any, thread_name: str) -> None:
        self._sock = sock
        self._halt.clear()
        self._thread = threading.Thread(target=self._run, name=thread_name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        raise NotImplementedError

    def _stop(self) -> None:
        self._halt.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class PacedThread:
    """Calls `tick(k)` at `rate` Hz on a monotonic deadline schedule in a daemon thread (for
    sources that generate or replay data rather than receive it)."""

    def __init__(self, rate: float, tick, name: str = "paced") -> None:
        self.period = 1.0 / rate
        self._tick = tick
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def _run(self) -> None:
        start = time.monotonic()
        k = 0
        while not self._stop.is_set():
            if self._tick(k) is False:
                return
            k += 1
            delay = start + k * self.period - time.monotonic()
            if delay < -self.period:  # fell far behind: skip, never burst
                k = int((time.monotonic() - start) / self.period)
                continue
            if delay > 0:
                self._stop.wait(delay)
