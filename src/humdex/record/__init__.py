"""Demonstration recording: episodes on disk, LeRobot export, repair and viewing.

- `episode`: the on-disk episode (HumDex/TWIST2 layout), its crash-safe writer and its loader.
- `recorder`: the 30 Hz sampler of bus + camera (`Recorder`, `RecorderConfig`).
- `sampler`: what it reads from the bus per slot; `freshness`: each value's age against the
  limit (stale values are counted, and no episode starts while an input is stale).
- `pacing`: when it ticks: a slot grid phase-locked to the camera's frame arrivals.
- `cameras`: RealSense and file/video sources, `open_camera` (the ZMQ stream and the frame
  type are `humdex.bus.camera`'s).
- `lerobot`: LeRobot v3 export (`export_lerobot`) and reader (`LeRobotDataset`).
- `human`: state_t := action_{t-1} for human data. `repair`: interrupted episodes.

Names are resolved lazily so that `import humdex.record` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "EpisodeWriter": "episode",
    "Episode": "episode",
    "load_episode": "episode",
    "list_episode_dirs": "episode",
    "EpisodeError": "episode",
    "DiskFullError": "episode",
    "Recorder": "recorder",
    "RecorderConfig": "recorder",
    "open_camera": "cameras",
    "CameraError": "cameras",
    "export_lerobot": "lerobot",
    "ExportOptions": "lerobot",
    "LeRobotDataset": "lerobot",
    "DatasetError": "lerobot",
    "human_state_action": "human",
    "repair_recording": "repair",
}


__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
