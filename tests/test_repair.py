"""`humdex dataset repair`: interrupted episodes rebuilt from their journal or marked incomplete."""

from __future__ import annotations

import json

from humdex.cli import main
from humdex.record import episode as ep
from humdex.record.episode import EpisodeWriter, episode_name, episode_state, load_episode
from humdex.record.repair import repair_recording
from test_episode import jpeg, make_recording, robot_frame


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


def test_repair_rebuilds_a_torn_data_json_from_the_journal_and_keeps_it(tmp_path, capsys):
    cut = _interrupted(tmp_path, 0, frames=5)
    (cut / "data.json").write_text('{"in')
    assert main(["dataset", "repair", str(tmp_path)]) == 0
    assert "rebuilt from journal, 5 frames" in capsys.readouterr().out
    assert len(load_episode(cut)) == 5
    assert (cut / "data.json.broken").read_text() == '{"in'
    assert not (cut / ep.JOURNAL_FILE).exists()  # gone only after the rebuilt episode loaded


def test_repair_keeps_everything_when_it_cannot_rebuild(tmp_path, capsys, monkeypatch):
    cut = _interrupted(tmp_path, 0, frames=3)
    (cut / "data.json").write_text('{"in')
    (lonely := tmp_path / episode_name(1)).mkdir()
    (lonely / "data.json").write_text("[1, 2")
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}

    def failing_validation(path, expect_frames=None):
        raise ep.EpisodeError(f"{path.name}: frame 0: image rgb/000000.jpg is missing or torn")

    monkeypatch.setattr(ep, "validate_episode", failing_validation)
    monkeypatch.setattr("humdex.record.repair.validate_episode", failing_validation)
    assert main(["dataset", "repair", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert "no journal to rebuild it from; left as is" in captured.out
    assert captured.err.strip().splitlines() == [
        "humdex: error: cannot repair episode_0001 (see above); nothing was deleted"
    ]
    # the journal survives a rebuild that does not validate; the torn data.json is only moved
    assert (cut / ep.JOURNAL_FILE).read_bytes() == before[cut / ep.JOURNAL_FILE]
    assert (cut / "data.json.broken").read_bytes() == b'{"in'
    assert (lonely / "data.json").read_bytes() == b"[1, 2"
