"""LeRobot v3 datasets: the exporter from recorded episodes, and the project's own reader.

The layout follows LeRobot 0.6 (codebase_version "v3.0"), so `lerobot.datasets.LeRobotDataset`
loads it, without depending on the lerobot package::

    meta/info.json                                   features, fps, totals, path templates
    meta/stats.json                                  min/max/mean/std/count/q01..q99 per feature
    meta/tasks.parquet                               task_index, indexed by the task string
    meta/episodes/chunk-000/file-000.parquet         one row per episode: ranges, files, stats/...
    data/chunk-000/file-000.parquet                  one row per frame, one row group per episode
    videos/observation.images.ego/chunk-000/file-000.mp4   all episodes back to back

Features: `observation.state` (71: roll, pitch, 29 body joints, 20 left, 20 right hand joints),
`action` (75: the 35-D TWIST2 body command, 20 left, 20 right hand targets), and the ego camera
as H.264 (libx264, yuv420p, `tune=fastdecode`, no B-frames, a keyframe every `gop` frames so a
random frame costs at most `gop` decodes). Timestamps are frame_index / fps, as LeRobot checks.
The embodiment ("robot" or "human") is a per-episode column of meta/episodes, so robot and
human datasets can be mixed with per-embodiment normalisation. info.json holds only the fields
of LeRobot's `DatasetInfo` (an extra key is dropped with a warning on every LeRobot load, and
lost when LeRobot rewrites the file); the reader below still accepts the info-level
`embodiment` of earlier exports. Checked against lerobot 0.6.1 itself (Python 3.12): its
`LeRobotDataset` loads these datasets (single and rolled-over chunk/file layouts, robot and
human) with both its pyav and torchcodec backends, to the same numbers and pixels as this
reader.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import cast

import numpy as np

from humdex.bus.camera import decode_jpeg
from humdex.errors import HumdexError, ParseError
from humdex.layout import PolicyAction, PolicyState, policy_action, policy_state
from humdex.record.episode import (
    Episode,
    EpisodeError,
    episode_state,
    list_episode_dirs,
    load_episode,
)
from humdex.validate import check_writable_dir, refuse_overlap

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "unitree_g1_with_hands"
STATE_KEY = "observation.state"
ACTION_KEY = "action"
VIDEO_KEY = "observation.images.ego"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE + ".parquet"
DATA_PATH = "data/" + CHUNK_FILE + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE + ".mp4"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
INDEX_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
#: Written into every export: `--overwrite` replaces only a folder that holds it.
EXPORT_MARKER = "meta/humdex_export.json"


class DatasetError(HumdexError):
    """A dataset cannot be exported or read."""


def _decode_image(path: Path) -> np.ndarray:
    """RGB of one recorded JPEG; a corrupt one is a DatasetError that names the file."""
    try:
        return decode_jpeg(path.read_bytes())
    except (ParseError, OSError) as exc:
        raise DatasetError(f"{path}: {exc}") from exc


# ------------------------------------------------------------------------------------ arrays


def robot_state(episode: Episode) -> np.ndarray:
    """(T, 71) measured state: roll, pitch, joints from state_body; both hands' measured joints."""
    return policy_state(
        episode.vector("state_body"),
        episode.vector("state_wuji_hand_left"),
        episode.vector("state_wuji_hand_right"),
    )


def robot_action(episode: Episode) -> np.ndarray:
    """(T, 75) command: the 35-D body command, then the left and right hand targets."""
    return policy_action(
        episode.vector("action_body"),
        episode.vector("action_wuji_qpos_target_left"),
        episode.vector("action_wuji_qpos_target_right"),
    )


@dataclass
class _EpisodeArrays:
    """What the exporter keeps of an episode: arrays and image paths, not its frame dicts."""

    name: str
    task: str
    fps: float
    state: np.ndarray
    action: np.ndarray
    frames: np.ndarray  # indices of the source frames that are exported
    images: list[Path]  # their image files


def _episode_arrays(episode: Episode, human: bool) -> _EpisodeArrays:
    from humdex.record.human import human_state_action

    action = robot_action(episode)
    if human:
        state, action, kept = human_state_action(action)
    else:
        try:
            state = robot_state(episode)
        except EpisodeError as exc:
            raise DatasetError(f"{exc} (human data? export with --human)") from exc
        kept = np.arange(len(episode))
    for name, arr in (("state", state), ("action", action)):
        if not np.isfinite(arr).all():
            bad = int(np.argwhere(~np.isfinite(arr))[0, 0])
            raise DatasetError(f"{episode.name}: {name} of exported frame {bad} is NaN or infinite")
    images = [episode.image_path(int(i)) for i in kept]
    for i, path in zip(kept, images, strict=True):  # checked before anything is written
        if not path.is_file():
            raise DatasetError(
                f"{episode.name}: frame {int(i)}: image {episode.frames[int(i)]['rgb']} is missing"
            )
    return _EpisodeArrays(
        episode.name,
        episode.task or "",
        episode.fps,
        state.astype(np.float32),
        action.astype(np.float32),
        kept,
        images,
    )


# ------------------------------------------------------------------------------------- stats


def feature_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's per-feature stats over axis 0 of (N, D) (or (N,) kept as (1,))."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    stats = {
        "min": x.min(0),
        "max": x.max(0),
        "mean": x.mean(0),
        "std": x.std(0),
        "count": np.array([len(x)]),
    }
    for q, value in zip(QUANTILES, np.quantile(x, QUANTILES, axis=0), strict=True):
        stats[f"q{round(q * 100):02d}"] = value
    return stats


def image_stats(samples: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel stats of (N, H, W, 3) uint8 samples in [0, 1], shaped (3, 1, 1) as LeRobot."""
    x = samples.reshape(-1, 3).astype(np.float64) / 255.0
    stats = feature_stats(x)
    out = {k: (v if k == "count" else v.reshape(3, 1, 1)) for k, v in stats.items()}
    out["count"] = np.array([len(samples)])
    return out


def _jsonable(stats: dict[str, dict[str, np.ndarray]]) -> dict:
    return {key: {k: np.asarray(v).tolist() for k, v in s.items()} for key, s in stats.items()}


# -------------------------------------------------------------------------------- file index


class _FileCursor:
    """chunk/file indices of LeRobot's rolling files: a new file when the current is too big."""

    def __init__(self, chunks_size: int):
        self.chunks_size = chunks_size
        self.chunk = 0
        self.file = 0

    def advance(self) -> None:
        if self.file == self.chunks_size - 1:
            self.chunk, self.file = self.chunk + 1, 0
        else:
            self.file += 1


class _VideoFile:
    """One mp4 being written: frames appended at pts = frames so far (time base 1/fps)."""

    def __init__(
        self,
        path: Path,
        fps: int,
        width: int,
        height: int,
        codec: str,
        crf: int,
        gop: int,
        preset: str,
    ):
        import av

        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.fps = fps
        self.container = av.open(str(path), "w")
        options = {"g": str(gop), "bf": "0"}
        if codec == "libx264":
            options.update(
                {
                    "crf": str(crf),
                    "preset": preset,
                    "tune": "fastdecode",
                    "x264-params": f"keyint={gop}:min-keyint={gop}:scenecut=0",
                }
            )
        try:
            self.stream = cast(
                "av.VideoStream", self.container.add_stream(codec, rate=fps, options=options)
            )
        except Exception as exc:  # unknown codec in this PyAV build
            self.container.close()
            raise DatasetError(
                f"video codec {codec!r} is not available in PyAV here: {exc}"
            ) from exc
        self.stream.width, self.stream.height = width, height
        self.stream.pix_fmt = "yuv420p"
        self.frames = 0

    def add(self, rgb: np.ndarray) -> None:
        import av

        frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
        frame.pts = self.frames
        frame.time_base = Fraction(1, self.fps)
        for packet in self.stream.encode(frame):
            self.container.mux(packet)
        self.frames += 1

    def size_mb(self) -> float:
        return self.path.stat().st_size / 2**20 if self.path.exists() else 0.0

    def close(self) -> None:
        for packet in self.stream.encode(None):
            self.container.mux(packet)
        self.container.close()


# ------------------------------------------------------------------------------------ export


@dataclass
class ExportOptions:
    """How to encode: defaults chosen for fast random-access decoding during training."""

    codec: str = "libx264"
    crf: int = 23
    gop: int = 10
    preset: str = "veryfast"
    chunks_size: int = 1000
    data_files_size_in_mb: int = 100
    video_files_size_in_mb: int = 500
    image_stats_every: int = 15
    decode_threads: int = 2

    def __post_init__(self) -> None:
        # LeRobot refuses an info.json whose sizes are not positive; catch it before any work
        for name in (
            "crf",
            "gop",
            "chunks_size",
            "data_files_size_in_mb",
            "video_files_size_in_mb",
            "image_stats_every",
            "decode_threads",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise DatasetError(
                    f"export option {name} must be a positive integer, got {value!r}"
                )


@dataclass
class ExportSummary:
    out: Path
    episodes: int
    frames: int
    skipped: list[str]
    embodiment: str


def _complete_dirs(recording: Path, log: Callable[[str], None]) -> tuple[list[Path], list[str]]:
    episodes, skipped = [], []
    for path in list_episode_dirs(recording):
        state = episode_state(path)
        if state != "complete":
            skipped.append(path.name)
            hint = "run `humdex dataset repair` first" if state == "interrupted" else "marked"
            log(f"skipping {path.name}: {state} ({hint})")
            continue
        episodes.append(path)
    return episodes, skipped


def export_lerobot(
    recording: str | Path,
    out: str | Path,
    human: bool = False,
    options: ExportOptions | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
    overwrite: bool = False,
) -> ExportSummary:
    """Export every complete episode of a recording folder as one LeRobot v3 dataset at `out`.

    The dataset is built in `OUT.partial` and renamed at the end, so a failed or interrupted
    export never leaves something that looks like a dataset."""
    options = options or ExportOptions()
    recording, out = Path(recording), Path(out)
    _check_out(recording, out, overwrite)
    episodes, skipped = _complete_dirs(recording, log)
    if not episodes:
        raise DatasetError(f"{recording}: no complete episode to export")
    prepared = [_episode_arrays(load_episode(path), human) for path in episodes]  # one at a time
    prepared = [p for p in prepared if len(p.frames) > 0]
    if not prepared:
        raise DatasetError(f"{recording}: every episode is too short to export")
    fps = round(prepared[0].fps)
    for p in prepared:
        if round(p.fps) != fps:
            raise DatasetError(f"{p.name}: fps {p.fps} differs from {fps}")
    first = _decode_image(prepared[0].images[0])
    height, width = first.shape[:2]
    embodiment = "human" if human else "robot"
    tasks = sorted({p.task for p in prepared})

    out.parent.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        frames = _write_dataset(
            partial, prepared, fps, width, height, tasks, embodiment, options, progress
        )
        (partial / EXPORT_MARKER).write_text(json.dumps({"source": str(recording.resolve())}))
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    if out.exists():
        _check_out(recording, out, overwrite)  # still only our own previous export
        shutil.rmtree(out)
    os.replace(partial, out)
    return ExportSummary(out, len(prepared), frames, skipped, embodiment)


def _check_out(recording: Path, out: Path, overwrite: bool) -> None:
    """The exporter deletes only its own previous export: never its input, never a folder it
    did not write (recognised by EXPORT_MARKER)."""
    refuse_overlap(out, [recording], what="--out")
    if out.exists() and not out.is_dir():
        raise DatasetError(f"{out} is a file; --out wants a dataset folder")
    check_writable_dir(out.parent if not out.exists() else out)
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise DatasetError(
                f"{out} exists and is not empty (pass --overwrite to replace a previous export)"
            )
        if not (out / EXPORT_MARKER).is_file():
            raise DatasetError(
                f"{out} is not a previous humdex export (no {EXPORT_MARKER}): "
                "--overwrite replaces only those; choose another --out"
            )


def _write_dataset(
    out: Path,
    prepared: list[_EpisodeArrays],
    fps: int,
    width: int,
    height: int,
    tasks: list[str],
    embodiment: str,
    options: ExportOptions,
    progress: bool,
) -> int:
    """Write all files of the dataset into `out`; returns the number of frames."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from tqdm import tqdm

    task_index = {t: i for i, t in enumerate(tasks)}
    out.mkdir(parents=True, exist_ok=True)
    data_schema = pa.schema(
        [
            (STATE_KEY, pa.list_(pa.float32(), PolicyState.DIM)),
            (ACTION_KEY, pa.list_(pa.float32(), PolicyAction.DIM)),
            ("timestamp", pa.float32()),
            ("frame_index", pa.int64()),
            ("episode_index", pa.int64()),
            ("index", pa.int64()),
            ("task_index", pa.int64()),
        ]
    )
    data_cursor, video_cursor = _FileCursor(options.chunks_size), _FileCursor(options.chunks_size)
    data_writer = None
    data_path = None
    video = None
    rows: list[dict] = []
    all_state, all_action, all_samples = [], [], []
    global_index = 0
    total = sum(len(p.frames) for p in prepared)
    bar = tqdm(total=total, unit="frame", desc="export", disable=not progress)
    pool = ThreadPoolExecutor(max(1, options.decode_threads))
    try:
        for ep_index, p in enumerate(prepared):
            n = len(p.frames)
            # data file (one row group per episode)
            if (
                data_writer is not None
                and data_path is not None
                and data_path.stat().st_size / 2**20 > options.data_files_size_in_mb
            ):
                data_writer.close()
                data_writer = None
                data_cursor.advance()
            if data_writer is None:
                data_path = out / DATA_PATH.format(
                    chunk_index=data_cursor.chunk, file_index=data_cursor.file
                )
                data_path.parent.mkdir(parents=True, exist_ok=True)
                data_writer = pq.ParquetWriter(data_path, data_schema)
            frame_index = np.arange(n, dtype=np.int64)
            timestamps = (frame_index / fps).astype(np.float32)
            t_idx = task_index[p.task]
            table = pa.table(
                {
                    STATE_KEY: pa.FixedSizeListArray.from_arrays(
                        pa.array(p.state.reshape(-1)), PolicyState.DIM
                    ),
                    ACTION_KEY: pa.FixedSizeListArray.from_arrays(
                        pa.array(p.action.reshape(-1)), PolicyAction.DIM
                    ),
                    "timestamp": pa.array(timestamps),
                    "frame_index": pa.array(frame_index),
                    "episode_index": pa.array(np.full(n, ep_index, dtype=np.int64)),
                    "index": pa.array(np.arange(global_index, global_index + n, dtype=np.int64)),
                    "task_index": pa.array(np.full(n, t_idx, dtype=np.int64)),
                },
                schema=data_schema,
            )
            data_writer.write_table(table)

            # video file (episodes back to back)
            if video is not None and video.size_mb() > options.video_files_size_in_mb:
                video.close()
                video = None
                video_cursor.advance()
            if video is None:
                video = _VideoFile(
                    out
                    / VIDEO_PATH.format(
                        video_key=VIDEO_KEY,
                        chunk_index=video_cursor.chunk,
                        file_index=video_cursor.file,
                    ),
                    fps,
                    width,
                    height,
                    options.codec,
                    options.crf,
                    options.gop,
                    options.preset,
                )
            from_ts = video.frames / fps
            samples = []
            for k, rgb in enumerate(pool.map(_decode_image, p.images)):
                if rgb.shape[:2] != (height, width):
                    raise DatasetError(
                        f"{p.name}: frame {int(p.frames[k])} is "
                        f"{rgb.shape[1]}x{rgb.shape[0]}, expected {width}x{height}"
                    )
                video.add(rgb)
                if k % options.image_stats_every == 0:
                    samples.append(rgb[::8, ::8])
                bar.update(1)
            sample_array = np.stack(samples)
            all_samples.append(sample_array)
            all_state.append(p.state)
            all_action.append(p.action)

            ep_stats = {
                STATE_KEY: feature_stats(p.state),
                ACTION_KEY: feature_stats(p.action),
                VIDEO_KEY: image_stats(sample_array),
                "timestamp": feature_stats(timestamps),
                "frame_index": feature_stats(frame_index),
                "episode_index": feature_stats(np.full(n, ep_index)),
                "index": feature_stats(np.arange(global_index, global_index + n)),
                "task_index": feature_stats(np.full(n, t_idx)),
            }
            row = {
                "episode_index": ep_index,
                "tasks": [p.task],
                "length": n,
                "data/chunk_index": data_cursor.chunk,
                "data/file_index": data_cursor.file,
                "dataset_from_index": global_index,
                "dataset_to_index": global_index + n,
                f"videos/{VIDEO_KEY}/chunk_index": video_cursor.chunk,
                f"videos/{VIDEO_KEY}/file_index": video_cursor.file,
                f"videos/{VIDEO_KEY}/from_timestamp": from_ts,
                f"videos/{VIDEO_KEY}/to_timestamp": from_ts + n / fps,
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
                "embodiment": embodiment,
                "source_episode": p.name,
            }
            for feature, feature_stat in ep_stats.items():
                for stat, value in feature_stat.items():
                    row[f"stats/{feature}/{stat}"] = np.asarray(value).tolist()
            rows.append(row)
            global_index += n
    finally:
        bar.close()
        pool.shutdown()
        if data_writer is not None:
            data_writer.close()
        if video is not None:
            video.close()

    episodes_path = out / EPISODES_PATH.format(chunk_index=0, file_index=0)
    episodes_path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(rows), episodes_path)
    _write_tasks(out / TASKS_PATH, tasks)

    state_all, action_all = np.concatenate(all_state), np.concatenate(all_action)
    n_all = len(state_all)
    ep_lengths = [r["length"] for r in rows]
    stats: dict[str, dict[str, np.ndarray]] = {
        STATE_KEY: feature_stats(state_all),
        ACTION_KEY: feature_stats(action_all),
        VIDEO_KEY: image_stats(np.concatenate(all_samples)),
        "timestamp": feature_stats(np.concatenate([np.arange(m) / fps for m in ep_lengths])),
        "frame_index": feature_stats(np.concatenate([np.arange(m) for m in ep_lengths])),
        "episode_index": feature_stats(np.repeat(np.arange(len(rows)), ep_lengths)),
        "index": feature_stats(np.arange(n_all)),
        "task_index": feature_stats(
            np.concatenate([np.full(r["length"], task_index[r["tasks"][0]]) for r in rows])
        ),
    }
    (out / STATS_PATH).write_text(json.dumps(_jsonable(stats), indent=4))
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": ROBOT_TYPE,
        "total_episodes": len(rows),
        "total_frames": n_all,
        "total_tasks": len(tasks),
        "chunks_size": options.chunks_size,
        "data_files_size_in_mb": options.data_files_size_in_mb,
        "video_files_size_in_mb": options.video_files_size_in_mb,
        "fps": fps,
        "splits": {"train": f"0:{len(rows)}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": _features(fps, width, height, options.codec),
    }
    (out / INFO_PATH).write_text(json.dumps(info, indent=4))
    return n_all


def _features(fps: int, width: int, height: int, codec: str) -> dict:
    video_codec = {"libx264": "h264", "libsvtav1": "av1", "libaom-av1": "av1"}.get(codec, codec)
    scalar = {"shape": [1], "names": None}
    return {
        STATE_KEY: {
            "dtype": "float32",
            "shape": [PolicyState.DIM],
            "names": list(PolicyState.NAMES),
        },
        ACTION_KEY: {
            "dtype": "float32",
            "shape": [PolicyAction.DIM],
            "names": list(PolicyAction.NAMES),
        },
        VIDEO_KEY: {
            "dtype": "video",
            "shape": [height, width, 3],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": height,
                "video.width": width,
                "video.codec": video_codec,
                "video.pix_fmt": "yuv420p",
                "video.fps": fps,
                "video.channels": 3,
                "has_audio": False,
                "is_depth_map": False,
            },
        },
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


def _write_tasks(path: Path, tasks: Sequence[str]) -> None:
    """tasks.parquet as pandas would write LeRobot's DataFrame (index named "task")."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    table = pa.table(
        {
            "task_index": pa.array(range(len(tasks)), pa.int64()),
            "task": pa.array(list(tasks), pa.string()),
        }
    )
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
    pq.write_table(table, path)


# ------------------------------------------------------------------------------------ reader


class _VideoReader:
    """An open mp4 that decodes ranges by timestamp: one seek to the keyframe before, then forward."""

    def __init__(self, path: Path):
        import av

        if not path.is_file():
            raise DatasetError(f"video file missing: {path}")
        self.path = path
        self.container = av.open(str(path))
        self.stream: av.VideoStream = self.container.streams.video[0]
        self.stream.thread_type = "AUTO"
        self.pid = os.getpid()

    def decode(self, start_s: float, stop_s: float, fps: float) -> list[np.ndarray]:
        """Frames with start_s <= t < stop_s (timestamps to within half a frame)."""
        tb = self.stream.time_base
        if tb is None:
            raise DatasetError(f"{self.path}: the video stream has no time base")
        half = 0.5 / fps
        self.container.seek(max(0, int((start_s - half) / tb)), stream=self.stream, backward=True)
        frames = []
        for frame in self.container.decode(self.stream):
            if frame.pts is None:
                continue  # a frame without a timestamp cannot be placed in the range
            t = float(frame.pts * tb)
            if t < start_s - half:
                continue
            if t >= stop_s - half:
                break
            frames.append(frame.to_ndarray(format="rgb24"))
        return frames

    def close(self) -> None:
        self.container.close()


class LeRobotEpisode:
    """One episode of a LeRobotDataset: numbers in memory, video frames decoded on demand."""

    def __init__(self, dataset: LeRobotDataset, row: dict):
        self.dataset = dataset
        self.row = row
        self.index = int(row["episode_index"])
        self.length = int(row["length"])
        self.task = (row.get("tasks") or [""])[0]
        self.embodiment = row.get("embodiment") or dataset.embodiment
        start, stop = int(row["dataset_from_index"]), int(row["dataset_to_index"])
        data = dataset._data_file(int(row["data/chunk_index"]), int(row["data/file_index"]))
        first = int(data["index"][0])
        self._rows = slice(start - first, stop - first)
        self.state = data[STATE_KEY][self._rows]
        self.action = data[ACTION_KEY][self._rows]
        self.timestamp = data["timestamp"][self._rows]
        self.frame_index = data["frame_index"][self._rows]

    def __len__(self) -> int:
        return self.length

    def frames(self, start: int = 0, stop: int | None = None, key: str = VIDEO_KEY) -> np.ndarray:
        """(N, H, W, 3) uint8 frames [start, stop) of this episode, with one seek."""
        stop = self.length if stop is None else min(stop, self.length)
        if not 0 <= start < stop:
            raise DatasetError(f"episode {self.index}: frame range [{start}, {stop}) is empty")
        reader = self.dataset._video(
            key,
            int(self.row[f"videos/{key}/chunk_index"]),
            int(self.row[f"videos/{key}/file_index"]),
        )
        origin = float(self.row[f"videos/{key}/from_timestamp"])
        fps = self.dataset.fps
        images = reader.decode(origin + start / fps, origin + stop / fps, fps)
        if len(images) != stop - start:
            raise DatasetError(
                f"episode {self.index}: decoded {len(images)} frames of "
                f"[{start}, {stop}) from {reader.path.name}"
            )
        return np.stack(images)

    def frame(self, k: int, key: str = VIDEO_KEY) -> np.ndarray:
        return self.frames(k, k + 1, key)[0]


class LeRobotDataset:
    """Read a LeRobot v3 dataset (as exported here, or by LeRobot) without the lerobot package.

    `ds.episode(i)` gives arrays of one episode and decodes video ranges; `ds[i]` gives frame
    `i` of the whole dataset as a dict of numpy arrays keyed by feature name, image included.
    """

    def __init__(self, root: str | Path):
        import pyarrow.parquet as pq

        self.root = Path(root)
        info_path = self.root / INFO_PATH
        if not self.root.is_dir():
            raise DatasetError(f"dataset folder not found: {self.root}")
        if not info_path.is_file():
            raise DatasetError(f"{self.root}: not a LeRobot dataset (no {INFO_PATH})")
        self.info = json.loads(info_path.read_text())
        if self.info.get("codebase_version") != CODEBASE_VERSION:
            raise DatasetError(
                f"{self.root}: codebase_version {self.info.get('codebase_version')}"
                f", this reader reads {CODEBASE_VERSION}"
            )
        self.fps = float(self.info["fps"])
        self.features = self.info["features"]
        self.stats = (
            json.loads((self.root / STATS_PATH).read_text())
            if (self.root / STATS_PATH).is_file()
            else {}
        )
        tasks = pq.read_table(self.root / TASKS_PATH).to_pydict()
        self.tasks = dict(zip(tasks["task_index"], tasks["task"], strict=True))
        ep_files = sorted((self.root / "meta/episodes").glob("*/*.parquet"))
        self._episodes: list[dict] = []
        for path in ep_files:
            table = pq.read_table(path)
            keep = [c for c in table.column_names if not c.startswith("stats/")]
            self._episodes.extend(table.select(keep).to_pylist())
        self._episodes.sort(key=lambda r: r["episode_index"])
        # embodiment: the episodes' column (info.json in earlier exports; none: LeRobot's own
        # robot datasets); exposed in `info` too, where callers of earlier exports look
        declared = {r.get("embodiment") for r in self._episodes} - {None}
        self.embodiment = self.info.get("embodiment") or (
            "robot" if not declared else declared.pop() if len(declared) == 1 else "mixed"
        )
        if self.embodiment != "mixed":
            self.info.setdefault("embodiment", self.embodiment)
        self._starts = np.array([r["dataset_from_index"] for r in self._episodes], dtype=np.int64)
        self._data_cache: dict[tuple[int, int], dict[str, np.ndarray]] = {}
        self._videos: dict[tuple[str, int, int], _VideoReader] = {}
        self._episode_cache: dict[int, LeRobotEpisode] = {}

    @property
    def num_episodes(self) -> int:
        return len(self._episodes)

    @property
    def num_frames(self) -> int:
        return int(self.info["total_frames"])

    @property
    def video_keys(self) -> list[str]:
        return [k for k, f in self.features.items() if f.get("dtype") == "video"]

    def names(self, key: str) -> list[str]:
        return list(self.features[key]["names"])

    def __len__(self) -> int:
        return self.num_frames

    def episode(self, i: int) -> LeRobotEpisode:
        if not 0 <= i < self.num_episodes:
            raise DatasetError(
                f"{self.root}: episode {i} out of range (0..{self.num_episodes - 1})"
            )
        if i not in self._episode_cache:
            self._episode_cache[i] = LeRobotEpisode(self, self._episodes[i])
        return self._episode_cache[i]

    def __getitem__(self, index: int) -> dict[str, np.ndarray | int | str]:
        if not 0 <= index < self.num_frames:
            raise IndexError(index)
        ep = self.episode(int(np.searchsorted(self._starts, index, side="right") - 1))
        k = index - int(ep.row["dataset_from_index"])
        item: dict = {
            STATE_KEY: ep.state[k],
            ACTION_KEY: ep.action[k],
            "timestamp": float(ep.timestamp[k]),
            "frame_index": int(ep.frame_index[k]),
            "episode_index": ep.index,
            "index": index,
            "task": ep.task,
            "task_index": next((i for i, t in self.tasks.items() if t == ep.task), 0),
        }
        for key in self.video_keys:
            item[key] = ep.frame(k, key)
        return item

    def _data_file(self, chunk: int, file: int) -> dict[str, np.ndarray]:
        import pyarrow.parquet as pq

        key = (chunk, file)
        if key not in self._data_cache:
            path = self.root / self.info["data_path"].format(chunk_index=chunk, file_index=file)
            if not path.is_file():
                raise DatasetError(f"data file missing: {path}")
            table = pq.read_table(path)
            columns = {}
            for name in table.column_names:
                col = table.column(name).combine_chunks()
                if (
                    name in self.features
                    and len(self.features[name]["shape"]) == 1
                    and self.features[name]["shape"][0] > 1
                ):
                    width = self.features[name]["shape"][0]
                    columns[name] = np.asarray(col.flatten()).reshape(-1, width)
                else:
                    columns[name] = col.to_numpy()
            self._data_cache[key] = columns
        return self._data_cache[key]

    def _video(self, video_key: str, chunk: int, file: int) -> _VideoReader:
        key = (video_key, chunk, file)
        reader = self._videos.get(key)
        if reader is None or reader.pid != os.getpid():  # reopen in a forked worker
            path = self.root / self.info["video_path"].format(
                video_key=video_key, chunk_index=chunk, file_index=file
            )
            reader = self._videos[key] = _VideoReader(path)
        return reader

    def __getstate__(self) -> dict:
        # open video containers do not travel to DataLoader worker processes; each reopens
        state = dict(self.__dict__)
        state["_videos"] = {}
        return state

    def close(self) -> None:
        for reader in self._videos.values():
            reader.close()
        self._videos.clear()
