"""Deploy an ACT policy in place of the operator: a 30 Hz loop on the same bus keys as teleop.

Each tick (deadline schedule, never `sleep(1/fps)`) the loop first publishes the command it
prepared in the previous tick (the 35-D body command and both 20-D hand targets: one bus write is
all that happens at the deadline), then takes in the chunks that have come back, reads the robot
state, hands the newest observation to the inference process, and prepares the next tick's
command: the action from the chunks in hand, through the teleop safety guard (joint/hand limits,
rate limits, finite values). Inference is
asynchronous: a forward pass slower than a period only delays when new chunks arrive, never the
30 Hz output. Chunks are combined by ACT's temporal ensembling (weights exp(-k i), i = 0 the
oldest prediction) or executed open loop with re-planning every `replan_every` ticks.

Start/hold/stop by the recorder's keys (r = start/hold, q = stop; the scheme's e-stop keys,
space and e, hold) when an input is given; holding republishes the last safe command. A stale robot state (older than
`state_timeout_s`) also holds. Works against `--robot sim` (the MuJoCo G1 in this process) or
any Redis bus (`redis://...`), e.g. a real robot's, unchanged.
"""

from __future__ import annotations

import contextlib
import os
import queue
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field

from humdex.bus import keys
from humdex.config import StrictModel
from humdex.errors import HumdexError
from humdex.layout import BodyState, PolicyAction, PolicyState
from humdex.realtime import enter_fifo, is_fifo, leave_fifo, set_fifo

DEFAULT_CAMERA = "tcp://127.0.0.1:5555"


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class DeployError(HumdexError):
    """Deployment cannot start or lost its inputs."""


class DeployConfig(StrictModel):
    """Settings of `humdex deploy`."""

    policy: str
    robot: str = "sim"  # "sim" or a Redis URL (redis://[:password@]host:port/db)
    robot_key: str = keys.ROBOT_KEY
    seconds: float = Field(60.0, gt=0, allow_inf_nan=False)
    rate_hz: float = Field(30.0, gt=0, le=1000, allow_inf_nan=False)
    execution: Literal["ensemble", "chunk"] = "ensemble"
    ensemble_k: float = Field(0.01, ge=0, allow_inf_nan=False)  # ACT's ensembling weight exp(-k i)
    replan_every: int | None = Field(
        None, ge=1
    )  # chunk mode: ticks per re-plan (default: chunk size)
    camera: str = DEFAULT_CAMERA  # ZMQ JPEG stream (TWIST2 format)
    embodiment: str | None = None  # stats to use; default: the checkpoint's deploy choice
    device: str = "cpu"
    threads: int = Field(1, ge=1)  # torch threads for inference (leave cores to the loop)
    #: where inference runs: a child process (no GIL shared with the 30 Hz loop) or a thread
    inference: Literal["process", "thread"] = "process"
    #: OS niceness added to the inference thread: on a shared CPU the 30 Hz loop must win the
    #: core when its deadline comes; a forward pass can wait.
    background_nice: int = 10
    state_timeout_s: float = 0.2
    camera_timeout_s: float = 0.5  # an older camera frame also holds (frozen stream)
    start_timeout_s: float = 20.0
    input: Literal["none", "keyboard"] = "none"  # "none": run at once
    sim_mode: Literal["auto", "policy", "kinematic"] = "auto"
    sim_camera: str = "160x120@30"  # head camera of --robot sim when the policy uses images
    video: str | None = None  # rollout video: the head camera frames, to this .mp4
    #: niceness of the --robot sim child (and its camera renderer): a real robot computes on its
    #: own machine; sharing this CPU, the simulator can yield to the 30 Hz loop
    sim_nice: int = 0
    #: SCHED_FIFO priority (1-99) for the loop thread (and one below it for the private
    #: redis-server of --robot sim) where the OS allows it (root or CAP_SYS_NICE); 0 leaves normal
    #: scheduling. The report says whether it took effect. On a CPU shared with other work the
    #: period jitter is the scheduler's wake-up delay of the loop and of the bus server, which
    #: only a priority removes (measured in bench/policy.py).
    realtime_priority: int = Field(0, ge=0, le=99)


# --------------------------------------------------------------------------- chunk combination


class TemporalEnsembler:
    """ACT's temporal ensembling: the action for tick t averages every chunk that covers t,
    weighted exp(-k i) with i = 0 for the oldest chunk (older predictions weigh more)."""

    def __init__(self, k: float = 0.01):
        self.k = k
        self.chunks: deque[tuple[int, np.ndarray]] = deque()

    def add(self, start_tick: int, chunk: np.ndarray) -> None:
        self.chunks.append((start_tick, np.asarray(chunk, dtype=np.float64)))

    def action(self, tick: int) -> np.ndarray | None:
        while self.chunks and self.chunks[0][0] + len(self.chunks[0][1]) <= tick:
            self.chunks.popleft()  # ended before this tick
        rows = [c[tick - s] for s, c in self.chunks if s <= tick < s + len(c)]
        if not rows:
            return None
        weights = np.exp(-self.k * np.arange(len(rows)))
        return (weights[:, None] * np.stack(rows)).sum(0) / weights.sum()


class ChunkPlayer:
    """Open-loop chunk execution: the newest chunk plays from its start tick; a new one is
    wanted every `replan_every` ticks; past its end the last action is held."""

    def __init__(self, replan_every: int):
        self.replan_every = max(1, int(replan_every))
        self.start: int | None = None
        self.chunk: np.ndarray | None = None

    def add(self, start_tick: int, chunk: np.ndarray) -> None:
        if self.start is None or start_tick > self.start:
            self.start, self.chunk = start_tick, np.asarray(chunk, dtype=np.float64)

    def action(self, tick: int) -> np.ndarray | None:
        if self.chunk is None or tick < self.start:
            return None
        return self.chunk[min(tick - self.start, len(self.chunk) - 1)]

    def wants_plan(self, tick: int) -> bool:
        return self.start is None or tick - self.start >= self.replan_every


# --------------------------------------------------------------------------- inference thread


@dataclass
class Observation:
    tick: int
    state: np.ndarray  # (state_dim,) float32
    jpeg: bytes | None = None  # decoded and resized in the inference thread


@dataclass
class Prediction:
    tick: int
    chunk: np.ndarray  # (chunk, action_dim)
    latency_ms: float


class AsyncPolicy:
    """Runs the policy in its own thread on the newest observation (a one-slot mailbox: an
    observation that waited while a forward pass ran is replaced, never queued)."""

    def __init__(
        self, policy, embodiment_index: int, device: str = "cpu", threads: int = 1, nice: int = 0
    ):
        import torch

        self.nice = nice
        self.torch = torch
        self.policy = policy
        self.device = torch.device(device)
        self.emb = torch.tensor([embodiment_index], dtype=torch.long, device=self.device)
        self.threads = threads
        self._pending: Observation | None = None
        self._cv = threading.Condition()
        self._results: queue.SimpleQueue[Prediction] = queue.SimpleQueue()
        self._stop = False
        self.error: str | None = None
        self.busy = False
        self._thread = threading.Thread(target=self._run, name="act-inference", daemon=True)
        self._thread.start()

    def submit(self, obs: Observation) -> None:
        with self._cv:
            self._pending = obs
            self._cv.notify()

    def results(self) -> list[Prediction]:
        out = []
        while True:
            try:
                out.append(self._results.get_nowait())
            except queue.Empty:
                return out

    def _image(self, jpeg: bytes):
        from humdex.bus.camera import decode_jpeg

        cfg = self.policy.config
        rgb = decode_jpeg(jpeg)
        x = self.torch.from_numpy(np.array(rgb)).permute(2, 0, 1)[None].to(self.device)
        if tuple(x.shape[-2:]) != (cfg.image_height, cfg.image_width):
            x = (
                self.torch.nn.functional.interpolate(
                    x.float(),
                    size=(cfg.image_height, cfg.image_width),
                    mode="bilinear",
                    antialias=True,
                    align_corners=False,
                )
                .round()
                .clamp(0, 255)
                .to(self.torch.uint8)
            )
        return x

    def predict(self, obs: Observation) -> np.ndarray:
        """One forward pass (also usable synchronously, e.g. by the benchmark)."""
        torch = self.torch
        state = torch.from_numpy(np.asarray(obs.state, dtype=np.float32))[None].to(self.device)
        image = self._image(obs.jpeg) if self.policy.config.use_images else None
        chunk = self.policy.predict_chunk(state, image, self.emb)[0]
        return chunk.float().cpu().numpy()

    def _run(self) -> None:
        self.torch.set_num_threads(self.threads)
        if self.nice > 0 and hasattr(os, "setpriority"):
            # Linux: a thread is a task with its own niceness (best effort: needs the privilege)
            with contextlib.suppress(OSError):
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self.nice)
        while True:
            with self._cv:
                while self._pending is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                obs, self._pending = self._pending, None
                self.busy = True
            t0 = time.perf_counter()
            try:
                chunk = self.predict(obs)
            except Exception as exc:  # noqa: BLE001 - reported by the loop, which then holds
                self.error = f"{type(exc).__name__}: {exc}"
                self.busy = False
                return
            self.busy = False
            self._results.put(Prediction(obs.tick, chunk, (time.perf_counter() - t0) * 1000))

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(5)


def _inference_process(
    conn, policy_dir: str, embodiment: str, device: str, threads: int, nice: int
) -> None:
    """Child side of ProcessPolicy: load the checkpoint, answer observations until told to stop."""
    try:
        if nice > 0:
            os.nice(nice)
        from humdex.policy.act.checkpoint import load_checkpoint

        ckpt = load_checkpoint(policy_dir, device)
        worker = AsyncPolicy.__new__(AsyncPolicy)  # reuse predict() without starting a thread
        import torch

        torch.set_num_threads(threads)
        worker.torch, worker.policy, worker.device = torch, ckpt.policy, torch.device(device)
        worker.emb = torch.tensor([ckpt.policy.normalizer.index(embodiment)], device=worker.device)
        conn.send(("ready", None))
        while True:
            obs = conn.recv()
            if obs is None:
                return
            t0 = time.perf_counter()
            chunk = worker.predict(obs)
            conn.send(("chunk", Prediction(obs.tick, chunk, (time.perf_counter() - t0) * 1000)))
    except (EOFError, KeyboardInterrupt):
        return
    except Exception as exc:  # noqa: BLE001 - sent to the loop, which stops with one line
        with contextlib.suppress(OSError, EOFError):
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class ProcessPolicy:
    """The policy in a child process, with AsyncPolicy's interface: the 30 Hz loop shares no GIL
    with a forward pass, and at most one observation is in flight (submitted only when idle)."""

    def __init__(
        self,
        policy_dir: str,
        embodiment: str,
        device: str = "cpu",
        threads: int = 1,
        nice: int = 0,
        start_timeout_s: float = 60.0,
    ):
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_inference_process,
            name="act-inference",
            daemon=True,
            args=(child, str(policy_dir), embodiment, device, threads, nice),
        )
        self._proc.start()
        child.close()
        self.error: str | None = None
        self.busy = False
        if not self._conn.poll(start_timeout_s):
            self.close()
            raise DeployError(f"the inference process did not start within {start_timeout_s:.0f} s")
        try:
            kind, payload = self._conn.recv()
        except (EOFError, OSError):
            kind, payload = "error", f"it exited with code {self._proc.exitcode}"
        if kind != "ready":
            self.close()
            raise DeployError(f"the inference process failed: {payload}")

    def submit(self, obs: Observation) -> None:
        if not self.busy:
            self._conn.send(obs)
            self.busy = True

    def results(self) -> list[Prediction]:
        out = []
        try:
            while self._conn.poll():
                kind, payload = self._conn.recv()
                self.busy = False
                if kind == "chunk":
                    out.append(payload)
                else:
                    self.error = payload
        except (EOFError, OSError):
            self.error = self.error or "the inference process exited"
        return out

    def close(self) -> None:
        with contextlib.suppress(OSError, EOFError, BrokenPipeError):
            self._conn.send(None)
        self._proc.join(5)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(2)
        self._conn.close()


# --------------------------------------------------------------------------- the loop


def state_vector(state, sides=keys.SIDES) -> np.ndarray | None:
    """The policy's 71-D state from a RobotState (None when a hand state is missing)."""
    parts = [np.asarray(state.body)[BodyState.POLICY]]
    for side in sides:
        if side not in state.hands:
            return None
        parts.append(np.asarray(state.hands[side]))
    return np.concatenate(parts).astype(np.float32)


def check_policy_shape(act_config) -> None:
    """The robot's policy vectors are 71-D states and 75-D actions; anything else is refused."""
    if (act_config.state_dim, act_config.action_dim) != (PolicyState.DIM, PolicyAction.DIM):
        raise DeployError(
            f"this policy maps {act_config.state_dim}-D states to "
            f"{act_config.action_dim}-D actions; the robot needs 71 -> 75"
        )


def command_guard():
    """The safety guard (joint and hand limits, rate limits, finite values) a policy's actions
    pass through, as the operator's commands do."""
    from humdex.assets.g1 import g1_joint_limits
    from humdex.runtime.guard import CommandGuard, SafetyConfig, hand_limits

    lo, hi = g1_joint_limits()
    hl = hand_limits()
    return CommandGuard(SafetyConfig(), lo, hi, *(hl if hl is not None else (None, None)))


def make_combiner(config: DeployConfig, chunk_size: int):
    """Temporal ensembling or open-loop chunks, as `config.execution` says."""
    if config.execution == "ensemble":
        return TemporalEnsembler(config.ensemble_k)
    return ChunkPlayer(config.replan_every or chunk_size)


def safe_command(guard, action: np.ndarray, dt: float):
    """A 75-D action as a Command through `guard` (None: not finite, keep the last)."""
    from humdex.runtime.command import Command

    cmd = Command(
        action[PolicyAction.BODY].copy(),
        {s: action[sl].copy() for s, sl in PolicyAction.HANDS.items()},
    )
    return guard.apply(cmd, dt)


@dataclass
class DeployStats:
    ticks: int = 0
    published: int = 0
    held_ticks: int = 0
    stale_state_ticks: int = 0
    stale_camera_ticks: int = 0
    waiting_ticks: int = 0
    rejected_nonfinite: int = 0
    predictions: int = 0
    missed_deadlines: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    publish_times: list[float] = field(default_factory=list)  # bus write acknowledged
    send_times: list[float] = field(default_factory=list)  # bus write issued
    start_jitter_ms: list[float] = field(default_factory=list)

    def report(self, rate_hz: float, guard=None) -> dict:
        def deviation(times):
            period = np.diff(times) * 1000 if len(times) > 1 else np.zeros(0)
            return period, np.abs(period - 1000.0 / rate_hz)

        def pct(values, q):
            return round(float(np.percentile(values, q)), 3) if len(values) else None

        period, dev = deviation(self.publish_times)
        send_dev = deviation(self.send_times)[1]

        return {
            "ticks": self.ticks,
            "published": self.published,
            "predictions": self.predictions,
            "inference_ms_p50": pct(self.latencies_ms, 50),
            "inference_ms_p99": pct(self.latencies_ms, 99),
            "period_ms_p50": pct(period, 50),
            "period_jitter_ms_p50": pct(dev, 50),
            "period_jitter_ms_p99": pct(dev, 99),
            "send_period_jitter_ms_p99": pct(send_dev, 99),
            "start_jitter_ms_p99": pct(self.start_jitter_ms, 99),
            "missed_deadlines": self.missed_deadlines,
            "held_ticks": self.held_ticks,
            "stale_state_ticks": self.stale_state_ticks,
            "stale_camera_ticks": self.stale_camera_ticks,
            "waiting_ticks": self.waiting_ticks,
            "rejected_nonfinite": self.rejected_nonfinite,
            "clamped_ticks": guard.clamped_ticks if guard is not None else 0,
        }


class DeployLoop:
    """The fixed-rate loop. `bus`: a humdex Bus; `camera`: a CameraSource (latest()) or None."""

    def __init__(self, checkpoint, bus, camera, config: DeployConfig, user_input=None):
        self.cfg = config
        self.bus = bus
        self.camera = camera
        self.input = user_input
        policy = checkpoint.policy
        self.act = policy.config
        check_policy_shape(self.act)
        if self.act.use_images and camera is None:
            raise DeployError("this policy needs the camera stream (--camera)")
        emb = config.embodiment or checkpoint.deploy_embodiment
        if emb != "robot" and config.embodiment is None:
            raise DeployError(
                f"this checkpoint has only {emb!r} normalisation stats (a human-"
                "only stage); pass --embodiment to deploy it anyway"
            )
        self.embodiment = emb
        policy.normalizer.index(emb)  # a clear error now if the stats are missing
        if config.inference == "process" and checkpoint.path is not None:
            self.inference = ProcessPolicy(
                checkpoint.path, emb, config.device, config.threads, config.background_nice
            )
        else:
            self.inference = AsyncPolicy(
                policy,
                policy.normalizer.index(emb),
                config.device,
                config.threads,
                config.background_nice,
            )
        self.guard = command_guard()
        self.combiner = make_combiner(config, self.act.chunk_size)
        self.stats = DeployStats()
        self.outgoing = None
        self.running = user_input is None
        self.video = None
        self._video_seq = None
        if config.video and camera is not None:
            from humdex.policy.act.rollout_video import RolloutVideo

            self.video = RolloutVideo(config.video, config.rate_hz)

    def _film(self) -> None:
        """Queue the newest head-camera frame for the rollout video (each frame once)."""
        frame = self.camera.latest()
        if frame is not None and frame.jpeg is not None and frame.seq != self._video_seq:
            self._video_seq = frame.seq
            self.video.add(frame.jpeg)

    def _observe(self, tick: int) -> Observation | None:
        if self.video is not None:
            self._film()
        state = self.bus.read_state()
        if state is None or time.time() - state.timestamp > self.cfg.state_timeout_s:
            self.stats.stale_state_ticks += 1
            return None
        vec = state_vector(state)
        if vec is None:
            self.stats.stale_state_ticks += 1
            return None
        jpeg = None
        if self.act.use_images:
            frame = self.camera.latest()
            if frame is None or time.time() * 1000 - frame.t_ms > self.cfg.camera_timeout_s * 1000:
                self.stats.stale_camera_ticks += 1
                return None
            jpeg = frame.jpeg
        return Observation(tick, vec, jpeg)

    def _poll_input(self) -> bool:
        """False when the user asked to stop."""
        if self.input is None:
            return True
        for action in self.input.poll():
            if action == "quit":
                return False
            if action == "toggle":
                self.running = not self.running
                print("policy running" if self.running else "holding", file=sys.stderr)
            elif action == "estop_key" and self.running:
                self.running = False
                print("e-stop key: holding (r resumes)", file=sys.stderr)
        return True

    def _prepare(self, action: np.ndarray | None, dt: float) -> None:
        """The next tick's command: `action` through the safety guard; None (or a refused
        action) keeps the last safe command, which then is sent again."""
        if action is None:
            return
        safe = safe_command(self.guard, action, dt)
        if safe is None:
            self.stats.rejected_nonfinite += 1
        else:
            self.outgoing = safe

    def _publish(self) -> None:
        """The one bus write of a tick (the prepared command, stamped now)."""
        from humdex.frames import RobotCommand

        if self.outgoing is None:
            return  # nothing safe to send yet: the robot keeps (then blends to) its idle command
        command = RobotCommand(time.time(), self.outgoing.body, dict(self.outgoing.hands))
        self.stats.send_times.append(time.perf_counter())
        self.bus.publish_command(command)
        self.stats.published += 1
        self.stats.publish_times.append(time.perf_counter())

    def wait_until_ready(self) -> None:
        """Block until the robot publishes fresh state (and the camera a frame, if used)."""
        deadline = time.monotonic() + self.cfg.start_timeout_s
        while time.monotonic() < deadline:
            state = self.bus.read_state()
            fresh = state is not None and time.time() - state.timestamp <= self.cfg.state_timeout_s
            if fresh and (not self.act.use_images or self.camera.latest() is not None):
                return
            time.sleep(0.02)
        what = "robot state" if not self.act.use_images else "robot state and camera frames"
        raise DeployError(
            f"no fresh {what} within {self.cfg.start_timeout_s:.0f} s "
            f"(is the robot running on {self.cfg.robot}?)"
        )

    def run(self, seconds: float | None = None, stop: threading.Event | None = None) -> dict:
        from humdex.runtime.scheduling import DeadlineScheduler

        seconds = self.cfg.seconds if seconds is None else seconds
        period = 1.0 / self.cfg.rate_hz
        n_ticks = round(seconds * self.cfg.rate_hz)
        scheduler = DeadlineScheduler(self.cfg.rate_hz)
        old_switch = sys.getswitchinterval()
        sys.setswitchinterval(0.0005)  # the inference thread must not hold the GIL for 5 ms
        self._previous_policy = enter_fifo(self.cfg.realtime_priority, "humdex deploy")
        self.realtime = self.cfg.realtime_priority > 0 and is_fifo()
        import gc

        gc.freeze()  # objects made before the loop are never rescanned: short collector pauses
        scheduler.start()
        tick = 0
        try:
            for _ in range(n_ticks):
                deadline, late = scheduler.wait_next()
                tick = round((deadline - scheduler.t0) / period)
                self.stats.ticks += 1
                self.stats.start_jitter_ms.append(late * 1000)
                # the deadline's only work: send what the previous tick prepared
                self._publish()
                if (stop is not None and stop.is_set()) or not self._poll_input():
                    break
                if self.inference.error:
                    raise DeployError(f"inference failed: {self.inference.error}")
                for pred in self.inference.results():
                    self.combiner.add(pred.tick, pred.chunk)
                    self.stats.predictions += 1
                    self.stats.latencies_ms.append(pred.latency_ms)
                fresh = False
                if self.running:
                    obs = self._observe(tick)
                    fresh = obs is not None
                    want = self.cfg.execution == "ensemble" or self.combiner.wants_plan(tick)
                    if fresh and want and not self.inference.busy:
                        self.inference.submit(obs)
                # the next tick's command, from the chunks in hand (a stale input holds)
                action = None
                if not self.running or not fresh:
                    self.stats.held_ticks += 1
                else:
                    action = self.combiner.action(tick + 1)
                    if action is None:
                        self.stats.waiting_ticks += 1
                self._prepare(action, period)
            self.stats.missed_deadlines = scheduler.missed
        finally:
            gc.unfreeze()
            sys.setswitchinterval(old_switch)
            leave_fifo(self._previous_policy)
        report = self.stats.report(self.cfg.rate_hz, self.guard)
        report["realtime_priority"] = self.cfg.realtime_priority if self.realtime else 0
        return report

    def close(self) -> dict | None:
        """Stop inference; finish the rollout video (what it holds) when there is one."""
        self.inference.close()
        video, self.video = self.video, None
        return video.close() if video is not None else None


# --------------------------------------------------------------------------- the simulated robot


class SimRobotProcess:
    """`--robot sim`: a private redis-server on a free loopback port and `humdex sim` as a child
    process on it, so the deployment talks to the simulated robot over exactly the bus a real
    robot uses, and the physics never competes with the 30 Hz loop for this process's GIL."""

    def __init__(
        self,
        mode: str = "auto",
        camera_spec: str | None = None,
        camera_endpoint: str = "tcp://127.0.0.1:5555",
        nice: int = 0,
        realtime_priority: int = 0,
    ):
        import shutil
        import subprocess
        import tempfile

        exe = shutil.which("redis-server")
        if exe is None:
            raise DeployError(
                "--robot sim needs redis-server on PATH (e.g. apt install "
                "redis-server), or run `humdex sim` yourself and pass --robot redis://..."
            )
        port = _free_port()
        self.url = f"redis://127.0.0.1:{port}/0"
        self._dir = tempfile.TemporaryDirectory(prefix="humdex-deploy-")
        self.redis = subprocess.Popen(
            [
                exe,
                "--port",
                str(port),
                "--bind",
                "127.0.0.1",
                "--save",
                "",
                "--appendonly",
                "no",
                "--dir",
                self._dir.name,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        # the bus server is on the output path: every command is one round trip to it
        self.redis_realtime = set_fifo(realtime_priority - 1, self.redis.pid)
        cmd = [sys.executable, "-m", "humdex", "sim", "--redis", self.url]
        if camera_spec is not None:
            cmd += ["--camera", camera_spec, "--camera-endpoint", camera_endpoint]
        if mode == "kinematic":
            cmd.append("--no-policy")
        self._log = open(f"{self._dir.name}/sim.log", "w+b")  # noqa: SIM115 - the child's log, closed in close()
        self.sim = subprocess.Popen(
            cmd,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            preexec_fn=(lambda: os.nice(nice)) if nice > 0 else None,
        )

    def connect(self, robot_key: str, timeout_s: float = 10.0):
        """A RedisBus on the private server, once it answers."""
        from humdex.bus.redis_bus import RedisBus

        deadline = time.monotonic() + timeout_s
        while True:
            try:
                bus = RedisBus.from_url(self.url, robot=robot_key)
                bus.ping()
                return bus
            except HumdexError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def check(self) -> None:
        if self.sim.poll() is not None:
            raise DeployError(
                f"the simulated robot exited ({self.sim.returncode}): {self.log_tail()}"
            )

    def log_tail(self) -> str:
        self._log.flush()
        self._log.seek(0)
        lines = self._log.read().decode(errors="replace").strip().splitlines()
        return lines[-1] if lines else "no output"

    def describe(self) -> str:
        return "sim (humdex sim child process on a private redis-server" + (
            ", the server under SCHED_FIFO)" if self.redis_realtime else ")"
        )

    def close(self) -> None:
        for proc in (self.sim, self.redis):
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(5)
                except Exception:  # noqa: BLE001 - a stuck child is killed
                    proc.kill()
                    proc.wait(2)
        self._log.close()
        self._dir.cleanup()


def deploy(config: DeployConfig) -> dict:
    """Run a deployment as `humdex deploy` does and return its report."""
    import torch

    from humdex.bus.camera import CameraSubscriber
    from humdex.policy.act.checkpoint import load_checkpoint
    from humdex.record.input import InputConfig, open_input

    torch.set_num_threads(config.threads)
    if config.video:
        from humdex.policy.act.rollout_video import check_video_path

        check_video_path(config.video)
    checkpoint = load_checkpoint(config.policy, config.device)
    uses_images = checkpoint.policy.config.use_images
    sim = None
    if config.robot == "sim":
        if config.camera == DEFAULT_CAMERA:  # a private stream: never collide with a real one
            config = config.model_copy(update={"camera": f"tcp://127.0.0.1:{_free_port()}"})
        filmed = uses_images or config.video is not None
        sim = SimRobotProcess(
            config.sim_mode,
            config.sim_camera if filmed else None,
            config.camera,
            config.sim_nice,
            config.realtime_priority,
        )
        bus = sim.connect(config.robot_key)
    elif config.robot.startswith(("redis://", "rediss://")):
        from humdex.bus.redis_bus import RedisBus

        bus = RedisBus.from_url(config.robot, robot=config.robot_key)
        bus.ping(option="--robot")
    else:
        raise DeployError(f"--robot must be 'sim' or a redis:// URL, got {config.robot!r}")
    camera = CameraSubscriber(config.camera) if uses_images or config.video else None
    user_input = open_input(InputConfig(kind=config.input)) if config.input != "none" else None
    from humdex.robots.outcome import BusOutcome

    # fell / tracking from the robot's own reports, on a second connection in its own thread
    outcome = BusOutcome(
        sim.connect(config.robot_key)
        if sim is not None
        else type(bus).from_url(config.robot, robot=config.robot_key)
    )
    loop = video = None
    try:
        loop = DeployLoop(checkpoint, bus, camera, config, user_input)
        try:
            loop.wait_until_ready()
        except DeployError:
            if sim is not None:
                sim.check()
            raise
        outcome.start()
        report = loop.run()
    finally:
        outcome.stop()
        outcome.bus.close()
        if loop is not None:
            video = loop.close()
        if camera is not None:
            camera.close()
        if user_input is not None:
            user_input.close()
        if sim is not None:
            sim.close()
        bus.close()
    report.update(outcome.summary())
    if video is not None:
        report["video"] = video
    report.update(
        {
            "robot": sim.describe() if sim is not None else config.robot,
            "execution": config.execution,
            "embodiment": loop.embodiment,
            "policy": config.policy,
        }
    )
    return report
