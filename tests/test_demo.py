"""`humdex demo --seconds 5`: the whole path (synthetic operator, calibration, IK, loop, bus,
simulated robot) runs offline and prints one JSON summary."""

import json
import os
import subprocess
import sys

import pytest


def assert_loop_accounting(loop: dict, seconds: float) -> None:
    """What a loop summary must satisfy however slow the machine: it ticked, every tick is in
    exactly one mode, the rate it reports is its own ticks over its own time, and ticks plus
    skipped deadlines never exceed the deadlines in the run (the scheduler skips, never bursts)."""
    assert loop["ticks"] > 0 and sum(loop["mode_ticks"].values()) == loop["ticks"]
    assert loop["rate_hz"] == pytest.approx(loop["ticks"] / loop["seconds"], rel=1e-3, abs=1e-2)
    assert loop["ticks"] + loop["missed_ticks"] <= seconds * loop["target_rate_hz"] + 3


def _demo(*extra, timeout=240):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.run(
        [sys.executable, "-m", "humdex", "demo", "--seconds", "5", "--no-fetch", *extra],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


def test_demo_runs_end_to_end(tmp_path):
    stats = tmp_path / "stats.json"
    summary, err = _demo("--stats", str(stats))
    assert summary["robot_mode"] in ("policy", "kinematic")
    assert summary["robot_mode_reason"] and "mode" in err  # says which mode and why
    assert (
        summary["hands"].startswith("MLP + pinch closure (") and f"hands: {summary['hands']}" in err
    )
    assert summary["fell"] is False
    assert summary["robot_steps"] > 100  # the robot ran at its 50 Hz for seconds
    assert summary["joint_tracking_error_rad"]["mean"] < 0.2
    assert_loop_accounting(summary["loop"], seconds=5.0)  # speed itself is bench/teleop.py's job
    assert summary["loop_rate_hz"] == summary["loop"]["rate_hz"]
    assert 0 < summary["latency_ms"]["p50"] <= summary["latency_ms"]["p99"]
    assert summary["transitions"][0]["to"] == "follow"
    assert summary["robot_error"] is None and isinstance(summary["faults"], dict)
    assert json.loads(stats.read_text())["loop_rate_hz"] == summary["loop_rate_hz"]


def test_demo_bad_redis_url_is_one_line_error():
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "humdex",
            "demo",
            "--seconds",
            "1",
            "--no-fetch",
            "--redis",
            "http://nowhere",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("humdex: error:")
    assert "Traceback" not in proc.stderr


def test_teleop_from_slimevr_packets_on_loopback(tmp_path):
    """`humdex teleop --body vmc://...`: SlimeVR bundles on loopback -> T-pose calibration
    (saved) -> IK -> bus -> simulated robot."""
    import socket
    import threading
    import time

    from conftest import free_port
    from humdex.mocap.body_model import Skeleton
    from humdex.mocap.synthetic import body_locals
    from humdex.teleop.run import SessionOptions, run_session
    from test_vmc import slimevr_bundle

    port = free_port()
    sk = Skeleton.from_height(1.75)
    calibration = tmp_path / "operator.json"
    stop = threading.Event()

    def sender():  # the operator holds a T-pose until calibrated, then moves
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        start, moving = time.monotonic(), None
        while not stop.is_set():
            now = time.monotonic()
            if moving is None and calibration.is_file():
                moving = now
            t = 1.0 if moving is None else min(3.0 + now - moving, 20.0)
            tx.sendto(slimevr_bundle(*body_locals(t, sk), now - start), ("127.0.0.1", port))
            time.sleep(0.01)
        tx.close()

    thread = threading.Thread(target=sender, daemon=True)
    thread.start()
    try:
        summary = run_session(
            SessionOptions(
                body=f"vmc://127.0.0.1:{port}",
                hands="none",
                robot="sim",
                robot_mode="kinematic",
                seconds=4.0,
                follow=True,
                calibration=str(calibration),
            )
        )
    finally:
        stop.set()
        thread.join(2)
    assert calibration.is_file()  # captured from the T-pose and saved for reuse
    assert summary["loop"]["sources"]["vmc"]["received"] > 100
    assert summary["transitions"][0]["to"] == "follow"
    assert summary["fell"] is False and summary["robot_steps"] > 50
    assert_loop_accounting(summary["loop"], seconds=4.0)
    assert 0 < summary["latency_ms"]["p50"] <= summary["latency_ms"]["p99"]


def test_teleop_publishes_the_contract_keys_to_redis(redis_server):
    """`--robot redis://...`: the commands land in Redis in the TWIST2/HumDex key format."""
    from humdex.bus.redis_bus import RedisBus
    from humdex.teleop.run import SessionOptions, run_session

    summary = run_session(
        SessionOptions(
            body="synthetic", hands="synthetic", robot=redis_server.url, seconds=4.0, follow=True
        )
    )
    assert summary["robot"] == "redis" and summary["loop"]["published"] > 100
    sample = RedisBus.from_url(redis_server.url).read_command()
    assert sample.body is not None and sample.body.shape == (35,)
    assert sample.body_age_s() < 60
    assert set(sample.hands) == {"left", "right"}
    assert set(sample.hand_mode.values()) <= {"follow", "hold", "default"}


def test_demo_gives_up_on_an_unresponsive_network_promptly(tmp_path, monkeypatch):
    """A network that swallows packets (resolver or connect never answers) must not stall the
    demo's start: the reachability probe gives up after its budget and kinematic mode says why."""
    import socket
    import threading

    from humdex.assets import twist2
    from humdex.teleop import session

    monkeypatch.setenv("HUMDEX_ASSET_DIR", str(tmp_path))  # an empty cache: the policy is absent
    release = threading.Event()

    def never_answers(*args, **kwargs):
        release.wait(60)
        raise TimeoutError("timed out")

    monkeypatch.setattr(socket, "create_connection", never_answers)
    downloads = []
    monkeypatch.setattr(twist2, "fetch_twist2", lambda **k: downloads.append(k))
    monkeypatch.setattr(session, "REACH_TIMEOUT_S", 0.2)
    try:
        mode, why = session.choose_robot_mode("auto", fetch=True)
    finally:
        release.set()
    assert mode == "kinematic" and "did not answer within 0.2 s" in why
    assert downloads == []  # no download started against a host that never answered


@pytest.mark.parametrize(
    "argv, message",
    [
        (["teleop", "--seconds", "nan"], "argument --seconds: expected a"),  # never ended
        (["teleop", "--seconds", "-1"], "argument --seconds: expected a"),  # ran zero ticks
        (["demo", "--fast", "--seconds", "nan"], "argument --seconds: expected a"),
        (
            ["teleop", "--hands", "synthetic", "--hand-model", "right=nowhere.safetensors"],
            "file not found",
        ),
        (["teleop", "--hand-model", "right=nowhere.safetensors"], "no hands are retargeted"),
        (["demo", "--rate", "nan"], "finite number"),
        (["teleop", "--height", "0.1"], "operator's height in metres"),  # was silently accepted
    ],
)
def test_bad_session_options_fail_before_anything_starts(argv, message, capsys):
    from humdex.cli import main

    assert main([*argv, "--no-fetch"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1] and err[-1].startswith("humdex: error:")
    assert not any("robot:" in line for line in err)  # refused before a robot was set up


def test_sigterm_ends_the_demo_with_its_summary(tmp_path):
    """`kill`/`docker stop` send SIGTERM: the session stops like Ctrl-C and the summary survives."""
    import signal
    import time

    stats = tmp_path / "stats.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "humdex",
            "demo",
            "--no-fetch",
            "--hand-method",
            "none",
            "--stats",
            str(stats),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        lines = []
        while not any("following" in line for line in lines):  # the loop is running
            assert time.monotonic() < deadline and proc.poll() is None
            lines.append(proc.stderr.readline())
        time.sleep(1.0)  # let it tick a while (how many ticks is not the point)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0 and "stopped (SIGTERM)" in err
    summary = json.loads(out.strip().splitlines()[-1])
    assert "ticks" in summary["loop"] and json.loads(stats.read_text())["loop"] == summary["loop"]
