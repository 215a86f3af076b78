"""ACT (Action Chunking with Transformers, Zhao et al. 2023) in LeRobot's layout.

`ACTModel` is the network on normalised tensors: a CVAE encoder over [CLS, state, action chunk]
gives a latent z (z = 0 at inference); the transformer encoder reads [z, state, image tokens] (the
ResNet-18 feature map, with a sinusoidal 2D positional embedding); the decoder turns learned
action queries into the chunk. `ACTPolicy` adds the per-embodiment normalisation and the loss (L1
on the chunk, masked by padding, plus KL weighted by `kl_weight`), and takes frames as uint8.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from humdex.policy.act.backbone import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    RESNET18_CHANNELS,
    ResNet18Backbone,
)
from humdex.policy.act.configuration_act import ACTConfig
from humdex.policy.act.normalization import Normalizer


def sinusoidal_table(length: int, dim: int) -> torch.Tensor:
    """(length, dim) fixed 1D sinusoidal positions (Vaswani et al.)."""
    position = torch.arange(length, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    table = torch.zeros(length, dim)
    table[:, 0::2] = torch.sin(position * freq)
    table[:, 1::2] = torch.cos(position * freq)[:, : dim // 2]
    return table


def sinusoidal_2d(height: int, width: int, dim: int, temperature: float = 10000.0) -> torch.Tensor:
    """(height*width, dim) 2D positions: half the channels encode y, half x (as in DETR)."""
    half = dim // 2
    y = torch.arange(1, height + 1, dtype=torch.float32) / (height + 1e-6) * 2 * math.pi
    x = torch.arange(1, width + 1, dtype=torch.float32) / (width + 1e-6) * 2 * math.pi
    dim_t = temperature ** (2 * (torch.arange(half, dtype=torch.float32) // 2) / half)

    def encode(values: torch.Tensor) -> torch.Tensor:
        angles = values[:, None] / dim_t
        return torch.stack((angles[:, 0::2].sin(), angles[:, 1::2].cos()), dim=2).flatten(1)

    pos_y = encode(y)[:, None, :].expand(height, width, half)
    pos_x = encode(x)[None, :, :].expand(height, width, half)
    pos = torch.cat((pos_y, pos_x), dim=2).reshape(height * width, 2 * half)
    if pos.shape[1] < dim:  # odd d_model: pad the last channel
        pos = F.pad(pos, (0, dim - pos.shape[1]))
    return pos


class _FeedForward(nn.Module):
    def __init__(self, cfg: ACTConfig):
        super().__init__()
        self.linear1 = nn.Linear(cfg.d_model, cfg.dim_feedforward)
        self.linear2 = nn.Linear(cfg.dim_feedforward, cfg.d_model)
        self.dropout = nn.Dropout(cfg.dropout)
        self.activation = F.relu if cfg.feedforward_activation == "relu" else F.gelu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.linear2(self.dropout(self.activation(self.linear1(x))))


class EncoderLayer(nn.Module):
    """Self-attention layer whose positions are added to queries and keys (not values), as DETR."""

    def __init__(self, cfg: ACTConfig):
        super().__init__()
        self.attn = nn.MultiheadAttention(
            cfg.d_model, cfg.n_heads, dropout=cfg.dropout, batch_first=True
        )
        self.ff = _FeedForward(cfg)
        self.norm1, self.norm2 = nn.LayerNorm(cfg.d_model), nn.LayerNorm(cfg.d_model)
        self.drop1, self.drop2 = nn.Dropout(cfg.dropout), nn.Dropout(cfg.dropout)
        self.pre_norm = cfg.pre_norm

    def forward(
        self,
        x: torch.Tensor,
        pos: torch.Tensor | None = None,
        key_padding_mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        h = self.norm1(x) if self.pre_norm else x
        qk = h if pos is None else h + pos
        x = x + self.drop1(
            self.attn(qk, qk, h, key_padding_mask=key_padding_mask, need_weights=False)[0]
        )
        if not self.pre_norm:
            x = self.norm1(x)
        h = self.norm2(x) if self.pre_norm else x
        x = x + self.drop2(self.ff(h))
        return x if self.pre_norm else self.norm2(x)


class Encoder(nn.Module):
    def __init__(self, cfg: ACTConfig, n_layers: int):
        super().__init__()
        self.layers = nn.ModuleList(EncoderLayer(cfg) for _ in range(n_layers))
        self.norm = nn.LayerNorm(cfg.d_model) if cfg.pre_norm else nn.Identity()

    def forward(self, x, pos=None, key_padding_mask=None):
        for layer in self.layers:
            x = layer(x, pos, key_padding_mask)
        return self.norm(x)


class DecoderLayer(nn.Module):
    """Self-attention over the action queries, then cross-attention to the encoder's tokens."""

    def __init__(self, cfg: ACTConfig):
        super().__init__()
        self.self_attn = nn.MultiheadAttention(
            cfg.d_model, cfg.n_heads, dropout=cfg.dropout, batch_first=True
        )
        self.cross_attn = nn.MultiheadAttention(
            cfg.d_model, cfg.n_heads, dropout=cfg.dropout, batch_first=True
        )
        self.ff = _FeedForward(cfg)
        self.norms = nn.ModuleList(nn.LayerNorm(cfg.d_model) for _ in range(3))
        self.drops = nn.ModuleList(nn.Dropout(cfg.dropout) for _ in range(3))
        self.pre_norm = cfg.pre_norm

    def _block(self, i: int, x: torch.Tensor, fn) -> torch.Tensor:
        if self.pre_norm:
            return x + self.drops[i](fn(self.norms[i](x)))
        return self.norms[i](x + self.drops[i](fn(x)))

    def forward(self, x, memory, query_pos, memory_pos):
        def self_attention(h):
            q = h + query_pos
            return self.self_attn(q, q, h, need_weights=False)[0]

        def cross_attention(h):
            return self.cross_attn(h + query_pos, memory + memory_pos, memory, need_weights=False)[
                0
            ]

        x = self._block(0, x, self_attention)
        x = self._block(1, x, cross_attention)
        return self._block(2, x, self.ff)


class Decoder(nn.Module):
    def __init__(self, cfg: ACTConfig):
        super().__init__()
        self.layers = nn.ModuleList(DecoderLayer(cfg) for _ in range(cfg.n_decoder_layers))
        self.norm = nn.LayerNorm(cfg.d_model)

    def forward(self, x, memory, query_pos, memory_pos):
        for layer in self.layers:
            x = layer(x, memory, query_pos, memory_pos)
        return self.norm(x)


class ACTModel(nn.Module):
    """The ACT network on normalised state/action and ImageNet-normalised float images."""

    vae_pos: torch.Tensor

    def __init__(self, cfg: ACTConfig):
        super().__init__()
        self.config = cfg
        d = cfg.d_model
        if cfg.use_vae:
            self.vae_encoder = Encoder(cfg, cfg.n_vae_encoder_layers)
            self.vae_cls = nn.Embedding(1, d)
            self.vae_state_proj = nn.Linear(cfg.state_dim, d)
            self.vae_action_proj = nn.Linear(cfg.action_dim, d)
            self.vae_latent_proj = nn.Linear(d, 2 * cfg.latent_dim)
            self.register_buffer(
                "vae_pos", sinusoidal_table(cfg.chunk_size + 2, d)[None], persistent=False
            )
        if cfg.use_images:
            self.backbone = ResNet18Backbone(cfg.replace_final_stride_with_dilation)
            self.image_proj = nn.Conv2d(RESNET18_CHANNELS, d, kernel_size=1)
        self.latent_proj = nn.Linear(cfg.latent_dim, d)
        self.state_proj = nn.Linear(cfg.state_dim, d)
        self.token_pos = nn.Embedding(2, d)  # learned positions of the latent and state tokens
        self.encoder = Encoder(cfg, cfg.n_encoder_layers)
        self.decoder = Decoder(cfg)
        self.query_pos = nn.Embedding(cfg.chunk_size, d)  # the learned action queries
        self.action_head = nn.Linear(d, cfg.action_dim)
        self._reset_transformer()

    def _reset_transformer(self) -> None:
        for module in (self.encoder, self.decoder):
            for p in module.parameters():
                if p.dim() > 1:
                    nn.init.xavier_uniform_(p)

    def encode_latent(
        self, state: torch.Tensor, action: torch.Tensor, action_is_pad: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu, log_sigma_x2) of q(z | state, chunk); padded actions are masked out of attention."""
        b = state.shape[0]
        tokens = torch.cat(
            [
                self.vae_cls.weight.expand(b, 1, -1),
                self.vae_state_proj(state)[:, None],
                self.vae_action_proj(action),
            ],
            dim=1,
        )
        mask = torch.cat(
            [torch.zeros(b, 2, dtype=torch.bool, device=state.device), action_is_pad], dim=1
        )
        out = self.vae_encoder(tokens, self.vae_pos[:, : tokens.shape[1]], mask)
        latent = self.vae_latent_proj(out[:, 0])
        return latent[:, : self.config.latent_dim], latent[:, self.config.latent_dim :]

    def forward(
        self,
        state: torch.Tensor,
        image: torch.Tensor | None = None,
        action: torch.Tensor | None = None,
        action_is_pad: torch.Tensor | None = None,
    ):
        """Chunk (B, chunk, action_dim) and (mu, log_sigma_x2), the latter None without a CVAE
        pass (inference, or no action given)."""
        cfg = self.config
        b = state.shape[0]
        if cfg.use_vae and action is not None:
            if action_is_pad is None:
                action_is_pad = torch.zeros(action.shape[:2], dtype=torch.bool, device=state.device)
            mu, log_sigma_x2 = self.encode_latent(state, action, action_is_pad)
            z = mu + (0.5 * log_sigma_x2).exp() * torch.randn_like(mu)
            posterior = (mu, log_sigma_x2)
        else:
            z = torch.zeros(b, cfg.latent_dim, device=state.device, dtype=state.dtype)
            posterior = None
        tokens = [self.latent_proj(z)[:, None], self.state_proj(state)[:, None]]
        pos = [self.token_pos.weight[None].expand(b, -1, -1)]
        if cfg.use_images:
            if image is None:
                raise ValueError("this ACT model needs an image")
            features = self.image_proj(self.backbone(image))  # (B, D, h, w)
            h, w = features.shape[-2:]
            tokens.append(features.flatten(2).transpose(1, 2))
            pos.append(sinusoidal_2d(h, w, cfg.d_model).to(features)[None].expand(b, -1, -1))
        tokens_t = torch.cat(tokens, dim=1)
        pos_t = torch.cat(pos, dim=1).to(tokens_t.dtype)
        memory = self.encoder(tokens_t, pos_t)
        query_pos = self.query_pos.weight[None].expand(b, -1, -1)
        out = self.decoder(torch.zeros_like(query_pos), memory, query_pos, pos_t)
        return self.action_head(out), posterior


class ACTPolicy(nn.Module):
    """ACTModel plus per-embodiment normalisation, image preprocessing and the training loss."""

    image_mean: torch.Tensor
    image_std: torch.Tensor

    def __init__(self, cfg: ACTConfig, normalizer: Normalizer):
        super().__init__()
        self.config = cfg
        self.model = ACTModel(cfg)
        self.normalizer = normalizer
        self.register_buffer(
            "image_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False
        )
        self.register_buffer(
            "image_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False
        )

    def preprocess_image(self, image: torch.Tensor) -> torch.Tensor:
        """uint8 (B, 3, H, W) -> float, resized to the configured size, ImageNet-normalised."""
        x = image.float() / 255.0 if image.dtype == torch.uint8 else image.float()
        size = (self.config.image_height, self.config.image_width)
        if tuple(x.shape[-2:]) != size:
            x = F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=True)
        return (x - self.image_mean) / self.image_std

    def _image(self, batch: dict) -> torch.Tensor | None:
        return self.preprocess_image(batch["image"]) if self.config.use_images else None

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Training loss of a batch: state (B, S), action (B, T, A), action_is_pad (B, T) bool,
        image uint8 (B, 3, H, W), embodiment (B,) long. Returns (loss, parts)."""
        emb = batch["embodiment"]
        state = self.normalizer.normalize_state(batch["state"], emb)
        action = self.normalizer.normalize_action(batch["action"], emb)
        is_pad = batch["action_is_pad"]
        pred, posterior = self.model(state, self._image(batch), action, is_pad)
        valid = (~is_pad).unsqueeze(-1).to(pred.dtype)
        l1 = ((pred - action).abs() * valid).sum() / (valid.sum() * pred.shape[-1]).clamp(min=1)
        parts = {"l1": l1}
        loss = l1
        if posterior is not None:
            mu, log_sigma_x2 = posterior
            kl = (-0.5 * (1 + log_sigma_x2 - mu.pow(2) - log_sigma_x2.exp())).sum(-1).mean()
            parts["kl"] = kl
            loss = l1 + self.config.kl_weight * kl
        return loss, parts

    @torch.no_grad()
    def inference_l1(self, batch: dict) -> torch.Tensor:
        """Masked L1 (normalised units) of the z = 0 prediction: the error deployment will see."""
        emb = batch["embodiment"]
        pred, _ = self.model(
            self.normalizer.normalize_state(batch["state"], emb), self._image(batch)
        )
        target = self.normalizer.normalize_action(batch["action"], emb)
        valid = (~batch["action_is_pad"]).unsqueeze(-1).to(pred.dtype)
        return ((pred - target).abs() * valid).sum() / (valid.sum() * pred.shape[-1]).clamp(min=1)

    @torch.no_grad()
    def predict_chunk(
        self, state: torch.Tensor, image: torch.Tensor | None, embodiment: torch.Tensor
    ) -> torch.Tensor:
        """Un-normalised action chunk (B, chunk, A) with z = 0."""
        norm_state = self.normalizer.normalize_state(state, embodiment)
        img = None
        if self.config.use_images:
            if image is None:
                raise ValueError("this policy was trained with images: pass one")
            img = self.preprocess_image(image)
        pred, _ = self.model(norm_state, img)
        return self.normalizer.unnormalize_action(pred, embodiment)
