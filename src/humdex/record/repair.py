"""Recover episodes a killed recorder (or a full disk) left without their data.json.

An interrupted episode's journal holds every frame flushed before the crash; `repair_episode`
rebuilds data.json from it (dropping a torn last line and frames whose JPEG is not whole) and
records what it did in `info.repaired`. When nothing is usable, the folder gets an
`INCOMPLETE` marker with the reason, so loaders and the exporter skip it knowingly.
Complete episodes are never rewritten; only a stale journal or `.tmp` left beside them goes,
and only once the episode validates. A data.json that does not load is rebuilt from the journal
when there is one (the bad file kept beside it); without a journal everything is left as is.
"""

from __future__ import annotations

import os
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
    validate_episode,
)

#: Where repair keeps a data.json that does not load (moved aside, never deleted).
BROKEN_FILE = DATA_FILE + ".broken"


@dataclass
class RepairResult:
    episode: str
    before: str  # complete | interrupted | incomplete | broken (data.json does not load)
    after: str
    frames: int
    message: str


def repair_episode(path: Path) -> RepairResult:
    """Bring one episode folder to a loadable state (complete) or mark it incomplete.

    Nothing is deleted before the episode validates: a data.json that does not load is moved
    aside to data.json.broken (kept, never overwritten), and the journal stays until the
    data.json rebuilt from it reads back whole."""
    path = Path(path)
    before = episode_state(path)
    (path / (DATA_FILE + ".tmp")).unlink(missing_ok=True)
    has_journal = (path / JOURNAL_FILE).is_file()
    if before == "complete":
        try:
            validate_episode(path)
        except EpisodeError as exc:
            if not has_journal:
                return RepairResult(
                    path.name,
                    before,
                    "broken",
                    0,
                    f"data.json does not load ({exc}) and there is no journal "
                    "to rebuild it from; left as is",
                )
            broken = _free_name(path / BROKEN_FILE)
            os.replace(path / DATA_FILE, broken)
            before = "broken"
        else:
            (path / JOURNAL_FILE).unlink(missing_ok=True)  # closed, only the cleanup was cut short
            return RepairResult(path.name, before, before, -1, "complete, left as is")
    if before == "incomplete":
        return RepairResult(path.name, before, before, 0, "already marked incomplete")
    if not has_journal:
        return _mark(path, before, "no journal and no data.json")
    try:
        frames = finalize_from_journal(path, repaired=True)
    except EpisodeError as exc:
        return _mark(path, before, f"{exc}; the journal is kept")
    if frames == 0:
        (path / DATA_FILE).unlink(missing_ok=True)
        return _mark(path, before, "journal holds no frame")
    kept = f" (the unreadable data.json is kept as {BROKEN_FILE})" if before == "broken" else ""
    return RepairResult(
        path.name, before, "complete", frames, f"rebuilt from journal, {frames} frames{kept}"
    )


def _free_name(path: Path) -> Path:
    """`path`, or path.1, path.2, ... : the first that does not exist (never overwrite)."""
    candidate, n = path, 0
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.name}.{n}")
    return candidate


def _mark(path: Path, before: str, reason: str) -> RepairResult:
    (path / INCOMPLETE_MARKER).write_text(reason + "\n")
    return RepairResult(path.name, before, "incomplete", 0, f"marked incomplete: {reason}")


def repair_recording(root: Path) -> list[RepairResult]:
    """Repair every episode folder under a recording folder."""
    return [repair_episode(p) for p in list_episode_dirs(Path(root))]
