"""ACT training: a tiny overfit run, checkpoint round trip and resume, two-stage initialisation,
the Mix baseline's per-embodiment stats, and the CLI's one-line errors."""

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from helpers import synthetic_episodes
from humdex.config import load_config
from humdex.errors import ConfigError
from humdex.policy.act.checkpoint import load_checkpoint, load_training_state
from humdex.policy.act.configuration_act import act_config
from humdex.policy.act.modeling_act import ACTPolicy
from humdex.policy.act.normalization import Normalizer, compute_stats
from humdex.policy.act.train import TrainConfig, TrainingData, lr_factor, train

torch.set_num_threads(1)
TINY = {"image_height": 24, "image_width": 24}


def _cfg(tmp_path, name, **kw):
    base = dict(
        out=str(tmp_path / name),
        preset="tiny",
        model=TINY,
        batch_size=4,
        lr=1e-3,
        lr_backbone=1e-4,
        val_every=10,
        val_batches=2,
    )
    base.update(kw)
    return TrainConfig(**base)


def _metrics(out):
    return json.loads((out / "metrics.json").read_text())


def test_tiny_overfit_run_learns_and_writes_outputs(tmp_path):
    episodes = synthetic_episodes(1, 24, image_size=(24, 24), seed=3)
    result = train(
        _cfg(tmp_path, "overfit", steps=40, val_every=40, lr=2e-3), TrainingData(robot=episodes)
    )
    stage = _metrics(result.out)["stages"][0]
    l1 = stage["train_l1"]
    assert len(l1) == 40 and len(stage["train_loss"]) == 40
    assert np.median(l1[-10:]) < np.median(l1[:5]) / 3
    assert (result.out / "loss_curves.png").stat().st_size > 1000
    # the best checkpoint reproduces the training data better than predicting the mean
    ckpt = load_checkpoint(result.best)
    ep = episodes[0]
    state = torch.from_numpy(ep.states[:4])
    image = torch.from_numpy(ep.frames[:4]).permute(0, 3, 1, 2)
    chunk = ckpt.policy.predict_chunk(state, image, torch.zeros(4, dtype=torch.long)).numpy()
    target = np.stack([ep.actions[t : t + 10] for t in range(4)])
    assert np.abs(chunk - target).mean() < np.abs(ep.actions.mean(0) - target).mean()


def test_validation_runs_through_a_short_stage_and_best_is_the_real_best(tmp_path, capsys):
    episodes = synthetic_episodes(3, 24, image_size=(24, 24), seed=5)
    result = train(
        _cfg(tmp_path, "cadence", steps=30, val_every=None, lr=3e-3, val_fraction=0.34),
        TrainingData(robot=episodes),
    )
    stage = _metrics(result.out)["stages"][0]
    assert stage["val_every"] == 3  # 10 validations, not one at the last step
    assert [v["step"] for v in stage["val"]] == list(range(3, 31, 3))
    losses = [v["l1_inference"] for v in stage["val"]]
    best = stage["val"][int(np.argmin(losses))]["step"]
    assert stage["best_step"] == best and stage["best_val"] == min(losses)
    assert load_checkpoint(result.best).meta["step"] == best
    said = capsys.readouterr().out
    assert "backbone: random weights" in said and "--backbone-weights FILE" in said
    assert "backbone random too" in stage["init_from"]


def test_checkpoint_round_trip_and_resume(tmp_path):
    episodes = synthetic_episodes(3, 16, image_size=(24, 24))
    first = train(_cfg(tmp_path, "run", steps=6, val_every=3), TrainingData(robot=episodes))
    before = _metrics(first.out)["stages"][0]
    assert [v["step"] for v in before["val"]] == [3, 6]
    ckpt = load_checkpoint(first.out / "last")
    weights = load_file(str(first.out / "last" / "model.safetensors"))
    for key, value in ckpt.policy.model.state_dict().items():
        assert torch.equal(value, weights[key])
    assert ckpt.meta["step"] == 6 and ckpt.deploy_embodiment == "robot"
    assert ckpt.policy.config.chunk_size == 10 and ckpt.policy.config.image_height == 24
    stats = json.loads((first.out / "last" / "stats.json").read_text())["embodiments"]["robot"]
    assert np.allclose(ckpt.policy.normalizer.state_mean[0].numpy(), stats["state_mean"])

    resumed = train(
        _cfg(tmp_path, "run", steps=9, val_every=3, resume=True), TrainingData(robot=episodes)
    )
    after = _metrics(resumed.out)["stages"][0]
    assert len(after["train_loss"]) == 9
    assert after["train_loss"][:6] == before["train_loss"]
    assert [v["step"] for v in after["val"]] == [3, 6, 9]
    assert load_checkpoint(resumed.out / "last").meta["step"] == 9
    moved = load_file(str(resumed.out / "last" / "model.safetensors"))
    assert not torch.equal(moved["action_head.weight"], weights["action_head.weight"])


def test_lr_schedule_warms_up_decays_and_drives_the_optimizer(tmp_path):
    assert lr_factor(50, 100, "constant", 0) == 1.0
    assert lr_factor(5, 100, "constant", 10) == 0.5
    cosine = [lr_factor(s, 100, "cosine", 10) for s in range(1, 101)]
    assert cosine[:10] == [s / 10 for s in range(1, 11)]
    assert all(a > b for a, b in itertools.pairwise(cosine[9:]))  # strictly decaying after warm-up
    assert 0 < cosine[-1] < 1e-3  # the last step still moves
    # the run's optimizer follows it (the saved state holds the last step's lr), per group
    cfg = _cfg(
        tmp_path,
        "cos",
        steps=6,
        val_every=6,
        lr=1e-3,
        lr_backbone=1e-4,
        lr_schedule="cosine",
        warmup_steps=2,
    )
    result = train(cfg, TrainingData(robot=synthetic_episodes(2, 12, image_size=(24, 24))))
    groups = load_training_state(result.out / "last")["optimizer"]["param_groups"]
    factor = lr_factor(6, 6, "cosine", 2)
    assert 0 < factor < 0.2
    assert [g["lr"] for g in groups] == pytest.approx([1e-3 * factor, 1e-4 * factor])
    with pytest.raises(ConfigError, match="warmup_steps"):
        load_config(TrainConfig, None, warmup_steps=-1)


def test_stage_two_starts_from_stage_one_weights_with_robot_stats(tmp_path):
    human = synthetic_episodes(2, 16, image_size=(24, 24), embodiment="human", seed=1)
    for ep in human:  # a different embodiment: offset scale, so its stats differ
        ep.actions = ep.actions * 3 + 1
        ep.states = ep.states * 3 + 1
    robot = synthetic_episodes(2, 16, image_size=(24, 24), seed=2)
    # stage 1 trains; stage 2 with lr 0 must keep exactly stage 1's best weights
    cfg = _cfg(
        tmp_path,
        "two",
        pretrain_steps=4,
        steps=2,
        lr=0.0,
        lr_backbone=0.0,
        weight_decay=0.0,
        pretrain_lr=1e-3,
        pretrain_lr_backbone=1e-4,
    )
    with pytest.raises(ConfigError):
        train(_cfg(tmp_path, "bad", steps=2), TrainingData(human=human))
    with pytest.raises(ConfigError, match="pretrain"):
        train(_cfg(tmp_path, "bad2", steps=2), TrainingData(robot=robot, human=human))
    result = train(cfg, TrainingData(robot=robot, human=human))
    stage1 = load_file(str(result.out / "stage1" / "best" / "model.safetensors"))
    stage2 = load_file(str(result.best / "model.safetensors"))
    assert stage1.keys() == stage2.keys()
    assert all(torch.equal(stage1[k], stage2[k]) for k in stage1)
    torch.manual_seed(cfg.seed)  # what a fresh stage-2 initialisation would have been
    fresh = ACTPolicy(
        act_config("tiny", **TINY),
        Normalizer({"robot": compute_stats(robot[0].states, robot[0].actions)}),
    ).model.state_dict()
    assert not torch.equal(fresh["action_head.weight"], stage2["action_head.weight"])
    s1, s2 = load_checkpoint(result.out / "stage1" / "best"), load_checkpoint(result.best)
    assert s1.policy.normalizer.embodiments == ["human"]
    assert s2.policy.normalizer.embodiments == ["robot"] and s2.deploy_embodiment == "robot"
    assert s2.meta["init_from"].endswith("stage1/best")
    robot_mean = np.concatenate([ep.actions for ep in robot]).mean(0)
    human_mean = np.concatenate([ep.actions for ep in human]).mean(0)
    stage2_mean = s2.policy.normalizer.action_mean[0].numpy()
    # stats from the robot training split only (one episode is held out)
    assert np.abs(stage2_mean - robot_mean).max() < np.abs(stage2_mean - human_mean).max()
    names = [s["name"] for s in _metrics(result.out)["stages"]]
    assert names == ["stage1_human", "stage2_robot"]


def test_mix_keeps_stats_per_embodiment(tmp_path):
    human = synthetic_episodes(3, 12, image_size=None, embodiment="human", seed=1)
    for ep in human:
        ep.actions = ep.actions + 5
    robot = synthetic_episodes(3, 12, image_size=None, seed=2)
    cfg = _cfg(tmp_path, "mix", steps=3, model={"use_images": False}, val_fraction=0.0)
    result = train(cfg, TrainingData(mix=human + robot))
    ckpt = load_checkpoint(result.best)
    norm = ckpt.policy.normalizer
    assert norm.embodiments == ["human", "robot"] and ckpt.deploy_embodiment == "robot"
    means = norm.action_mean.numpy()
    assert np.allclose(means[0], np.concatenate([e.actions for e in human]).mean(0), atol=1e-4)
    assert np.allclose(means[1], np.concatenate([e.actions for e in robot]).mean(0), atol=1e-4)


def test_cli_reports_bad_arguments_in_one_line(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "humdex",
            "train",
            "act",
            "--out",
            str(tmp_path / "r"),
            "--pretrain",
            str(tmp_path),
            "--steps",
            "1",
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "humdex: error: --pretrain needs --dataset (the robot data of stage 2)"
    ]
