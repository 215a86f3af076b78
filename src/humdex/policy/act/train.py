"""ACT training: single stage, the HumDex paper's two stages (human pretraining, robot fine-tuning), or
the Mix baseline; on CPU, one GPU, or several through torchrun (DistributedDataParallel).

Normalisation between stages (the explicit choice): every stage computes its stats on its own
training data, per embodiment. Stage 1 normalises human data by human stats; stage 2 starts from
stage 1's weights but recomputes stats on the robot data and stores only those, so the deployed
policy sees robot inputs scaled by robot stats. The checkpoint's `config.json` records which
stats (embodiment, dataset, frame count) and which initial weights each stage used. Mix keeps
one set of stats per embodiment and normalises every sample by its own.

Outputs in OUT: `best/` and `last/` checkpoints (stage 1 under `OUT/stage1/`), `metrics.json`
(per-step training loss, validation losses), `loss_curves.png`.
"""

from __future__ import annotations

import json
import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import torch
from pydantic import Field, NonNegativeInt, PositiveInt
from torch.utils.data import DataLoader, RandomSampler
from torch.utils.data.distributed import DistributedSampler

from humdex.config import StrictModel
from humdex.errors import ConfigError
from humdex.policy.act.checkpoint import load_training_state, load_weights_into, save_checkpoint
from humdex.policy.act.configuration_act import ACTConfig, act_config
from humdex.policy.act.data import (
    ChunkDataset,
    DatasetError,
    Episode,
    dataset_embodiment,
    load_lerobot_dataset,
    split_by_episode,
)
from humdex.policy.act.modeling_act import ACTPolicy
from humdex.policy.act.normalization import (
    DEFAULT_STD_FLOOR,
    EmbodimentStats,
    Normalizer,
    compute_stats,
)
from humdex.validate import check_torch_device, check_writable_dir

#: Finite numbers > 0 and >= 0: a NaN learning rate or a zero batch fails before any work.
_Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
_NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class TrainConfig(StrictModel):
    """Everything `humdex train act` can set (YAML via --config, or flags)."""

    dataset: str | None = None  # robot data (single stage, or stage 2)
    pretrain: str | None = None  # human data for stage 1
    mix: list[str] | None = None  # Mix baseline: train on all at once
    out: str = "runs/act"
    preset: Literal["tiny", "small", "paper"] = "paper"
    model: dict = Field(default_factory=dict)  # any ACTConfig field, over the preset
    steps: PositiveInt | None = None
    epochs: _Positive | None = None
    pretrain_steps: PositiveInt | None = None
    pretrain_epochs: _Positive | None = None
    batch_size: PositiveInt = 16
    lr: _NonNegative = 2e-5
    lr_backbone: _NonNegative = 1e-5
    pretrain_lr: _NonNegative | None = None  # stage 1 learning rates (default: lr, lr_backbone)
    pretrain_lr_backbone: _NonNegative | None = None
    weight_decay: _NonNegative = 1e-4
    #: "constant" is the HumDex paper's ACT recipe. "cosine" decays every group's lr to 0 over the stage:
    #: with an L1 loss the gradient's size does not shrink near the optimum, so at a constant lr
    #: Adam keeps jumping around it and the training L1 stalls; the decay lets it settle.
    lr_schedule: Literal["constant", "cosine"] = "constant"
    warmup_steps: NonNegativeInt = 0  # linear warm-up from 0 (both schedules)
    grad_clip: _Positive = 10.0
    amp: bool = True  # mixed precision, on GPU only
    seed: int = 0
    val_fraction: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.1
    #: steps between validations (and `last` checkpoints); None: `auto_val_every`, at least
    #: VALIDATIONS_PER_STAGE per stage, so `best` is a real choice even in a short run
    val_every: PositiveInt | None = None
    val_batches: PositiveInt = 20  # cap on validation batches
    num_workers: NonNegativeInt = 0
    device: str = "auto"
    std_floor: _Positive = DEFAULT_STD_FLOOR
    state_noise_std: _NonNegative = (
        0.0  # human stage only: copycat countermeasures, off as in the HumDex paper
    )
    state_dropout: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.0
    backbone_weights: str | None = None  # torchvision-format ImageNet resnet18 file
    frame_cache: bool = False  # decode video into a memory-mapped file under OUT/cache
    resume: bool = False
    init_from: str | None = None  # start from a checkpoint's weights (any single stage)


VALIDATIONS_PER_STAGE = 10
MAX_VAL_EVERY = 200


def auto_val_every(total_steps: int) -> int:
    """Validation cadence of a stage: every 200 steps, or often enough for 10 validations."""
    return max(1, min(MAX_VAL_EVERY, total_steps // VALIDATIONS_PER_STAGE))


RANDOM_BACKBONE = (
    "backbone: random weights (no pretrained weights are downloaded); pass "
    "--backbone-weights FILE, torchvision's resnet18 ImageNet state dict "
    "(.safetensors or .pth), to start from ImageNet features"
)


@dataclass
class Stage:
    """One training stage: its episodes, where it writes, how long it runs."""

    name: str
    episodes: list[Episode]
    out: Path
    steps: int | None
    epochs: float | None
    init_from: Path | None = None
    human_noise: bool = False
    lr: float | None = None  # overrides of the run's learning rates
    lr_backbone: float | None = None


@dataclass
class TrainResult:
    out: Path
    best: Path
    stages: list[dict] = field(default_factory=list)


# --------------------------------------------------------------------------- distributed helpers


@dataclass
class Runtime:
    device: torch.device
    rank: int = 0
    world: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0


def _runtime(device: str) -> Runtime:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1:
        import torch.distributed as dist

        local = int(os.environ.get("LOCAL_RANK", "0"))
        cuda = torch.cuda.is_available() and device != "cpu"
        if not dist.is_initialized():
            dist.init_process_group("nccl" if cuda else "gloo")
        dev = torch.device(f"cuda:{local}") if cuda else torch.device("cpu")
        if cuda:
            torch.cuda.set_device(dev)
        return Runtime(dev, dist.get_rank(), world)
    check_torch_device(device)
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    return Runtime(torch.device(device))


def _mean_across_ranks(value: float, rt: Runtime) -> float:
    if rt.world == 1:
        return value
    import torch.distributed as dist

    t = torch.tensor([value], device=rt.device)
    dist.all_reduce(t)
    return float(t.item()) / rt.world


def _barrier(rt: Runtime) -> None:
    if rt.world > 1:
        import torch.distributed as dist

        dist.barrier()


# --------------------------------------------------------------------------- data


def _load(
    path: str, role_default: str, cfg: ACTConfig, out: Path, frame_cache: bool
) -> list[Episode]:
    size = (cfg.image_height, cfg.image_width) if cfg.use_images else None
    emb = dataset_embodiment(path, role_default)
    return load_lerobot_dataset(
        path, size, embodiment=emb, cache_dir=out / "cache" if frame_cache else None
    ).episodes


def _stats_per_embodiment(episodes: list[Episode], floor: float) -> dict[str, EmbodimentStats]:
    stats = {}
    for emb in sorted({ep.embodiment for ep in episodes}, key=lambda e: (e != "human", e)):
        own = [ep for ep in episodes if ep.embodiment == emb]
        sources = sorted({ep.source or "in-memory" for ep in own})
        stats[emb] = compute_stats(
            np.concatenate([ep.states for ep in own]),
            np.concatenate([ep.actions for ep in own]),
            floor,
            source=", ".join(sources),
        )
    return stats


def _check_dims(episodes: list[Episode], cfg: ACTConfig) -> None:
    for ep in episodes:
        if ep.states.shape[1] != cfg.state_dim or ep.actions.shape[1] != cfg.action_dim:
            raise DatasetError(
                f"{ep.source or 'episode'} {ep.index}: state/action sizes "
                f"{ep.states.shape[1]}/{ep.actions.shape[1]} differ from the policy's "
                f"{cfg.state_dim}/{cfg.action_dim}"
            )


def _loader(dataset: ChunkDataset, cfg: TrainConfig, rt: Runtime, seed: int, shuffle: bool):
    g = torch.Generator().manual_seed(seed)
    if rt.world > 1:
        sampler = DistributedSampler(dataset, rt.world, rt.rank, shuffle=shuffle, seed=seed)
    elif shuffle:
        sampler = RandomSampler(dataset, generator=g)
    else:
        sampler = None
    return DataLoader(
        dataset,
        batch_size=cfg.batch_size,
        sampler=sampler,
        shuffle=False,
        num_workers=cfg.num_workers,
        drop_last=False,
        generator=g,
        pin_memory=rt.device.type == "cuda",
        persistent_workers=cfg.num_workers > 0,
    )


def _batches(loader: DataLoader):
    """Endless stream of batches; reshuffles each pass (the DistributedSampler via set_epoch)."""
    epoch = 0
    while True:
        if isinstance(loader.sampler, DistributedSampler):
            loader.sampler.set_epoch(epoch)
        yield from loader
        epoch += 1


def _to(batch: dict, device: torch.device) -> dict:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


# --------------------------------------------------------------------------- one stage


def _optimizer(policy: ACTPolicy, cfg: TrainConfig, stage: Stage) -> torch.optim.Optimizer:
    """AdamW with the backbone in its own group (ACT: 1e-5 against 2e-5 for the rest)."""
    lr = cfg.lr if stage.lr is None else stage.lr
    lr_backbone = cfg.lr_backbone if stage.lr_backbone is None else stage.lr_backbone
    backbone, rest = [], []
    for name, p in policy.named_parameters():
        if p.requires_grad:
            (backbone if name.startswith("model.backbone.") else rest).append(p)
    groups = [{"params": rest, "lr": lr}]
    if backbone:
        groups.append({"params": backbone, "lr": lr_backbone})
    return torch.optim.AdamW(groups, lr=lr, weight_decay=cfg.weight_decay)


@torch.no_grad()
def evaluate(policy: ACTPolicy, loader: DataLoader, device: torch.device, max_batches: int) -> dict:
    """Validation: the training loss (with the CVAE posterior) and the z = 0 L1 deployment sees."""
    was_training = policy.training
    policy.eval()
    totals = {"loss": 0.0, "l1": 0.0, "kl": 0.0, "l1_inference": 0.0}
    n = 0
    for i, batch in enumerate(loader):
        if i >= max_batches:
            break
        batch = _to(batch, device)
        loss, parts = policy(batch)
        totals["loss"] += float(loss)
        totals["l1"] += float(parts["l1"])
        totals["kl"] += float(parts.get("kl", 0.0))
        totals["l1_inference"] += float(policy.inference_l1(batch))
        n += 1
    policy.train(was_training)
    return {k: v / max(n, 1) for k, v in totals.items()}


def lr_factor(step: int, total_steps: int, schedule: str, warmup_steps: int) -> float:
    """Multiplier of the base learning rates at optimizer step `step` (1-based). A pure function
    of the step, so a resumed run continues the same schedule."""
    if warmup_steps > 0 and step <= warmup_steps:
        return step / warmup_steps
    if schedule == "constant":
        return 1.0
    # the last step still moves (progress < 1): a step at lr 0 would be wasted
    progress = min(1.0, (step - warmup_steps) / max(1, total_steps - warmup_steps + 1))
    return 0.5 * (1.0 + math.cos(math.pi * progress))


def _stage_steps(stage: Stage, n_items: int, cfg: TrainConfig, rt: Runtime) -> int:
    if stage.steps is not None:
        return int(stage.steps)
    epochs = stage.epochs if stage.epochs is not None else 1.0
    per_epoch = math.ceil(n_items / (cfg.batch_size * rt.world))
    return max(1, round(epochs * per_epoch))


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def run_stage(
    stage: Stage, act: ACTConfig, cfg: TrainConfig, rt: Runtime, meta: dict, metrics: dict
) -> dict:
    """Train one stage; returns its metrics entry. Writes best/ and last/ under stage.out."""
    from tqdm import tqdm

    _seed_everything(cfg.seed + rt.rank)
    train_eps, val_eps = split_by_episode(stage.episodes, cfg.val_fraction, cfg.seed)
    _check_dims(stage.episodes, act)
    stats = _stats_per_embodiment(train_eps, cfg.std_floor)
    embodiments = list(stats)
    noise = stage.human_noise and (cfg.state_noise_std > 0 or cfg.state_dropout > 0)
    train_ds = ChunkDataset(
        train_eps,
        act.chunk_size,
        embodiments,
        act.use_images,
        cfg.state_noise_std if noise else 0.0,
        cfg.state_dropout if noise else 0.0,
        stats,
    )
    val_ds = ChunkDataset(val_eps, act.chunk_size, embodiments, act.use_images) if val_eps else None

    policy = ACTPolicy(act, Normalizer(stats))
    init_note = "random"
    if stage.init_from is not None:
        load_weights_into(policy, stage.init_from)
        init_note = str(stage.init_from)
    elif cfg.backbone_weights and act.use_images:
        from humdex.policy.act.backbone import load_torchvision_weights

        report = load_torchvision_weights(policy.model.backbone, cfg.backbone_weights)
        init_note = f"random, backbone from {report.summary()}"
        if rt.main:
            print(f"backbone: {report.summary()}")
    elif act.use_images:
        init_note = "random, backbone random too (no --backbone-weights)"
        if rt.main:
            print(f"{stage.name}: {RANDOM_BACKBONE}")
    policy.to(rt.device).train()
    optimizer = _optimizer(policy, cfg, stage)
    base_lrs = [g["lr"] for g in optimizer.param_groups]  # before a resume overwrites them
    total_steps = _stage_steps(stage, len(train_ds), cfg, rt)
    val_every = cfg.val_every or auto_val_every(total_steps)
    entry = {
        "name": stage.name,
        "steps": total_steps,
        "val_every": val_every,
        "train_loss": [],
        "train_l1": [],
        "val": [],
        "best_val": None,
        "best_step": None,
        "init_from": init_note,
        "stats": {e: {"source": s.source, "frames": s.frames} for e, s in stats.items()},
        "train_episodes": [ep.index for ep in train_eps],
        "val_episodes": [ep.index for ep in val_eps],
    }
    start = 0
    state = load_training_state(stage.out / "last") if cfg.resume else None
    if state is not None and state.get("stage") == stage.name:
        load_weights_into(policy, stage.out / "last")
        optimizer.load_state_dict(state["optimizer"])
        torch.set_rng_state(state["rng"])
        start = int(state["step"])
        entry = json.loads(bytes(state["metrics"].tolist()).decode())
        entry["steps"] = total_steps
        if rt.main:
            print(
                f"{stage.name}: resuming at step {start}/{total_steps}"
                + (" (already finished)" if start >= total_steps else "")
            )
    model: torch.nn.Module = policy
    if rt.world > 1:
        model = torch.nn.parallel.DistributedDataParallel(
            policy, device_ids=[rt.device.index] if rt.device.type == "cuda" else None
        )
    use_amp = cfg.amp and rt.device.type == "cuda"
    amp_dtype = torch.bfloat16 if use_amp and torch.cuda.is_bf16_supported() else torch.float16
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp and amp_dtype == torch.float16)
    stage_meta = dict(meta, stage=stage.name, stats_choice=entry["stats"], init_from=init_note)
    deploy_emb = "robot" if "robot" in stats else embodiments[0]

    def save(kind: str, step: int) -> None:
        training_state = None
        if kind == "last":
            blob = torch.tensor(list(json.dumps(entry).encode()), dtype=torch.uint8)
            training_state = {
                "stage": stage.name,
                "step": step,
                "optimizer": optimizer.state_dict(),
                "rng": torch.get_rng_state(),
                "metrics": blob,
            }
        save_checkpoint(
            stage.out / kind, policy, dict(stage_meta, step=step), deploy_emb, training_state
        )

    def validate(step: int) -> None:
        if val_ds is None:
            return
        result = evaluate(
            policy,
            _loader(val_ds, cfg, Runtime(rt.device), cfg.seed, False),
            rt.device,
            cfg.val_batches,
        )
        entry["val"].append(dict(step=step, **result))
        if entry["best_val"] is None or result["l1_inference"] < entry["best_val"]:
            entry["best_val"], entry["best_step"] = result["l1_inference"], step
            save("best", step)

    batches = _batches(_loader(train_ds, cfg, rt, cfg.seed + start, True))
    bar = tqdm(total=total_steps, initial=start, desc=stage.name, unit="step", disable=not rt.main)
    t0 = time.perf_counter()
    for step in range(start + 1, total_steps + 1):
        batch = _to(next(batches), rt.device)
        factor = lr_factor(step, total_steps, cfg.lr_schedule, cfg.warmup_steps)
        for group, base in zip(optimizer.param_groups, base_lrs, strict=True):
            group["lr"] = base * factor
        with torch.autocast(rt.device.type, dtype=amp_dtype, enabled=use_amp):
            loss, parts = model(batch)
        optimizer.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.unscale_(optimizer)
        torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.grad_clip)
        scaler.step(optimizer)
        scaler.update()
        loss_value = _mean_across_ranks(float(loss.detach()), rt)
        if not math.isfinite(loss_value):
            raise ConfigError(
                f"{stage.name}: training loss became {loss_value} at step {step} "
                "(lower --lr, or check the data)"
            )
        entry["train_loss"].append(loss_value)
        entry["train_l1"].append(_mean_across_ranks(float(parts["l1"].detach()), rt))
        bar.update(1)
        bar.set_postfix(loss=f"{loss_value:.4f}")
        if rt.main and (step % val_every == 0 or step == total_steps):
            validate(step)
            save("last", step)
            _write_metrics(Path(cfg.out), metrics, entry)
        if step % val_every == 0:
            _barrier(rt)
    bar.close()
    entry["seconds"] = entry.get("seconds", 0.0) + time.perf_counter() - t0
    if rt.main:
        if val_ds is None:  # no held-out episode: the last weights are the best we know
            save("best", total_steps)
            entry["best_step"] = total_steps
        _write_metrics(Path(cfg.out), metrics, entry)
    _barrier(rt)
    return entry


def _write_metrics(out: Path, metrics: dict, entry: dict) -> None:
    stages = [s for s in metrics["stages"] if s["name"] != entry["name"]] + [entry]
    metrics["stages"] = stages
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "metrics.json.tmp"
    tmp.write_text(json.dumps(metrics))
    os.replace(tmp, out / "metrics.json")


def plot_loss_curves(metrics: dict, path: Path) -> None:
    """Training loss (and its moving median) with validation points, one panel per stage."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = metrics["stages"]
    fig, axes = plt.subplots(1, len(stages), figsize=(6 * len(stages), 4), squeeze=False)
    for ax, s in zip(axes[0], stages, strict=True):
        steps = np.arange(1, len(s["train_loss"]) + 1)
        ax.plot(steps, s["train_loss"], alpha=0.3, label="train loss")
        ax.plot(steps, s["train_l1"], alpha=0.6, label="train L1")
        if s["val"]:
            ax.plot(
                [v["step"] for v in s["val"]],
                [v["l1_inference"] for v in s["val"]],
                "o-",
                label="val L1 (z=0)",
            )
        if s.get("best_val") is not None:
            ax.plot(
                [s["best_step"]],
                [s["best_val"]],
                "*",
                markersize=14,
                color="black",
                label=f"best/ (step {s['best_step']})",
            )
        ax.set_yscale("log")
        ax.set_xlabel("step")
        ax.set_title(s["name"])
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# --------------------------------------------------------------------------- the whole run


@dataclass
class TrainingData:
    """Episodes given in memory (tests, benchmarks) instead of dataset paths."""

    robot: list[Episode] | None = None
    human: list[Episode] | None = None
    mix: list[Episode] | None = None


def _act_config(cfg: TrainConfig, episodes: list[Episode]) -> ACTConfig:
    fields = dict(cfg.model)
    fields.setdefault("state_dim", int(episodes[0].states.shape[1]))
    fields.setdefault("action_dim", int(episodes[0].actions.shape[1]))
    return act_config(cfg.preset, **fields)


def plan_stages(
    cfg: TrainConfig, data: TrainingData | None, out: Path
) -> tuple[list[Stage], ACTConfig]:
    """Which stages to run, on which episodes (loading datasets from disk when not given)."""
    given = [
        bool(cfg.dataset or (data and data.robot)),
        bool(cfg.pretrain or (data and data.human)),
        bool(cfg.mix or (data and data.mix)),
    ]
    if given[2] and (given[0] or given[1]):
        raise ConfigError(
            "--mix trains on all datasets at once: do not combine it with --dataset or --pretrain"
        )
    if not any(given):
        raise ConfigError(
            "nothing to train on: give --dataset, --pretrain with --dataset, or --mix"
        )
    if given[1] and not given[0]:
        raise ConfigError("--pretrain needs --dataset (the robot data of stage 2)")
    if cfg.init_from and given[1]:
        raise ConfigError("--init-from and --pretrain both set initial weights: choose one")
    probe = act_config(
        cfg.preset, **{k: v for k, v in cfg.model.items() if k not in ("state_dim", "action_dim")}
    )

    def load(path, role):
        return _load(path, role, probe, out, cfg.frame_cache)

    if given[2]:
        if data and data.mix:
            episodes = data.mix
        else:
            if len(cfg.mix) < 2:
                raise ConfigError("--mix needs two or more datasets (human and robot)")
            episodes = [
                ep
                for path in cfg.mix
                for ep in load(path, "human" if "human" in Path(path).name else "robot")
            ]
        act = _act_config(cfg, episodes)
        return [Stage("mix", episodes, out, cfg.steps, cfg.epochs)], act
    robot = data.robot if data and data.robot else load(cfg.dataset, "robot")
    act = _act_config(cfg, robot)
    init = Path(cfg.init_from) if cfg.init_from else None
    if not given[1]:
        return [Stage("robot", robot, out, cfg.steps, cfg.epochs, init_from=init)], act
    human = data.human if data and data.human else load(cfg.pretrain, "human")
    if not (cfg.pretrain_steps or cfg.pretrain_epochs):
        raise ConfigError("two-stage training needs --pretrain-epochs or --pretrain-steps")
    stage1 = Stage(
        "stage1_human",
        human,
        out / "stage1",
        cfg.pretrain_steps,
        cfg.pretrain_epochs,
        human_noise=True,
        lr=cfg.pretrain_lr,
        lr_backbone=cfg.pretrain_lr_backbone,
    )
    stage2 = Stage(
        "stage2_robot", robot, out, cfg.steps, cfg.epochs, init_from=out / "stage1" / "best"
    )
    return [stage1, stage2], act


def train(cfg: TrainConfig, data: TrainingData | None = None) -> TrainResult:
    """Run every stage of `cfg` and return where the best policy is."""
    if cfg.steps is None and cfg.epochs is None:
        raise ConfigError("give --steps or --epochs")
    out = check_writable_dir(cfg.out)
    rt = _runtime(cfg.device)
    stages, act = plan_stages(cfg, data, out)
    metrics: dict = {
        "config": cfg.model_dump(mode="json"),
        "act": act.model_dump(mode="json"),
        "stages": [],
    }
    if cfg.resume and (out / "metrics.json").is_file():
        metrics["stages"] = json.loads((out / "metrics.json").read_text()).get("stages", [])
    meta = {"preset": cfg.preset, "seed": cfg.seed, "world_size": rt.world}
    for stage in stages:
        run_stage(stage, act, cfg, rt, meta, metrics)
    if rt.main:
        plot_loss_curves(metrics, out / "loss_curves.png")
    if rt.world > 1:
        import torch.distributed as dist

        dist.destroy_process_group()
    return TrainResult(out=out, best=out / "best", stages=metrics["stages"])


__all__ = [
    "TrainConfig",
    "TrainResult",
    "TrainingData",
    "evaluate",
    "lr_factor",
    "plot_loss_curves",
    "train",
]
