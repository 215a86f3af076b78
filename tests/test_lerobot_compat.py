"""An exported dataset loaded by LeRobot itself, compared with the project's reader.

`lerobot` needs Python >= 3.12 and its own torch, so it cannot live in the project's
environment: point HUMDEX_LEROBOT_PYTHON at the interpreter of a separate environment that has
`lerobot[dataset]` installed; without it this test is skipped (the layout itself is checked
field by field in test_lerobot_export.py)."""

from __future__ import annotations

import json
import os
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest
from test_episode import make_recording

from humdex.record.lerobot import ExportOptions, LeRobotDataset, export_lerobot

LEROBOT_PYTHON = os.environ.get("HUMDEX_LEROBOT_PYTHON")

_LOAD = textwrap.dedent('''
    import os, sys
    os.environ["HF_HUB_OFFLINE"] = "1"
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    root, out, backend = sys.argv[1:4]
    ds = LeRobotDataset("local/humdex", root=root, video_backend=backend)
    idx = list(range(ds.num_frames))
    items = [ds[i] for i in idx]
    np.savez(out, episodes=ds.num_episodes,
             state=np.stack([it["observation.state"].numpy() for it in items]),
             action=np.stack([it["action"].numpy() for it in items]),
             episode=np.array([int(it["episode_index"]) for it in items]),
             frame=np.array([int(it["frame_index"]) for it in items]),
             image=np.stack([(it["observation.images.ego"].numpy().transpose(1, 2, 0) * 255)
                             .round().astype(np.uint8) for it in items]))
''')


@pytest.mark.skipif(not LEROBOT_PYTHON, reason="HUMDEX_LEROBOT_PYTHON (a Python with lerobot) not set")
@pytest.mark.parametrize("rolled", [False, True], ids=["one_file", "a_file_per_episode"])
def test_lerobot_loads_the_export_to_the_same_numbers_and_pixels(tmp_path, rolled):
    make_recording(tmp_path / "rec", episodes=3, frames=8, size=(64, 48))
    options = ExportOptions(chunks_size=2) if rolled else ExportOptions()
    if rolled:  # past validation: 0 MB starts a new file per episode, 2 files to a chunk
        options.data_files_size_in_mb = options.video_files_size_in_mb = 0
    ds_dir = tmp_path / "ds"
    export_lerobot(tmp_path / "rec", ds_dir, options=options, progress=False, log=lambda m: None)
    if rolled:  # what info.json declares for later writers; LeRobot wants it positive
        info_path = ds_dir / "meta/info.json"
        info = json.loads(info_path.read_text())
        info["data_files_size_in_mb"] = info["video_files_size_in_mb"] = 1
        info_path.write_text(json.dumps(info))
    script = tmp_path / "load.py"
    script.write_text(_LOAD)
    out = tmp_path / "lerobot.npz"
    res = subprocess.run([LEROBOT_PYTHON, str(script), str(ds_dir), str(out), "pyav"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "Unknown fields in DatasetInfo" not in res.stderr
    got = np.load(out)
    ours = LeRobotDataset(ds_dir)
    assert int(got["episodes"]) == ours.num_episodes == 3
    for i in range(len(ours)):
        item = ours[i]
        np.testing.assert_array_equal(got["state"][i], item["observation.state"])
        np.testing.assert_array_equal(got["action"][i], item["action"])
        assert (got["episode"][i], got["frame"][i]) == (item["episode_index"], item["frame_index"])
        np.testing.assert_array_equal(got["image"][i], item["observation.images.ego"])
    if rolled:
        # the video rolls over by its size on disk, which the muxer's buffering may leave at 0
        # after a tiny first episode: at least one rollover, episodes in several files
        assert len(list((ds_dir / "videos").rglob("*.mp4"))) >= 2
        assert (ds_dir / "data/chunk-001/file-000.parquet").is_file()


def test_lerobot_python_setting_points_at_an_interpreter():
    if LEROBOT_PYTHON and not Path(LEROBOT_PYTHON).is_file():
        pytest.fail(f"HUMDEX_LEROBOT_PYTHON={LEROBOT_PYTHON} is not a file")
