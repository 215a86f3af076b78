"""`humdex retarget body` end to end on shared BVH files (short frame ranges for speed)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import shared_path
from humdex.assets import G1_JOINT_NAMES
from humdex.cli import main


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["retarget", "body", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_cmu_clip_to_npz_with_render(tmp_path, capsys):
    bvh = shared_path("data", "mocap", "cmu_01_01.bvh")
    out, png = tmp_path / "walk.npz", tmp_path / "walk.png"
    code, stdout, _ = run_cli(
        capsys, str(bvh), "--out", str(out), "--frames", "100:220", "--render", str(png)
    )
    assert code == 0
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["frames"] == 120 and summary["frames_per_second"] > 0
    assert summary["joint_limit_violations"] == 0 and summary["nan_values"] == 0
    assert 0 <= summary["mean_limb_direction_error_deg"] < 10
    assert summary["p95_limb_direction_error_deg"] >= summary["mean_limb_direction_error_deg"]
    data = np.load(out)
    assert data["qpos"].shape == (120, 36) and data["command"].shape == (120, 35)
    assert data["timestamps"][0] == 0.0 and np.allclose(
        np.diff(data["timestamps"]), 1 / 120, atol=1e-6
    )
    assert list(data["joint_names"]) == list(G1_JOINT_NAMES)
    assert np.allclose(data["command"][:, 6:], data["qpos"][:, 7:])
    assert data["qpos"][:, 2].min() > 0.4
    from PIL import Image

    with Image.open(png) as image:
        assert image.size[0] == 4 * image.size[1]
        pixels = np.asarray(image.convert("RGB"))
    # each panel is labelled: a white box with dark text in its top-left corner
    side = pixels.shape[0]
    for k in range(4):
        corner = pixels[4:22, k * side + 4 : k * side + 90]
        assert (corner == 255).all(axis=-1).mean() > 0.3 and (corner < 80).all(axis=-1).any()
        pixels = np.asarray(image.convert("RGB"), dtype=float)
    assert pixels.std() > 5  # something was drawn


@pytest.mark.parametrize("name", ["bandai1_bow_active_001", "freebvh_mixamo", "mocapbank"])
def test_other_skeletons_need_no_profile(tmp_path, capsys, name):
    bvh = shared_path("data", "mocap", f"{name}.bvh")
    code, stdout, _ = run_cli(capsys, str(bvh), "--out", str(tmp_path / "o.npz"), "--frames", ":40")
    assert code == 0
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["frames"] == 40 and summary["joint_limit_violations"] == 0
    assert summary["mean_limb_direction_error_deg"] < 10


def test_synthetic_skeleton_fails_with_the_unknown_skeleton_message(tmp_path, capsys):
    bvh = shared_path("data", "mocap", "sinusoidal.bvh")
    code, stdout, stderr = run_cli(capsys, str(bvh), "--out", str(tmp_path / "o.npz"))
    assert code == 2 and stdout == ""
    assert "unknown skeleton" in stderr and len(stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.npz").exists()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--frames", "5:5"], "selects no frame"),
        (["--frames", "x"], "expected A:B"),
        (["--render", "o.gif"], ".png or .mp4"),
        (["--render", "no/such/folder/o.png"], "does not exist"),
        (["--calibration-frame", "99999"], "calibration-frame"),
        (["--command-rate", "0"], "command-rate"),
        (["--height", "nan"], "height: expected a finite number"),  # not "less than 2.6"
        (["--height", "175"], "in metres: 1.75?"),
    ],
)
def test_bad_options_give_one_line(tmp_path, capsys, extra, message):
    bvh = shared_path("data", "mocap", "freebvh_mixamo.bvh")
    code, _, stderr = run_cli(capsys, str(bvh), "--out", str(tmp_path / "o.npz"), *extra)
    assert code == 2 and message in stderr and len(stderr.strip().splitlines()) == 1


def test_missing_input_and_bad_config(tmp_path, capsys):
    code, _, stderr = run_cli(capsys, str(tmp_path / "none.bvh"), "--out", str(tmp_path / "o.npz"))
    assert code == 2 and "not found" in stderr
    bvh = shared_path("data", "mocap", "freebvh_mixamo.bvh")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("segment_wieght: 3\n")
    code, _, stderr = run_cli(
        capsys, str(bvh), "--out", str(tmp_path / "o.npz"), "--config", str(cfg)
    )
    assert code == 2 and "segment_wieght" in stderr


def test_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["retarget", "body", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for option in ("--out", "--profile", "--height", "--config", "--render", "--frames"):
        assert option in text


def test_render_mp4(tmp_path, capsys):
    import av

    bvh = shared_path("data", "mocap", "bandai1_bow_active_001.bvh")
    mp4 = tmp_path / "bow.mp4"
    code, stdout, _ = run_cli(
        capsys, str(bvh), "--out", str(tmp_path / "o.npz"), "--frames", "0:6", "--render", str(mp4)
    )
    assert code == 0 and json.loads(stdout.strip().splitlines()[-1])["render"] == str(mp4)
    with av.open(str(mp4)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) >= 5 and frames[0].std() > 5


def test_render_mp4_covers_the_whole_motion_or_the_seconds_asked(tmp_path, capsys):
    import av

    bvh = shared_path("data", "mocap", "bandai1_bow_active_001.bvh")
    counts = {}
    for extra in ([], ["--render-seconds", "0.5"]):
        mp4 = tmp_path / f"bow{len(extra)}.mp4"
        code, _, err = run_cli(
            capsys,
            str(bvh),
            "--out",
            str(tmp_path / "o.npz"),
            "--frames",
            "0:80",
            "--render",
            str(mp4),
            *extra,
        )
        assert code == 0
        with av.open(str(mp4)) as container:
            counts[len(extra)] = sum(1 for _ in container.decode(video=0))
        assert "rendering" in err
    data = np.load(tmp_path / "o.npz")
    assert counts[0] == int(np.floor(data["timestamps"][-1] * 30 + 1e-6)) + 1  # all of it
    assert counts[2] == 16  # 0.5 s at 30 fps
    code, _, err = run_cli(
        capsys,
        str(bvh),
        "--out",
        str(tmp_path / "o.npz"),
        "--render",
        str(tmp_path / "x.mp4"),
        "--render-seconds",
        "-1",
    )
    assert code == 2 and "--render-seconds" in err


def test_commands_resampled_on_request(tmp_path, capsys):
    bvh = shared_path("data", "mocap", "cmu_01_01.bvh")
    out = tmp_path / "o.npz"
    code, _, _ = run_cli(
        capsys, str(bvh), "--out", str(out), "--frames", "0:121", "--command-rate", "50"
    )
    assert code == 0
    data = np.load(out)
    assert data["command"].shape == (121, 35)
    duration = data["timestamps"][-1]
    assert data["command_resampled"].shape == (int(np.floor(duration * 50 + 1e-9)) + 1, 35)
    assert np.allclose(np.diff(data["command_timestamps"]), 0.02)
