"""`humdex retarget hand` end to end: outputs, the JSON line, NaN frames, bad inputs."""

import json
import subprocess
import sys

import numpy as np
import pytest

from humdex.cli import main
from humdex.retarget.hand import human_hand as hh
from humdex.retarget.hand.kinematics import WujiHandKinematics


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from humdex.retarget.hand import dataset as ds
    from humdex.retarget.hand import mlp

    data = ds.build(120, "left", seed=11)
    lower, upper = WujiHandKinematics("left").joint_limits
    result = mlp.train(
        data["fingertips"],
        data["qpos"],
        "left",
        lower,
        upper,
        epochs=3,
        lr=1e-3,
        batch_size=64,
        progress=False,
    )
    return mlp.save(result.model, result.config, tmp_path_factory.mktemp("m") / "left.safetensors")


def _glove(tmp_path, side="left", frames=15, nan_at=None):
    angles = hh.transition(hh.canonical_pose("open"), hh.canonical_pose("pinch_index"), frames)
    points = hh.keypoints(angles, side=side) + np.array([0.3, -0.1, 1.0])  # not at the origin
    if nan_at is not None:
        points[nan_at, 7] = np.nan
    path = tmp_path / "glove.npy"
    np.save(path, points)
    return path


def _last_json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.mark.parametrize("method", ["opt", "mlp"])
def test_end_to_end_writes_joints_tips_and_a_json_line(method, tiny_model, tmp_path, capsys):
    out = tmp_path / "hand.npz"
    args = [
        "retarget",
        "hand",
        str(_glove(tmp_path, nan_at=6)),
        "--format",
        "mediapipe21",
        "--side",
        "left",
        "--method",
        method,
        "--model",
        str(tiny_model),
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(args) == 0
    line = _last_json(capsys)
    for key in (
        "frames",
        "mean_fingertip_error_mm",
        "p95_fingertip_error_mm",
        "latency_us_per_frame",
        "joint_limit_violations",
    ):
        assert key in line
    assert line["frames"] == 15 and line["held_frames"] == 1 and line["joint_limit_violations"] == 0
    with np.load(out) as f:
        qpos, target, robot = f["qpos"], f["fingertips_target"], f["fingertips_robot"]
    assert qpos.shape == (15, 20) and target.shape == (15, 5, 3) and robot.shape == (15, 5, 3)
    assert np.isfinite(qpos).all()
    np.testing.assert_array_equal(qpos[6], qpos[5])  # the NaN frame holds the last good output
    lower, upper = WujiHandKinematics("left").joint_limits
    assert (qpos >= lower).all() and (qpos <= upper).all()
    np.testing.assert_allclose(robot, WujiHandKinematics("left").fingertips(qpos), atol=1e-9)
    err = np.linalg.norm(robot - target, axis=-1)[np.isfinite(target).all(axis=-1)]
    assert line["mean_fingertip_error_mm"] == pytest.approx(err.mean() * 1000, abs=1e-3)


def test_fingertips5_input_and_the_optimizer_quality(tmp_path, capsys):
    from humdex.retarget.hand.keypoints import fingertips_in_wrist

    tips = fingertips_in_wrist(np.load(_glove(tmp_path, "right")), "mediapipe21", "right")
    np.save(tmp_path / "tips.npy", tips)
    assert (
        main(
            [
                "retarget",
                "hand",
                str(tmp_path / "tips.npy"),
                "--format",
                "fingertips5",
                "--side",
                "right",
                "--method",
                "opt",
                "--out",
                str(tmp_path / "o.npz"),
                "--quiet",
            ]
        )
        == 0
    )
    assert _last_json(capsys)["mean_fingertip_error_mm"] < 15.0


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: np.save(p, np.zeros((4, 20, 3))), "shape"),
        (lambda p: np.save(p, np.full((3, 21, 3), np.nan)), "no frame has finite keypoints"),
        (lambda p: np.savez(p, x=np.zeros(3)), "npz"),
        (lambda p: p.write_text("not numpy"), "not a readable .npy array"),
    ],
)
def test_bad_inputs_give_one_error_line(make, message, tmp_path, capsys):
    path = tmp_path / "bad.npy"
    make(path)
    if path.with_suffix(".npy.npz").exists():
        path.with_suffix(".npy.npz").rename(path)
    code = main(
        [
            "retarget",
            "hand",
            str(path),
            "--format",
            "mediapipe21",
            "--side",
            "right",
            "--method",
            "opt",
            "--out",
            str(tmp_path / "o.npz"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "allow_pickle" not in err  # never advise unpickling a file


def test_unknown_format_and_wrong_model_side_are_one_line_errors(tiny_model, tmp_path):
    glove = _glove(tmp_path, "right")
    base = [
        sys.executable,
        "-m",
        "humdex",
        "retarget",
        "hand",
        str(glove),
        "--side",
        "right",
        "--out",
        str(tmp_path / "o.npz"),
    ]
    for extra, message in (
        (["--format", "leapmotion"], "unknown hand keypoint format"),
        (
            ["--format", "mediapipe21", "--method", "mlp", "--model", str(tiny_model)],
            "left hand model",
        ),
    ):
        done = subprocess.run(base + extra, capture_output=True, text=True)
        assert done.returncode == 2
        assert len(done.stderr.strip().splitlines()) == 1 and message in done.stderr


def test_shipped_default_model_is_used_without_model_and_tracks_the_real_hand(tmp_path, capsys):
    from conftest import shared_path
    from humdex.retarget.hand.evaluation import REAL_RECORDING, default_model_path, make_retargeter

    for side in ("left", "right"):
        assert default_model_path(side).stat().st_size < 1_000_000
        assert make_retargeter("mlp", side).side == side
    recording = shared_path(*REAL_RECORDING)
    errors, pinch = {}, {}
    for method in ("opt", "mlp", "mlp_pinch"):
        assert (
            main(
                [
                    "retarget",
                    "hand",
                    str(recording),
                    "--format",
                    "mediapipe21",
                    "--side",
                    "right",
                    "--method",
                    method,
                    "--out",
                    str(tmp_path / f"{method}.npz"),
                    "--quiet",
                ]
            )
            == 0
        )
        line = _last_json(capsys)
        errors[method], pinch[method] = line["mean_fingertip_error_mm"], line["pinch_success_rate"]
    assert errors["mlp"] < errors["opt"] + 3.0 and errors["mlp_pinch"] < errors["opt"] + 3.0, errors
    # the real hand's pinches: the bare network misses them, the pinch closure makes them
    assert pinch["mlp_pinch"] >= 0.95 and pinch["mlp"] < pinch["mlp_pinch"], pinch
