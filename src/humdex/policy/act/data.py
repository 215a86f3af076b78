"""Training data for ACT: episodes read from the project's LeRobot v3 datasets, split by
episode, sampled as (random frame, the next `chunk_size` actions with a padding mask).

Video is decoded once, sequentially (the cheap direction for H.264/AV1), straight to the training
resolution, into a uint8 array (in memory, or a memory-mapped file under `cache_dir` for datasets
larger than RAM); batches carry frames as uint8 and the policy normalises them on the device.
"""

from __future__ import annotations

import bisect
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from humdex.errors import HumdexError
from humdex.policy.act.normalization import EmbodimentStats

#: Feature names of the project's export (LeRobot conventions).
STATE_KEY = "observation.state"
ACTION_KEY = "action"
DEFAULT_CAMERA_KEY = "observation.images.ego"
EMBODIMENTS = ("robot", "human")


class DatasetError(HumdexError):
    """A dataset folder is missing, malformed or unsuitable for training."""


@dataclass
class Episode:
    """One episode in memory: states (T, S), actions (T, A) float32, frames (T, H, W, 3) uint8."""

    states: np.ndarray
    actions: np.ndarray
    frames: np.ndarray | None
    embodiment: str = "robot"
    index: int = 0
    source: str = ""

    def __len__(self) -> int:
        return len(self.actions)


@dataclass
class LoadedDataset:
    episodes: list[Episode]
    embodiment: str
    fps: float
    path: str


def _read_info(root: Path) -> dict:
    if not root.is_dir():
        raise DatasetError(f"dataset not found: {root}")
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise DatasetError(f"{root} is not a LeRobot v3 dataset: meta/info.json is missing")
    try:
        info = json.loads(info_path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{info_path}: not valid JSON: {exc}") from exc
    version = str(info.get("codebase_version", ""))
    if not version.startswith("v3"):
        raise DatasetError(f"{root}: codebase_version {version or '?'} is not v3.x")
    return info


def dataset_embodiment(root: str | Path, default: str) -> str:
    """The embodiment a dataset's metadata declares ("robot" or "human"), else `default`."""
    info = _read_info(Path(root))
    value = info.get("embodiment") or info.get("humdex", {}).get("embodiment") or default
    if value not in EMBODIMENTS:
        raise DatasetError(f"{root}: unknown embodiment {value!r} (expected robot or human)")
    return value


def _read_table(root: Path, sub: str):
    import pyarrow.parquet as pq

    files = sorted((root / sub).glob("chunk-*/file-*.parquet"))
    if not files:
        raise DatasetError(f"{root}: no parquet files under {sub}/")
    import pyarrow as pa

    return pa.concat_tables([pq.read_table(f) for f in files]).to_pydict()


def _decode_video_frames(root: Path, info: dict, camera_key: str, episodes_meta: dict,
                         lengths: dict[int, int], size: tuple[int, int],
                         cache_dir: Path | None) -> dict[int, np.ndarray]:
    """Frames per episode, decoded file by file in order and resized while decoding."""
    import av
    from tqdm import tqdm

    height, width = size
    total = sum(lengths.values())
    if cache_dir is not None:
        cache_dir.mkdir(parents=True, exist_ok=True)
        store = np.lib.format.open_memmap(cache_dir / f"{root.name}_{camera_key}_{height}x{width}.npy",
                                          mode="w+", dtype=np.uint8, shape=(total, height, width, 3))
    else:
        store = np.empty((total, height, width, 3), dtype=np.uint8)
    offsets, start = {}, 0
    for ep in sorted(lengths):
        offsets[ep] = start
        start += lengths[ep]
    filled = {ep: 0 for ep in lengths}
    fps = float(info["fps"])
    pattern = info.get("video_path", "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4")
    by_file: dict[tuple[int, int], list[tuple[float, int]]] = {}
    prefix = f"videos/{camera_key}/"
    for i, ep in enumerate(episodes_meta["episode_index"]):
        if ep not in lengths:
            continue
        key = (int(episodes_meta[prefix + "chunk_index"][i]), int(episodes_meta[prefix + "file_index"][i]))
        by_file.setdefault(key, []).append((float(episodes_meta[prefix + "from_timestamp"][i]), ep))
    with tqdm(total=total, desc=f"decode {root.name}", unit="frame", leave=False) as bar:
        for (chunk, file), eps in sorted(by_file.items()):
            path = root / pattern.format(video_key=camera_key, chunk_index=chunk, file_index=file)
            if not path.is_file():
                raise DatasetError(f"{root}: video file missing: {path.relative_to(root)}")
            eps.sort()
            starts_ts = [from_ts for from_ts, _ in eps]
            with av.open(str(path)) as container:
                stream = container.streams.video[0]
                stream.thread_type = "AUTO"
                for frame in container.decode(stream):
                    t = float(frame.pts * stream.time_base) if frame.pts is not None else 0.0
                    # the episode whose span holds t: the last one starting at or before it
                    k = bisect.bisect_right(starts_ts, t + 0.5 / fps) - 1
                    if k < 0:
                        continue
                    from_ts, owner = eps[k]
                    f = int(round((t - from_ts) * fps))
                    if 0 <= f < lengths[owner]:
                        store[offsets[owner] + f] = frame.to_ndarray(width=width, height=height,
                                                                     format="rgb24")
                        filled[owner] += 1
                        bar.update(1)
    short = [ep for ep, n in filled.items() if n < lengths[ep]]
    if short:
        raise DatasetError(f"{root}: video has fewer frames than the data for episodes {short[:5]}")
    return {ep: store[offsets[ep]: offsets[ep] + lengths[ep]] for ep in lengths}


def load_lerobot_dataset(root: str | Path, image_size: tuple[int, int] | None = (96, 128),
                         embodiment: str | None = None, camera_key: str = DEFAULT_CAMERA_KEY,
                         cache_dir: str | Path | None = None) -> LoadedDataset:
    """Read a LeRobot v3.0 dataset (the project's export) into Episodes.

    `image_size` (height, width) is the decode resolution (None: no images); `embodiment`
    overrides the metadata's declaration.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"dataset not found: {root}")
    info = _read_info(root)
    features = info.get("features", {})
    for key in (STATE_KEY, ACTION_KEY):
        if key not in features:
            raise DatasetError(f"{root}: feature {key!r} missing from meta/info.json")
    emb = embodiment or dataset_embodiment(root, "robot")
    data = _read_table(root, "data")
    ep_index = np.asarray(data["episode_index"], dtype=np.int64)
    frame_index = np.asarray(data["frame_index"], dtype=np.int64)
    states = np.asarray(data[STATE_KEY], dtype=np.float32)
    actions = np.asarray(data[ACTION_KEY], dtype=np.float32)
    if states.ndim != 2 or actions.ndim != 2:
        raise DatasetError(f"{root}: state/action columns are not fixed-size vectors")
    order = np.lexsort((frame_index, ep_index))
    ep_index, frame_index, states, actions = ep_index[order], frame_index[order], states[order], actions[order]
    episode_ids = [int(e) for e in np.unique(ep_index)]
    lengths = {e: int((ep_index == e).sum()) for e in episode_ids}
    frames: dict[int, np.ndarray | None] = {e: None for e in episode_ids}
    if image_size is not None:
        if camera_key not in features:
            raise DatasetError(f"{root}: camera {camera_key!r} not in the dataset "
                               f"(features: {', '.join(features)})")
        episodes_meta = _read_table(root, "meta/episodes")
        frames = _decode_video_frames(root, info, camera_key, episodes_meta, lengths, image_size,
                                      Path(cache_dir) if cache_dir else None)
    episodes = []
    for e in episode_ids:
        rows = ep_index == e
        episodes.append(Episode(states=states[rows], actions=actions[rows], frames=frames[e],
                                embodiment=emb, index=e, source=str(root)))
    return LoadedDataset(episodes=episodes, embodiment=emb, fps=float(info.get("fps", 30)),
                         path=str(root))


def split_by_episode(episodes: list[Episode], val_fraction: float = 0.1,
                     seed: int = 0) -> tuple[list[Episode], list[Episode]]:
    """Train/validation split by whole episodes (frames of one episode never straddle it), done
    per embodiment so a Mix run validates on both. At least one episode per embodiment is held
    out when it has two or more and `val_fraction` > 0.
    """
    if not episodes:
        raise DatasetError("no episodes to train on")
    rng = np.random.default_rng(seed)
    train, val = [], []
    for emb in sorted({ep.embodiment for ep in episodes}):
        own = [ep for ep in episodes if ep.embodiment == emb]
        order = rng.permutation(len(own))
        n_val = 0
        if val_fraction > 0 and len(own) >= 2:
            n_val = min(len(own) - 1, max(1, int(round(val_fraction * len(own)))))
        val += [own[i] for i in sorted(order[:n_val])]
        train += [own[i] for i in sorted(order[n_val:])]
    return train, val


class ChunkDataset(Dataset):
    """Item i: frame i of the concatenated episodes with the next `chunk_size` actions.

    Actions past the episode's end are padded by repeating the last one and flagged in
    `action_is_pad`, so the loss ignores them. `state_noise_std` / `state_dropout` (in normalised
    units / probability) perturb the state for the human stage, where state is the previous action
    and a policy may learn to copy it; both are off by default.
    """

    def __init__(self, episodes: list[Episode], chunk_size: int, embodiments: list[str],
                 use_images: bool = True, state_noise_std: float = 0.0, state_dropout: float = 0.0,
                 stats: dict[str, EmbodimentStats] | None = None):
        if not episodes:
            raise DatasetError("no episodes in this split")
        self.episodes = episodes
        self.chunk_size = chunk_size
        self.use_images = use_images
        self.emb_index = [embodiments.index(ep.embodiment) for ep in episodes]
        self.lengths = np.array([len(ep) for ep in episodes])
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)[:-1]])
        self.state_noise_std = state_noise_std
        self.state_dropout = state_dropout
        self.stats = stats or {}
        if (state_noise_std > 0 or state_dropout > 0) and not all(
                ep.embodiment in self.stats for ep in episodes):
            raise DatasetError("state noise/dropout needs the stats of every embodiment")
        if use_images and any(ep.frames is None for ep in episodes):
            raise DatasetError("images requested but an episode has no frames")

    def __len__(self) -> int:
        return int(self.lengths.sum())

    def locate(self, i: int) -> tuple[int, int]:
        e = int(np.searchsorted(self.starts, i, side="right") - 1)
        return e, int(i - self.starts[e])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        e, t = self.locate(i)
        ep = self.episodes[e]
        end = min(t + self.chunk_size, len(ep))
        chunk = np.empty((self.chunk_size, ep.actions.shape[1]), dtype=np.float32)
        chunk[: end - t] = ep.actions[t:end]
        chunk[end - t:] = ep.actions[-1]
        is_pad = np.zeros(self.chunk_size, dtype=bool)
        is_pad[end - t:] = True
        state = ep.states[t].copy()
        if self.state_noise_std > 0 or self.state_dropout > 0:
            state = self._perturb(state, ep.embodiment)
        item = {
            "state": torch.from_numpy(state),
            "action": torch.from_numpy(chunk),
            "action_is_pad": torch.from_numpy(is_pad),
            "embodiment": torch.tensor(self.emb_index[e], dtype=torch.long),
        }
        if self.use_images:
            item["image"] = torch.from_numpy(np.ascontiguousarray(ep.frames[t])).permute(2, 0, 1)
        return item

    def _perturb(self, state: np.ndarray, embodiment: str) -> np.ndarray:
        """Gaussian noise scaled by the embodiment's std; dropout replaces the state by its mean
        (zero once normalised), so the policy must read the image."""
        stats = self.stats[embodiment]
        if self.state_noise_std > 0:
            noise = np.random.normal(size=state.shape) * self.state_noise_std
            state = state + noise * np.asarray(stats.state_std)
        if self.state_dropout > 0 and np.random.random() < self.state_dropout:
            state = np.asarray(stats.state_mean)
        return np.asarray(state, dtype=np.float32)


def synthetic_episodes(n_episodes: int, length: int, state_dim: int = 71, action_dim: int = 75,
                       image_size: tuple[int, int] | None = (32, 32), embodiment: str = "robot",
                       seed: int = 0) -> list[Episode]:
    """A small learnable task for tests and benchmarks when no recorded dataset is at hand.

    Each episode moves a 4-D latent from rest towards a random goal plus a periodic motion; the
    actions are a fixed linear image of it (75-D), the state the previous action's first
    `state_dim` entries (as a robot tracking its command would report), and the frame shows a
    square whose position is the goal, so the chunk is predictable from image + state but not
    from either constant.
    """
    rng = np.random.default_rng(seed)
    mix = np.random.default_rng(1234).normal(size=(4, action_dim)) / 2.0
    t = np.arange(length + 1, dtype=np.float64)
    episodes = []
    for e in range(n_episodes):
        goal = rng.uniform(-1, 1, size=2)
        phase = rng.uniform(0, 2 * np.pi)
        latent = np.stack([goal[0] * (1 - np.exp(-t / 15)), goal[1] * (1 - np.exp(-t / 15)),
                           0.5 * np.sin(2 * np.pi * t / 40 + phase),
                           0.5 * np.cos(2 * np.pi * t / 40 + phase)], axis=1)
        actions = (latent @ mix).astype(np.float32)
        states = np.concatenate([actions[:1], actions[:-1]])[:, :state_dim]
        states = np.pad(states, ((0, 0), (0, max(0, state_dim - states.shape[1]))))
        frames = None
        if image_size is not None:
            h, w = image_size
            frames = np.full((length, h, w, 3), 40, dtype=np.uint8)
            cy = int((goal[1] + 1) / 2 * (h - h // 4))
            cx = int((goal[0] + 1) / 2 * (w - w // 4))
            frames[:, cy: cy + h // 4, cx: cx + w // 4] = (230, 200, 60)
        episodes.append(Episode(states=states[:length].astype(np.float32),
                                actions=actions[1:].astype(np.float32), frames=frames,
                                embodiment=embodiment, index=e, source="synthetic"))
    return episodes
