"""The retargeting stages the teleop loop calls, built from the project's retargeters:

- body: `BodyRetargeter` (pelvis-centric IK, qpos 36) followed by the streaming command builder
  (qpos + time -> TWIST2's 35-D command);
- hands: per side, wrist-frame fingertips -> the MLP (default, from a trained file) or the
  optimizer (selectable), -> 20 Wuji joint targets.

Each stage is a plain callable so the loop (and its tests) need not know what sits behind it.
When the project's streaming command builder is not importable, `_QposToCommand` below does the
same conversion (finite-difference velocities in the heading frame).
"""

from __future__ import annotations

import importlib
import logging
from pathlib import Path

import numpy as np

from humdex.errors import AssetError, HumdexError
from humdex.frames import HandKeypoints, HumanFrame

log = logging.getLogger("humdex.teleop")


def _yaw_roll_pitch(quat_wxyz: np.ndarray) -> tuple[float, float, float]:
    w, x, y, z = quat_wxyz
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return float(yaw), float(roll), float(pitch)


class _QposToCommand:
    """qpos (36) at time t -> 35-D command: local planar velocity, height, roll, pitch, yaw rate,
    joints. Velocities are finite differences, low-pass filtered (time constant `smooth_s`)."""

    def __init__(self, smooth_s: float = 0.05) -> None:
        self.smooth_s = smooth_s
        self._prev: tuple[float, np.ndarray, float] | None = None
        self._vel = np.zeros(3)

    def reset(self) -> None:
        self._prev, self._vel = None, np.zeros(3)

    def __call__(self, qpos: np.ndarray, t: float) -> np.ndarray:
        yaw, roll, pitch = _yaw_roll_pitch(qpos[3:7])
        if self._prev is not None and t > self._prev[0]:
            t0, xy0, yaw0 = self._prev
            dt = t - t0
            dyaw = (yaw - yaw0 + np.pi) % (2 * np.pi) - np.pi
            world = (qpos[:2] - xy0) / dt
            c, s = np.cos(yaw), np.sin(yaw)
            raw = np.array([c * world[0] + s * world[1], -s * world[0] + c * world[1], dyaw / dt])
            a = dt / (self.smooth_s + dt)
            self._vel = self._vel + a * (raw - self._vel)
        self._prev = (t, qpos[:2].copy(), yaw)
        return np.concatenate([self._vel[:2], [qpos[2], roll, pitch, self._vel[2]], qpos[7:36]])


def _command_builder():
    """The project's streaming CommandBuilder when present, else the local conversion."""
    try:
        module = importlib.import_module("humdex.retarget.command")
        builder = module.CommandBuilder()
    except (ImportError, AttributeError, TypeError):
        return _QposToCommand()
    for name in ("step", "update", "__call__", "build"):
        fn = getattr(builder, name, None)
        if callable(fn) and name != "__call__" or (name == "__call__" and callable(builder)):
            return fn if name != "__call__" else builder
    return _QposToCommand()


class BodyStage:
    """HumanFrame -> 35-D command through the IK and the command builder."""

    def __init__(self, config_path: str | Path | None = None) -> None:
        from humdex.retarget.body import BodyRetargeter
        from humdex.retarget.body_config import load_body_config

        config = load_body_config(config_path) if config_path else load_body_config()
        self.ik = BodyRetargeter(config)
        self.to_command = _command_builder()
        self.last_qpos: np.ndarray | None = None

    def calibrate(self, rest: HumanFrame) -> None:
        self.ik.calibrate(rest)
        self.reset()

    def reset(self) -> None:
        self.ik.reset()
        if hasattr(self.to_command, "reset"):
            self.to_command.reset()

    def __call__(self, frame: HumanFrame) -> np.ndarray:
        qpos = self.ik.retarget(frame)
        self.last_qpos = qpos
        return np.asarray(self.to_command(qpos, float(frame.timestamp)), dtype=float)


class HandStage:
    """HandKeypoints of one side -> 20 Wuji joint targets."""

    def __init__(self, side: str, solve) -> None:
        from humdex.retarget.hand.keypoints import fingertips_in_wrist

        self.side = side
        self._solve = solve
        self._tips = fingertips_in_wrist

    def __call__(self, keypoints: HandKeypoints) -> np.ndarray:
        tips = self._tips(keypoints.points, keypoints.format, self.side)
        return np.asarray(self._solve(tips), dtype=float)


def build_hand_stages(method: str = "mlp", models: dict[str, str | Path] | None = None
                      ) -> tuple[dict[str, HandStage], str]:
    """Hand stages per side and a one-line description of what runs (and why, when nothing).

    method "mlp" needs a trained model file per side (`models`); "optimizer" needs none; "none"
    leaves the hands at their default pose.
    """
    models = models or {}
    if method == "none":
        return {}, "hands: off"
    if method == "mlp":
        if not models:
            return {}, ("hands: off (the MLP needs a trained model per side: --hand-model "
                        "left=FILE --hand-model right=FILE, or --hand-method optimizer)")
        from humdex.retarget.hand.mlp import MLPRetargeter

        stages = {}
        for side, path in models.items():
            net = MLPRetargeter.from_file(path)
            if net.side != side:
                raise AssetError(f"{path} is a {net.side} hand model, given for the {side} hand")
            stages[side] = HandStage(side, net)
        return stages, f"hands: MLP ({', '.join(sorted(stages))})"
    if method == "optimizer":
        try:
            module = importlib.import_module("humdex.retarget.hand.optimizer")
        except ImportError as exc:
            raise HumdexError("the hand optimizer is not available in this build") from exc
        stages = {}
        for side in ("left", "right"):
            opt = module.HandOptimizer(side)
            solve = getattr(opt, "solve", None) or getattr(opt, "retarget", None) or opt
            stages[side] = HandStage(side, solve)
        return stages, "hands: optimizer (left, right)"
    raise HumdexError(f"unknown hand method {method!r}: use mlp, optimizer or none")


def hand_limits() -> tuple[np.ndarray, np.ndarray] | None:
    """Wuji joint limits (same for both sides), or None when the hand model is unavailable."""
    try:
        from humdex.retarget.hand.kinematics import WujiHandKinematics

        return WujiHandKinematics("right").joint_limits
    except (ImportError, HumdexError, OSError) as exc:
        log.warning("hand joint limits unavailable (%s); hand targets clamped by the robot", exc)
        return None
