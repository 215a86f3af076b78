"""Episodes on disk, in the folder layout of the HumDex/TWIST2 recorders, written so nothing is lost.

Layout of a recording folder::

    OUT/episode_0003/data.json        {"info": {...}, "text": {...}, "data": [frame, ...]}
    OUT/episode_0003/rgb/000000.jpg   the camera's JPEG bytes, as they arrived
    OUT/episode_0003/frames.jsonl     journal while recording: one JSON frame per line

Crash safety: a frame's image is written first, then its journal line (flushed to the OS at
once, so a killed process loses nothing; fsync'ed every `fsync_every` frames and at close, so a
power cut loses at most that many frames). `data.json` is written only when the episode closes,
to a temporary file that is fsync'ed and renamed over the final name: its presence is the marker
that an episode is complete, and it is never half-written. A folder with a journal and no
data.json is an interrupted episode; `humdex dataset repair` rebuilds its data.json from the
journal, or marks it incomplete (an `INCOMPLETE` file saying why) when nothing can be saved.
Folders written by HumDex's or TWIST2's own recorders (data.json only) load the same way.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from humdex.errors import HumdexError

FORMAT_VERSION = "1.0.0"
DATA_FILE = "data.json"
JOURNAL_FILE = "frames.jsonl"
INCOMPLETE_MARKER = "INCOMPLETE"
IMAGE_DIR = "rgb"
EPISODE_PREFIX = "episode_"

#: Vector fields of a frame and their length (the HumDex/TWIST2 recorder's names).
VECTOR_FIELDS: dict[str, int] = {
    "state_body": 34,
    "action_body": 35,
    "action_neck": 2,
    "state_wuji_hand_left": 20,
    "state_wuji_hand_right": 20,
    "action_wuji_qpos_target_left": 20,
    "action_wuji_qpos_target_right": 20,
}


class EpisodeError(HumdexError):
    """An episode folder is missing, malformed, or lacks a field a consumer needs."""


class DiskFullError(HumdexError):
    """The disk filled up while recording; what was written before is kept."""


def episode_name(index: int) -> str:
    return f"{EPISODE_PREFIX}{index:04d}"


def image_name(idx: int) -> str:
    return f"{IMAGE_DIR}/{idx:06d}.jpg"


def _os_write(fd: int, data: bytes) -> int:
    """The single OS-write boundary of episode files (tests replace it to simulate ENOSPC)."""
    return os.write(fd, data)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = _os_write(fd, view)
        view = view[n:]


def _write_file(path: Path, data: bytes, sync: bool = False) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        _write_all(fd, data)
        if sync:
            os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON to `path` via tmp + fsync + rename, so readers see the old file or the new one."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        _write_file(tmp, json.dumps(obj, separators=(",", ":")).encode(), sync=True)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def _is_disk_full(exc: OSError) -> bool:
    return exc.errno in (errno.ENOSPC, errno.EDQUOT)


class EpisodeWriter:
    """Appends frames of one episode to disk as they come; `close()` makes it complete."""

    def __init__(self, path: Path, info: dict, text: dict | None = None, fsync_every: int = 30):
        self.path = Path(path)
        self.info = dict(info)
        self.text = dict(text or {})
        self.fsync_every = max(1, int(fsync_every))
        self.frames = 0
        self._closed = False
        try:
            (self.path / IMAGE_DIR).mkdir(parents=True, exist_ok=False)
            self._journal = os.open(
                self.path / JOURNAL_FILE, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644
            )
            header = {"info": self.info, "text": self.text}
            _write_all(self._journal, (json.dumps(header) + "\n").encode())
            os.fsync(self._journal)
        except FileExistsError as exc:
            raise EpisodeError(f"{self.path} already exists; refusing to overwrite it") from exc
        except OSError as exc:
            self._raise_os(exc, "starting the episode")

    def _raise_os(self, exc: OSError, doing: str):
        if _is_disk_full(exc):
            raise DiskFullError(
                f"disk full while {doing} in {self.path.name} ({self.frames} frames kept); "
                "recording stopped: free space, then run `humdex dataset repair`"
            ) from exc
        raise EpisodeError(f"{self.path.name}: {doing} failed: {exc}") from exc

    def add_frame(self, frame: dict, jpeg: bytes | None = None) -> None:
        """Write the frame's image (if any) then its journal line; `frame["idx"]` is set here."""
        idx = self.frames
        record = dict(frame, idx=idx)
        image = None
        try:
            if jpeg is not None:
                record["rgb"] = image_name(idx)
                image = self.path / record["rgb"]
                _write_file(image, jpeg)
            _write_all(self._journal, (json.dumps(record) + "\n").encode())
            self.frames += 1
            if self.frames % self.fsync_every == 0:
                os.fsync(self._journal)
        except OSError as exc:
            if image is not None:
                image.unlink(missing_ok=True)
            self._raise_os(exc, f"writing frame {idx}")

    def close(self, extra_info: dict | None = None) -> Path:
        """Finish the episode: data.json (atomic) from the journal, then drop the journal;
        `extra_info` (e.g. the recorder's timing stats) is merged into info."""
        if self._closed:
            return self.path / DATA_FILE
        with contextlib.suppress(OSError):
            os.fsync(self._journal)
        os.close(self._journal)
        self._closed = True
        try:
            finalize_from_journal(self.path, extra_info=extra_info)
        except OSError as exc:
            self._raise_os(exc, "closing the episode")
        return self.path / DATA_FILE

    def abandon(self) -> None:
        """Close the journal without finishing (after a disk-full error): repair can finish it."""
        if not self._closed:
            self._closed = True
            os.close(self._journal)

    def discard(self) -> None:
        """Throw the episode away (the operator pressed discard)."""
        self.abandon()
        shutil.rmtree(self.path, ignore_errors=True)


@dataclass
class JournalContent:
    header: dict
    frames: list[dict]
    bad_lines: int = 0


def read_journal(path: Path) -> JournalContent:
    """Frames of a journal; a truncated last line (the process died mid-write) is dropped."""
    raw = (Path(path) / JOURNAL_FILE).read_bytes()
    lines = raw.split(b"\n")
    header: dict = {}
    frames: list[dict] = []
    bad = 0
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except ValueError:
            bad += 1
            continue
        if i == 0 and "info" in obj and "idx" not in obj:
            header = obj
        else:
            frames.append(obj)
    return JournalContent(header, frames, bad)


def _image_ok(path: Path) -> bool:
    """A JPEG that is whole: starts with SOI and ends with EOI."""
    try:
        size = path.stat().st_size
        if size < 4:
            return False
        with open(path, "rb") as f:
            head = f.read(2)
            f.seek(-2, os.SEEK_END)
            tail = f.read(2)
        return head == b"\xff\xd8" and tail == b"\xff\xd9"
    except OSError:
        return False


def finalize_from_journal(
    path: Path, repaired: bool = False, extra_info: dict | None = None
) -> int:
    """Write data.json from the journal (dropping frames whose image is not whole); returns the
    number of frames kept. Raises EpisodeError when the journal holds no usable frame."""
    path = Path(path)
    journal = read_journal(path)
    kept = []
    for frame in journal.frames:
        rgb = frame.get("rgb")
        if rgb is not None and not _image_ok(path / rgb):
            continue
        kept.append(frame)
    dropped = len(journal.frames) - len(kept) + journal.bad_lines
    info = dict(journal.header.get("info", {}))
    if not info:
        raise EpisodeError(f"{path.name}: journal has no header; cannot rebuild data.json")
    if repaired:
        info["repaired"] = {"frames_dropped": dropped, "at": time.strftime("%Y-%m-%dT%H:%M:%S")}
    info.update(extra_info or {})
    info["frames"] = len(kept)
    document = {"info": info, "text": journal.header.get("text", {}), "data": kept}
    write_json_atomic(path / DATA_FILE, document)
    try:  # the journal goes only once what was built from it reads back whole
        validate_episode(path, expect_frames=len(kept))
    except EpisodeError:
        (path / DATA_FILE).unlink(missing_ok=True)
        raise
    (path / JOURNAL_FILE).unlink(missing_ok=True)
    return len(kept)


def validate_episode(path: Path, expect_frames: int | None = None) -> Episode:
    """Load an episode and check it is whole: its frame count, and every image it names."""
    episode = load_episode(path)
    if expect_frames is not None and len(episode) != expect_frames:
        raise EpisodeError(
            f"{episode.name}: data.json holds {len(episode)} frames, expected {expect_frames}"
        )
    for i, frame in enumerate(episode.frames):
        if not isinstance(frame, dict):
            raise EpisodeError(f"{episode.name}: frame {i} is not an object")
        rgb = frame.get("rgb")
        if rgb is not None and not _image_ok(episode.image_path(i)):
            raise EpisodeError(f"{episode.name}: frame {i}: image {rgb} is missing or torn")
    return episode


def episode_state(path: Path) -> str:
    """'complete' (data.json), 'interrupted' (journal only: repairable) or 'incomplete' (marked)."""
    path = Path(path)
    if (path / DATA_FILE).is_file():
        return "complete"
    if (path / INCOMPLETE_MARKER).is_file():
        return "incomplete"
    return "interrupted"


def list_episode_dirs(root: Path) -> list[Path]:
    """Episode folders of a recording folder, in index order."""
    root = Path(root)
    if not root.is_dir():
        raise EpisodeError(f"recording folder not found: {root}")
    dirs = [p for p in root.iterdir() if p.is_dir() and p.name.startswith(EPISODE_PREFIX)]
    return sorted(dirs, key=lambda p: p.name)


def next_episode_index(root: Path) -> int:
    """One past the highest existing episode number, so earlier episodes are never touched."""
    root = Path(root)
    if not root.is_dir():
        return 0
    numbers = []
    for p in root.iterdir():
        suffix = p.name[len(EPISODE_PREFIX) :]
        if p.name.startswith(EPISODE_PREFIX) and suffix.isdigit():
            numbers.append(int(suffix))
    return max(numbers) + 1 if numbers else 0


@dataclass
class Episode:
    """A complete episode loaded from its data.json."""

    path: Path
    info: dict
    text: dict
    frames: list[dict] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.path.name

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def task(self) -> str:
        """The task text, wherever the recorder put it (humdex: info.task; HumDex: text.goal)."""
        for value in (self.info.get("task"), self.text.get("goal"), self.text.get("desc")):
            if value:
                return str(value)
        return ""

    @property
    def fps(self) -> float:
        fps = self.info.get("fps")
        if fps is None:
            fps = (self.info.get("image") or {}).get("fps")
        if fps is None:
            return 30.0
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0 < fps <= 1000:
            raise EpisodeError(
                f"{self.name}: info.fps must be a number of frames per second, got {fps!r}"
            )
        return float(fps)

    def vector(self, name: str, dim: int | None = None) -> np.ndarray:
        """(T, dim) float array of a vector field; a missing or short field names the frame."""
        dim = dim or VECTOR_FIELDS.get(name)
        out = np.empty((len(self.frames), dim), dtype=np.float64)
        for i, frame in enumerate(self.frames):
            value = frame.get(name)
            if value is None:
                raise EpisodeError(
                    f"{self.name}: frame {frame.get('idx', i)} has no field {name!r}"
                )
            try:
                row = np.asarray(value, dtype=np.float64).reshape(-1)
            except (TypeError, ValueError) as exc:
                raise EpisodeError(
                    f"{self.name}: frame {i}: field {name!r} is not numeric"
                ) from exc
            if row.shape[0] != dim:
                raise EpisodeError(
                    f"{self.name}: frame {i}: field {name!r} has {row.shape[0]} values, expected {dim}"
                )
            out[i] = row
        return out

    def image_path(self, i: int) -> Path:
        rgb = self.frames[i].get("rgb")
        if not rgb or not isinstance(rgb, str):
            raise EpisodeError(f"{self.name}: frame {i} has no field 'rgb' (image path)")
        path = self.path / rgb
        if not path.resolve().is_relative_to(self.path.resolve()):  # never read outside it
            raise EpisodeError(
                f"{self.name}: frame {i}: image path {rgb!r} leaves the episode folder"
            )
        return path

    def image_bytes(self, i: int) -> bytes:
        path = self.image_path(i)
        try:
            return path.read_bytes()
        except OSError as exc:
            raise EpisodeError(f"{self.name}: frame {i}: image {path.name} unreadable") from exc

    def stamps(self, name: str) -> np.ndarray:
        """A timestamp field as float ms (NaN where absent)."""
        return np.array(
            [float(f[name]) if f.get(name) is not None else np.nan for f in self.frames]
        )


def load_episode(path: Path) -> Episode:
    """Load a complete episode; an interrupted or malformed one is an EpisodeError saying why."""
    path = Path(path)
    data_file = path / DATA_FILE
    if not data_file.is_file():
        state = episode_state(path) if path.is_dir() else "missing"
        hint = " (run `humdex dataset repair`)" if state == "interrupted" else ""
        raise EpisodeError(f"{path.name}: no data.json, episode is {state}{hint}")
    try:
        document = json.loads(data_file.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise EpisodeError(f"{path.name}: data.json is not valid JSON: {exc}") from exc
    if not isinstance(document, dict) or not isinstance(document.get("data"), list):
        raise EpisodeError(f"{path.name}: data.json has no 'data' list of frames")
    bad = next((i for i, f in enumerate(document["data"]) if not isinstance(f, dict)), None)
    if bad is not None:
        raise EpisodeError(f"{path.name}: data.json frame {bad} is not an object")
    for key in ("info", "text"):
        if not isinstance(document.get(key) or {}, dict):
            raise EpisodeError(f"{path.name}: data.json '{key}' is not an object")
    return Episode(path, document.get("info") or {}, document.get("text") or {}, document["data"])
