"""`humdex dataset view`: PNG contact sheet + curves and MP4, from a dataset and a recording."""

from __future__ import annotations

import av
import numpy as np
from PIL import Image

from humdex.cli import main
from humdex.record.lerobot import export_lerobot
from test_episode import make_recording


def test_png_and_video_of_an_exported_episode(tmp_path, capsys):
    make_recording(tmp_path / "rec", episodes=2, frames=20, size=(64, 48))
    export_lerobot(tmp_path / "rec", tmp_path / "ds", progress=False, log=lambda m: None)
    png = tmp_path / "sheet.png"
    assert main(["dataset", "view", str(tmp_path / "ds"), "--episode", "1", "--out", str(png)]) == 0
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape[0] > 300 and image.shape[1] > 600
    assert image.reshape(-1, 3).std(0).min() > 10  # not a blank canvas
    mp4 = tmp_path / "clip.mp4"
    assert main(["dataset", "view", str(tmp_path / "ds"), "--episode", "0", "--out", str(mp4)]) == 0
    with av.open(str(mp4)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == 20
    assert not np.array_equal(frames[0], frames[-1])  # the image and the cursor move


def test_view_of_a_raw_human_recording_and_bad_requests(tmp_path, capsys):
    make_recording(tmp_path / "rec", episodes=1, frames=8, size=(64, 48), human=True)
    png = tmp_path / "human.png"
    assert main(["dataset", "view", str(tmp_path / "rec"), "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert main(["dataset", "view", str(tmp_path / "rec"), "--episode", "5"]) == 2
    assert main(["dataset", "view", str(tmp_path / "rec"), "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err
    assert "episode_0005" in err and "png or .mp4" in err
