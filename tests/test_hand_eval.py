"""Evaluation of the hand retargeters: run-time sequence handling, metrics, canonical study, report."""

import json

import numpy as np
import pytest

from humdex.retarget.hand import evaluation as ev
from humdex.retarget.hand import human_hand as hh
from humdex.retarget.hand.keypoints import fingertips_in_wrist
from humdex.retarget.hand.optimizer import HandOptimizer

torch = pytest.importorskip("torch")
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    """A small MLP trained on real optimizer labels (few pairs, few epochs: fast, not accurate)."""
    from humdex.retarget.hand import dataset as ds
    from humdex.retarget.hand import mlp

    data = ds.build(200, "right", seed=7)
    lower, upper = HandOptimizer("right").joint_limits
    result = mlp.train(
        data["fingertips"],
        data["qpos"],
        "right",
        lower,
        upper,
        epochs=5,
        lr=1e-3,
        batch_size=64,
        progress=False,
    )
    return mlp.save(result.model, result.config, tmp_path_factory.mktemp("m") / "tiny.safetensors")


def _sequence_tips(frames=12):
    angles = hh.transition(hh.canonical_pose("open"), hh.canonical_pose("fist"), frames)
    return fingertips_in_wrist(hh.keypoints(angles), "mediapipe21", "right")


@pytest.mark.parametrize("method", ["opt", "mlp"])
def test_nan_frames_are_held_never_passed_on(method, tiny_model):
    rt = ev.make_retargeter(method, "right", tiny_model)
    tips = _sequence_tips()
    tips[0] = np.nan  # before any good frame: the neutral pose
    tips[5, 2, 1] = np.nan  # inside: the last good output
    res = ev.retarget_sequence(rt, tips)
    lower, upper = rt.joint_limits
    assert np.isfinite(res.qpos).all()
    assert (res.qpos >= lower).all() and (res.qpos <= upper).all()
    np.testing.assert_array_equal(res.qpos[5], res.qpos[4])
    np.testing.assert_array_equal(res.qpos[0], np.clip(0.0, lower, upper))
    assert not res.valid[0] and not res.valid[5] and res.valid[1:5].all()
    assert np.isnan(res.latency_us[5]) and np.isfinite(res.latency_us[6])


def test_jerk_of_a_cubic_is_its_third_derivative():
    fps = 30.0
    t = np.arange(40) / fps
    q = np.repeat((0.5 * t**3)[:, None], 20, axis=1)
    np.testing.assert_allclose(ev.jerk(q, None, fps), 3.0, rtol=1e-6)
    seq = np.repeat([0, 1], 20)  # differences across a sequence boundary are not jerk
    q[20:] += 1.0
    np.testing.assert_allclose(ev.jerk(q, seq, fps), 3.0, rtol=1e-6)


def test_pinch_stats_count_success_and_distance_error():
    human = np.zeros((3, 5, 3))
    robot = np.zeros((3, 5, 3))
    human[:, 1:, 0] = [
        [0.01, 0.05, 0.05, 0.05],
        [0.02, 0.05, 0.05, 0.05],
        [0.012, 0.05, 0.05, 0.05],
    ]
    robot[:, 1:, 0] = [
        [0.005, 0.05, 0.05, 0.05],
        [0.02, 0.05, 0.05, 0.05],
        [0.015, 0.05, 0.05, 0.05],
    ]
    stats = ev.pinch_stats(human, robot)
    assert stats["pinch_frames"] == 2  # human gaps 1.0 and 1.2 cm
    assert stats["pinch_success_rate"] == 0.5  # robot 0.5 cm yes, 1.5 cm no
    assert stats["pinch_distance_error_mm"] == pytest.approx((5 + 0 + 3) / 3)


def test_fingerwise_mlp_never_moves_uninvolved_fingers(tiny_model):
    rows = ev.canonical_study({"mlp": ev.make_retargeter("mlp", "right", tiny_model)}, "right")
    assert {r["pose"] for r in rows} == set(hh.CANONICAL_NAMES)
    for r in rows:
        if r["pose"].startswith(("pinch_", "touch_")):
            # Same human tips for those fingers as in the open hand: the same joints, exactly.
            assert r["uninvolved_max_joint_change_rad"] == 0.0, r["pose"]
    assert ev.table_markdown(rows).count("\n") == len(rows) + 2


def test_report_folder_has_metrics_table_and_pictures(tiny_model, tmp_path):
    from PIL import Image

    report = ev.evaluate(
        tiny_model, "right", tmp_path, heldout_frames=60, shared_root=None, progress=False
    )
    saved = json.loads((tmp_path / "metrics.json").read_text())
    block = saved["sets"]["heldout_generated"]
    for method in ("opt", "mlp"):
        m = block[method]
        assert m["frames"] == 60 and m["joint_limit_violations"] == 0
        assert m["mean_fingertip_error_mm"] > 0 and m["latency_us_per_frame"] > 0
    assert "real_recording" not in report["sets"]
    assert "| pinch_index | mlp |" in (tmp_path / "table.md").read_text()
    pictures = sorted(p.name for p in tmp_path.glob("*.png"))
    assert "canonical_ok.png" in pictures and len(pictures) == len(hh.CANONICAL_NAMES) + 1
    with Image.open(tmp_path / "canonical_fist.png") as img:
        assert img.size[0] > 300


def test_real_recording_is_used_when_present(tiny_model):
    from conftest import SHARED, shared_path

    shared_path(*ev.REAL_RECORDING)
    tips = ev.real_recording("right", SHARED)
    assert tips.shape == (621, 5, 3) and np.isfinite(tips).all()
    left = ev.real_recording("left", SHARED)
    # The mirror image is a left hand; the left wrist frame is the mirrored one (+y to the little finger).
    np.testing.assert_allclose(left, tips * np.array([1.0, -1.0, 1.0]), atol=1e-12)


def test_pinch_step_closes_the_shipped_mlps_pinches():
    rts = {m: ev.make_retargeter(m, "right") for m in ("mlp", "mlp_pinch")}
    rows = ev.canonical_study(rts, "right")
    pinches = [r for r in rows if r["pose"].startswith("pinch_")]
    refined = [r for r in pinches if r["method"] == "mlp_pinch"]
    assert all(r["reached"] for r in refined), [r["detail"] for r in refined]
    # Outside pinches it is the bare network.
    open_rows = {r["method"]: r["qpos"] for r in rows if r["pose"] == "open"}
    np.testing.assert_array_equal(open_rows["mlp"], open_rows["mlp_pinch"])


def test_eval_with_a_wrong_shared_folder_is_an_error_not_a_silent_skip(tmp_path, capsys):
    from humdex.cli import main

    code = main(
        [
            "hand",
            "eval",
            "--report",
            str(tmp_path / "r"),
            "--shared",
            str(tmp_path),
            "--quiet",
            "--no-render",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "mediapipe21_right_dexretargeting.npy not found" in err[-1]
    assert not (tmp_path / "r").exists()  # refused before any work
