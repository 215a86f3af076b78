"""Task episodes recorded by the project's recorder on the simulated clock, and `humdex eval`:
the recorded format and its LeRobot export, and the evaluation path's sanity checks."""

import json

import numpy as np
import pytest

from humdex.tasks import get_task


@pytest.fixture(scope="module")
def short_recording(tmp_path_factory):
    """One failed scripted attempt (seed 3, 3 s: the reach), kept, and one discarded (seed 0)."""
    from humdex.tasks.collect import collect

    task = get_task("pick_bread")
    out = tmp_path_factory.mktemp("rec")
    task.time_limit_s = 1.0
    discarded = collect(task, "seen", [0], record_out=out)
    task.time_limit_s = 3.0
    kept = collect(task, "seen", [3], record_out=out, keep_failures=True)
    return out, discarded, kept


def test_scripted_attempts_are_recorded_kept_or_discarded_and_export_to_lerobot(
    shared, short_recording, tmp_path
):
    shared("assets", "twist2", "twist2_1017_20k.onnx")
    from humdex.record.episode import list_episode_dirs, load_episode
    from humdex.record.lerobot import export_lerobot

    out, (results, fig), (kept, kept_fig) = short_recording
    assert (
        fig["episodes_discarded"] == 1 and fig["episodes_kept"] == 0 and results[0].episode is None
    )
    assert kept_fig["episodes_kept"] == 1 and kept[0].episode == "episode_0000"
    (path,) = list_episode_dirs(out)
    ep = load_episode(path)
    info = ep.info
    assert info["success"] is False and info["task_name"] == "pick_bread"
    assert (
        info["variant"] == "seen" and info["seed"] == 3 and info["outcome"]["failure"] == "timeout"
    )
    assert info["image"] == {"width": 160, "height": 120, "fps": 30.0}
    # 30 Hz of simulated time over the 3 s attempt (recording starts once the bus has state)
    assert len(ep) == pytest.approx(90, abs=3)
    body = ep.vector("state_body")
    assert body.shape == (len(ep), 34) and np.isfinite(body).all()
    assert np.ptp(ep.vector("action_body"), axis=0).max() > 0.01  # the operator moved the arm
    img = np.asarray(__import__("PIL.Image", fromlist=["Image"]).open(ep.image_path(len(ep) - 1)))
    assert img.shape == (120, 160, 3) and img.std() > 5  # the scene, not a blank frame
    summary = export_lerobot(out, tmp_path / "lerobot")
    assert summary.episodes == 1 and summary.frames == len(ep) and not summary.skipped


def small_checkpoint(path, state_dim=71, action_dim=75):
    """A tiny untrained ACT checkpoint (state-only) whose actions wave around the idle pose."""
    from humdex.policy.act.checkpoint import save_checkpoint
    from humdex.policy.act.configuration_act import act_config
    from humdex.policy.act.modeling_act import ACTPolicy
    from humdex.policy.act.normalization import Normalizer, compute_stats
    from humdex.tasks.evaluate import IdlePolicy

    rng = np.random.default_rng(0)
    cfg = act_config("tiny", use_images=False, state_dim=state_dim, action_dim=action_dim)
    actions = rng.normal(size=(64, action_dim)) * 0.05
    if action_dim == 75:
        actions += IdlePolicy().action
    stats = compute_stats(rng.normal(size=(64, state_dim)) * 0.1, actions)
    return save_checkpoint(
        path, ACTPolicy(cfg, Normalizer({"robot": stats})), deploy_embodiment="robot"
    )


def test_eval_idle_scores_zero_and_results_do_not_depend_on_the_worker_count(
    shared, tmp_path, capsys
):
    shared("assets", "twist2", "twist2_1017_20k.onnx")
    from humdex.cli import main
    from humdex.tasks.evaluate import EvalSettings, evaluate

    out = tmp_path / "idle"
    assert (
        main(
            [
                "eval",
                "--policy",
                "idle",
                "--task",
                "pick_bread",
                "--trials",
                "2",
                "--seed",
                "4",
                "--time-limit",
                "1.5",
                "--video-trials",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["trials"] == 2 and summary["successes"] == 0 and summary["success_rate"] == 0.0
    assert summary["success_rate_ci95"][0] == 0.0 and 0.5 < summary["success_rate_ci95"][1] < 0.9
    assert summary["failures"] == {"timeout": 2} and summary["subgoal_rates"]["grasped"] == 0.0
    trials = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert [t["seed"] for t in trials] == [4, 5] and trials[0]["video"] == "trial_seed4.mp4"
    assert trials[0]["policy_ticks"] == pytest.approx(45, abs=1)  # 30 Hz of simulated time
    import av

    with av.open(str(out / "trial_seed4.mp4")) as video:
        stream = video.streams.video[0]
        assert (stream.width, stream.height) == (320, 120)  # head camera | third-person camera
        assert sum(1 for _ in video.decode(stream)) == trials[0]["policy_ticks"]
    # a policy that moves the robot: the same trials on one and on two workers end identically
    settings = EvalSettings(
        "pick_bread", "seen", str(small_checkpoint(tmp_path / "ckpt")), time_limit_s=1.0
    )
    one = evaluate(settings, [0, 1], workers=1)[1]  # the second trial reuses the first's scene
    two = evaluate(settings, [0, 1], workers=2)[1]
    assert [t["final_state_sha1"] for t in one] == [t["final_state_sha1"] for t in two]
    assert one == two and len({t["final_state_sha1"] for t in one}) == 2


def test_eval_replaying_a_recorded_attempt_retraces_it(shared, short_recording):
    """The evaluation path's timing and layout: the recorded actions, replayed open loop on the
    episode's seed through the guard, drive the robot along the recorded states."""
    shared("assets", "twist2", "twist2_1017_20k.onnx")
    from humdex.record.episode import load_episode
    from humdex.record.lerobot import robot_state
    from humdex.tasks.episode import TaskScene
    from humdex.tasks.evaluate import EvalSettings, ReplayPolicy, run_trial

    path = short_recording[0] / "episode_0000"
    policy = ReplayPolicy(path)
    states, predict = [], policy.predict

    def logging_predict(tick, t, state, jpeg):
        states.append((t, state))
        return predict(tick, t, state, jpeg)

    policy.predict = logging_predict
    task = get_task("pick_bread")
    task.time_limit_s = 3.0
    run_trial(
        TaskScene(task, camera=False),
        policy,
        EvalSettings("pick_bread", "seen", "replay"),
        policy.info["seed"],
    )
    recorded = robot_state(load_episode(path))
    index = {round(t, 3): i for i, t in enumerate(policy.times)}
    errors = np.array(
        [np.abs(s - recorded[index[round(t, 3)]]) for t, s in states if round(t, 3) in index]
    )
    assert len(errors) > 80  # the eval ticks fall on the recorded frames' simulated times
    lagged = np.abs(recorded[3:] - recorded[:-3])  # the recording against itself 0.1 s later
    assert errors.max() < 0.12 and errors.max() < 0.5 * lagged.max()  # body and hand joints (rad)
    assert errors.mean() < 0.3 * lagged.mean()
