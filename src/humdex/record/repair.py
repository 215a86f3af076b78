"""Recover episodes a killed recorder (or a full disk) left without their data.json.

An interrupted episode's journal holds every frame flushed before the crash; `repair_episode`
rebuilds data.json from it (dropping a torn last line and frames whose JPEG is not whole) and
records what it did in `info.repaired`. When nothing is usable, the folder gets an
`INCOMPLETE` marker with the reason, so loaders and the exporter skip it knowingly.
Complete episodes are never rewritten; only a stale journal or `.tmp` left beside them goes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from humdex.record.episode import (
    DATA_FILE,
    INCOMPLETE_MARKER,
    JOURNAL_FILE,
    EpisodeError,
    episode_state,
    finalize_from_journal,
    list_episode_dirs,
)


@dataclass
class RepairResult:
    episode: str
    before: str  # complete | interrupted | incomplete
    after: str
    frames: int
    message: str


def repair_episode(path: Path) -> RepairResult:
    """Bring one episode folder to a loadable state (complete) or mark it incomplete."""
    path = Path(path)
    before = episode_state(path)
    (path / (DATA_FILE + ".tmp")).unlink(missing_ok=True)
    if before == "complete":
        (path / JOURNAL_FILE).unlink(missing_ok=True)  # closed, only the cleanup was cut short
        return RepairResult(path.name, before, before, -1, "complete, left as is")
    if before == "incomplete":
        return RepairResult(path.name, before, before, 0, "already marked incomplete")
    if not (path / JOURNAL_FILE).is_file():
        return _mark(path, before, "no journal and no data.json")
    try:
        frames = finalize_from_journal(path, repaired=True)
    except EpisodeError as exc:
        return _mark(path, before, str(exc))
    if frames == 0:
        (path / DATA_FILE).unlink(missing_ok=True)
        return _mark(path, before, "journal holds no frame")
    return RepairResult(path.name, before, "complete", frames, f"rebuilt from journal, {frames} frames")


def _mark(path: Path, before: str, reason: str) -> RepairResult:
    (path / INCOMPLETE_MARKER).write_text(reason + "\n")
    return RepairResult(path.name, before, "incomplete", 0, f"marked incomplete: {reason}")


def repair_recording(root: Path) -> list[RepairResult]:
    """Repair every episode folder under a recording folder."""
    return [repair_episode(p) for p in list_episode_dirs(Path(root))]
