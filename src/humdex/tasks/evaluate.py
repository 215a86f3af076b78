"""`humdex eval`: a policy in a task scene for N seeded trials, judged by the task's predicate.

Each trial resets the scene from its seed and runs the deployment's control path on the
simulated clock: the robot steps from an in-process bus at its control rate, and at 30 Hz of
simulated time the policy loop publishes the command it prepared, reads the robot state (and
the head camera), asks the policy for a chunk, combines chunks as `humdex deploy` does
(temporal ensembling or open-loop chunks) and passes the next action through the same safety
guard. Inference is synchronous on that clock (no latency), so a trial's outcome depends only on
its seed and the policy, never on the machine's load or on how trials are spread over worker
processes (each worker builds its own simulator; results are sorted by trial).

Policies (`load_policy`): an ACT checkpoint folder, `idle` (the teleop idle command: a
sanity check that must score 0) or `replay:EPISODE` (a recorded episode's actions, open loop, by
the simulated time of its frames: on the episode's own seed a check of the evaluation path).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humdex.errors import ConfigError

RATE_HZ = 30.0


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95% for z = 1.96); (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


# ------------------------------------------------------------------------------ policies


class IdlePolicy:
    """Outputs the teleop idle command (stand, hands open) forever."""

    use_images = False
    chunk_size = 1

    def __init__(self) -> None:
        from humdex.runtime.command import IDLE_BODY, OPEN_HAND

        self.action = np.concatenate([IDLE_BODY, OPEN_HAND, OPEN_HAND])[None]

    def predict(self, tick: int, t: float, state: np.ndarray, jpeg: bytes | None) -> np.ndarray:
        return self.action


class ReplayPolicy:
    """A recorded episode's 75-D actions played open loop: the chunk from the frame recorded at
    (or just before) the simulated time `t`; past the end, the last action."""

    use_images = False
    chunk_size = 30

    def __init__(self, episode_dir: str | Path) -> None:
        from humdex.record.episode import load_episode
        from humdex.record.lerobot import robot_action

        episode = load_episode(Path(episode_dir))
        self.actions = robot_action(episode)
        self.times = np.array([f["t_img"] for f in episode.frames], float) / 1000.0
        self.info = episode.info

    def predict(self, tick: int, t: float, state: np.ndarray, jpeg: bytes | None) -> np.ndarray:
        i = max(int(np.searchsorted(self.times, t + 1e-6, side="right")) - 1, 0)
        rows = np.arange(i, i + self.chunk_size).clip(max=len(self.actions) - 1)
        return self.actions[rows]


class ACTPolicy:
    """An ACT checkpoint through the deployment's forward pass (robot normalisation stats)."""

    def __init__(self, path: str | Path, device: str = "cpu") -> None:
        from humdex.policy.act.checkpoint import load_checkpoint
        from humdex.policy.act.deploy import AsyncPolicy, check_policy_shape

        ckpt = load_checkpoint(path, device)
        check_policy_shape(ckpt.policy.config)
        if ckpt.deploy_embodiment != "robot":
            raise ConfigError(
                f"this checkpoint has only {ckpt.deploy_embodiment!r} normalisation stats "
                "(a human-only stage); evaluate a robot-data checkpoint"
            )
        self.runner = AsyncPolicy(ckpt.policy, ckpt.policy.normalizer.index("robot"), device)
        self.use_images = ckpt.policy.config.use_images
        self.chunk_size = ckpt.policy.config.chunk_size

    def predict(self, tick: int, t: float, state: np.ndarray, jpeg: bytes | None) -> np.ndarray:
        from humdex.policy.act.deploy import Observation

        return self.runner.predict(Observation(tick, state, jpeg))

    def close(self) -> None:
        self.runner.close()


def load_policy(spec: str, device: str = "cpu"):
    """`idle`, `replay:EPISODE_DIR` or an ACT checkpoint folder (see the module docstring)."""
    from humdex.errors import HumdexError

    if spec == "idle":
        return IdlePolicy()
    if spec.startswith("replay:"):
        path = Path(spec[len("replay:") :])
        if not (path / "data.json").is_file():
            raise ConfigError(
                f"--policy replay: {path} is not a recorded episode folder (no data.json)"
            )
        return ReplayPolicy(path)
    if not Path(spec).is_dir():
        raise ConfigError(
            f"--policy: {spec} is not a checkpoint folder (nor idle or replay:EPISODE)"
        )
    try:
        return ACTPolicy(spec, device)
    except HumdexError as exc:
        raise ConfigError(str(exc)) from exc


# ------------------------------------------------------------------------------ one trial


@dataclass
class EvalSettings:
    """What every trial shares (sent to worker processes as is)."""

    task: str
    variant: str
    policy: str
    execution: str = "ensemble"
    time_limit_s: float | None = None  #: None: the task's own
    image_size: tuple[int, int] = (160, 120)
    video_dir: str | None = None


def run_trial(scene, policy, settings: EvalSettings, seed: int, video: bool = False) -> dict:
    """One seeded trial (see the module docstring); returns its outcome record."""
    from humdex.bus.inprocess import InProcessBus
    from humdex.frames import RobotCommand
    from humdex.policy.act.deploy import (
        DeployConfig,
        command_guard,
        make_combiner,
        safe_command,
        state_vector,
    )
    from humdex.record.recorder import _encode_jpeg
    from humdex.runtime.sim import SimRobotRunner
    from humdex.tasks.base import EpisodeMonitor
    from humdex.tasks.episode import _fell
    from humdex.tasks.render import SceneCameras

    task = scene.task
    params = scene.reset(settings.variant, seed)
    bus = InProcessBus()
    runner = SimRobotRunner(scene.robot, bus, realtime=False)
    combiner = make_combiner(
        DeployConfig(policy="-", execution=settings.execution), policy.chunk_size
    )
    guard = command_guard()
    monitor = EpisodeMonitor(task)
    cams = SceneCameras(scene.model, *settings.image_size) if (video or policy.use_images) else None
    writer = None
    period = 1.0 / RATE_HZ
    tick, outgoing, outcome, clamps, last_t = 0, None, None, 0, None
    try:
        while outcome is None:
            runner.step_once()
            t = scene.robot.sim_time
            outcome = monitor.update(
                task.judge(
                    task.observe(scene.model, scene.data, _fell(scene.robot)), monitor.reached
                ),
                t,
            )
            while outcome is None and t + 1e-9 >= tick * period:
                if outgoing is not None:  # the deadline's work: the command prepared last tick
                    bus.publish_command(RobotCommand(t, outgoing.body, dict(outgoing.hands)))
                vec = state_vector(bus.read_state())
                jpeg = _encode_jpeg(cams.head_image(scene.data), 90) if policy.use_images else None
                if settings.execution == "ensemble" or combiner.wants_plan(tick):
                    combiner.add(tick, policy.predict(tick, t, vec, jpeg))
                action = combiner.action(tick + 1)
                if action is not None:  # rate-limited over the real spacing of the 30 Hz ticks
                    safe = safe_command(guard, action, t - last_t if last_t is not None else period)
                    last_t = t
                    outgoing = safe if safe is not None else outgoing
                if video:
                    writer = writer or _video(settings, seed, cams)
                    writer.add(cams.side_by_side(scene.data))
                tick += 1
        clamps = guard.clamped_ticks
    finally:
        if writer is not None:
            writer.close()
        if cams is not None:
            cams.close()
    import hashlib

    digest = hashlib.sha1(scene.data.qpos.tobytes() + scene.data.qvel.tobytes()).hexdigest()[:16]
    return {
        "seed": seed,
        **outcome.as_dict(),
        "scene": params,
        "policy_ticks": tick,
        "clamped_ticks": clamps,
        "final_state_sha1": digest,
        **({"video": writer.path.name} if writer is not None else {}),
    }


def _video(settings: EvalSettings, seed: int, cams):
    from humdex.record.lerobot import _VideoFile

    w, h = cams.renderer.width * 2, cams.renderer.height
    return _VideoFile(
        Path(settings.video_dir) / f"trial_seed{seed}.mp4",
        int(RATE_HZ),
        w,
        h,
        "libx264",
        23,
        30,
        "veryfast",
    )


# ------------------------------------------------------------------------------ many trials

_WORKER: dict = {}


def _worker_init(settings: EvalSettings) -> None:
    import torch

    from humdex.tasks import get_task
    from humdex.tasks.episode import TaskScene

    torch.set_num_threads(1)
    task = get_task(settings.task)
    if settings.time_limit_s is not None:
        task.time_limit_s = settings.time_limit_s
    _WORKER.update(
        settings=settings, scene=TaskScene(task, camera=True), policy=load_policy(settings.policy)
    )


def _worker_trial(job: tuple[int, int, bool]) -> tuple[int, dict]:
    index, seed, video = job
    return index, run_trial(_WORKER["scene"], _WORKER["policy"], _WORKER["settings"], seed, video)


def evaluate(
    settings: EvalSettings, seeds: list[int], workers: int = 1, video_trials: int = 0, on_trial=None
) -> tuple[dict, list[dict]]:
    """Run the trials (in `workers` processes when > 1): their summary and the trial records
    in seed order; `on_trial(record)` as each one ends (in completion order)."""
    jobs = [(i, s, i < video_trials) for i, s in enumerate(seeds)]
    results: dict[int, dict] = {}
    if workers <= 1:
        _worker_init(settings)
        for job in jobs:
            index, record = _worker_trial(job)
            results[index] = record
            if on_trial is not None:
                on_trial(record)
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(
            min(workers, len(jobs)), _worker_init, (settings,)
        ) as pool:
            for index, record in pool.imap_unordered(_worker_trial, jobs):
                results[index] = record
                if on_trial is not None:
                    on_trial(record)
    trials = [results[i] for i in range(len(jobs))]
    return summary(settings, trials), trials


def summary(settings: EvalSettings, trials: list[dict]) -> dict:
    """Success rate with its 95% Wilson interval, sub-goal rates, failure reasons, the trials."""
    n = len(trials)
    ok = sum(t["success"] for t in trials)
    lo, hi = wilson_interval(ok, n)
    names = list(trials[0]["subgoals"]) if trials else []
    failures: dict[str, int] = {}
    for t in trials:
        if not t["success"]:
            failures[t["failure"]] = failures.get(t["failure"], 0) + 1
    return {
        "task": settings.task,
        "variant": settings.variant,
        "policy": settings.policy,
        "trials": n,
        "successes": ok,
        "success_rate": round(ok / n, 4) if n else None,
        "success_rate_ci95": [round(lo, 4), round(hi, 4)],
        "subgoal_rates": {k: round(sum(t["subgoals"][k] for t in trials) / n, 4) for k in names},
        "failures": failures,
        "outcomes": [{k: t[k] for k in ("seed", "success", "failure", "time_s")} for t in trials],
    }


def write_results(out: Path, result: dict, trials: list[dict]) -> None:
    """summary.json and trials.jsonl (one record per trial, in seed order) in `out`."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "trials.jsonl").write_text("".join(json.dumps(t) + "\n" for t in trials))
    (out / "summary.json").write_text(json.dumps(result, indent=1) + "\n")
