"""ACT model: shapes for the project's 71-D state / 75-D action, padding masks, loss terms."""

import numpy as np
import pytest
import torch

from humdex.errors import ConfigError
from humdex.policy.act.configuration_act import PRESETS, act_config
from humdex.policy.act.modeling_act import ACTPolicy, sinusoidal_2d
from humdex.policy.act.normalization import Normalizer, compute_stats

torch.set_num_threads(1)


def _policy(**overrides):
    cfg = act_config("tiny", image_height=32, image_width=32, **overrides)
    rng = np.random.default_rng(0)
    stats = compute_stats(
        rng.normal(size=(50, cfg.state_dim)), rng.normal(size=(50, cfg.action_dim))
    )
    return ACTPolicy(cfg, Normalizer({"robot": stats}))


def _batch(cfg, b=3, pad_from=None):
    g = torch.Generator().manual_seed(1)
    is_pad = torch.zeros(b, cfg.chunk_size, dtype=torch.bool)
    if pad_from is not None:
        is_pad[:, pad_from:] = True
    return {
        "state": torch.randn(b, cfg.state_dim, generator=g),
        "action": torch.randn(b, cfg.chunk_size, cfg.action_dim, generator=g),
        "action_is_pad": is_pad,
        "image": torch.randint(0, 256, (b, 3, 48, 40), dtype=torch.uint8, generator=g),
        "embodiment": torch.zeros(b, dtype=torch.long),
    }


def test_presets_match_the_issue():
    tiny, small, paper = (act_config(p) for p in ("tiny", "small", "paper"))
    assert (tiny.d_model, tiny.n_encoder_layers, tiny.n_decoder_layers, tiny.chunk_size) == (
        64,
        1,
        1,
        10,
    )
    assert (tiny.image_height, tiny.image_width) == (96, 128)
    assert (small.d_model, small.n_encoder_layers, small.n_decoder_layers) == (256, 2, 2)
    assert (small.image_height, small.image_width, small.chunk_size) == (120, 160, 50)
    assert (paper.d_model, paper.n_heads, paper.dim_feedforward, paper.n_encoder_layers) == (
        512,
        8,
        3200,
        4,
    )
    assert paper.latent_dim == 32 and paper.kl_weight == 10 and paper.n_decoder_layers == 1
    assert (paper.image_height, paper.image_width) == (480, 640)
    assert act_config("tiny", chunk_size=7).chunk_size == 7
    assert set(PRESETS) == {"tiny", "small", "paper"}
    with pytest.raises(ConfigError):
        act_config("huge")
    with pytest.raises(ConfigError, match="n_heads"):
        act_config("tiny", d_model=65)


def test_shapes_with_project_sizes_and_any_sizes():
    policy = _policy()
    cfg = policy.config
    loss, parts = policy(_batch(cfg))
    assert loss.ndim == 0 and torch.isfinite(loss) and set(parts) == {"l1", "kl"}
    loss.backward()
    assert policy.model.query_pos.weight.grad is not None
    policy.eval()
    b = _batch(cfg)
    chunk = policy.predict_chunk(b["state"], b["image"], b["embodiment"])
    assert chunk.shape == (3, cfg.chunk_size, 75)
    other = _policy(state_dim=5, action_dim=9, use_images=False)
    b = _batch(other.config, b=2)
    assert other(b)[0].ndim == 0
    assert other.eval().predict_chunk(b["state"], None, b["embodiment"]).shape == (2, 10, 9)


def test_inference_uses_z_zero_and_is_deterministic():
    policy = _policy().eval()
    b = _batch(policy.config)
    first = policy.predict_chunk(b["state"], b["image"], b["embodiment"])
    second = policy.predict_chunk(b["state"], b["image"], b["embodiment"])
    assert torch.equal(first, second)
    # a different image changes the output (the visual path is wired in)
    other = policy.predict_chunk(b["state"], 255 - b["image"], b["embodiment"])
    assert not torch.allclose(first, other)


def test_padded_actions_do_not_change_the_loss():
    policy = _policy().eval()  # dropout off; the CVAE sample still uses a seeded eps
    b = _batch(policy.config, pad_from=4)
    torch.manual_seed(0)
    loss_a, parts_a = policy(b)
    b2 = dict(b, action=b["action"].clone())
    b2["action"][:, 4:] = 1e3  # garbage where padded
    torch.manual_seed(0)
    loss_b, parts_b = policy(b2)
    assert torch.allclose(loss_a, loss_b) and torch.allclose(parts_a["kl"], parts_b["kl"])
    b3 = dict(b, action=b["action"].clone())
    b3["action"][:, 2] += 5.0  # a real action: the loss must see it
    torch.manual_seed(0)
    assert not torch.allclose(policy(b3)[0], loss_a)


def test_l1_is_mean_over_valid_entries_and_kl_weighted():
    policy = _policy(use_vae=False, use_images=False).eval()
    b = _batch(policy.config, pad_from=3)
    emb = b["embodiment"]
    pred = policy.model(policy.normalizer.normalize_state(b["state"], emb))[0]
    target = policy.normalizer.normalize_action(b["action"], emb)
    expected = (pred - target)[:, :3].abs().mean()
    loss, parts = policy(b)
    assert torch.allclose(loss, expected, atol=1e-6) and "kl" not in parts
    vae = _policy()
    _, parts = vae(_batch(vae.config))
    torch.manual_seed(0)
    loss, parts = vae(_batch(vae.config))
    assert torch.allclose(loss, parts["l1"] + 10.0 * parts["kl"])


def test_sinusoidal_2d_distinguishes_every_cell():
    pos = sinusoidal_2d(3, 4, 64)
    assert pos.shape == (12, 64)
    assert torch.cdist(pos, pos).fill_diagonal_(1.0).min() > 1e-3
