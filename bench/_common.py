"""Helpers shared by the benchmark scripts (run as `python bench/<name>.py`, which puts this
folder on sys.path): loopback ports, a private redis-server, pinning to one core."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A free loopback port (TCP by default, `socket.SOCK_DGRAM` for UDP)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def pin_one_core() -> int | None:
    """Pin this process to one core (the issues' 'one core of this machine'); None if not possible."""
    try:
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return core
    except (AttributeError, OSError):
        return None


def start_redis(workdir: str | os.PathLike, port: int | None = None) -> tuple[subprocess.Popen, str]:
    """A private redis-server on loopback (no persistence) and its URL; `port` reuses a port,
    so a fault drill can restart the server where its clients expect it."""
    port = port or free_port()
    proc = subprocess.Popen([shutil.which("redis-server") or "redis-server", "--port", str(port),
                             "--bind", "127.0.0.1", "--save", "", "--appendonly", "no",
                             "--dir", str(workdir)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # A `nice`d bench must not hand its niceness to the server: on a loaded machine a niced
    # redis-server wakes late for every request, which is the scheduler's latency, not the bus's.
    # Best effort (lowering niceness needs the privilege).
    try:
        os.setpriority(os.PRIO_PROCESS, proc.pid, 0)
    except OSError:
        pass
    for _ in range(500):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.1).close()
            return proc, f"redis://127.0.0.1:{port}/0"
        except OSError:
            time.sleep(0.02)
    proc.kill()
    raise RuntimeError("redis-server did not start")
