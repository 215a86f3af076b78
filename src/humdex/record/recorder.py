"""The 30 Hz demonstration recorder: ticks on a slot grid phase-locked to the camera (each
frame triggers its slot's tick at its arrival, a stall deadline fills slots without one; see
`pacing`), samples the bus at that instant and hands the frame to a writer thread, which
writes it to the current episode at once.

Robot mode records, per frame, the ego camera's JPEG (as it arrived), body state (34), hand
states (2 x 20), body action (35), neck action (2), hand actions (2 x 20), the operator's hand tracking, and each
value's own stamp next to the record time. Human mode records the operator camera and the
retargeted body (35) and hand (2 x 20) targets the teleop loop publishes; no robot.

Threads: the sampling thread only reads (one Redis MGET, the camera's next frame) and queues;
the writer thread does all disk work, including JPEG encoding of raw camera images, so a slow
disk shows up as queue depth, not as jitter. Start/stop/discard arrive as actions ("toggle",
"discard", "quit") from an input source or from `Recorder.request` (the hook for other code,
e.g. the teleop loop), and are applied on the sampling thread between ticks.
"""

from __future__ import annotations

import json
import math
import queue
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from humdex.bus import keys
from humdex.bus.base import now_ms
from humdex.config import StrictModel
from humdex.errors import HumdexError
from humdex.bus.camera import CameraSource
from humdex.record.episode import (
    FORMAT_VERSION,
    EpisodeError,
    EpisodeWriter,
    episode_name,
    next_episode_index,
)
from humdex.record.input import InputConfig
from humdex.record.pacing import CameraPacedClock, Tick


class RecorderConfig(StrictModel):
    mode: Literal["robot", "human"] = "robot"
    fps: float = Field(30.0, gt=0, le=1000, allow_inf_nan=False)
    redis: str = "redis://127.0.0.1:6379/0"
    redis_password: str | None = None  #: overrides a password in the URL (keep it out of argv)
    robot: str = keys.ROBOT_KEY
    camera: str = "tcp://127.0.0.1:5555"
    out: str = "data/recording"
    task: str = ""
    jpeg_quality: int = 90  #: only for cameras that deliver raw images (RealSense, video files)
    fsync_every: int = 30  #: journal fsync interval in frames (power-cut loss bound)
    queue_frames: int = 300  #: writer backlog before the sampler waits (10 s at 30 Hz)
    status_interval_s: float = 0.5
    #: a frame opens its slot's tick at most this many periods before the slot
    slot_early_periods: float = 0.5
    #: no new frame this many periods after the slot: tick anyway (a camera stall); under 1
    #: so a stall tick cannot race the next frame, generous for a late-but-coming one
    slot_late_periods: float = 0.75
    input: InputConfig = InputConfig()


@dataclass
class _Spec:
    field: str
    key: str
    kind: str  # vector | stamp | json
    dim: int = 0
    absent: object = None  #: recorded when the key is not on the bus


def _specs(mode: str, robot: str) -> list[_Spec]:
    specs = [_Spec("action_body", keys.action_body(robot), "vector", keys.BODY_ACTION_DIM),
             _Spec("t_action", keys.T_ACTION, "stamp"),
             # HumDex's converter reads it from every frame; zeros: the robot has no neck
             _Spec("action_neck", keys.action_neck(robot), "vector", keys.NECK_DOF,
                   absent=[0.0] * keys.NECK_DOF)]
    for side in keys.SIDES:
        specs += [_Spec(f"action_wuji_qpos_target_{side}", keys.hand_action(side, robot), "vector",
                        keys.HAND_DOF),
                  _Spec(f"t_action_wuji_hand_{side}", keys.t_hand_action(side, robot), "stamp"),
                  _Spec(f"hand_tracking_{side}", keys.hand_tracking(side, robot), "json")]
    if mode == "robot":
        specs += [_Spec("state_body", keys.state_body(robot), "vector", keys.BODY_STATE_DIM),
                  _Spec("t_state", keys.T_STATE, "stamp")]
        for side in keys.SIDES:
            specs += [_Spec(f"state_wuji_hand_{side}", keys.hand_state(side, robot), "vector",
                            keys.HAND_DOF),
                      _Spec(f"t_state_wuji_hand_{side}", keys.t_hand_state(side, robot), "stamp")]
    return specs


class BusSampler:
    """Reads every key a mode records in one round trip and validates each value.

    Works on the project's `humdex.bus.Bus` through its raw multi-key read (`get_many`); the
    recorder's keys go beyond the command/state contract (hand tracking, hand-state stamps), so
    this adapter does the decoding itself. A value
    that is not what the contract says is recorded as None and counted in `malformed`.
    """

    def __init__(self, bus, mode: str, robot: str = keys.ROBOT_KEY):
        self.bus = bus
        self.specs = _specs(mode, robot)
        self.names = [s.key for s in self.specs]
        self.malformed: dict[str, int] = {}

    def _bad(self, name: str) -> None:
        self.malformed[name] = self.malformed.get(name, 0) + 1

    def sample(self) -> dict:
        values = {}
        for spec, raw in zip(self.specs, self.bus.get_many(self.names), strict=True):
            values[spec.field] = spec.absent if raw is None else self._decode(spec, raw)
            if spec.kind == "json":
                tracking = values[spec.field]
                stamp = tracking.get("timestamp") if isinstance(tracking, dict) else None
                values["t_" + spec.field] = stamp
        return values

    def _decode(self, spec: _Spec, raw):
        try:
            value = json.loads(raw)
        except (ValueError, TypeError, UnicodeDecodeError):
            self._bad(spec.field)
            return None
        if spec.kind == "stamp":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                self._bad(spec.field)
                return None
            return int(value)
        if spec.kind == "vector":
            ok = (isinstance(value, list) and len(value) == spec.dim and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in value))
            if not ok:
                self._bad(spec.field)
                return None
        return value


class _JitterHistogram:
    """p50/p99 of tick latency in constant memory (0.1 ms bins up to 100 ms)."""

    def __init__(self):
        self.bins = np.zeros(1001, dtype=np.int64)
        self.max = 0.0

    def add(self, seconds: float) -> None:
        ms = max(0.0, seconds * 1000)
        self.bins[min(int(ms * 10), 1000)] += 1
        self.max = max(self.max, ms)

    def quantile(self, q: float) -> float:
        total = self.bins.sum()
        if total == 0:
            return 0.0
        return float(np.searchsorted(np.cumsum(self.bins), q * total) + 1) / 10


def _encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).save(buf, format="JPEG",
                                                                     quality=quality)
    return buf.getvalue()


class _WriterThread(threading.Thread):
    """Owns the episode on disk: opens, appends (encoding raw images), closes, discards."""

    def __init__(self, config: RecorderConfig):
        super().__init__(name="episode-writer", daemon=True)
        self.config = config
        self.queue: queue.Queue = queue.Queue(maxsize=config.queue_frames)
        self.writer: EpisodeWriter | None = None
        self.error: HumdexError | None = None
        self.saved: list[Path] = []

    def run(self) -> None:
        while True:
            item = self.queue.get()
            op = item[0]
            if op == "stop":
                return
            if self.error is not None:
                continue  # after a failure nothing more is written; the sampler stops
            try:
                self._handle(op, item)
            except HumdexError as exc:
                self.error = exc
                if self.writer is not None:
                    self.writer.abandon()
                    self.writer = None

    def _handle(self, op: str, item: tuple) -> None:
        if op == "open":
            _, path, info, text = item
            self.writer = EpisodeWriter(path, info, text, fsync_every=self.config.fsync_every)
        elif op == "frame" and self.writer is not None:
            _, frame, camera = item
            jpeg = camera.jpeg if camera.jpeg is not None else \
                _encode_jpeg(camera.rgb, self.config.jpeg_quality)
            self.writer.add_frame(frame, jpeg)
        elif op == "close" and self.writer is not None:
            self.saved.append(self.writer.close(item[1]).parent)
            self.writer = None
        elif op == "discard" and self.writer is not None:
            self.writer.discard()
            self.writer = None


@dataclass
class EpisodeStats:
    """Per-episode accounting, kept apart by whose fault it is: the recorder's (dropped ticks,
    duplicate or skipped images) or the camera's (stall ticks: no new frame in time)."""

    name: str
    frames: int = 0
    dropped_ticks: int = 0  #: ticks sampled over a period after their trigger (recorder stalled)
    duplicate_images: int = 0  #: a camera tick recorded an image already recorded (never expected)
    skipped_images: int = 0  #: frames the camera delivered that were never recorded
    camera_stall_ticks: int = 0  #: ticks with no new frame in time (the last image repeated)
    jitter: _JitterHistogram = field(default_factory=_JitterHistogram)
    first_image: tuple[int, float] | None = None  #: (seq, arrival) for the camera's real rate
    last_image: tuple[int, float] | None = None

    def camera_fps(self) -> float | None:
        """The camera's delivered rate over the episode (frames by arrival stamps)."""
        if self.first_image is None or self.last_image is None:
            return None
        (s0, t0), (s1, t1) = self.first_image, self.last_image
        return (s1 - s0) / (t1 - t0) if t1 > t0 else None

    def as_info(self) -> dict:
        return {"recorder": {"dropped_ticks": self.dropped_ticks,
                             "duplicate_images": self.duplicate_images,
                             "skipped_images": self.skipped_images,
                             "camera_stall_ticks": self.camera_stall_ticks,
                             "jitter_p50_ms": self.jitter.quantile(0.5),
                             "jitter_p99_ms": self.jitter.quantile(0.99),
                             "jitter_max_ms": round(self.jitter.max, 3),
                             "jitter_is": "trigger (frame arrival or stall deadline) to sample",
                             "camera_fps_measured": (None if self.camera_fps() is None
                                                     else round(self.camera_fps(), 3))}}


@dataclass
class RecorderSummary:
    saved: list[Path]
    discarded: int
    episodes: list[dict]


class Recorder:
    """Records episodes from a bus and a camera at `config.fps`.

    Hooks for other code: `request("toggle" | "discard" | "quit")` from any thread,
    `recording` and `status_line()` for display; `run()` blocks until quit (or the limits).
    """

    def __init__(self, config: RecorderConfig, bus, camera: CameraSource, inputs=None,
                 status_stream=None):
        self.config = config
        self.out = Path(config.out)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise EpisodeError(f"cannot create the recording folder {self.out}: {exc}") from exc
        self.sampler = BusSampler(bus, config.mode, config.robot)
        self.camera = camera
        self.inputs = inputs
        self.status_stream = status_stream if status_stream is not None else sys.stderr
        self._requests: deque[str] = deque()
        self._writer = _WriterThread(config)
        self._writer.start()
        self.current: EpisodeStats | None = None
        self._episode_t0 = 0.0
        self._pending_start = False
        self._last_seq: int | None = None  # the last image recorded in this episode
        self._quit = False
        self.discarded = 0
        self.finished: list[dict] = []
        self._waiting_reason = ""

    # ---------------------------------------------------------------- hooks
    def request(self, action: str) -> None:
        """Ask for "toggle", "start", "stop", "discard" or "quit"; applied at the next tick."""
        self._requests.append(action)

    @property
    def recording(self) -> bool:
        return self.current is not None

    # ---------------------------------------------------------------- episode control
    def _cue(self, text: str) -> None:
        print(f"\n{text}", file=self.status_stream, flush=True)

    def _try_start(self) -> None:
        frame = self.camera.latest()
        if frame is None:
            self._waiting_reason = "waiting for the camera"
            self._pending_start = True
            return
        values = self.sampler.sample()
        need = ["action_body"] + (["state_body"] if self.config.mode == "robot" else [])
        missing = [n for n in need if values.get(n) is None]
        if missing:
            self._waiting_reason = f"waiting for {', '.join(missing)} on the bus"
            self._pending_start = True
            return
        self._pending_start = False
        self._waiting_reason = ""
        index = max(next_episode_index(self.out), self._next_index_floor())
        name = episode_name(index)
        info = {"version": FORMAT_VERSION, "fps": self.config.fps, "task": self.config.task,
                "mode": self.config.mode, "robot": self.config.robot,
                "image": {"width": frame.width, "height": frame.height, "fps": self.config.fps},
                "date": time.strftime("%Y-%m-%d %H:%M:%S"), "recorder": "humdex"}
        text = {"goal": self.config.task, "desc": self.config.task, "steps": ""}
        self._put(("open", self.out / name, info, text))
        self.current = EpisodeStats(name)
        self._episode_t0 = time.monotonic()
        self._last_seq = None
        self._cue(f"\a● recording {name}" + (f" ({self.config.task})" if self.config.task else ""))

    def _next_index_floor(self) -> int:
        # episodes queued but not yet on disk must not be reused
        names = [p.name for p in self._writer.saved] + [e["name"] for e in self.finished]
        return max((int(n.split("_")[1]) + 1 for n in names), default=0)

    def _stop(self, extra_info: dict | None = None) -> None:
        stats = self.current
        self.current = None
        self._put(("close", {**stats.as_info(), **(extra_info or {})}))
        self.finished.append({"name": stats.name, "frames": stats.frames, **stats.as_info()["recorder"]})
        self._cue(f"■ saved {stats.name}: {stats.frames} frames, {stats.frames / self.config.fps:.1f} s")
        camera_fps = stats.camera_fps()
        if camera_fps and stats.frames > self.config.fps and \
                abs(camera_fps / self.config.fps - 1) > 0.1:
            self._cue(f"warning: the camera delivered {camera_fps:.1f} frames/s, not "
                      f"{self.config.fps:g}: {stats.camera_stall_ticks} ticks repeated an image, "
                      f"{stats.skipped_images} frames were skipped; set --fps to the camera's rate")

    def _discard(self) -> None:
        name = self.current.name
        self.current = None
        self._put(("discard",))
        self.discarded += 1
        self._cue(f"✖ discarded {name}")

    def end_episode(self, keep: bool, extra_info: dict | None = None) -> None:
        """Close (keep) or discard the running episode now, from the sampling thread; a kept
        episode gets `extra_info` merged into its info (e.g. a task's outcome)."""
        if self.recording:
            self._stop(extra_info) if keep else self._discard()

    def _apply(self, action: str) -> None:
        if action == "quit":
            self._quit = True
        elif action in ("toggle", "start", "stop"):
            if self.recording and action != "start":
                self._stop()
            elif not self.recording and action != "stop":
                self._try_start()
        elif action == "discard" and self.recording:
            self._discard()

    def _put(self, item: tuple) -> None:
        while True:
            self._check_writer()
            try:
                self._writer.queue.put(item, timeout=0.5)
                return
            except queue.Full:
                continue

    def _check_writer(self) -> None:
        if self._writer.error is not None:
            raise self._writer.error

    # ---------------------------------------------------------------- sampling
    def tick(self, tick: Tick) -> None:
        """One sampling step: apply requests, then record `tick.frame` if an episode is running."""
        self._check_writer()
        if self.inputs is not None:
            self._requests.extend(self.inputs.poll())
        while self._requests:
            self._apply(self._requests.popleft())
        if self._pending_start and not self.recording:
            self._try_start()
        if not self.recording or tick.frame is None:  # no image yet: nothing to record
            return
        stats = self.current
        stats.dropped_ticks += tick.latency_s > 1.0 / self.config.fps
        stats.jitter.add(tick.latency_s)
        mono_ms = time.monotonic() * 1000
        values = self.sampler.sample()
        # stamped once the bus was read: t_record_ms - t_state is the state's age, never negative
        t_record_ms = now_ms()
        camera = tick.frame
        if tick.stalled:
            stats.camera_stall_ticks += 1
        elif self._last_seq is not None and camera.seq <= self._last_seq:
            stats.duplicate_images += 1
        elif self._last_seq is not None:
            stats.skipped_images += camera.seq - self._last_seq - 1
        self._last_seq = camera.seq
        if camera.t_mono is not None and not tick.stalled:
            stats.last_image = (camera.seq, camera.t_mono)
            stats.first_image = stats.first_image or stats.last_image
        frame = {"t_img": camera.t_ms, "t_record_ms": t_record_ms,
                 "t_img_mono_ms": None if camera.t_mono is None else round(camera.t_mono * 1000, 3),
                 "t_record_mono_ms": round(mono_ms, 3), "t_slot_mono_ms": round(tick.slot * 1000, 3),
                 "camera_seq": camera.seq,
                 "camera_stalled": tick.stalled, **values}
        self._put(("frame", frame, camera))
        stats.frames += 1

    def status_line(self) -> str:
        saved = len(self.finished)
        if self.recording:
            s = self.current
            secs = time.monotonic() - self._episode_t0
            return (f"● REC {s.name}  {int(secs // 60):02d}:{secs % 60:04.1f}  frames {s.frames}  "
                    f"dropped {s.dropped_ticks}  dup {s.duplicate_images}  "
                    f"camera stalls {s.camera_stall_ticks}  saved {saved}")
        wait = f"  ({self._waiting_reason})" if self._waiting_reason else ""
        return f"  idle  saved {saved} episodes{wait}  [space] start/stop  [d] discard  [q] quit"

    def run(self, episodes: int | None = None, episode_seconds: float | None = None,
            duration_s: float | None = None, show_status: bool = True) -> RecorderSummary:
        """Sample until quit; with `episode_seconds`, record back-to-back episodes of that
        length (`episodes` of them) without waiting for input."""
        frames_per_episode = round(episode_seconds * self.config.fps) if episode_seconds else None
        clock = CameraPacedClock(self.camera, self.config.fps, self.config.slot_early_periods,
                                 self.config.slot_late_periods)
        t_end = time.monotonic() + duration_s if duration_s else math.inf
        next_status = 0.0
        if frames_per_episode:
            self.request("start")
        try:
            while not self._quit and time.monotonic() < t_end:
                self.tick(clock.wait())
                if frames_per_episode and self.recording and self.current.frames >= frames_per_episode:
                    self._stop()
                    if episodes is None or len(self.finished) < episodes:
                        self.request("start")
                if episodes is not None and len(self.finished) >= episodes and not self.recording:
                    break
                now = time.monotonic()
                if show_status and now >= next_status:
                    print("\r" + self.status_line().ljust(100), end="", file=self.status_stream,
                          flush=True)
                    next_status = now + self.config.status_interval_s
        finally:
            self.close()
        return RecorderSummary(list(self._writer.saved), self.discarded, self.finished)

    def close(self) -> None:
        """Close a running episode properly (Ctrl-C, SIGTERM) and wait for the writer."""
        if self._writer.is_alive():
            if self.recording and self._writer.error is None:
                self._stop()
            self._writer.queue.put(("stop",))
            self._writer.join()
        if self.status_stream is not None:
            print("", file=self.status_stream, flush=True)
        self._check_writer()
