"""The 30 Hz demonstration recorder: ticks on a slot grid phase-locked to the camera (each
frame triggers its slot's tick at its arrival, a stall deadline fills slots without one; see
`pacing`), samples the bus at that instant and hands the frame to a writer thread, which
writes it to the current episode at once.

Robot mode records, per frame, the ego camera's JPEG (as it arrived), body state (34), hand
states (2 x 20), body action (35), neck action (2), hand actions (2 x 20), the operator's hand tracking, and each
value's own stamp next to the record time. Human mode records the operator camera and the
retargeted body (35) and hand (2 x 20) targets the teleop loop publishes; no robot.

Every value's age is checked against `max_age_ms` (`freshness`): a stale one is named in the
frame's `stale` list and counted per episode, and an episode does not start while one is. The
camera that is read is named in the episode's info; one that sends nothing for `camera_warn_s`
is reported, after `camera_timeout_s` the recorder closes the episode and stops.

Threads: the sampling thread only reads (one Redis MGET, the camera's next frame) and queues;
the writer thread does all disk work, including JPEG encoding of raw camera images, so a slow
disk shows up as queue depth, not as jitter. Start/stop/discard arrive as actions ("toggle",
"discard", "quit") from an input source, from `Recorder.request` (the hook for other code and
signal handlers) or from scripts through the Redis list `control_key(robot)`, and are applied
on the sampling thread between ticks.
"""

from __future__ import annotations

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
from humdex.bus.camera import CameraSource
from humdex.config import StrictModel
from humdex.errors import HumdexError
from humdex.record.cameras import CameraError
from humdex.record.episode import (
    FORMAT_VERSION,
    EpisodeError,
    EpisodeWriter,
    episode_name,
    next_episode_index,
)
from humdex.record.freshness import describe_stale, stale_names, value_ages_ms
from humdex.record.input import InputConfig
from humdex.record.pacing import CameraPacedClock, Tick
from humdex.record.sampler import BusSampler


class RecorderConfig(StrictModel):
    mode: Literal["robot", "human"] = "robot"
    fps: float = Field(30.0, gt=0, le=1000, allow_inf_nan=False)
    redis: str = "redis://127.0.0.1:6379/0"
    redis_password: str | None = None  #: overrides a password in the URL (keep it out of argv)
    robot: str = keys.ROBOT_KEY
    #: camera spec (tcp://HOST:PORT, realsense[:SERIAL], a path); unset: the mode's own default
    #: (robot: the robot's head stream, human: the operator's RealSense), never shared
    camera: str | None = None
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
    #: a recorded value (state, action, hands, camera frame) older than this is stale
    max_age_ms: float = 500.0
    camera_warn_s: float = 3.0  #: no new camera frame this long: say so
    camera_timeout_s: float = 10.0  #: no new camera frame this long: close the episode, stop

    input: InputConfig = InputConfig()

    def camera_source(self) -> str:
        """The camera spec this recorder uses (the mode's default when none is given)."""
        return self.camera or DEFAULT_CAMERAS[self.mode]


#: robot episodes see through the robot's head camera stream (TWIST2's ZMQ port); human episodes
#: through the operator's own camera, so one can never silently record the other's
DEFAULT_CAMERAS = {"robot": "tcp://127.0.0.1:5555", "human": "realsense"}
CAMERA_ROLES = {"robot": "robot head camera", "human": "operator camera"}


def control_key(robot: str = keys.ROBOT_KEY) -> str:
    """The Redis list scripts push requests onto to start/stop episodes (`RPUSH KEY start`)."""
    return f"humdex_record_control_{robot}"


CONTROL_ACTIONS = ("start", "stop", "toggle", "discard", "quit")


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
    Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).save(
        buf, format="JPEG", quality=quality
    )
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
            jpeg = (
                camera.jpeg
                if camera.jpeg is not None
                else _encode_jpeg(camera.rgb, self.config.jpeg_quality)
            )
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
    stale_frames: int = 0  #: frames holding at least one value older than the age limit
    stale_slots: dict[str, int] = field(default_factory=dict)  #: per value: frames it was stale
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
        return {
            "recorder": {
                "dropped_ticks": self.dropped_ticks,
                "duplicate_images": self.duplicate_images,
                "skipped_images": self.skipped_images,
                "camera_stall_ticks": self.camera_stall_ticks,
                "stale_frames": self.stale_frames,
                "stale_slots": dict(self.stale_slots),
                "jitter_p50_ms": self.jitter.quantile(0.5),
                "jitter_p99_ms": self.jitter.quantile(0.99),
                "jitter_max_ms": round(self.jitter.max, 3),
                "jitter_is": "trigger (frame arrival or stall deadline) to sample",
                "camera_fps_measured": (
                    None if self.camera_fps() is None else round(self.camera_fps(), 3)
                ),
            }
        }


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

    def __init__(
        self, config: RecorderConfig, bus, camera: CameraSource, inputs=None, status_stream=None
    ):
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
        self._told = ""  # the last refusal printed, so each is said once
        self.camera_spec = config.camera_source()
        self._last_new_frame = time.monotonic()
        self._camera_warned = False
        self._control_name = control_key(config.robot)
        left = self._take_control()  # requests left from before are not for this recorder
        if left:
            self._cue(f"ignored {len(left)} old requests on {self._control_name}")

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
            self._wait(f"waiting for the {CAMERA_ROLES[self.config.mode]} ({self.camera_spec})")
            return
        values = self.sampler.sample()
        need = ["action_body"] + (["state_body"] if self.config.mode == "robot" else [])
        missing = [n for n in need if values.get(n) is None]
        if missing:
            self._wait(f"waiting for {', '.join(missing)} on the bus")
            return
        ages = value_ages_ms(values, now_ms(), frame.t_mono)
        stale = stale_names(ages, self.config.max_age_ms)
        if stale:
            self._wait(
                "not starting: " + describe_stale(ages, stale, self.config.max_age_ms),
                say_once=",".join(stale),
            )
            return
        self._pending_start = False
        self._waiting_reason, self._told = "", ""
        index = max(next_episode_index(self.out), self._next_index_floor())
        name = episode_name(index)
        info = {
            "version": FORMAT_VERSION,
            "fps": self.config.fps,
            "task": self.config.task,
            "mode": self.config.mode,
            "robot": self.config.robot,
            "image": {"width": frame.width, "height": frame.height, "fps": self.config.fps},
            "camera": {"source": self.camera_spec, "role": CAMERA_ROLES[self.config.mode]},
            "max_age_ms": self.config.max_age_ms,
            "date": time.strftime("%Y-%m-%d %H:%M:%S"),
            "recorder": "humdex",
        }
        text = {"goal": self.config.task, "desc": self.config.task, "steps": ""}
        self._put(("open", self.out / name, info, text))
        self.current = EpisodeStats(name)
        self._episode_t0 = time.monotonic()
        self._last_seq = None
        self._cue(f"\a● recording {name}" + (f" ({self.config.task})" if self.config.task else ""))

    def _wait(self, reason: str, say_once: str | None = None) -> None:
        """Keep the start pending; a refusal (`say_once` names its cause) is printed once."""
        self._waiting_reason = reason
        self._pending_start = True
        if say_once is not None and say_once != self._told:
            self._cue(reason)
            self._told = say_once

    def _next_index_floor(self) -> int:
        # episodes queued but not yet on disk must not be reused
        names = [p.name for p in self._writer.saved] + [e["name"] for e in self.finished]
        return max((int(n.split("_")[1]) + 1 for n in names), default=0)

    def _stop(self, extra_info: dict | None = None) -> None:
        stats = self.current
        self.current = None
        self._put(("close", {**stats.as_info(), **(extra_info or {})}))
        self.finished.append(
            {"name": stats.name, "frames": stats.frames, **stats.as_info()["recorder"]}
        )
        self._cue(
            f"■ saved {stats.name}: {stats.frames} frames, {stats.frames / self.config.fps:.1f} s"
        )
        if stats.stale_frames:
            which = ", ".join(f"{k} {v}" for k, v in sorted(stats.stale_slots.items()))
            self._cue(
                f"warning: {stats.stale_frames} of {stats.frames} frames of {stats.name} "
                f"hold values older than {self.config.max_age_ms:g} ms ({which}); see "
                "each frame's `stale`"
            )
        camera_fps = stats.camera_fps()
        if (
            camera_fps
            and stats.frames > self.config.fps
            and abs(camera_fps / self.config.fps - 1) > 0.1
        ):
            self._cue(
                f"warning: the camera delivered {camera_fps:.1f} frames/s, not "
                f"{self.config.fps:g}: {stats.camera_stall_ticks} ticks repeated an image, "
                f"{stats.skipped_images} frames were skipped; set --fps to the camera's rate"
            )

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
        elif action == "estop_key":
            self._cue(
                "that key is teleop's e-stop, not a recording key: r starts/stops, d discards"
            )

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
        """One sampling step: apply requests, then record `tick.frame` if an episode is running;
        the script-control key is read after sampling, for the next tick."""
        self._check_writer()
        self._watch_camera(tick)
        self._record(tick)
        self._poll_control()

    def _record(self, tick: Tick) -> None:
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
        frame = {
            "t_img": camera.t_ms,
            "t_record_ms": t_record_ms,
            "t_img_mono_ms": None if camera.t_mono is None else round(camera.t_mono * 1000, 3),
            "t_record_mono_ms": round(mono_ms, 3),
            "t_slot_mono_ms": round(tick.slot * 1000, 3),
            "camera_seq": camera.seq,
            "camera_stalled": tick.stalled,
            **values,
        }
        ages = value_ages_ms(values, t_record_ms, camera.t_mono, mono_ms / 1000)
        frame["stale"] = stale_names(ages, self.config.max_age_ms)
        if frame["stale"]:
            stats.stale_frames += 1
            for name in frame["stale"]:
                stats.stale_slots[name] = stats.stale_slots.get(name, 0) + 1
        self._put(("frame", frame, camera))
        stats.frames += 1

    def _watch_camera(self, tick: Tick) -> None:
        """Warn when the camera sends nothing for `camera_warn_s`; after `camera_timeout_s`
        close the episode (it is kept) and stop with a line naming the source."""
        now = time.monotonic()
        if tick.frame is not None and not tick.stalled:
            if self._camera_warned:
                self._cue(f"the {CAMERA_ROLES[self.config.mode]} is delivering again")
            self._last_new_frame, self._camera_warned = now, False
            return
        silent = now - self._last_new_frame
        where = f"the {CAMERA_ROLES[self.config.mode]} {self.camera_spec}"
        if silent >= self.config.camera_timeout_s:
            hint = (
                "is the robot's (or humdex sim's) camera streaming there?"
                if self.config.mode == "robot"
                else "is it connected?"
            )
            raise CameraError(f"no frame from {where} for {silent:.0f} s; {hint} (--camera)")
        if silent >= self.config.camera_warn_s and not self._camera_warned:
            self._camera_warned = True
            self._cue(
                f"warning: no frame from {where} for {silent:.0f} s (giving up after "
                f"{self.config.camera_timeout_s:g} s)"
            )

    # ---------------------------------------------------------------- script control
    def _take_control(self) -> list[str]:
        pop = getattr(self.sampler.bus, "pop_list", None)  # a Redis list; other buses have none
        return pop(self._control_name) if pop is not None else []

    def _poll_control(self) -> None:
        """Scripts start/stop episodes by pushing action words (start, stop, toggle, discard,
        quit) onto the Redis list `control_key(robot)` (`RPUSH key start`); each is one request,
        taken in order."""
        for value in self._take_control():
            action = value.strip()
            if action in CONTROL_ACTIONS:
                self._requests.append(action)
            else:
                self._cue(
                    f"ignored {action!r} on {self._control_name}: "
                    f"expected one of {', '.join(CONTROL_ACTIONS)}"
                )

    def status_line(self) -> str:
        saved = len(self.finished)
        if self.recording:
            s = self.current
            secs = time.monotonic() - self._episode_t0
            return (
                f"● REC {s.name}  {int(secs // 60):02d}:{secs % 60:04.1f}  frames {s.frames}  "
                f"dropped {s.dropped_ticks}  dup {s.duplicate_images}  "
                f"camera stalls {s.camera_stall_ticks}  stale {s.stale_frames}  saved {saved}"
            )
        wait = f"  ({self._waiting_reason})" if self._waiting_reason else ""
        return f"  idle  saved {saved} episodes{wait}  [r] start/stop  [d] discard  [q] quit"

    def run(
        self,
        episodes: int | None = None,
        episode_seconds: float | None = None,
        duration_s: float | None = None,
        show_status: bool = True,
    ) -> RecorderSummary:
        """Sample until quit; with `episode_seconds`, record back-to-back episodes of that
        length (`episodes` of them) without waiting for input."""
        frames_per_episode = round(episode_seconds * self.config.fps) if episode_seconds else None
        clock = CameraPacedClock(
            self.camera,
            self.config.fps,
            self.config.slot_early_periods,
            self.config.slot_late_periods,
        )
        t_end = time.monotonic() + duration_s if duration_s else math.inf
        next_status = 0.0
        if frames_per_episode:
            self.request("start")
        try:
            while not self._quit and time.monotonic() < t_end:
                self.tick(clock.wait())
                if (
                    frames_per_episode
                    and self.recording
                    and self.current.frames >= frames_per_episode
                ):
                    self._stop()
                    if episodes is None or len(self.finished) < episodes:
                        self.request("start")
                if episodes is not None and len(self.finished) >= episodes and not self.recording:
                    break
                now = time.monotonic()
                if show_status and now >= next_status:
                    print(
                        "\r" + self.status_line().ljust(100),
                        end="",
                        file=self.status_stream,
                        flush=True,
                    )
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
