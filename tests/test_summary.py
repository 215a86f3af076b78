"""Session commands end with a short human summary on a terminal and the JSON line otherwise."""

from __future__ import annotations

import io
import json
import os
import pty
import select

from humdex.summary import deploy_lines, emit, session_lines

SESSION = {
    "robot": "redis",
    "robot_mode": "external",
    "hands": "off",
    "fell": True,
    "fell_at_s": 3.2,
    "loop_rate_hz": 100.0,
    "latency_ms": {"p99": 4.1},
    "missed_ticks": 0,
    "faults": {"estop": 1},
    "loop": {"clamped_ticks": 7, "published": 900, "clamped_by": {"yaw_rate": 7}},
}


def _read_all(fd: int) -> str:
    """Everything written to the pty so far (one read may return only part of it)."""
    chunks = []
    while select.select([fd], [], [], 0.5)[0]:
        chunks.append(os.read(fd, 65536))
    return b"".join(chunks).decode()


def test_a_terminal_gets_lines_a_pipe_gets_the_json():
    piped = io.StringIO()
    emit(SESSION, session_lines(SESSION), stream=piped)
    assert json.loads(piped.getvalue()) == SESSION
    leader, follower = pty.openpty()
    with os.fdopen(follower, "w") as tty:
        emit(SESSION, session_lines(SESSION), stream=tty)
        tty.flush()
        said = _read_all(leader)
        emit(SESSION, session_lines(SESSION), force_json=True, stream=tty)
        tty.flush()
        forced = _read_all(leader)
    os.close(leader)
    assert "robot FELL at 3.2 s" in said and "clamped 7 of 900 commands (yaw_rate 7)" in said
    assert "faults: estop 1" in said and "{" not in said
    assert json.loads(forced) == SESSION
    report = {
        "policy": "runs/x/best",
        "robot": "sim",
        "execution": "ensemble",
        "fell": False,
        "joint_tracking_error_rad": {"mean": 0.05},
        "ticks": 90,
    }
    assert deploy_lines(report)[1] == "robot stayed up, joint tracking error 0.050 rad mean"
