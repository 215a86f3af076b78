"""The retargeting stages the teleop loop calls, built from the project's retargeters:

- body: `BodyRetargeter` (pelvis-centric IK, qpos 36) followed by the streaming command builder
  (`CommandStream`: qpos + time -> TWIST2's 35-D command);
- hands: per side, wrist-frame fingertips -> the MLP (default, from a trained file) or the
  optimizer (selectable), -> 20 Wuji joint targets.

Each stage is a plain callable so the loop (and its tests) need not know what sits behind it.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from humdex.errors import AssetError, HumdexError
from humdex.frames import HandKeypoints, HumanFrame
from humdex.runtime.guard import hand_limits as hand_limits  # old import path

log = logging.getLogger("humdex.teleop")


class BodyStage:
    """HumanFrame -> 35-D command through the IK and the command builder.

    Live teleop drives a physical robot, so the IK's torso avoidance (elbows and wrists kept
    outside a capsule around the torso) is on by default here, although the shipped IK config
    leaves it off for offline retargeting. Without it, an operator whose hands rest against the
    belly (a bow, clasped hands) makes the G1 press its hands into its own hips: the contact
    twists the wrist against its torque limit (0.7 rad off its target on
    bandai1_bow_active_001.bvh) and the policy fights it with the legs.
    `torso_avoidance=None` means: on with the default config, as written with `config_path`.
    """

    def __init__(
        self, config_path: str | Path | None = None, torso_avoidance: bool | None = None
    ) -> None:
        from humdex.retarget.body import BodyRetargeter
        from humdex.retarget.body_config import load_body_config
        from humdex.retarget.command import CommandStream

        config = load_body_config(config_path) if config_path else load_body_config()
        if torso_avoidance is None:
            torso_avoidance = True if not config_path else config.collision.enabled
        config = config.model_copy(
            update={
                "collision": config.collision.model_copy(update={"enabled": bool(torso_avoidance)})
            }
        )
        self.ik = BodyRetargeter(config)
        self.commands = CommandStream()
        self.last_qpos: np.ndarray | None = None

    def calibrate(self, rest: HumanFrame) -> None:
        self.ik.calibrate(rest)
        self.reset()

    def reset(self) -> None:
        self.ik.reset()
        self.commands.reset()

    def __call__(self, frame: HumanFrame) -> np.ndarray:
        qpos = self.ik.retarget(frame)
        self.last_qpos = qpos
        return np.asarray(self.commands.update(float(frame.timestamp), qpos), dtype=float)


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


def _shipped_model(side: str) -> Path | None:
    """The trained MLP shipped with the package for `side`, when there is one."""
    try:
        from humdex.retarget.hand.evaluation import default_model_path
    except ImportError:
        return None
    path = default_model_path(side)
    return path if path.is_file() else None


def build_hand_stages(
    method: str = "auto", models: dict[str, str | Path] | None = None
) -> tuple[dict[str, HandStage], str]:
    """Hand stages per side and a one-line description of what runs (and why).

    "mlp": the finger-wise MLP from `models` (per side) or the model shipped with the package;
    "mlp_pinch": that MLP plus the pinch closure from its output while the operator pinches (the
    bare network misses most thumb-finger contacts by a few mm; the closure costs ~0.1 ms per
    pinching hand here, against ~0.01 ms for the network); "optimizer": the optimization
    retargeter (no model needed); "auto": mlp_pinch when a model is there, else the optimizer;
    "none": hands stay at their default pose.
    """
    models = {side: Path(p) for side, p in (models or {}).items()}
    if method == "none":
        return {}, "hands: off"
    if method in ("mlp", "mlp_pinch", "auto"):
        for side in ("left", "right"):
            if side not in models and (shipped := _shipped_model(side)) is not None:
                models[side] = shipped
        if models:
            from humdex.retarget.hand.mlp import MLPRetargeter, PinchRefinedMLP

            pinch = method != "mlp"
            stages = {}
            for side, path in models.items():
                net = MLPRetargeter.from_file(path)
                if net.side != side:
                    raise AssetError(
                        f"{path} is a {net.side} hand model, given for the {side} hand"
                    )
                stages[side] = HandStage(side, PinchRefinedMLP(net) if pinch else net)
            kind = "MLP + pinch closure" if pinch else "MLP"
            return stages, f"hands: {kind} ({', '.join(sorted(stages))})"
        if method in ("mlp", "mlp_pinch"):
            raise AssetError(
                "no trained hand MLP: pass --hand-model SIDE=FILE (train one with "
                "`humdex hand train`) or use --hand-method optimizer"
            )
    if method in ("optimizer", "auto"):
        from humdex.retarget.hand.optimizer import HandOptimizer

        stages = {side: HandStage(side, HandOptimizer(side)) for side in ("left", "right")}
        why = " (no trained MLP found)" if method == "auto" else ""
        return stages, f"hands: optimizer (left, right){why}"
    raise HumdexError(
        f"unknown hand method {method!r}: use auto, mlp, mlp_pinch, optimizer or none"
    )
