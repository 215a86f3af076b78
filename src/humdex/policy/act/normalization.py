"""Per-embodiment normalisation of state and action (mean/std per dimension, with a std floor).

Human and robot data differ in scale and offset (a retargeted human arm is not a measured robot
arm), so each embodiment keeps its own statistics and every sample is normalised by the stats of
the embodiment it came from. Stats travel in the checkpoint (`stats.json`) with where they were
computed, so a deployed policy cannot silently see inputs scaled by another embodiment's stats.
Normalisation runs on the device, on batches, inside `Normalizer`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from humdex.errors import HumdexError

#: Dimensions that (almost) never move would be divided by ~0; their std is raised to this.
DEFAULT_STD_FLOOR = 1e-2


@dataclass
class EmbodimentStats:
    """Mean/std of state and action of one embodiment, and where they were computed."""

    state_mean: list[float]
    state_std: list[float]
    action_mean: list[float]
    action_std: list[float]
    source: str = ""
    frames: int = 0

    def __post_init__(self) -> None:
        # stats.json is a user file: one NaN there made deploy refuse every action it produced
        for name in ("state_mean", "state_std", "action_mean", "action_std"):
            values = np.asarray(getattr(self, name), dtype=np.float64)
            if values.ndim != 1 or not np.isfinite(values).all():
                raise HumdexError(f"normalisation stats: {name} must be a list of finite numbers")
            if name.endswith("_std") and (values <= 0).any():
                raise HumdexError(f"normalisation stats: {name} must be positive")


def compute_stats(
    states: np.ndarray, actions: np.ndarray, std_floor: float = DEFAULT_STD_FLOOR, source: str = ""
) -> EmbodimentStats:
    """Stats over all frames given (N, state_dim) and (N, action_dim); std floored."""
    states = np.asarray(states, dtype=np.float64)
    actions = np.asarray(actions, dtype=np.float64)
    if len(states) == 0 or len(actions) == 0:
        raise HumdexError(f"cannot compute normalisation stats of {source or 'data'}: no frames")
    if not (np.isfinite(states).all() and np.isfinite(actions).all()):
        raise HumdexError(f"{source or 'data'}: state or action contains NaN/inf")
    return EmbodimentStats(
        state_mean=states.mean(0).tolist(),
        state_std=np.maximum(states.std(0), std_floor).tolist(),
        action_mean=actions.mean(0).tolist(),
        action_std=np.maximum(actions.std(0), std_floor).tolist(),
        source=source,
        frames=len(states),
    )


def stats_to_json(stats: dict[str, EmbodimentStats]) -> dict:
    return {name: asdict(s) for name, s in stats.items()}


def stats_from_json(data: dict) -> dict[str, EmbodimentStats]:
    return {name: EmbodimentStats(**fields) for name, fields in data.items()}


class Normalizer(nn.Module):
    """Stacked stats of several embodiments as buffers (E, D); samples pick theirs by index."""

    state_mean: torch.Tensor
    state_std: torch.Tensor
    action_mean: torch.Tensor
    action_std: torch.Tensor

    def __init__(self, stats: dict[str, EmbodimentStats]):
        super().__init__()
        if not stats:
            raise HumdexError("a policy needs normalisation stats of at least one embodiment")
        self.embodiments: list[str] = list(stats)
        self.stats = dict(stats)
        for field in ("state_mean", "state_std", "action_mean", "action_std"):
            rows = [getattr(s, field) for s in stats.values()]
            if len({len(r) for r in rows}) != 1:
                raise HumdexError(f"embodiments disagree on the size of {field}")
            self.register_buffer(field, torch.tensor(rows, dtype=torch.float32), persistent=False)

    def index(self, embodiment: str) -> int:
        """Row of `embodiment`; a clear error if the policy has no stats for it."""
        if embodiment not in self.embodiments:
            raise HumdexError(
                f"this policy has no normalisation stats for embodiment "
                f"{embodiment!r} (it has: {', '.join(self.embodiments)})"
            )
        return self.embodiments.index(embodiment)

    def normalize_state(self, state: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        return (state - self.state_mean[emb]) / self.state_std[emb]

    def normalize_action(self, action: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        """action (B, T, A) or (B, A); emb (B,) long."""
        mean, std = self.action_mean[emb], self.action_std[emb]
        if action.dim() == 3:
            mean, std = mean[:, None], std[:, None]
        return (action - mean) / std

    def unnormalize_action(self, action: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        mean, std = self.action_mean[emb], self.action_std[emb]
        if action.dim() == 3:
            mean, std = mean[:, None], std[:, None]
        return action * std + mean
