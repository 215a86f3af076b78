"""Playback of recorded commands on a robot: a recorded episode's actions, or a motion (a
`humdex retarget body` output or a TWIST2 motion) turned into commands, paced in real time.

They enter the teleop loop as its body and hand sources, so a replay reaches the robot exactly
as teleoperation does: started from the robot's measured pose, ramped into follow by the state
machine, clamped by the guard (limits and rates), stopped by the same e-stop keys, watched by the
same freshness watchdog (the end of the playback holds, then ramps to idle).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humdex.bus import keys
from humdex.errors import ParseError
from humdex.mocap.replay import _Paced


@dataclass
class Playback:
    times: np.ndarray  #: (T,) seconds from the first command
    body: np.ndarray  #: (T, 35) TWIST2 body commands
    hands: dict[str, np.ndarray] = field(default_factory=dict)  #: side -> (T, 20) hand targets
    what: str = ""  #: one line: what is played
    stale_frames: int = 0  #: episode frames the recorder marked stale (played as recorded)

    @property
    def seconds(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0


def load_playback(path: str | Path) -> Playback:
    """An episode folder (its recorded actions) or a motion `.npz` (its commands, no hands)."""
    path = Path(path)
    if path.is_dir():
        return _from_episode(path)
    if path.suffix == ".npz" and path.is_file():
        return _from_motion(path)
    raise ParseError(
        f"nothing to replay at {path}: give a recorded episode folder or a motion "
        ".npz (`humdex retarget body` output or a TWIST2 motion)"
    )


def _from_episode(path: Path) -> Playback:
    from humdex.record.episode import EpisodeError, load_episode

    try:
        episode = load_episode(path)
    except EpisodeError as exc:
        raise ParseError(str(exc)) from exc
    frames = [f for f in episode.frames if f.get("action_body") is not None]
    if len(frames) < 2:
        raise ParseError(f"{path}: fewer than 2 frames with a body action to replay")
    body = np.array([f["action_body"] for f in frames], dtype=float)
    if body.shape[1] != keys.BODY_ACTION_DIM or not np.isfinite(body).all():
        raise ParseError(f"{path}: body actions are not finite {keys.BODY_ACTION_DIM}-vectors")
    times = np.array([f.get("idx", i) for i, f in enumerate(frames)], dtype=float) / episode.fps
    hands = {}
    for side in keys.SIDES:
        name = f"action_wuji_qpos_target_{side}"
        if all(f.get(name) is not None for f in frames):
            q = np.array([f[name] for f in frames], dtype=float)
            if q.shape == (len(frames), keys.HAND_DOF) and np.isfinite(q).all():
                hands[side] = q
    stale = sum(1 for f in frames if "action_body" in (f.get("stale") or ()))
    what = (
        f"episode {episode.name}: {len(frames)} actions, {times[-1] - times[0]:.1f} s, "
        f"hands {', '.join(hands) or 'none'}"
    )
    return Playback(times - times[0], body, hands, what, stale)


def _from_motion(path: Path) -> Playback:
    from humdex.retarget.command import build_commands
    from humdex.robots.replay import load_reference_motion

    motion = load_reference_motion(path)
    qpos = np.concatenate([motion.root_pos, motion.root_quat, motion.dof_pos], axis=1)
    times, body = build_commands(qpos, motion.times())
    return Playback(
        times - times[0],
        body,
        {},
        f"motion {path.name}: {len(body)} commands, {times[-1] - times[0]:.1f} s",
    )


class CommandReplay(_Paced):
    """Body commands (35,) delivered at their times."""

    kind = "body"
    name = "playback"

    def __init__(self, playback: Playback) -> None:
        self.playback = playback
        super().__init__(playback.times, loop=False)

    def _item(self, i: int, now: float) -> np.ndarray:
        return self.playback.body[i].copy()


class HandCommandReplay(_Paced):
    """Hand targets {side: (20,)} delivered at their times."""

    kind = "hands"
    name = "playback-hands"

    def __init__(self, playback: Playback) -> None:
        self.playback = playback
        super().__init__(playback.times, loop=False)

    def _item(self, i: int, now: float) -> dict[str, np.ndarray]:
        return {side: q[i].copy() for side, q in self.playback.hands.items()}


def as_command(value) -> np.ndarray:
    """The loop's retarget step for played commands: they already are commands."""
    return np.asarray(value, dtype=float)


def open_playback(path: str | Path):
    """(body source, hand source or None, body stage, hand stages, description) for the loop."""
    playback = load_playback(path)
    hand_source = HandCommandReplay(playback) if playback.hands else None
    stages = {side: as_command for side in playback.hands}
    return CommandReplay(playback), hand_source, as_command, stages, playback
