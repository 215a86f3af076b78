"""`humdex dataset repair`: interrupted episodes rebuilt from their journal or marked incomplete."""

from __future__ import annotations

import json

from test_episode import jpeg, make_recording, robot_frame

from humdex.cli import main
from humdex.record import episode as ep
from humdex.record.episode import EpisodeWriter, episode_name, episode_state, load_episode
from humdex.record.repair import repair_recording


def _interrupted(root, index, frames, torn_tail=True, torn_image=False):
    writer = EpisodeWriter(root / episode_name(index), {"fps": 30, "task": "t"})
    for i in range(frames):
        writer.add_frame(robot_frame(i), jpeg(i))
    writer.abandon()  # as if SIGKILLed: no close
    if torn_tail:
        with open(writer.path / ep.JOURNAL_FILE, "ab") as f:
            f.write(b'{"idx": 99, "state_bo')
    if torn_image:
        img = writer.path / "rgb" / f"{frames - 1:06d}.jpg"
        img.write_bytes(img.read_bytes()[:50])
    return writer.path


def test_repair_rebuilds_interrupted_and_leaves_complete_untouched(tmp_path):
    (done,) = make_recording(tmp_path, episodes=1, frames=4)
    before = (done / "data.json").read_bytes()
    cut = _interrupted(tmp_path, 1, frames=6, torn_image=True)
    empty = tmp_path / episode_name(2)
    empty.mkdir()
    results = {r.episode: r for r in repair_recording(tmp_path)}
    assert (done / "data.json").read_bytes() == before
    assert results["episode_0001"].after == "complete" and results["episode_0001"].frames == 5
    repaired = load_episode(cut)
    assert [f["idx"] for f in repaired.frames] == [0, 1, 2, 3, 4]
    assert repaired.info["repaired"]["frames_dropped"] == 2  # torn line + torn image
    assert episode_state(empty) == "incomplete"
    assert "no journal" in (empty / ep.INCOMPLETE_MARKER).read_text()


def test_repair_command(tmp_path, capsys):
    _interrupted(tmp_path, 0, frames=3)
    assert main(["dataset", "repair", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "episode_0000" in out and "3 frames" in out
    assert json.loads((tmp_path / "episode_0000" / "data.json").read_text())["info"]["frames"] == 3
    assert main(["dataset", "repair", str(tmp_path / "nope")]) == 2
