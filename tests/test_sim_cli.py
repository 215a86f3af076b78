"""`humdex sim` end to end: the process on a real redis-server, replay, export, one-line errors."""

import json
import os
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest
import redis

from conftest import shared_path
from humdex.cli import main
from humdex.robots import twist2 as tw


def test_replay_reports_one_json_line(tmp_path, capsys):
    motion = shared_path("assets", "twist2", "accad_A3___Swing_t2.npz")
    out = tmp_path / "out.json"
    assert main(["sim", "--replay", str(motion), "--seconds", "3", "--report", str(out)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    report = json.loads(line)
    assert json.loads(out.read_text()) == report
    assert report["mode"] == "policy" and report["fell"] is False
    assert report["mean_joint_error_rad"] < 0.1
    assert report["policy_ms_p50"] > 0 and report["real_time_factor"] > 0
    assert set(report) >= {
        "fell",
        "mean_joint_error_rad",
        "mean_root_z_error_m",
        "real_time_factor",
        "policy_ms_p50",
        "policy_ms_p99",
    }


def test_replay_accepts_the_project_s_own_retarget_output(tmp_path, capsys):
    bvh = shared_path("data", "mocap", "bandai1_bow_active_001.bvh")
    motion = tmp_path / "bow.npz"
    assert main(["retarget", "body", str(bvh), "--out", str(motion)]) == 0
    capsys.readouterr()
    assert main(["sim", "--replay", str(motion), "--seconds", "1"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["motion"] == "bow.npz" and report["seconds"] > 0.9
    assert report["fell"] is False and report["mean_joint_error_rad"] < 0.2


def test_bad_inputs_are_one_line_errors(tmp_path, capsys):
    assert main(["sim", "--replay", str(tmp_path / "missing.npz")]) == 2
    bad = tmp_path / "bad.npz"
    np.savez(bad, fps=30.0, root_pos=np.zeros((5, 3)))
    assert main(["sim", "--replay", str(bad)]) == 2
    assert main(["sim", "--redis", "http://nope", "--seconds", "1"]) == 2
    assert main(["sim", "--camera", "640by480", "--seconds", "1"]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("humdex: error:")]
    assert len(lines) == 4 and "Traceback" not in err


def test_export_xml_loads_alone(tmp_path, capsys):
    path = tmp_path / "g1.xml"
    assert main(["sim", "--export-xml", str(path)]) == 0
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nu == 29 + 40 and model.camera("head_camera") is not None


def test_sim_process_speaks_the_contract(redis_server, tmp_path):
    """A real `humdex sim` process (kinematic, paced) against a real redis-server."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "humdex",
            "sim",
            "--redis",
            redis_server.url,
            "--no-policy",
            "--seconds",
            "8",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    client = redis.Redis(port=redis_server.port)
    try:
        cmd = tw.IDLE_COMMAND.copy()
        cmd[6 + 18] = 0.77  # left elbow
        hand = np.full(20, 0.3)
        deadline = time.monotonic() + 30
        seen = None
        while time.monotonic() < deadline:
            now = int(time.time() * 1000)
            client.mset(
                {
                    "action_body_unitree_g1_with_hands": json.dumps(cmd.tolist()),
                    "t_action": now,
                    "action_wuji_qpos_target_right_unitree_g1_with_hands": json.dumps(
                        hand.tolist()
                    ),
                    "t_action_wuji_hand_right_unitree_g1_with_hands": now,
                    "wuji_hand_mode_right_unitree_g1_with_hands": "follow",
                }
            )
            raw = client.get("state_body_unitree_g1_with_hands")
            if raw is not None and abs(json.loads(raw)[5 + 18] - 0.77) < 1e-6:
                seen = json.loads(raw)
                break
            time.sleep(0.02)
        assert seen is not None and len(seen) == 34, "the sim never applied the command"
        assert abs(int(client.get("t_state")) - time.time() * 1000) < 2000
        time.sleep(0.3)
        right = json.loads(client.get("state_wuji_hand_right_unitree_g1_with_hands"))
        assert len(right) == 20 and np.abs(np.array(right[4:]) - 0.3).max() < 0.1
        # malformed value: ignored (state keeps the last command), counted in the summary
        client.set("action_body_unitree_g1_with_hands", "[1, 2, 3]")
        time.sleep(0.15)
        assert abs(json.loads(client.get("state_body_unitree_g1_with_hands"))[5 + 18] - 0.77) < 1e-6
        # no fresh command: hold, then blend to the idle pose after 1 s (done by ~2.2 s)
        time.sleep(2.5)
        idle = json.loads(client.get("state_body_unitree_g1_with_hands"))
        assert idle[5 + 18] == pytest.approx(tw.Q_DEFAULT[18], abs=1e-6)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "sim mode: kinematic" in err and "humdex assets fetch twist2" in err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["malformed_values"] >= 1 and summary["command_status_ticks"]["idle"] > 0
    # this publisher writes only TWIST2's body key: the sim ran on and said so once, in one line
    crash = [line for line in err.splitlines() if "TWIST2 low-level server would crash" in line]
    assert len(crash) == 1 and "on action_hand_left_unitree_g1_with_hands (missing" in crash[0]
    assert summary["twist2_gap_ticks"]["action_neck_unitree_g1_with_hands"] > 0
    assert summary["fell"] is False and summary["fall_checked"] == "every tick"
