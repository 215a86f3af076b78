"""ACT configuration: one typed model for the architecture, with size presets.

Kept apart from the training options so a checkpoint's `config.json` fully describes the network
that its weights fit, whatever training recipe produced it.
"""

from __future__ import annotations

from typing import Literal

from pydantic import model_validator

from humdex.config import StrictModel
from humdex.errors import ConfigError
from humdex.layout import PolicyAction, PolicyState

#: Sizes of the project's LeRobot v3 datasets (see humdex.layout).
DEFAULT_STATE_DIM = PolicyState.DIM
DEFAULT_ACTION_DIM = PolicyAction.DIM


class ACTConfig(StrictModel):
    """Architecture of an ACT policy (field names follow LeRobot's `ACTConfig` where they exist)."""

    state_dim: int = DEFAULT_STATE_DIM
    action_dim: int = DEFAULT_ACTION_DIM
    chunk_size: int = 100
    #: Image fed to the backbone (frames of another size are resized on the device).
    image_height: int = 480
    image_width: int = 640
    use_images: bool = True
    #: Transformer.
    d_model: int = 512
    n_heads: int = 8
    dim_feedforward: int = 3200
    n_encoder_layers: int = 4
    #: The original ACT builds 7 decoder layers but reads only the first one's output, so the
    #: other 6 never receive gradients; 1 is what actually trains (LeRobot does the same).
    n_decoder_layers: int = 1
    dropout: float = 0.1
    pre_norm: bool = False
    feedforward_activation: Literal["relu", "gelu"] = "relu"
    #: CVAE encoder over [CLS, proprioception, action chunk]; z = 0 at inference.
    use_vae: bool = True
    latent_dim: int = 32
    n_vae_encoder_layers: int = 4
    kl_weight: float = 10.0
    #: Visual backbone (the project's ResNet-18 with frozen batch norm).
    replace_final_stride_with_dilation: bool = False

    @model_validator(mode="after")
    def _check(self) -> ACTConfig:
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model {self.d_model} is not divisible by n_heads {self.n_heads}")
        for name in (
            "state_dim",
            "action_dim",
            "chunk_size",
            "image_height",
            "image_width",
            "d_model",
            "n_heads",
            "dim_feedforward",
            "n_encoder_layers",
            "n_decoder_layers",
            "latent_dim",
            "n_vae_encoder_layers",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1")
        return self


#: Presets: tiny for tests, small for a CPU, paper as the HumDex paper's method.
PRESETS: dict[str, dict] = {
    "tiny": dict(
        d_model=64,
        n_heads=4,
        dim_feedforward=256,
        n_encoder_layers=1,
        n_decoder_layers=1,
        n_vae_encoder_layers=1,
        image_height=96,
        image_width=128,
        chunk_size=10,
    ),
    "small": dict(
        d_model=256,
        n_heads=8,
        dim_feedforward=1024,
        n_encoder_layers=2,
        n_decoder_layers=2,
        n_vae_encoder_layers=2,
        image_height=120,
        image_width=160,
        chunk_size=50,
    ),
    "paper": dict(
        d_model=512,
        n_heads=8,
        dim_feedforward=3200,
        n_encoder_layers=4,
        n_decoder_layers=1,
        n_vae_encoder_layers=4,
        image_height=480,
        image_width=640,
        chunk_size=200,
    ),
}


def act_config(preset: str = "paper", **overrides) -> ACTConfig:
    """An ACTConfig from a preset with any field overridden (None values are ignored)."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown ACT preset {preset!r}; choose one of {', '.join(PRESETS)}")
    fields = dict(PRESETS[preset])
    fields.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return ACTConfig.model_validate(fields)
    except Exception as exc:  # pydantic ValidationError: report its first problem on one line
        errors = getattr(exc, "errors", None)
        if errors:
            first = errors()[0]
            where = ".".join(str(p) for p in first["loc"]) or "config"
            raise ConfigError(f"ACT config: {where}: {first['msg']}") from exc
        raise ConfigError(f"ACT config: {exc}") from exc
