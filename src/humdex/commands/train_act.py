"""`humdex train act`: train an ACT policy (single stage, two-stage, or the Mix baseline)."""

from __future__ import annotations

import argparse

COMMAND = ("train", "act")
HELP = "train an ACT policy on LeRobot v3 datasets (single stage, two-stage human->robot, or mix)"

# ACTConfig fields exposed as flags (any other field: --set NAME=VALUE or a YAML --config).
_MODEL_FLAGS = {
    "chunk_size": int,
    "d_model": int,
    "n_heads": int,
    "dim_feedforward": int,
    "n_encoder_layers": int,
    "n_decoder_layers": int,
    "n_vae_encoder_layers": int,
    "image_height": int,
    "image_width": int,
    "latent_dim": int,
    "kl_weight": float,
    "dropout": float,
}


# Optimisation flags: (TrainConfig field, humdex.validate type, help); the config checks YAML too.
_OPTIMISATION_FLAGS = (
    ("batch_size", "positive_int", "samples per step (default 16)"),
    ("lr", "nonnegative_float", "AdamW learning rate of the transformer (default 2e-5)"),
    ("lr_backbone", "nonnegative_float", "learning rate of the ResNet backbone (default 1e-5)"),
    ("pretrain_lr", "nonnegative_float", "stage 1 learning rate (default: --lr)"),
    (
        "pretrain_lr_backbone",
        "nonnegative_float",
        "stage 1 backbone learning rate (default: --lr-backbone)",
    ),
    ("weight_decay", "nonnegative_float", "AdamW weight decay (default 1e-4)"),
    ("warmup_steps", "nonnegative_int", "linear learning-rate warm-up from 0 (default 0)"),
    ("grad_clip", "positive_float", "gradient norm clip (default 10)"),
    ("seed", "nonnegative_int", "random seed (default 0)"),
    (
        "val_fraction",
        "finite_float",
        "share of episodes held out for validation, 0 to <1 (default 0.1)",
    ),
    ("val_every", "positive_int", "steps between validations and `last` checkpoints (default 200)"),
    ("num_workers", "nonnegative_int", "DataLoader worker processes (default 0)"),
    (
        "state_noise_std",
        "nonnegative_float",
        "human stage: Gaussian noise on the normalised state (default 0)",
    ),
    ("state_dropout", "finite_float", "human stage: probability of zeroing the state (default 0)"),
)


def register(parser: argparse.ArgumentParser) -> None:
    from humdex import validate
    from humdex.validate import output_dir

    parser.epilog = (
        "examples:\n"
        "  humdex train act --dataset datasets/pick_bread --out runs/robot_only --steps 20000\n"
        "  humdex train act --pretrain datasets/pick_bread_human --dataset datasets/pick_bread"
        " --out runs/two_stage --pretrain-epochs 1000 --epochs 4000\n"
        "  humdex train act --mix datasets/pick_bread_human datasets/pick_bread --out runs/mix\n"
        "  torchrun --nproc-per-node 4 -m humdex train act ..."
    )
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    data = parser.add_argument_group("data")
    data.add_argument("--dataset", help="robot dataset (single stage, or stage 2 after --pretrain)")
    data.add_argument("--pretrain", metavar="HUMAN_DATASET", help="human dataset for stage 1")
    data.add_argument(
        "--mix", nargs="+", metavar="DATASET", help="Mix baseline: train on all at once"
    )
    data.add_argument(
        "--frame-cache",
        action="store_true",
        help="decode video into a memory-mapped file under OUT/cache (large datasets)",
    )
    parser.add_argument(
        "--out", required=True, type=output_dir, help="run folder (best/, last/, metrics.json, PNG)"
    )
    parser.add_argument("--config", help="YAML file of training options (flags override it)")
    parser.add_argument(
        "--preset",
        choices=("tiny", "small", "paper"),
        help="model size: tiny (tests, seconds on a CPU), small (a CPU), "
        "paper (the HumDex paper's ACT, a GPU; default)",
    )
    length = parser.add_argument_group("length")
    length.add_argument(
        "--steps", type=validate.positive_int, help="optimiser steps of the (last) stage"
    )
    length.add_argument(
        "--epochs",
        type=validate.positive_float,
        help="or its length in passes over the training frames",
    )
    length.add_argument(
        "--pretrain-steps", type=validate.positive_int, help="steps of stage 1 (human data)"
    )
    length.add_argument(
        "--pretrain-epochs", type=validate.positive_float, help="or its length in epochs"
    )
    opt = parser.add_argument_group("optimisation")
    for name, kind, text in _OPTIMISATION_FLAGS:
        opt.add_argument(
            "--" + name.replace("_", "-"), type=getattr(validate, kind), dest=name, help=text
        )
    opt.add_argument(
        "--lr-schedule",
        choices=("constant", "cosine"),
        dest="lr_schedule",
        help="constant (default, as in the HumDex paper) or cosine decay to 0 over each stage",
    )
    opt.add_argument("--device", help="auto (default), cpu, cuda, cuda:1")
    opt.add_argument("--no-amp", action="store_true", help="disable mixed precision on GPU")
    opt.add_argument(
        "--backbone-weights",
        help="torchvision resnet18 ImageNet weights (.safetensors or .pth state_dict)",
    )
    opt.add_argument("--init-from", help="initialise from a checkpoint folder (single stage)")
    opt.add_argument("--resume", action="store_true", help="continue from OUT's last checkpoints")
    model = parser.add_argument_group("model (over the preset)")
    for name, kind in _MODEL_FLAGS.items():
        model.add_argument(
            "--" + name.replace("_", "-"),
            type=kind,
            dest="model_" + name,
            help=f"ACTConfig.{name} (default: the preset's)",
        )
    model.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="any other ACTConfig field, e.g. --set use_vae=false",
    )


def _parse_set(items: list[str]) -> dict:
    import yaml

    from humdex.errors import ConfigError

    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects FIELD=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        out[key.strip()] = yaml.safe_load(value)
    return out


def run(args: argparse.Namespace) -> int:
    import torch

    from humdex.config import load_config
    from humdex.policy.act.train import TrainConfig, train

    model = {
        name: getattr(args, "model_" + name)
        for name in _MODEL_FLAGS
        if getattr(args, "model_" + name) is not None
    }
    model.update(_parse_set(args.set))
    overrides = {
        k: getattr(args, k)
        for k in (
            "dataset",
            "pretrain",
            "mix",
            "out",
            "preset",
            "steps",
            "epochs",
            "pretrain_steps",
            "pretrain_epochs",
            "batch_size",
            "lr",
            "lr_backbone",
            "pretrain_lr",
            "pretrain_lr_backbone",
            "weight_decay",
            "lr_schedule",
            "warmup_steps",
            "grad_clip",
            "seed",
            "val_fraction",
            "val_every",
            "num_workers",
            "state_noise_std",
            "state_dropout",
            "device",
            "backbone_weights",
            "init_from",
        )
    }
    if args.no_amp:
        overrides["amp"] = False
    if args.resume:
        overrides["resume"] = True
    if args.frame_cache:
        overrides["frame_cache"] = True
    cfg = load_config(TrainConfig, args.config, **overrides)
    if model:
        cfg = cfg.model_copy(update={"model": {**cfg.model, **model}})
    if not torch.cuda.is_available():
        torch.set_num_threads(max(1, torch.get_num_threads()))
    import os

    result = train(cfg)
    if os.environ.get("RANK", "0") != "0":  # torchrun: rank 0 reports
        return 0
    print(f"best policy: {result.best}")
    for stage in result.stages:
        val = (
            f", best val L1 {stage['best_val']:.4f} at step {stage['best_step']}"
            if stage.get("best_val") is not None
            else ""
        )
        print(f"  {stage['name']}: {stage['steps']} steps{val}")
    return 0
