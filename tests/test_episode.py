"""Episode format on disk: HumDex field names, journal + atomic data.json, full-disk behaviour."""

from __future__ import annotations

import errno
import io
import json
import os
import shutil
import subprocess
import uuid

import numpy as np
import pytest
from PIL import Image

from humdex.record import episode as ep
from humdex.record.episode import (
    DiskFullError,
    EpisodeError,
    EpisodeWriter,
    episode_name,
    episode_state,
    load_episode,
    next_episode_index,
)


def jpeg(i: int, size=(64, 48)) -> bytes:
    """A small JPEG whose colour encodes i, so frames are distinguishable after decoding."""
    img = Image.new("RGB", size, ((i * 37) % 256, (i * 11) % 256, 128))
    buf = io.BytesIO()
    img.save(buf, format="JPEG", quality=90)
    return buf.getvalue()


def robot_frame(i: int, t0: int = 1_700_000_000_000) -> dict:
    """A robot-mode frame with HumDex's field names and distinct per-frame values."""
    t = t0 + i * 33
    frame = {
        "t_img": t - 5,
        "t_record_ms": t,
        "state_body": [0.01 * i + k for k in range(34)],
        "t_state": t - 3,
        "action_body": [0.02 * i - k for k in range(35)],
        "t_action": t - 2,
    }
    for side, sign in (("left", 1.0), ("right", -1.0)):
        frame[f"state_wuji_hand_{side}"] = [sign * (0.001 * i + 0.01 * k) for k in range(20)]
        frame[f"t_state_wuji_hand_{side}"] = t - 4
        frame[f"action_wuji_qpos_target_{side}"] = [
            sign * (0.002 * i + 0.01 * k) for k in range(20)
        ]
        frame[f"t_action_wuji_hand_{side}"] = t - 1
        frame[f"hand_tracking_{side}"] = {"is_active": True, "timestamp": t - 6}
    return frame


def make_recording(root, episodes=2, frames=10, task="pick the bread", size=(64, 48), human=False):
    """Write `episodes` complete episodes with the episode writer; returns their folders."""
    paths = []
    for e in range(episodes):
        info = {
            "version": ep.FORMAT_VERSION,
            "fps": 30,
            "task": task,
            "image": {"width": size[0], "height": size[1], "fps": 30},
            "mode": "human" if human else "robot",
        }
        writer = EpisodeWriter(root / episode_name(e), info)
        for i in range(frames):
            frame = robot_frame(i + 100 * e)
            if human:
                frame = {k: v for k, v in frame.items() if "state" not in k}
            writer.add_frame(frame, jpeg(i + 100 * e, size))
        writer.close()
        paths.append(root / episode_name(e))
    return paths


def test_written_episode_has_humdex_layout_and_loads(tmp_path):
    (path,) = make_recording(tmp_path, episodes=1, frames=5)
    assert episode_state(path) == "complete"
    assert not (path / ep.JOURNAL_FILE).exists()
    doc = json.loads((path / "data.json").read_text())
    assert doc["info"]["fps"] == 30 and doc["info"]["task"] == "pick the bread"
    first = doc["data"][0]
    for key in (
        "idx",
        "rgb",
        "t_img",
        "t_record_ms",
        "state_body",
        "t_state",
        "action_body",
        "t_action",
        "action_wuji_qpos_target_left",
        "state_wuji_hand_right",
        "hand_tracking_left",
    ):
        assert key in first, key
    assert [f["idx"] for f in doc["data"]] == list(range(5))
    assert (path / "rgb" / "000004.jpg").read_bytes() == jpeg(4)  # stored as given, no re-encode
    loaded = load_episode(path)
    np.testing.assert_allclose(loaded.vector("state_body")[3], robot_frame(3)["state_body"])
    assert loaded.vector("action_wuji_qpos_target_right").shape == (5, 20)
    assert next_episode_index(tmp_path) == 1


def test_journal_is_readable_while_recording_and_interrupted_is_not_loadable(tmp_path):
    writer = EpisodeWriter(tmp_path / episode_name(0), {"fps": 30})
    for i in range(3):
        writer.add_frame(robot_frame(i), jpeg(i))
    content = ep.read_journal(writer.path)  # on disk already, not held in memory
    assert [f["idx"] for f in content.frames] == [0, 1, 2]
    assert episode_state(writer.path) == "interrupted"
    with pytest.raises(EpisodeError, match="repair"):
        load_episode(writer.path)
    writer.close()
    assert len(load_episode(writer.path)) == 3


def test_legacy_episode_missing_field_is_a_clear_error(tmp_path):
    path = tmp_path / "episode_0007"
    path.mkdir()
    frames = [{"idx": 0, "rgb": "rgb/000000.jpg", "t_img": 1, "action_body": [0.0] * 35}]
    (path / "data.json").write_text(
        json.dumps({"info": {"version": "1.0.0"}, "text": {"goal": "wave"}, "data": frames})
    )
    loaded = load_episode(path)
    assert loaded.task == "wave" and loaded.fps == 30.0
    with pytest.raises(EpisodeError, match=r"episode_0007: frame 0 has no field 'state_body'"):
        loaded.vector("state_body")


def test_discard_removes_the_episode(tmp_path):
    writer = EpisodeWriter(tmp_path / episode_name(0), {"fps": 30})
    writer.add_frame(robot_frame(0), jpeg(0))
    writer.discard()
    assert not (tmp_path / episode_name(0)).exists()


def test_simulated_enospc_keeps_written_frames(tmp_path, monkeypatch):
    writer = EpisodeWriter(tmp_path / episode_name(0), {"fps": 30})
    for i in range(4):
        writer.add_frame(robot_frame(i), jpeg(i))
    real_write = ep._os_write

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ep, "_os_write", full)
    with pytest.raises(DiskFullError, match=r"disk full .*episode_0000 \(4 frames kept\)"):
        writer.add_frame(robot_frame(4), jpeg(4))
    assert not (writer.path / "rgb" / "000004.jpg").exists()
    with pytest.raises(DiskFullError):
        writer.close()  # data.json cannot be written either: no half file is left
    assert not (writer.path / "data.json").exists()
    assert not (writer.path / "data.json.tmp").exists()
    monkeypatch.setattr(ep, "_os_write", real_write)
    from humdex.record.repair import repair_episode

    assert repair_episode(writer.path).frames == 4
    assert len(load_episode(writer.path)) == 4


def _mount_tmpfs(path, size="256k") -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    )
    return res.returncode == 0


def test_real_full_filesystem_stops_with_clear_error(tmp_path):
    mnt = tmp_path / f"small_{uuid.uuid4().hex[:6]}"
    mnt.mkdir()
    if not _mount_tmpfs(mnt):
        pytest.skip("cannot mount a small tmpfs here (needs root and mount permission)")
    try:
        writer = EpisodeWriter(mnt / episode_name(0), {"fps": 30})
        noisy = np.random.default_rng(0).integers(0, 255, (240, 320, 3), dtype=np.uint8)
        buf = io.BytesIO()
        Image.fromarray(noisy).save(buf, format="JPEG", quality=95)
        big = buf.getvalue()
        written = 0
        with pytest.raises(DiskFullError, match="disk full"):
            for i in range(1000):
                writer.add_frame(robot_frame(i), big)
                written += 1
        assert 0 < written < 1000
        content = ep.read_journal(writer.path)
        assert len(content.frames) == written  # every acknowledged frame is on disk
        writer.abandon()
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)
