"""Training data for ACT: episodes read from the project's LeRobot v3 datasets, split by
episode, sampled as (random frame, the next `chunk_size` actions with a padding mask).

Video is decoded once per run, sequentially (the cheap direction for H.264/AV1), and resized to
the training resolution into a uint8 array (in memory, or a memory-mapped file under `cache_dir`
for datasets larger than RAM): random access during training then costs nothing. Batches carry
frames as uint8 and the policy normalises them on the device.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from humdex.policy.act.normalization import EmbodimentStats
from humdex.record.lerobot import ACTION_KEY, STATE_KEY, VIDEO_KEY, DatasetError, LeRobotDataset

DEFAULT_CAMERA_KEY = VIDEO_KEY
EMBODIMENTS = ("robot", "human")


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


def dataset_embodiment(root: str | Path, default: str = "robot") -> str:
    """The embodiment a dataset's metadata declares ("robot" or "human"), else `default`."""
    value = LeRobotDataset(root).info.get("embodiment") or default
    if value not in EMBODIMENTS:
        raise DatasetError(f"{root}: unknown embodiment {value!r} (expected robot or human)")
    return value


def _resize_frames(frames: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(N, H, W, 3) uint8 -> (N, h, w, 3) uint8, area-averaged (antialiased) when shrinking."""
    if frames.shape[1:3] == tuple(size):
        return frames
    x = torch.from_numpy(frames).permute(0, 3, 1, 2).float()
    x = torch.nn.functional.interpolate(
        x, size=size, mode="bilinear", antialias=True, align_corners=False
    )
    return x.round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1).numpy()


def load_lerobot_dataset(
    root: str | Path,
    image_size: tuple[int, int] | None = (96, 128),
    embodiment: str | None = None,
    camera_key: str = DEFAULT_CAMERA_KEY,
    cache_dir: str | Path | None = None,
    block: int = 256,
) -> LoadedDataset:
    """Read a LeRobot v3.0 dataset (the project's export) into Episodes, through the project's
    reader (`humdex.record.lerobot.LeRobotDataset`).

    Each episode's video is decoded sequentially in blocks of `block` frames (one seek per
    block) and resized to `image_size` (height, width) right away, so only the training
    resolution is kept; None skips images. `embodiment` overrides the metadata's declaration.
    """
    from tqdm import tqdm

    dataset = LeRobotDataset(root)
    features = dataset.features
    for key in (STATE_KEY, ACTION_KEY):
        if key not in features:
            raise DatasetError(f"{root}: feature {key!r} missing from meta/info.json")
    if image_size is not None and camera_key not in dataset.video_keys:
        raise DatasetError(
            f"{root}: camera {camera_key!r} not in the dataset "
            f"(videos: {', '.join(dataset.video_keys) or 'none'})"
        )
    emb = embodiment or dataset_embodiment(root)
    store: np.ndarray | None = None
    if image_size is not None:
        shape = (dataset.num_frames, *image_size, 3)
        if cache_dir is not None:
            Path(cache_dir).mkdir(parents=True, exist_ok=True)
            name = f"{Path(root).name}_{camera_key}_{image_size[0]}x{image_size[1]}.npy"
            store = np.lib.format.open_memmap(
                Path(cache_dir) / name, mode="w+", dtype=np.uint8, shape=shape
            )
        else:
            store = np.empty(shape, dtype=np.uint8)
    episodes, offset = [], 0
    bar = tqdm(
        total=dataset.num_frames if store is not None else 0,
        unit="frame",
        desc=f"decode {Path(root).name}",
        leave=False,
        disable=store is None,
    )
    try:
        for i in range(dataset.num_episodes):
            ep = dataset.episode(i)
            frames = None
            if store is not None and image_size is not None:
                frames = store[offset : offset + len(ep)]
                for start in range(0, len(ep), block):
                    stop = min(start + block, len(ep))
                    frames[start:stop] = _resize_frames(
                        ep.frames(start, stop, camera_key), image_size
                    )
                    bar.update(stop - start)
            episodes.append(
                Episode(
                    states=np.asarray(ep.state, dtype=np.float32),
                    actions=np.asarray(ep.action, dtype=np.float32),
                    frames=frames,
                    embodiment=embodiment or ep.embodiment or emb,
                    index=ep.index,
                    source=str(root),
                )
            )
            offset += len(ep)
    finally:
        bar.close()
        dataset.close()
    return LoadedDataset(episodes=episodes, embodiment=emb, fps=dataset.fps, path=str(root))


def split_by_episode(
    episodes: list[Episode], val_fraction: float = 0.1, seed: int = 0
) -> tuple[list[Episode], list[Episode]]:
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
            n_val = min(len(own) - 1, max(1, round(val_fraction * len(own))))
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

    def __init__(
        self,
        episodes: list[Episode],
        chunk_size: int,
        embodiments: list[str],
        use_images: bool = True,
        state_noise_std: float = 0.0,
        state_dropout: float = 0.0,
        stats: dict[str, EmbodimentStats] | None = None,
    ):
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
            ep.embodiment in self.stats for ep in episodes
        ):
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
        chunk[end - t :] = ep.actions[-1]
        is_pad = np.zeros(self.chunk_size, dtype=bool)
        is_pad[end - t :] = True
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
            if ep.frames is None:
                raise DatasetError(f"episode {ep.index} has no frames, and the policy uses images")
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
