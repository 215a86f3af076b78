"""Helpers shared by the benchmark scripts (run as `python bench/<name>.py`, which puts this
folder on sys.path): loopback ports, a private redis-server, pinning to one core, and a probe
that tells machine stalls from the code's own."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import subprocess
import sys
import time

import numpy as np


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


def start_redis(
    workdir: str | os.PathLike, port: int | None = None
) -> tuple[subprocess.Popen, str]:
    """A private redis-server on loopback (no persistence) and its URL; `port` reuses a port,
    so a fault drill can restart the server where its clients expect it."""
    port = port or free_port()
    proc = subprocess.Popen(
        [
            shutil.which("redis-server") or "redis-server",
            "--port",
            str(port),
            "--bind",
            "127.0.0.1",
            "--save",
            "",
            "--appendonly",
            "no",
            "--dir",
            str(workdir),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # A `nice`d bench must not hand its niceness to the server: on a loaded machine a niced
    # redis-server wakes late for every request, which is the scheduler's latency, not the bus's.
    # Best effort (lowering niceness needs the privilege).
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, proc.pid, 0)
    for _ in range(500):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.1).close()
            return proc, f"redis://127.0.0.1:{port}/0"
        except OSError:
            time.sleep(0.02)
    proc.kill()
    raise RuntimeError("redis-server did not start")


_PROBE = """
import json, os, select, sys, time
os.sched_setaffinity(0, {int(sys.argv[1])})
threshold, wait = float(sys.argv[2]), float(sys.argv[3])
print("ready", flush=True)
gaps, last = [], time.monotonic()
while not select.select([sys.stdin], [], [], wait)[0]:  # wait, until stdin closes
    now = time.monotonic()
    if now - last > threshold:
        gaps.append((now, now - last))
    last = now
print(json.dumps(gaps), flush=True)
"""


class MachineStallProbe:
    """Sleeping probe processes, one pinned to each core, that log every `wait_s` wait which
    took longer than `threshold_s`: when that happens to a process doing nothing, the machine (a
    virtual CPU not scheduled, the host busy) stalled, not the code being measured. They wake
    250 times a second, which costs the measured code little (a 1 ms probe slowed the teleop
    loop's ticks by ~30%).

    `stalls` after the block: (monotonic end, seconds, core) per stall, monotonic time being
    shared by all processes; `outside(starts, ends)` says which spans no stall touched.
    """

    def __init__(self, threshold_s: float = 0.009, wait_s: float = 0.004) -> None:
        self.threshold_s, self.wait_s = threshold_s, wait_s
        self.stalls: list[tuple[float, float, int]] = []
        self._procs: list[tuple[int, subprocess.Popen]] = []

    def __enter__(self) -> MachineStallProbe:
        for core in sorted(os.sched_getaffinity(0)):
            proc = subprocess.Popen(
                [sys.executable, "-c", _PROBE, str(core), str(self.threshold_s), str(self.wait_s)],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
            self._procs.append((core, proc))
        for _, proc in self._procs:
            proc.stdout.readline()  # "ready"
        return self

    def __exit__(self, *exc) -> None:
        for core, proc in self._procs:
            proc.stdin.close()
            line = proc.stdout.readline()
            proc.wait(10)
            self.stalls += [
                (end, length, core) for end, length in (json.loads(line) if line else [])
            ]
        self.stalls.sort()

    def outside(self, starts, ends):
        """Mask of the spans [starts[i], ends[i]] that no stall touched (vectorised overlaps)."""
        starts, ends = np.asarray(starts, dtype=float), np.asarray(ends, dtype=float)
        keep = np.ones(starts.shape, dtype=bool)
        for s_end, length, _ in self.stalls:
            keep &= ~((ends >= s_end - length) & (starts <= s_end))
        return keep

    def attribute(
        self, events, period: float, since: float, until: float, received=None, latency=None
    ) -> dict:
        """Missed-tick `events` (noticed at, deadlines skipped, seconds late) of a loop that ran
        from `since` to `until`: how many fall inside a machine stall (the loop was blocked from
        a period before its late deadline until it noticed), and the stalls of that window.
        With the frames' receive times and latencies (s): the latency percentiles (ms) of the
        frames whose way from receive to publish no stall touched."""
        noticed, skipped, late = np.asarray(events, dtype=float).reshape(-1, 3).T
        outside = int(skipped[self.outside(noticed - late - period, noticed)].sum())
        window = [length for end, length, _ in self.stalls if since <= end <= until]
        out = {
            "missed_ticks_outside_machine_stalls": outside,
            "machine_stalls": len(window),
            "longest_machine_stall_ms": round(max(window) * 1e3, 1) if window else 0.0,
        }
        if received is not None and len(received):
            received, latency = np.asarray(received), np.asarray(latency)
            keep = self.outside(received, received + latency)
            out["latency_ms_outside_machine_stalls"] = {
                f"p{q}": round(float(np.percentile(latency[keep], q)) * 1e3, 4)
                for q in (50, 90, 99)
            }
            out["frames_in_machine_stalls"] = int((~keep).sum())
        return out
