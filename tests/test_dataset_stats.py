"""`humdex dataset stats` on a recording and on its LeRobot export, and the labelled groups the
viewer and the statistics share."""

from __future__ import annotations

import json

import numpy as np

from humdex.cli import main
from humdex.layout import PolicyAction, PolicyState
from humdex.record.episode import FORMAT_VERSION, EpisodeWriter, episode_name
from humdex.record.groups import ACTION_GROUPS, STATE_GROUPS
from humdex.record.lerobot import export_lerobot
from humdex.record.stats import dataset_stats
from test_episode import jpeg, robot_frame

ELBOW = 6 + 18  # left elbow target in the 35-D body action
AMPLITUDE, OMEGA = 0.5, 2.0  # rad, rad/s


def _recording(root, frames=(90, 60)):
    for e, n in enumerate(frames):
        info = {
            "version": FORMAT_VERSION,
            "fps": 30,
            "task": "wave",
            "mode": "robot",
            "image": {"width": 64, "height": 48, "fps": 30},
        }
        writer = EpisodeWriter(root / episode_name(e), info)
        for i in range(n):
            frame = robot_frame(i)
            body = [0.0] * 35
            body[2] = 0.8
            body[ELBOW] = AMPLITUDE * np.sin(OMEGA * i / 30)
            frame["action_body"] = body
            writer.add_frame(frame, jpeg(i))
        writer.close({"recorder": {"stale_frames": 2 + e, "camera_stall_ticks": 1}})


def test_stats_of_a_recording_and_its_export(tmp_path, capsys):
    _recording(tmp_path / "rec")
    stats = dataset_stats(tmp_path / "rec")
    assert stats["episodes"] == 2 and stats["frames"] == 150 and stats["fps"] == 30
    assert stats["seconds"] == {"total": 5.0, "min": 2.0, "median": 2.5, "max": 3.0}
    assert stats["stale_frames"] == 5 and stats["camera_stall_ticks"] == 2
    arm = stats["action_ranges"]["left arm"]
    assert np.isclose(arm["max"], (AMPLITUDE * np.sin(OMEGA * np.arange(90) / 30)).max(), atol=1e-3)
    # the elbow's jerk: A w^3 cos(w t), sampled; the other left-arm targets stand still
    t = np.arange(90) / 30
    expected = AMPLITUDE * OMEGA**3 * np.abs(np.cos(OMEGA * t)).max()
    assert 0.7 * expected < stats["action_jerk"]["left arm"]["p99"] <= 1.05 * expected
    assert stats["action_jerk"]["right arm"]["rms"] == 0.0

    export_lerobot(tmp_path / "rec", tmp_path / "ds", progress=False, log=lambda m: None)
    exported = dataset_stats(tmp_path / "ds")
    assert exported["format"] == "lerobot" and exported["frames"] == 150
    assert exported["stale_frames"] is None  # the export keeps arrays, not the recorder's counts
    assert np.isclose(exported["action_ranges"]["left arm"]["max"], arm["max"], atol=1e-4)

    out = tmp_path / "stats.json"
    assert main(["dataset", "stats", str(tmp_path / "rec"), "--json", str(out)]) == 0
    said = capsys.readouterr().out
    assert "2 episodes, 150 frames, 5.0 s" in said and "stale frames 5" in said
    assert json.loads(out.read_text())["per_episode"][1] == {
        "index": 1,
        "frames": 60,
        "seconds": 2.0,
        "stale_frames": 3,
        "camera_stall_ticks": 1,
    }
    assert main(["dataset", "stats", str(tmp_path / "nowhere")]) == 2


def test_groups_cover_every_dimension_once_and_name_its_joints():
    for groups, names in (
        (STATE_GROUPS, list(PolicyState.NAMES)),
        (ACTION_GROUPS, list(PolicyAction.NAMES)),
    ):
        covered = np.concatenate([np.arange(len(names))[g.span] for g in groups])
        assert sorted(covered.tolist()) == list(range(len(names)))
        for g in groups:
            if "hand" in g.label:
                continue
            for short, full in zip(g.joints, names[g.span], strict=True):
                assert short.replace(" ", "_") in full, (short, full)
    arm = next(g for g in ACTION_GROUPS if g.label == "left arm")
    assert arm.legend().startswith("left arm: shoulder pitch, shoulder roll, shoulder yaw, elbow")
