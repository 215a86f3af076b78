"""`humdex demo --seconds 5`: the whole path (synthetic operator, calibration, IK, loop, bus,
simulated robot) runs offline and prints one JSON summary."""

import json
import os
import subprocess
import sys

import pytest


def _demo(*extra, timeout=240):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.run([sys.executable, "-m", "humdex", "demo", "--seconds", "5", "--no-fetch",
                           *extra], capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


def test_demo_runs_end_to_end(tmp_path):
    stats = tmp_path / "stats.json"
    summary, err = _demo("--stats", str(stats))
    assert summary["robot_mode"] in ("policy", "kinematic")
    assert summary["robot_mode_reason"] and "mode" in err  # says which mode and why
    assert summary["fell"] is False
    assert summary["robot_steps"] > 100  # the robot ran at its 50 Hz for seconds
    assert summary["joint_tracking_error_rad"]["mean"] < 0.2
    assert summary["loop_rate_hz"] > 60
    assert summary["latency_ms"]["p50"] > 0 and "p99" in summary["latency_ms"]
    assert summary["transitions"][0]["to"] == "follow"
    assert summary["robot_error"] is None and isinstance(summary["faults"], dict)
    assert json.loads(stats.read_text())["loop_rate_hz"] == summary["loop_rate_hz"]


def test_demo_bad_redis_url_is_one_line_error():
    proc = subprocess.run([sys.executable, "-m", "humdex", "demo", "--seconds", "1", "--no-fetch",
                           "--redis", "http://nowhere"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("humdex: error:")
    assert "Traceback" not in proc.stderr
