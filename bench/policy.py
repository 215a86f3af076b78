"""ACT benchmark: training speed (small config; the full config's forward+backward for
comparison), proof of learning on a dataset written through the project's exporter, and the
30 Hz deployment on the simulated robot. Prints ONE JSON line.

    python bench/policy.py            # everything (several minutes on a CPU)
    python bench/policy.py --quick    # fewer steps, for a smoke run
    python bench/policy.py --sim-data # learn on episodes recorded from the simulated robot

Learning data: synthetic episodes (tests/helpers.py's `synthetic_episodes`: a goal shown in
the image, a periodic motion, state = previous action) written as a recording in the episode
format, exported with `humdex.record.lerobot.export_lerobot` and read back with the training
loader, i.e. the same path as recorded robot data. With --sim-data the episodes are really
recorded: `humdex sim --no-policy` (kinematic, low CPU) + `humdex teleop --body synthetic` +
`humdex record --robot-data` over a private redis-server, then `humdex dataset export`.
Baselines measured in the same run: a constant-mean predictor (training-set mean action) for
the held-out replay error, the small config's step time for the full one, and the deployment at
normal priority for the SCHED_FIFO one.

Learning runs use LEARN_RECIPE (cosine lr decay, no dropout; see there), one per seed (each seed
its own train/held-out split and initialisation). On --sim-data they are state-only: the head
camera at 32x32 changed neither train nor validation L1 measurably and costs ~14x per step here.
The falls are reported two ways: from the initial loss (median of the first 10 steps) to the
last 5% of steps (`*_fall_from_initial_x`, what `targets_met` judges), and first 5% against last
5% (`*_fall_x`, the earlier definition: its "first" window slides past the fast first descent as
runs get longer, so it shrinks with more training). `learn_data_roughness_l1` is the actions'
frame-to-frame part that no smooth policy predicts, in the loss's units.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def _test_helpers():
    """tests/helpers.py: the synthetic ACT task the tests learn too (not part of the package)."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "tests" / "helpers.py"
    spec = importlib.util.spec_from_file_location("humdex_test_helpers", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _batch(cfg, b, gen):
    return {
        "state": torch.randn(b, cfg.state_dim, generator=gen),
        "action": torch.randn(b, cfg.chunk_size, cfg.action_dim, generator=gen),
        "action_is_pad": torch.zeros(b, cfg.chunk_size, dtype=torch.bool),
        "image": torch.randint(
            0, 256, (b, 3, cfg.image_height, cfg.image_width), dtype=torch.uint8, generator=gen
        ),
        "embodiment": torch.zeros(b, dtype=torch.long),
    }


def step_times(preset: str, steps: int, batch: int = 16, **overrides) -> list[float]:
    """Seconds per optimizer step (forward, backward, AdamW) of a preset on random data."""
    from humdex.policy.act.configuration_act import act_config
    from humdex.policy.act.modeling_act import ACTPolicy
    from humdex.policy.act.normalization import Normalizer, compute_stats

    cfg = act_config(preset, **overrides)
    rng = np.random.default_rng(0)
    stats = compute_stats(
        rng.normal(size=(32, cfg.state_dim)), rng.normal(size=(32, cfg.action_dim))
    )
    policy = ACTPolicy(cfg, Normalizer({"robot": stats})).train()
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-5, weight_decay=1e-4)
    gen = torch.Generator().manual_seed(0)
    data = _batch(cfg, batch, gen)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        loss, _ = policy(data)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
        opt.step()
        times.append(time.perf_counter() - t0)
    return times


#: The learning runs' recipe (tiny preset). The seed's `humdex train act` defaults (constant lr,
#: dropout 0.1) stay as they are; for a short proof on a CPU two changes matter, both measured
#: on the recorded sim data and on the synthetic episodes: a cosine decay of the lr to 0 (with an
#: L1 loss the gradient does not shrink near the optimum, so at a constant lr Adam keeps hopping
#: around it) and no dropout (it adds noise to the very training loss being measured). Synthetic
#: data, 1000 steps: L1 fall 4.1x (constant lr, dropout 0.1) -> 13.2x (cosine, no dropout).
#: Batch 64 (the HumDex paper's 16 stays the command's default): on the recorded data the L1 is near the
#: floor a single state frame allows (the next 10 actions are ambiguous from one frame: a larger
#: MLP on the same state stops at L1 0.083, at 0.047 when also given the velocity), and the
#: smaller gradient noise is what reaches it (3000 steps: L1 0.076 at batch 64, ~0.09 at 16).
LEARN_RECIPE = dict(
    preset="tiny",
    batch_size=64,
    lr=1e-3,
    lr_backbone=1e-4,
    lr_schedule="cosine",
    warmup_steps=100,
    val_fraction=0.15,
)
LEARN_MODEL = dict(dropout=0.0)


def learning(
    work: Path, steps: int, episodes: int, length: int, image: tuple[int, int] | None, seeds: int
) -> dict:
    """Train on synthetic episodes exported as a dataset; loss fall and held-out replay error."""
    helpers = _test_helpers()
    synthetic_episodes, write_recording = helpers.synthetic_episodes, helpers.write_recording
    from humdex.record.lerobot import export_lerobot

    source = synthetic_episodes(episodes, length, image_size=(96, 128), seed=7)
    write_recording(source, work / "recording")
    export_lerobot(work / "recording", work / "dataset", progress=False, log=lambda m: None)
    out = {
        "learn_data": "synthetic episodes written through the project's episode writer + "
        "LeRobot exporter (no simulated-robot recording)",
        "learn_episodes": episodes,
        "learn_frames_per_episode": length,
    }
    out.update(learn_over_seeds(work / "dataset", work / "run", steps, image, seeds))
    return out


def data_roughness(dataset: Path) -> float:
    """Mean |a_t - (a_(t-1) + a_(t+1)) / 2| in the loss's units (per-dimension std, floored):
    the frame-to-frame part of the actions that no smooth function of the observation predicts
    (sampling-phase and rate-limit steps of a 100 Hz operator read at 30 Hz). A floor for the L1."""
    from humdex.policy.act.data import load_lerobot_dataset
    from humdex.policy.act.normalization import compute_stats

    eps = load_lerobot_dataset(dataset, image_size=None).episodes
    stats = compute_stats(
        np.concatenate([e.states for e in eps]), np.concatenate([e.actions for e in eps])
    )
    std = np.asarray(stats.action_std)
    rough = [np.abs(e.actions[1:-1] - (e.actions[:-2] + e.actions[2:]) / 2) / std for e in eps]
    return float(np.concatenate(rough).mean())


def train_and_replay(
    dataset: Path, run: Path, steps: int, image: tuple[int, int] | None, seed: int = 0
) -> dict:
    """Train the tiny preset (LEARN_RECIPE) on `dataset`; training-loss fall (total and L1 alone)
    and the held-out episodes' replay L1 against the training-set mean action (same run's
    baseline). `image` None trains the state-only ACT (no camera)."""
    from humdex.policy.act.checkpoint import load_checkpoint
    from humdex.policy.act.data import load_lerobot_dataset
    from humdex.policy.act.train import TrainConfig, train

    model = dict(LEARN_MODEL)
    model.update(
        {"use_images": False}
        if image is None
        else {"image_height": image[0], "image_width": image[1]}
    )
    cfg = TrainConfig(
        dataset=str(dataset),
        out=str(run),
        model=model,
        steps=steps,
        val_every=max(steps // 4, 1),
        seed=seed,
        **LEARN_RECIPE,
    )
    t0 = time.perf_counter()
    result = train(cfg)
    train_s = time.perf_counter() - t0
    stage = result.stages[-1]
    l1, total = stage["train_l1"], stage["train_loss"]
    k = max(5, steps // 20)

    # held-out replay: every frame of the validation episodes, the first action of each chunk
    ckpt = load_checkpoint(result.best)
    loaded = load_lerobot_dataset(dataset, image_size=image)
    held = [loaded.episodes[i] for i in stage["val_episodes"]]
    train_eps = [loaded.episodes[i] for i in stage["train_episodes"]]
    mean_action = np.concatenate([e.actions for e in train_eps]).mean(0)
    errors, baseline = [], []
    for ep in held:
        state = torch.from_numpy(np.array(ep.states))  # copy: the array is read-only
        img = None
        if image is not None:
            img = torch.from_numpy(np.ascontiguousarray(ep.frames)).permute(0, 3, 1, 2)
        emb = torch.zeros(len(ep), dtype=torch.long)
        pred = ckpt.policy.predict_chunk(state, img, emb)[:, 0].numpy()
        errors.append(np.abs(pred - ep.actions).mean(1))
        baseline.append(np.abs(mean_action - ep.actions).mean(1))
    policy_err = float(np.concatenate(errors).mean())
    base_err = float(np.concatenate(baseline).mean())
    return {
        "seed": seed,
        "train_s": round(train_s, 1),
        "train_loss_first": round(statistics.median(total[:k]), 4),
        "train_loss_last": round(statistics.median(total[-k:]), 4),
        "train_loss_fall_x": round(statistics.median(total[:k]) / statistics.median(total[-k:]), 2),
        "train_loss_fall_from_initial_x": round(
            statistics.median(total[:10]) / statistics.median(total[-k:]), 2
        ),
        "train_l1_first": round(statistics.median(l1[:k]), 4),
        "train_l1_initial": round(statistics.median(l1[:10]), 4),
        "train_l1_last": round(statistics.median(l1[-k:]), 4),
        "train_l1_fall_x": round(statistics.median(l1[:k]) / statistics.median(l1[-k:]), 2),
        "train_l1_fall_from_initial_x": round(
            statistics.median(l1[:10]) / statistics.median(l1[-k:]), 2
        ),
        "heldout_episodes": len(held),
        "heldout_l1_policy": round(policy_err, 5),
        "heldout_l1_mean_baseline": round(base_err, 5),
        "heldout_baseline_over_policy_x": round(base_err / policy_err, 2),
    }


def learn_over_seeds(
    dataset: Path, run: Path, steps: int, image: tuple[int, int] | None, seeds: int
) -> dict:
    """train_and_replay once per seed (each seed: its own train/held-out split and
    initialisation); seed 0's numbers at the top level, every seed's and the spread below."""
    runs = [train_and_replay(dataset, run / f"seed{s}", steps, image, s) for s in range(seeds)]
    out = {
        "learn_preset": "tiny, "
        + ("state only (no camera)" if image is None else f"camera at {image[0]}x{image[1]}"),
        "learn_recipe": dict(LEARN_RECIPE, **LEARN_MODEL),
        "learn_steps": steps,
        "learn_train_s": runs[0]["train_s"],
    }
    out.update({k: v for k, v in runs[0].items() if k not in ("seed", "train_s")})
    out["learn_data_roughness_l1"] = round(data_roughness(dataset), 4)
    if seeds > 1:
        for key in (
            "train_l1_fall_x",
            "train_l1_fall_from_initial_x",
            "train_loss_fall_x",
            "heldout_baseline_over_policy_x",
        ):
            values = [r[key] for r in runs]
            out[f"{key}_over_seeds"] = {
                "median": round(statistics.median(values), 2),
                "min": min(values),
                "max": max(values),
                "all": values,
            }
        out["learn_seeds"] = seeds
    return out


def _humdex(*args: str, log: Path) -> subprocess.Popen:
    """One `humdex` CLI child, its output to `log` (read back when it fails)."""
    with open(log, "wb") as fh:
        return subprocess.Popen(
            [sys.executable, "-m", "humdex", *args],
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )


def _stop(proc: subprocess.Popen, grace_s: float = 5.0) -> None:
    """Terminate a child (SIGTERM lets the CLI print its summary), kill it if it lingers."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _wait_for(proc: subprocess.Popen, log: Path, text: str, timeout_s: float) -> None:
    """Block until `text` shows in a child's log; a clear error if it exits or stays silent."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in log.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    tail = log.read_text(errors="replace").strip().splitlines()[-3:]
    raise RuntimeError(f"{log.stem} never printed {text!r} (rc {proc.poll()}): {' | '.join(tail)}")


def record_sim_dataset(work: Path, episodes: int, episode_s: float) -> tuple[Path, dict]:
    """Record robot-data episodes from the simulated G1 (kinematic mode: low CPU) driven by the
    synthetic operator, over a private redis-server and camera port, then export them with
    `humdex dataset export`: the whole user path, each part its own process."""
    from _common import free_port, start_redis

    redis, url = start_redis(work)
    camera = f"tcp://127.0.0.1:{free_port()}"
    logs = {name: work / f"{name}.log" for name in ("sim", "teleop", "record")}
    children: list[subprocess.Popen] = []
    try:
        sim = _humdex(
            "sim",
            "--redis",
            url,
            "--camera",
            "160x120@30",
            "--camera-endpoint",
            camera,
            "--no-policy",
            log=logs["sim"],
        )
        children.append(sim)
        _wait_for(sim, logs["sim"], "serving on", 120)
        teleop = _humdex(
            "teleop",
            "--body",
            "synthetic",
            "--hands",
            "synthetic",
            "--robot",
            url,
            "--follow",
            log=logs["teleop"],
        )
        children.append(teleop)
        _wait_for(teleop, logs["teleop"], "following", 120)
        t0 = time.perf_counter()
        rec = _humdex(
            "record",
            "--robot-data",
            "--redis",
            url,
            "--camera",
            camera,
            "--out",
            str(work / "sim_recording"),
            "--keys",
            "none",
            "--quiet",
            "--episode-seconds",
            str(episode_s),
            "--episodes",
            str(episodes),
            log=logs["record"],
        )
        children.append(rec)
        rc = rec.wait(episodes * episode_s + 120)
        record_s = time.perf_counter() - t0
        if rc != 0:
            raise RuntimeError(
                f"humdex record failed (rc {rc}): "
                + logs["record"].read_text(errors="replace")[-300:]
            )
    finally:
        for proc in reversed(children):
            _stop(proc)
        _stop(redis)
    export = subprocess.run(
        [
            sys.executable,
            "-m",
            "humdex",
            "dataset",
            "export",
            str(work / "sim_recording"),
            "--out",
            str(work / "sim_dataset"),
            "--no-progress",
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    if export.returncode != 0:
        raise RuntimeError(f"humdex dataset export failed: {export.stderr.strip()[-300:]}")
    return work / "sim_dataset", {
        "learn_data": "recorded from the simulated G1 in kinematic mode (--no-policy: joints and "
        "root set from the command, low CPU) driven by the synthetic operator "
        "(body + hands) over a private redis-server, camera 160x120@30, "
        "exported with `humdex dataset export`",
        "learn_sim_mode": "kinematic",
        "learn_episodes_requested": episodes,
        "learn_episode_s": episode_s,
        "learn_record_wall_s": round(record_s, 1),
    }


def sim_learning(
    work: Path,
    steps: int,
    episodes: int,
    episode_s: float,
    image: tuple[int, int] | None,
    seeds: int,
) -> dict:
    """The learning target on data recorded from the simulated robot (see record_sim_dataset)."""
    from humdex.policy.act.data import load_lerobot_dataset

    dataset, out = record_sim_dataset(work, episodes, episode_s)
    eps = load_lerobot_dataset(dataset, image_size=None).episodes
    out["learn_episodes"] = len(eps)
    out["learn_frames"] = int(sum(len(e) for e in eps))
    out["learn_frames_per_episode"] = [len(e) for e in eps]
    out.update(learn_over_seeds(dataset, work / "sim_run", steps, image, seeds))
    return out


def deployment(work: Path, seconds: float, sim_nice: int = 0, realtime: int = 0) -> dict:
    """30 Hz deployment of a small-config policy (with images) on the simulated robot."""
    from humdex.policy.act.checkpoint import save_checkpoint
    from humdex.policy.act.configuration_act import act_config
    from humdex.policy.act.deploy import DeployConfig, deploy
    from humdex.policy.act.modeling_act import ACTPolicy
    from humdex.policy.act.normalization import Normalizer, compute_stats
    from humdex.robots import twist2 as tw

    cfg = act_config("small")
    rng = np.random.default_rng(0)
    idle = np.concatenate([tw.IDLE_COMMAND, np.zeros(40)])
    stats = compute_stats(rng.normal(size=(64, 71)) * 0.05, idle + rng.normal(size=(64, 75)) * 0.02)
    path = save_checkpoint(
        work / f"small_policy_rt{realtime}", ACTPolicy(cfg, Normalizer({"robot": stats}))
    )
    report = deploy(
        DeployConfig(
            policy=str(path),
            robot="sim",
            seconds=seconds,
            threads=1,
            start_timeout_s=120,
            sim_nice=sim_nice,
            realtime_priority=realtime,
        )
    )
    out = {f"deploy_{k}": v for k, v in report.items() if k not in ("policy", "embodiment")}
    out["deploy_sim_nice"] = sim_nice
    return out


#: What the normal-priority baseline run reports (the same deployment without SCHED_FIFO).
BASELINE_KEYS = (
    "period_jitter_ms_p50",
    "period_jitter_ms_p99",
    "send_period_jitter_ms_p99",
    "start_jitter_ms_p99",
    "missed_deadlines",
    "inference_ms_p50",
)


def deployments(work: Path, seconds: float, realtime: int) -> dict:
    """The deployment under SCHED_FIFO (loop thread and the sim's redis-server) and, in the same
    run, at normal priority as the baseline. On a CPU shared with other work the normal-priority
    jitter is the scheduler waking the loop late (start jitter) and the bus server's round trip;
    the simulator yields the CPU to the loop (niced: a real robot computes on its own machine)."""
    # a `nice`d bench would hand its niceness to the loop and skew the normal-priority baseline:
    # the deployment runs at the niceness a user starts it with (best effort: needs the privilege)
    niceness = os.getpriority(os.PRIO_PROCESS, 0)
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, 0)
    try:
        out = _deployments(work, seconds, realtime)
    finally:
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, 0, niceness)
    return out


def _deployments(work: Path, seconds: float, realtime: int) -> dict:
    out = deployment(work, seconds, sim_nice=10, realtime=realtime)
    out["deploy_loop_nice"] = os.getpriority(os.PRIO_PROCESS, 0)
    if out.get("deploy_realtime_priority"):
        base = deployment(work, seconds, sim_nice=10, realtime=0)
        out.update({f"deploy_normal_priority_{k}": base[f"deploy_{k}"] for k in BASELINE_KEYS})
        p99, base_p99 = out["deploy_period_jitter_ms_p99"], base["deploy_period_jitter_ms_p99"]
        if p99 and base_p99:
            out["deploy_normal_over_realtime_jitter_p99_x"] = round(base_p99 / p99, 2)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--skip-full", action="store_true", help="skip the 480x640 config")
    parser.add_argument("--learn-steps", type=int, default=None)
    parser.add_argument("--deploy-seconds", type=float, default=None)
    parser.add_argument(
        "--sim-data",
        action="store_true",
        help="learn on episodes recorded from the simulated robot (sim + synthetic "
        "teleop + recorder + export) instead of synthetic episodes",
    )
    parser.add_argument(
        "--sim-episodes",
        type=int,
        default=20,
        help="20 x 4 s covers the synthetic operator's 31.5 s program 2.5 times, "
        "so a held-out episode's motion also occurs in training",
    )
    parser.add_argument("--sim-episode-seconds", type=float, default=4.0)
    parser.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="learning runs, each its own split and initialisation "
        "(default 3 with --sim-data, 1 on the synthetic episodes)",
    )
    parser.add_argument(
        "--learn-camera",
        action="store_true",
        help="--sim-data: train with the head camera at 32x32 too (~14x slower "
        "per step here; it changed neither train nor val L1 measurably)",
    )
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=50,
        help="SCHED_FIFO priority of the deployment (0: normal scheduling only)",
    )
    args = parser.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(1)  # the learning runs and the step times: one core, as the others share
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out: dict = {
        "bench": "policy",
        "device": "cpu",
        "torch_threads": 1,
        "load_average_at_start": round(load, 2) if load is not None else None,
        "gpu": "none available here (CPU only)"
        if not torch.cuda.is_available()
        else torch.cuda.get_device_name(0),
        "cpu_count": os.cpu_count(),
    }
    small = step_times("small", 3 if args.quick else 6)[1:]
    out["small_step_s_median"] = round(statistics.median(small), 3)
    out["small_train_steps_per_s"] = round(1 / statistics.median(small), 3)
    if not args.skip_full:
        full = step_times("paper", 2)
        out["paper_fwd_bwd_step_s"] = round(full[-1], 2)
        out["paper_over_small_step_x"] = round(full[-1] / statistics.median(small), 1)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        seeds = args.seeds or (1 if args.quick or not args.sim_data else 3)
        if args.sim_data:
            # 2400 recorded frames: at batch 16 the tiny preset's L1 still fell up to ~4000 steps
            # (0.143 at 1000, 0.107 at 2000, 0.090 at 4000); at batch 64, 3000 steps reach 0.076
            steps = args.learn_steps or (100 if args.quick else 3000)
            out.update(
                sim_learning(
                    work,
                    steps,
                    args.sim_episodes,
                    args.sim_episode_seconds,
                    image=(32, 32) if args.learn_camera else None,
                    seeds=seeds,
                )
            )
        else:  # the synthetic task shows its goal only in the image: keep the camera
            steps = args.learn_steps or (60 if args.quick else 300)
            out.update(
                learning(
                    work,
                    steps,
                    episodes=8 if args.quick else 14,
                    length=60,
                    image=(32, 32),
                    seeds=seeds,
                )
            )
        out.update(
            deployments(
                work, args.deploy_seconds or (5 if args.quick else 20), args.realtime_priority
            )
        )

    def judged(key: str) -> float:  # the median over seeds where there are several
        return out.get(f"{key}_over_seeds", {}).get("median", out[key])

    # the falls are judged from the initial loss: the first-5%-window ratio shrinks the longer a
    # run is (its "first" window then lies past the fast first descent)
    out["targets_met"] = {
        "train_loss_fall_10x": out["train_loss_fall_from_initial_x"] >= 10,
        "train_l1_alone_fall_10x": judged("train_l1_fall_from_initial_x") >= 10,
        "heldout_beats_mean_5x": judged("heldout_baseline_over_policy_x") >= 5,
        "deploy_p99_jitter_le_5ms": (out.get("deploy_period_jitter_ms_p99") or 1e9) <= 5,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
