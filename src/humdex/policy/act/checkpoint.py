"""ACT checkpoints: a folder with `model.safetensors`, `config.json` and `stats.json`.

`config.json` holds the architecture (ACTConfig) plus provenance (step, stage, what the weights
were initialised from); `stats.json` the per-embodiment normalisation with where it was computed
and which embodiment deployment uses. The optional `training_state.pt` (optimizer, scheduler, RNG,
step) makes a run resumable; it holds only tensors and plain containers and is read back with
`torch.load(weights_only=True)`, so nothing is ever unpickled.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from humdex.errors import AssetError
from humdex.policy.act.configuration_act import ACTConfig
from humdex.policy.act.modeling_act import ACTPolicy
from humdex.policy.act.normalization import (
    EmbodimentStats,
    Normalizer,
    stats_from_json,
    stats_to_json,
)

WEIGHTS = "model.safetensors"
CONFIG = "config.json"
STATS = "stats.json"
TRAINING_STATE = "training_state.pt"


@dataclass
class Checkpoint:
    """A loaded checkpoint: the policy and what the folder says about it."""

    policy: ACTPolicy
    meta: dict = field(default_factory=dict)
    #: Embodiment whose stats deployment uses ("robot" unless the run trained on humans only).
    deploy_embodiment: str = "robot"
    path: Path | None = None


def _unwrap(policy: torch.nn.Module) -> ACTPolicy:
    return policy.module if hasattr(policy, "module") else policy  # DistributedDataParallel


def save_checkpoint(
    path: str | Path,
    policy: torch.nn.Module,
    meta: dict | None = None,
    deploy_embodiment: str = "robot",
    training_state: dict | None = None,
) -> Path:
    """Write the folder atomically (a temporary sibling renamed into place): a crash mid-save
    never leaves a half-written `best` that a later resume or deployment would trip over."""
    policy = _unwrap(policy)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    weights = {k: v.detach().cpu().contiguous() for k, v in policy.model.state_dict().items()}
    save_file(weights, str(tmp / WEIGHTS))
    (tmp / CONFIG).write_text(
        json.dumps({"act": policy.config.model_dump(mode="json"), "meta": meta or {}}, indent=2)
    )
    (tmp / STATS).write_text(
        json.dumps(
            {
                "deploy_embodiment": deploy_embodiment,
                "embodiments": stats_to_json(policy.normalizer.stats),
            },
            indent=2,
        )
    )
    if training_state is not None:
        torch.save(training_state, tmp / TRAINING_STATE)
    old = path.with_name(path.name + ".old")
    if path.exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(path, old)
    os.replace(tmp, path)
    shutil.rmtree(old, ignore_errors=True)
    return path


def read_checkpoint_files(
    path: str | Path,
) -> tuple[ACTConfig, dict, dict[str, EmbodimentStats], str]:
    """(config, meta, stats, deploy_embodiment) of a checkpoint folder, with clear errors."""
    path = Path(path)
    for name in (WEIGHTS, CONFIG, STATS):
        if not (path / name).is_file():
            raise AssetError(f"{path} is not an ACT checkpoint: {name} is missing")
    try:
        config_json = json.loads((path / CONFIG).read_text())
        stats_json = json.loads((path / STATS).read_text())
        config = ACTConfig.model_validate(config_json["act"])
        stats = stats_from_json(stats_json["embodiments"])
    except Exception as exc:
        raise AssetError(f"{path}: unreadable checkpoint metadata: {exc}".splitlines()[0]) from exc
    return config, config_json.get("meta", {}), stats, stats_json.get("deploy_embodiment", "robot")


def load_weights_into(policy: torch.nn.Module, path: str | Path) -> None:
    """Copy a checkpoint's network weights into `policy` (its stats are left as they are)."""
    policy = _unwrap(policy)
    try:
        weights = load_file(str(Path(path) / WEIGHTS))
    except Exception as exc:  # noqa: BLE001 - safetensors' own error type on a garbage or truncated file
        raise AssetError(
            f"{Path(path) / WEIGHTS}: not a readable safetensors file "
            f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        ) from None
    try:
        missing, unexpected = policy.model.load_state_dict(weights, strict=False)
    except RuntimeError as exc:  # a tensor of the wrong shape
        raise AssetError(
            f"{path}: weights do not fit this ACT config ({str(exc).splitlines()[-1].strip()})"
        ) from None
    if missing or unexpected:
        raise AssetError(
            f"{path}: weights do not fit this ACT config (missing {list(missing)[:3]},"
            f" unexpected {list(unexpected)[:3]})"
        )


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> Checkpoint:
    """The policy of a checkpoint folder, in eval mode on `device`."""
    config, meta, stats, deploy_embodiment = read_checkpoint_files(path)
    policy = ACTPolicy(config, Normalizer(stats))
    load_weights_into(policy, path)
    policy.to(device).eval()
    return Checkpoint(
        policy=policy, meta=meta, deploy_embodiment=deploy_embodiment, path=Path(path)
    )


def load_training_state(path: str | Path) -> dict | None:
    file = Path(path) / TRAINING_STATE
    if not file.is_file():
        return None
    return torch.load(file, map_location="cpu", weights_only=True)
