"""LeRobot v3 export: the layout read back with pyarrow and PyAV alone, the project's reader,
human-data conversion and clear errors on legacy episodes missing fields."""

from __future__ import annotations

import json

import av
import numpy as np
import pyarrow.parquet as pq
import pytest

from humdex.cli import main
from humdex.record.episode import EpisodeWriter, episode_name
from humdex.record.human import state_from_action
from humdex.record.lerobot import DatasetError, LeRobotDataset, export_lerobot
from test_episode import make_recording, robot_frame

SIZE = (64, 48)


def expected_state(i):
    f = robot_frame(i)
    return np.array(
        f["state_body"][3:5]
        + f["state_body"][5:34]
        + f["state_wuji_hand_left"]
        + f["state_wuji_hand_right"],
        dtype=np.float32,
    )


def expected_action(i):
    f = robot_frame(i)
    return np.array(
        f["action_body"] + f["action_wuji_qpos_target_left"] + f["action_wuji_qpos_target_right"],
        dtype=np.float32,
    )


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    make_recording(root, episodes=3, frames=12, size=SIZE)
    out = tmp_path_factory.mktemp("ds") / "pick"
    summary = export_lerobot(root, out, progress=False, log=lambda m: None)
    assert (summary.episodes, summary.frames) == (3, 36)
    return out


def test_v3_layout_read_with_pyarrow_and_pyav(exported):
    info = json.loads((exported / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 30
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (3, 36, 1)
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert (
        info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    )
    feats = info["features"]
    assert feats["observation.state"]["shape"] == [71]
    assert len(set(feats["observation.state"]["names"])) == 71
    assert feats["action"]["shape"] == [75] and len(set(feats["action"]["names"])) == 75
    assert feats["observation.images.ego"]["shape"] == [SIZE[1], SIZE[0], 3]
    assert feats["observation.images.ego"]["info"]["video.codec"] == "h264"
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert feats[key]["shape"] == [1]

    data = pq.read_table(exported / "data/chunk-000/file-000.parquet").to_pydict()
    assert data["index"] == list(range(36))
    assert data["episode_index"] == [e for e in range(3) for _ in range(12)]
    assert data["frame_index"][12:15] == [0, 1, 2]
    np.testing.assert_allclose(data["timestamp"][13], 1 / 30, rtol=1e-6)
    np.testing.assert_allclose(data["observation.state"][12 + 5], expected_state(105), rtol=1e-6)
    np.testing.assert_allclose(data["action"][7], expected_action(7), rtol=1e-6)

    eps = pq.read_table(exported / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
    assert eps["episode_index"] == [0, 1, 2] and eps["length"] == [12, 12, 12]
    assert eps["dataset_from_index"] == [0, 12, 24] and eps["dataset_to_index"] == [12, 24, 36]
    assert eps["tasks"][0] == ["pick the bread"]
    assert eps["videos/observation.images.ego/from_timestamp"][1] == pytest.approx(12 / 30)
    assert eps["videos/observation.images.ego/to_timestamp"][2] == pytest.approx(36 / 30)
    assert len(eps["stats/observation.state/mean"][0]) == 71
    tasks = pq.read_table(exported / "meta/tasks.parquet")
    assert tasks.to_pydict() == {"task_index": [0], "task": ["pick the bread"]}
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    stats = json.loads((exported / "meta/stats.json").read_text())
    assert np.array(stats["observation.images.ego"]["mean"]).shape == (3, 1, 1)
    for k in ("min", "max", "mean", "std", "count", "q01", "q50", "q99"):
        assert k in stats["action"]
    assert stats["action"]["count"] == [36]

    with av.open(str(exported / "videos/observation.images.ego/chunk-000/file-000.mp4")) as c:
        stream = c.streams.video[0]
        assert stream.codec_context.name == "h264" and stream.pix_fmt == "yuv420p"
        frames = list(c.decode(stream))
    assert len(frames) == 36
    assert [round(float(f.pts * f.time_base) * 30) for f in frames] == list(range(36))
    # frame colour encodes the source index (episode 1, frame 4 -> i = 104)
    rgb = frames[16].to_ndarray(format="rgb24").reshape(-1, 3).mean(0)
    np.testing.assert_allclose(rgb[:2], [(104 * 37) % 256, (104 * 11) % 256], atol=6)


def test_project_reader_reads_the_same_numbers_and_frames(exported):
    ds = LeRobotDataset(exported)
    assert (ds.num_episodes, len(ds), ds.embodiment) == (3, 36, "robot")
    ep = ds.episode(2)
    assert ep.length == 12 and ep.task == "pick the bread"
    np.testing.assert_allclose(ep.state[3], expected_state(203), rtol=1e-6)
    np.testing.assert_allclose(ep.action[11], expected_action(211), rtol=1e-6)
    clip = ep.frames(4, 9)
    assert clip.shape == (5, SIZE[1], SIZE[0], 3) and clip.dtype == np.uint8
    for k, img in enumerate(clip):
        i = 204 + k
        np.testing.assert_allclose(
            img.reshape(-1, 3).mean(0)[:2], [(i * 37) % 256, (i * 11) % 256], atol=6
        )
    item = ds[13]
    assert item["episode_index"] == 1 and item["frame_index"] == 1
    np.testing.assert_allclose(item["observation.state"], expected_state(101), rtol=1e-6)
    np.testing.assert_array_equal(item["observation.images.ego"], ds.episode(1).frames(1, 2)[0])


def test_human_export_shifts_action_into_state(tmp_path):
    make_recording(tmp_path / "rec", episodes=1, frames=6, size=SIZE, human=True)
    with pytest.raises(
        DatasetError, match=r"episode_0000: frame 0 has no field 'state_body'.*--human"
    ):
        export_lerobot(tmp_path / "rec", tmp_path / "bad", progress=False, log=lambda m: None)
    export_lerobot(
        tmp_path / "rec", tmp_path / "ds", human=True, progress=False, log=lambda m: None
    )
    ds = LeRobotDataset(tmp_path / "ds")
    assert ds.embodiment == "human" and len(ds) == 5
    ep = ds.episode(0)
    assert ep.embodiment == "human"
    for t in range(5):  # exported frame t is source frame t+1; its state is action of frame t
        np.testing.assert_allclose(ep.state[t], state_from_action(expected_action(t)), rtol=1e-6)
        np.testing.assert_allclose(ep.action[t], expected_action(t + 1), rtol=1e-6)
    np.testing.assert_allclose(ep.state[0][:2], robot_frame(0)["action_body"][3:5], rtol=1e-6)


def test_export_command_skips_interrupted_and_reports_missing_field(tmp_path, capsys):
    make_recording(tmp_path / "rec", episodes=1, frames=4, size=SIZE)
    writer = EpisodeWriter(tmp_path / "rec" / episode_name(1), {"fps": 30})
    writer.add_frame(robot_frame(0))
    writer.abandon()
    assert (
        main(
            [
                "dataset",
                "export",
                str(tmp_path / "rec"),
                "--to",
                "lerobot",
                "--out",
                str(tmp_path / "ds"),
                "--no-progress",
            ]
        )
        == 0
    )
    out = capsys.readouterr()
    assert "skipping episode_0001: interrupted" in out.out and "1 episodes, 4 frames" in out.out
    legacy = tmp_path / "legacy" / "episode_0000"
    legacy.mkdir(parents=True)
    frame = {k: v for k, v in robot_frame(0).items() if k != "state_wuji_hand_left"}
    (legacy / "data.json").write_text(json.dumps({"info": {}, "data": [frame]}))
    assert (
        main(
            [
                "dataset",
                "export",
                str(tmp_path / "legacy"),
                "--out",
                str(tmp_path / "ds2"),
                "--no-progress",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "episode_0000" in err and "state_wuji_hand_left" in err and "Traceback" not in err


def test_missing_image_fails_before_writing_anything(tmp_path):
    (path,) = make_recording(tmp_path / "rec", episodes=1, frames=4, size=SIZE)
    (path / "rgb" / "000002.jpg").unlink()
    with pytest.raises(
        DatasetError, match=r"episode_0000: frame 2: image rgb/000002.jpg is missing"
    ):
        export_lerobot(tmp_path / "rec", tmp_path / "ds", progress=False, log=lambda m: None)
    assert not (tmp_path / "ds").exists() and not list(tmp_path.glob("*partial*"))


def test_corrupt_image_is_one_error_naming_the_file_and_leaves_no_dataset(tmp_path, capsys):
    (path,) = make_recording(tmp_path / "rec", episodes=1, frames=4, size=SIZE)
    (path / "rgb" / "000003.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    code = main(
        [
            "dataset",
            "export",
            str(tmp_path / "rec"),
            "--to",
            "lerobot",
            "--out",
            str(tmp_path / "ds"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and "Traceback" not in "\n".join(err)
    assert "rgb/000003.jpg" in err[-1] and "not a valid JPEG" in err[-1]
    assert not (tmp_path / "ds").exists() and not list(tmp_path.glob("*partial*"))


def test_reader_pickles_for_dataloader_workers(exported):
    import pickle

    ds = LeRobotDataset(exported)
    first = ds[3]["observation.images.ego"]
    clone = pickle.loads(pickle.dumps(ds))  # as a spawned DataLoader worker receives it
    np.testing.assert_array_equal(clone[3]["observation.images.ego"], first)


# the fields of LeRobot 0.6's DatasetInfo (lerobot/datasets/utils.py); any other key of
# info.json is dropped with a warning on each LeRobot load and lost when LeRobot rewrites it
LEROBOT_INFO_FIELDS = {
    "codebase_version",
    "fps",
    "features",
    "total_episodes",
    "total_frames",
    "total_tasks",
    "chunks_size",
    "data_files_size_in_mb",
    "video_files_size_in_mb",
    "data_path",
    "video_path",
    "robot_type",
    "splits",
    "tools",
}


def test_info_json_has_only_lerobot_fields_and_embodiment_is_per_episode(exported, tmp_path):
    info = json.loads((exported / "meta/info.json").read_text())
    assert set(info) <= LEROBOT_INFO_FIELDS, set(info) - LEROBOT_INFO_FIELDS
    eps = pq.read_table(exported / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
    assert eps["embodiment"] == ["robot"] * 3
    assert LeRobotDataset(exported).info["embodiment"] == "robot"
    # an earlier export that declared it in info.json still reads as declared
    old = tmp_path / "old"
    import shutil

    shutil.copytree(exported, old)
    (old / "meta/info.json").write_text(json.dumps({**info, "embodiment": "human"}))
    assert LeRobotDataset(old).embodiment == "human"


def test_export_options_lerobot_would_refuse_are_one_line_errors():
    from humdex.record.lerobot import ExportOptions

    for bad in (
        {"video_files_size_in_mb": 0},
        {"data_files_size_in_mb": -1},
        {"chunks_size": 0},
        {"gop": 2.5},
    ):
        with pytest.raises(DatasetError, match="must be a positive integer"):
            ExportOptions(**bad)


def _tree(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("where", ["same", "parent", "inside"])
def test_export_never_writes_over_its_input(tmp_path, capsys, where):
    rec = tmp_path / "rec"
    make_recording(rec, episodes=1, frames=3, size=SIZE)
    (tmp_path / "notes.txt").write_text("unrelated")
    out = {"same": rec, "parent": tmp_path, "inside": rec / "ds"}[where]
    before = _tree(tmp_path)
    assert (
        main(["dataset", "export", str(rec), "--out", str(out), "--overwrite", "--no-progress"])
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("humdex: error: --out") and "overlaps" in err[0]
    assert _tree(tmp_path) == before


def test_overwrite_replaces_only_a_previous_export(tmp_path, capsys):
    rec = tmp_path / "rec"
    make_recording(rec, episodes=1, frames=3, size=SIZE)
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("keep me")
    assert (
        main(["dataset", "export", str(rec), "--out", str(other), "--overwrite", "--no-progress"])
        == 2
    )
    assert "not a previous humdex export" in capsys.readouterr().err
    assert (other / "thesis.tex").read_text() == "keep me"
    ds = tmp_path / "ds"
    assert main(["dataset", "export", str(rec), "--out", str(ds), "--no-progress"]) == 0
    assert main(["dataset", "export", str(rec), "--out", str(ds), "--no-progress"]) == 2
    assert (
        main(["dataset", "export", str(rec), "--out", str(ds), "--overwrite", "--no-progress"]) == 0
    )
    assert LeRobotDataset(ds).num_episodes == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "mine", "rec"]
