"""Real-time (SCHED_FIFO) scheduling for the fixed-rate loops (teleop at 100 Hz, deploy at 30 Hz)
and the processes they talk to.

Why: on a busy machine the normal scheduler delays a loop, or the redis-server it waits on, by
milliseconds; SCHED_FIFO keeps them on time. It needs root or CAP_SYS_NICE (Linux); where it is
refused the caller keeps normal scheduling and says so, nothing fails.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator

log = logging.getLogger(__name__)

#: what `enter_fifo` returns to restore: (policy, sched_param)
Previous = tuple[int, os.sched_param] | None


def set_fifo(priority: int, pid: int = 0) -> bool:
    """SCHED_FIFO at `priority` (1-99) for the process/thread `pid` (0: the calling thread);
    False where the OS refuses it or has no such policy."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(min(priority, 99)))
    except OSError:
        return False
    return True


def is_fifo() -> bool:
    """Whether the calling thread runs under SCHED_FIFO."""
    return hasattr(os, "sched_getscheduler") and os.sched_getscheduler(0) == os.SCHED_FIFO


def enter_fifo(priority: int | None, who: str = "humdex") -> Previous:
    """Switch the calling thread to SCHED_FIFO (None: leave it). Returns what `leave_fifo`
    restores, or None when nothing changed (already there, not asked, or refused: logged)."""
    if priority is None or priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return None
    old = (os.sched_getscheduler(0), os.sched_getparam(0))
    if old[0] == os.SCHED_FIFO and old[1].sched_priority == priority:
        return None
    if not set_fifo(priority):
        log.warning(
            "%s: real-time priority %d refused (needs root or CAP_SYS_NICE); running "
            "with normal scheduling",
            who,
            priority,
        )
        return None
    return old


def leave_fifo(previous: Previous) -> None:
    """Undo `enter_fifo`."""
    if previous is not None:
        os.sched_setscheduler(0, previous[0], previous[1])


@contextlib.contextmanager
def realtime_scheduling(priority: int | None, who: str = "humdex") -> Iterator[bool]:
    """SCHED_FIFO for the calling thread and every thread it starts meanwhile (Linux threads
    inherit the policy): enter it *before* starting the sources, so that their receiver threads
    deliver on time too. Yields whether the thread now runs under SCHED_FIFO."""
    previous = enter_fifo(priority, who)
    try:
        yield priority is not None and is_fifo()
    finally:
        leave_fifo(previous)
