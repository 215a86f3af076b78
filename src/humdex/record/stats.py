"""What a dataset holds, before training on it: episodes, frames, durations, the range of every
state/action group, the recorder's stale and camera-stall counts, and how jerky the actions are.

Works on a LeRobot v3 export and on a recording folder (where the recorder's per-episode counts
live; the export keeps the arrays only). Jerk is the third time derivative of the position-like
entries (joint targets, root height, roll, pitch) and the second of the rate entries (base
velocity, yaw rate: the base's own jerk), in units/s^3, RMS and p99 of its magnitude per group.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from humdex.errors import HumdexError
from humdex.record.groups import ACTION_GROUPS, STATE_GROUPS, Group

RATE_GROUPS = ("base velocity", "yaw rate")


class StatsError(HumdexError):
    """The folder is neither a dataset nor a recording, or holds no episode."""


def _episodes(path: Path):
    """(format, fps, [(index, state or None, action, recorder info or None)])."""
    if (path / "meta" / "info.json").is_file():
        from humdex.record.lerobot import LeRobotDataset

        ds = LeRobotDataset(path)
        return (
            "lerobot",
            ds.fps,
            [(i, ds.episode(i).state, ds.episode(i).action, None) for i in range(ds.num_episodes)],
        )
    from humdex.record.episode import EpisodeError, list_episode_dirs, load_episode
    from humdex.record.lerobot import robot_action, robot_state

    if not path.is_dir():
        raise StatsError(f"{path}: no such folder")
    out, fps = [], None
    for k, folder in enumerate(list_episode_dirs(path)):
        try:
            raw = load_episode(folder)
            action = robot_action(raw)
        except EpisodeError as exc:
            raise StatsError(f"{folder.name}: {exc} (run `humdex dataset repair`)") from exc
        try:
            state = robot_state(raw)
        except EpisodeError:
            state = None  # human data
        fps = fps or raw.fps
        out.append((k, state, action, raw.info.get("recorder", {})))
    return "recording", fps, out


def _ranges(arrays: list[np.ndarray], groups: tuple[Group, ...]) -> dict:
    data = np.concatenate(arrays)
    return {
        g.label: {
            "min": round(float(data[:, g.span].min()), 4),
            "max": round(float(data[:, g.span].max()), 4),
        }
        for g in groups
    }


def _jerk(actions: list[np.ndarray], fps: float) -> dict:
    out = {}
    for g in ACTION_GROUPS:
        order = 2 if g.label in RATE_GROUPS else 3
        parts = [
            np.diff(a[:, g.span], n=order, axis=0) * fps**order for a in actions if len(a) > order
        ]
        if not parts:
            continue
        values = np.abs(np.concatenate(parts)).ravel()
        out[g.label] = {
            "rms": round(float(np.sqrt(np.mean(values**2))), 2),
            "p99": round(float(np.percentile(values, 99)), 2),
        }
    return out


def dataset_stats(path: str | Path) -> dict:
    """The statistics of a dataset or recording folder (see the module docstring)."""
    path = Path(path)
    fmt, fps, episodes = _episodes(path)
    if not episodes:
        raise StatsError(f"{path}: no episodes")
    seconds = np.array([len(a) / fps for _, _, a, _ in episodes])
    per_episode = []
    for index, _, action, info in episodes:
        entry = {"index": index, "frames": len(action), "seconds": round(len(action) / fps, 3)}
        if info is not None:
            entry["stale_frames"] = info.get("stale_frames")
            entry["camera_stall_ticks"] = info.get("camera_stall_ticks")
        per_episode.append(entry)

    def total(key):
        values = [e.get(key) for e in per_episode]
        return None if any(v is None for v in values) else int(sum(values))

    states = [s for _, s, _, _ in episodes if s is not None]
    actions = [a for _, _, a, _ in episodes]
    return {
        "path": str(path),
        "format": fmt,
        "fps": fps,
        "episodes": len(episodes),
        "frames": int(sum(len(a) for a in actions)),
        "seconds": {
            "total": round(float(seconds.sum()), 3),
            "min": round(float(seconds.min()), 3),
            "median": round(float(np.median(seconds)), 3),
            "max": round(float(seconds.max()), 3),
        },
        "stale_frames": total("stale_frames"),
        "camera_stall_ticks": total("camera_stall_ticks"),
        "action_ranges": _ranges(actions, ACTION_GROUPS),
        "state_ranges": _ranges(states, STATE_GROUPS) if states else None,
        "action_jerk": _jerk(actions, fps),
        "per_episode": per_episode,
    }


def describe(stats: dict) -> list[str]:
    """A short human summary of `dataset_stats` (the JSON holds everything)."""
    s = stats["seconds"]
    lines = [
        f"{stats['path']} ({stats['format']}, {stats['fps']:g} fps): {stats['episodes']} "
        f"episodes, {stats['frames']} frames, {s['total']:.1f} s (episodes {s['min']:.1f} "
        f"to {s['max']:.1f} s, median {s['median']:.1f} s)"
    ]
    if stats["stale_frames"] is None:
        lines.append("stale and camera-stall counts: not in this format (see the recording)")
    else:
        lines.append(
            f"stale frames {stats['stale_frames']}, camera stall ticks "
            f"{stats['camera_stall_ticks']}"
        )
    for label, r in stats["action_ranges"].items():
        jerk = stats["action_jerk"].get(label)
        extra = f", jerk rms {jerk['rms']:g} p99 {jerk['p99']:g}" if jerk else ""
        lines.append(f"  action {label:14s} {r['min']:+.3f} .. {r['max']:+.3f}{extra}")
    return lines
