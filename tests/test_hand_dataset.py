"""The paired hand dataset: deterministic per-frame labels, the run-time wrist frame, the mix."""

import json

import numpy as np
import pytest

from humdex.cli import main
from humdex.errors import ParseError
from humdex.retarget.hand import dataset as ds
from humdex.retarget.hand.keypoints import fingertips_in_wrist
from humdex.retarget.hand.optimizer import HandOptimizer


@pytest.fixture(scope="module")
def small():
    return ds.build(80, "right", seed=3)


def test_labels_depend_only_on_their_input(small):
    again = ds.build(80, "right", seed=3)
    np.testing.assert_array_equal(again["qpos"], small["qpos"])
    fresh = HandOptimizer("right")
    for i in (50, 3, 79, 20):  # any order, a fresh solver: the same label
        np.testing.assert_allclose(
            fresh.solve(small["fingertips"][i].astype(float)), small["qpos"][i], atol=1e-5
        )


def test_inputs_go_through_the_run_time_wrist_frame(small):
    tips = fingertips_in_wrist(small["keypoints"].astype(float), "mediapipe21", "right")
    np.testing.assert_allclose(small["fingertips"], tips, atol=1e-6)
    # The keypoints were moved rigidly: the raw wrist points are not at the origin.
    assert np.abs(small["keypoints"][:, 0]).max() > 0.05


def test_mix_covers_every_kind_with_sizes_and_pinches(small):
    kinds = set(small["kind_names"][np.unique(small["kind"])])
    assert kinds == set(ds.KINDS)
    assert ((small["hand_scale"] >= 0.85) & (small["hand_scale"] <= 1.15)).all()
    assert small["bone_lengths"].shape == (80, 5, 3)
    lower, upper = HandOptimizer("right").joint_limits
    assert (small["qpos"] >= lower - 1e-6).all() and (small["qpos"] <= upper + 1e-6).all()
    gaps = np.linalg.norm(small["fingertips"][:, 1:] - small["fingertips"][:, :1], axis=-1)
    assert (gaps < 0.015).any(), "the contacts must include real pinches"


def test_save_load_round_trip_and_bad_files(small, tmp_path):
    path = ds.save(small, tmp_path / "pairs.npz")
    back = ds.load(path)
    np.testing.assert_array_equal(back["qpos"], small["qpos"])
    assert str(back["side"]) == "right"
    with pytest.raises(ParseError, match="not found"):
        ds.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(ParseError, match="readable") as info:
        ds.load(tmp_path / "junk.npz")
    assert "allow_pickle" not in str(info.value)  # never advise unpickling a file
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ParseError, match="not a hand dataset"):
        ds.load(tmp_path / "other.npz")


def test_cli_writes_a_dataset_and_one_json_line(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert (
        main(["hand", "dataset", "--frames", "30", "--side", "left", "--out", str(out), "--quiet"])
        == 0
    )
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["frames"] == 30 and line["side"] == "left"
    assert ds.load(out)["qpos"].shape == (30, 20)
    assert main(["hand", "dataset", "--frames", "0", "--out", str(out)]) == 2


@pytest.mark.parametrize("option", ["--lr", "--tip-weight", "--pinch-weight", "--val-fraction"])
def test_train_refuses_nan_options_in_one_line(small, tmp_path, capsys, option):
    path = ds.save(small, tmp_path / "pairs.npz")
    code = main(
        [
            "hand",
            "train",
            str(path),
            "--out",
            str(tmp_path / "m.safetensors"),
            option,
            "nan",
            "--quiet",
        ]
    )
    assert code == 2 and "finite number" in capsys.readouterr().err  # NaN slipped past < and >
    assert not (tmp_path / "m.safetensors").exists()


def test_output_in_a_missing_folder_is_refused_before_any_work(small, tmp_path, capsys):
    pairs = ds.save(small, tmp_path / "pairs.npz")
    glove = tmp_path / "glove.npy"
    np.save(glove, np.zeros((2, 5, 3)) + [[0.0, 0.0, 0.1]])
    nowhere = str(tmp_path / "no" / "such" / "out")
    for argv in (
        ["hand", "dataset", "--frames", "5", "--out", nowhere + ".npz"],
        ["hand", "train", str(pairs), "--out", nowhere + ".safetensors"],
        [
            "retarget",
            "hand",
            str(glove),
            "--format",
            "fingertips5",
            "--side",
            "right",
            "--out",
            nowhere + ".npz",
        ],
    ):
        assert main([*argv, "--quiet"]) == 2
        assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "no").exists()
