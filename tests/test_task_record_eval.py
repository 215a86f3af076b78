"""Task episodes recorded by the project's recorder on the simulated clock, and `humdex eval`:
the recorded format and its LeRobot export, and the evaluation path's sanity checks."""


import numpy as np
import pytest

from humdex.tasks import get_task


def test_scripted_attempts_are_recorded_kept_or_discarded_and_export_to_lerobot(shared, tmp_path):
    shared("assets", "twist2", "twist2_1017_20k.onnx")
    from humdex.record.episode import list_episode_dirs, load_episode
    from humdex.record.lerobot import export_lerobot
    from humdex.tasks.collect import collect

    task = get_task("pick_bread")
    task.time_limit_s = 2.0  # CI smoke: two short attempts, both time out
    out = tmp_path / "rec"
    results, fig = collect(task, "seen", [0], record_out=out)
    assert fig["episodes_discarded"] == 1 and fig["episodes_kept"] == 0 and results[0].episode is None
    assert list_episode_dirs(out) == []  # a failed attempt leaves nothing behind
    results, fig = collect(task, "seen", [3], record_out=out, keep_failures=True)
    assert fig["episodes_kept"] == 1 and results[0].episode == "episode_0000"
    (path,) = list_episode_dirs(out)
    ep = load_episode(path)
    info = ep.info
    assert info["success"] is False and info["task_name"] == "pick_bread"
    assert info["variant"] == "seen" and info["seed"] == 3 and info["outcome"]["failure"] == "timeout"
    assert info["image"] == {"width": 160, "height": 120, "fps": 30.0}
    # 30 Hz of simulated time over the 2 s attempt (recording starts once the bus has state)
    assert len(ep) == pytest.approx(60, abs=3)
    body = ep.vector("state_body")
    assert body.shape == (len(ep), 34) and np.isfinite(body).all()
    assert np.ptp(ep.vector("action_body"), axis=0).max() > 0.01  # the operator moved the arm
    img = np.asarray(__import__("PIL.Image", fromlist=["Image"]).open(ep.image_path(len(ep) - 1)))
    assert img.shape == (120, 160, 3) and img.std() > 5  # the scene, not a blank frame
    summary = export_lerobot(out, tmp_path / "lerobot")
    assert summary.episodes == 1 and summary.frames == len(ep) and not summary.skipped
