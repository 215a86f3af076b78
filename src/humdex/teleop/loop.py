"""The fixed-rate teleop loop: latest body frame -> body retargeter -> 35-D command; latest hand
keypoints -> hand retargeter -> 2 x 20 Wuji targets; state machine + safety -> RobotCommand ->
bus, at a fixed rate (default 100 Hz) on a monotonic deadline schedule.

Only *fresh* samples are retargeted (a sample whose sequence number was already seen is skipped),
so a slow source costs nothing and its staleness is visible to the watchdog. The schedule is
`t0 + k * period` (never `sleep(1/fps)`, which drifts); a tick that starts more than a period
late skips the missed deadlines (counted) instead of bursting to catch up.

Frames arrive asynchronously to that grid, so a frame polled only at the next tick waits up to a
whole period before it is even retargeted. With `event_driven` (the default) the sources wake the
loop as they deliver: a fresh frame is retargeted and published at once (an *event tick*), while
the grid ticks still publish every period, carrying the hold/idle ramps, the watchdog and the
safety limits, so the robot gets a command every period whether frames come or not. A source at
the loop's rate is phase-locked to arrive soon after a grid tick (`event_phase_s`), so each
event tick has most of a period before the next grid tick: on a busy machine a preempted
event tick that starts mid-period made the next grid tick late or missed (A/B under load:
2-72 missed ticks in 8 s against 2-14 for polling).
"""

from __future__ import annotations

import gc
import logging
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from humdex.config import StrictModel
from humdex.errors import HumdexError
from humdex.frames import HandKeypoints, HumanFrame, RobotCommand
from humdex.mocap.base import MocapSource, sample_is_finite
from humdex.realtime import enter_fifo, is_fifo, leave_fifo
from humdex.runtime.command import Command, StateMachine, idle_command
from humdex.runtime.guard import (
    BusGuard,
    CommandGuard,
    FaultLog,
    FreshnessWatchdog,
    SafetyConfig,
    all_finite,
)
from humdex.runtime.scheduling import DeadlineScheduler
from humdex.teleop.stats import LoopStats

log = logging.getLogger("humdex.teleop")


class LoopConfig(StrictModel):
    """The loop's settings (the `loop:` section of a teleop config file)."""

    rate_hz: float = Field(100.0, gt=0, le=1000, allow_inf_nan=False)
    ramp_s: float = Field(1.0, ge=0)  #: cosine ramp length of every transition (e-stop excepted)
    auto_follow: bool = False  #: start following as soon as body frames arrive (demo, tests)
    spin_s: float = 0.0007  #: busy-wait this long before each deadline for sub-ms start jitter
    switch_interval_s: float = 0.0002  #: Python thread switch interval while the loop runs
    #: when the body source runs at the loop's rate, slowly shift the tick phase to just after
    #: its frames arrive (the period never changes), so frames do not wait most of a period
    sync_to_source: bool = True
    sync_lead_s: float = 0.0003  #: tick this long after the expected arrival (polling mode)
    #: retarget and publish a fresh frame as soon as its source delivers it (an event tick),
    #: between the grid ticks; False: frames are only picked up by the grid ticks
    event_driven: bool = True
    #: at most one event tick per this many seconds (a 200 Hz sender must not double the work)
    event_min_interval_s: float = Field(0.004, ge=0)
    #: event-driven: phase-lock a rate-matched source to arrive this long after a grid tick
    #: (far enough that a source which computes its frames, as the synthetic operator does for
    #: ~0.5-1 ms, does not hold the GIL across the grid deadline: 1 ms gave a 1.4 ms p99 start
    #: jitter under SCHED_FIFO, 3 ms 0.6 ms)
    event_phase_s: float = Field(0.003, ge=0)
    #: no event tick starts closer than this to a grid deadline (about an event tick's p99
    #: length): a frame arriving then is left to the grid tick, which must not start late
    event_guard_s: float = Field(0.0015, ge=0)
    #: run under SCHED_FIFO at this priority (Linux; needs CAP_SYS_NICE or root): keeps tick
    #: jitter and latency low on a busy machine. The session applies it before starting the
    #: sources (see humdex.realtime.realtime_scheduling); None: normal scheduling.
    realtime_priority: int | None = Field(None, ge=1, le=99)
    safety: SafetyConfig = SafetyConfig()


class PhaseLock:
    """Estimates the body source's arrival phase and period; proposes a bounded slew of the
    loop's deadlines toward `lead` after each arrival, only when the source's period matches
    the loop's within `tolerance` (otherwise the phase would wander and nothing is gained)."""

    def __init__(
        self,
        period: float,
        lead: float,
        gain: float = 0.05,
        max_slew: float = 1e-4,
        tolerance: float = 0.02,
    ) -> None:
        self.period, self.lead, self.gain = period, lead, gain
        self.max_slew, self.tolerance = max_slew, tolerance
        self._last: tuple[float, int] | None = None
        self.source_period: float | None = None
        self.locked = False

    def observe(self, receive_time: float, seq: int, t0: float) -> float:
        """Slew (seconds) to apply to the deadlines after seeing frame `seq` arrive at
        `receive_time` (frames skipped in between are accounted for by their sequence)."""
        if self._last is not None and seq > self._last[1]:
            d = (receive_time - self._last[0]) / (seq - self._last[1])
            if 0 < d < 3 * self.period:
                sp = self.source_period
                self.source_period = d if sp is None else sp + 0.05 * (d - sp)
        self._last = (receive_time, seq)
        sp = self.source_period
        self.locked = sp is not None and abs(sp - self.period) < self.tolerance * self.period
        if not self.locked:
            return 0.0
        p = self.period
        error = ((receive_time + self.lead - t0) + p / 2) % p - p / 2
        return max(-self.max_slew, min(self.max_slew, self.gain * error))


@dataclass
class TickResult:
    """What one tick did (for tests, the live view and the recorder)."""

    time: float
    mode: str
    command: Command
    published: bool
    fresh_body: bool
    fresh_hands: tuple[str, ...] = ()
    operator: HumanFrame | None = None
    hands: dict[str, HandKeypoints] = field(default_factory=dict)


BodyRetarget = Callable[[HumanFrame], np.ndarray]
HandRetarget = Callable[[HandKeypoints], np.ndarray]

#: Wuji hand mode published for each teleop mode (the hand server understands only these three).
HAND_MODE = {"follow": "follow", "hold": "hold", "idle": "follow", "default": "default"}


class TeleopLoop:
    """One teleop session: sources in, commands out, at a fixed rate.

    `body_retarget(frame) -> (35,)` and `hand_retarget[side](keypoints) -> (20,)` are plain
    callables so the loop does not care which IK or hand model sits behind them; `publish`
    sends a RobotCommand (raising on bus failure); `keys` (optional) has `poll() -> [action]`
    with actions "follow", "hold", "idle", "estop", "quit"; `on_tick(result)` is called after
    each publish (live view, status).
    """

    def __init__(
        self,
        *,
        body_source: MocapSource | None,
        hand_source: MocapSource | None,
        body_retarget: BodyRetarget | None,
        hand_retarget: dict[str, HandRetarget],
        publish: Callable[[RobotCommand], None],
        joint_limits: tuple[np.ndarray, np.ndarray],
        hand_limits: tuple[np.ndarray, np.ndarray] | None = None,
        config: LoopConfig | None = None,
        keys=None,
        on_tick: Callable[[TickResult], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config or LoopConfig()
        c = self.config
        self.body_source = body_source
        self.hand_source = hand_source
        self.body_retarget = body_retarget
        self.hand_retarget = dict(hand_retarget)
        self.sides = tuple(sorted(self.hand_retarget)) or ("left", "right")
        self.keys = keys
        self.on_tick = on_tick
        self.clock = clock
        self.faults = FaultLog()
        idle = idle_command(("left", "right"), hand_limits)
        self.sm = StateMachine(
            ramp_s=c.ramp_s, sides=("left", "right"), default=idle.copy(), idle=idle
        )
        self.watchdog = FreshnessWatchdog(c.safety.hold_after_s, c.safety.idle_after_s)
        hl, hu = hand_limits if hand_limits is not None else (None, None)
        self.guard = CommandGuard(c.safety, joint_limits[0], joint_limits[1], hl, hu)
        self.bus = BusGuard(publish, self.faults, c.safety.bus_retry_s, c.safety.bus_report_every_s)
        self.stats = LoopStats(c.rate_hz)
        self.scheduler = DeadlineScheduler(c.rate_hz, c.spin_s, clock)
        # event-driven: frames retargeted on arrival, just after a grid tick (the next grid
        # tick is a period minus event_phase_s after the arrival); polling: just before one
        lead = 1.0 / c.rate_hz - c.event_phase_s if c.event_driven else c.sync_lead_s
        self.phase = PhaseLock(1.0 / c.rate_hz, lead) if c.sync_to_source else None
        self.requested = "follow" if c.auto_follow else "idle"
        self.estopped = False
        self.quit = False
        self._body_seq = 0
        self._hand_seq = 0
        self._last_body_ok: float | None = None
        self._live: Command | None = None
        self._last_frame: HumanFrame | None = None
        self._last_hands: dict[str, HandKeypoints] = {}
        self._prev_tick: float | None = None
        self._last_event_tick = -float("inf")

    # --- operator input -------------------------------------------------------------------
    def handle_action(self, action: str, now: float) -> None:
        """Apply a key action: follow / hold / idle / estop / quit."""
        if action == "estop":
            self.estopped = True
            self.faults.record("estop", "e-stop: default pose", now)
        elif action in ("follow", "hold", "idle"):
            self.estopped = False
            self.requested = action
        elif action == "quit":
            self.quit = True
        else:
            self.faults.record("unknown_action", f"ignored key action {action!r}", now)

    def _effective_mode(self, now: float) -> tuple[str, str]:
        if self.estopped:
            return "default", "e-stop"
        if self.requested != "follow":
            return self.requested, "operator"
        verdict = self.watchdog.verdict(now, self._last_body_ok)
        if verdict == "ok":
            return "follow", "body frames fresh"
        age = "none yet" if self._last_body_ok is None else f"{now - self._last_body_ok:.3f} s"
        return verdict, f"no body frame for {age}"

    # --- one tick ---------------------------------------------------------------------------
    def _read_body(self, now: float) -> float | None:
        """Retarget a fresh body sample; returns its receive time (None if nothing new)."""
        sample = self.body_source.latest() if self.body_source else None
        if sample is None or sample.seq == self._body_seq:
            return None
        self._body_seq = sample.seq
        frame = sample.value
        if not sample_is_finite(frame):
            self.faults.record("nonfinite_frame", "body frame with NaN/inf dropped", now)
            return None
        if self.body_retarget is None:  # no IK: the operator is shown, the robot holds its pose
            self._last_frame = frame
            self._last_body_ok = sample.receive_time
            return None
        try:
            body = np.asarray(self.body_retarget(frame), dtype=float)
        except HumdexError as exc:
            self.faults.record("retarget_error", str(exc), now)
            return None
        if body.shape != (35,) or not all_finite(body):
            self.faults.record(
                "nonfinite_frame", "body retarget gave a non-finite command; frame dropped", now
            )
            return None
        self._last_frame = frame
        self._last_body_ok = sample.receive_time
        hands = self._live.hands if self._live else {}
        self._live = Command(body, dict(hands))
        return sample.receive_time

    def _read_hands(self, now: float) -> tuple[tuple[str, ...], float | None]:
        sample = self.hand_source.latest() if self.hand_source else None
        if sample is None or sample.seq == self._hand_seq:
            return (), None
        self._hand_seq = sample.seq
        done = []
        for side, keypoints in sample.value.items():
            fn = self.hand_retarget.get(side)
            if fn is None:
                continue
            try:
                q = np.asarray(fn(keypoints), dtype=float)
            except HumdexError as exc:
                self.faults.record("hand_retarget_error", f"{side}: {exc}", now)
                continue
            if q.shape != (20,) or not all_finite(q):
                self.faults.record(
                    "nonfinite_frame", f"{side} hand gave a non-finite command; dropped", now
                )
                continue
            self._last_hands[side] = keypoints
            if self._live is None:
                self._live = Command(self.sm.output.body.copy(), {})
            self._live.hands[side] = q
            done.append(side)
        return tuple(done), sample.receive_time if done else None

    def has_fresh(self) -> bool:
        """A body or hand sample has arrived that no tick has retargeted yet."""
        return bool(
            (self.body_source and self.body_source.seq != self._body_seq)
            or (self.hand_source and self.hand_source.seq != self._hand_seq)
        )

    def tick(self, now: float | None = None, jitter: float | None = 0.0) -> TickResult:
        """One pass: keys, fresh samples retargeted, mode, safety, publish. `jitter` is how
        late a grid tick started; None marks an event tick (woken by a frame, off the grid)."""
        now = self.clock() if now is None else now
        dt = 0.0 if self._prev_tick is None else now - self._prev_tick
        self._prev_tick = now
        t_read = self.clock()
        if self.keys is not None:
            for action in self.keys.poll():
                self.handle_action(action, now)
        t0 = self.clock()  # "read": keys; "body"/"hands": taking the newest sample + retargeting
        body_received = self._read_body(now)
        t1 = self.clock()
        fresh_hands, hands_received = self._read_hands(now)
        t2 = self.clock()
        mode, reason = self._effective_mode(now)
        if mode != self.sm.mode:
            self.faults.record(
                "transition", f"{self.sm.mode} -> {mode} ({reason})", now, logging.INFO
            )
            self.sm.set_mode(mode, now, reason)
        wanted = self.sm.update(now, self._live if mode == "follow" else None)
        safe = self.guard.apply(wanted, dt, bypass_rate=(mode == "default"))
        if safe is None:
            self.faults.record("nonfinite_command", "non-finite command not sent", now)
            safe = self.guard.last or self.sm.idle
        command = RobotCommand(
            time.time(),
            safe.body,
            dict(safe.hands),
            {s: HAND_MODE[mode] for s in safe.hands},
        )
        published = self.bus.publish(command, now)
        t3 = self.clock()
        st = self.stats
        if published:
            st.published += 1
            if body_received is not None:
                st.latency_body.append(t3 - body_received)
                st.latency_body_received.append(body_received)
            if hands_received is not None:
                st.latency_hands.append(t3 - hands_received)
        st.fresh_body += body_received is not None
        st.fresh_hands += bool(fresh_hands)
        st.record_tick(
            jitter,
            {"read": t0 - t_read, "body": t1 - t0, "hands": t2 - t1, "publish": t3 - t2},
            mode,
        )
        if self.phase is not None and body_received is not None and self.scheduler.t0 is not None:
            self.scheduler.slew(
                self.phase.observe(body_received, self._body_seq, self.scheduler.t0)
            )
        result = TickResult(
            now,
            mode,
            safe,
            published,
            body_received is not None,
            fresh_hands,
            self._last_frame,
            dict(self._last_hands),
        )
        if self.on_tick is not None:
            self.on_tick(result)
        return result

    # --- running ------------------------------------------------------------------------------
    def run(self, seconds: float | None = None, stop: Callable[[], bool] | None = None) -> dict:
        """Tick at the configured rate for `seconds` (None: until `stop()` or a quit key)."""
        old_interval = sys.getswitchinterval()
        sys.setswitchinterval(self.config.switch_interval_s)
        # everything allocated so far (models, torch, MuJoCo) moves to a permanent generation:
        # the collector then scans only what ticks allocate, and its pauses stay sub-millisecond
        gc.freeze()
        old_policy = enter_fifo(self.config.realtime_priority, "teleop loop")
        self.realtime = self.config.realtime_priority is not None and is_fifo()
        sched = self.scheduler
        wake = threading.Event() if self.config.event_driven else None
        sources = [s for s in (self.body_source, self.hand_source) if s is not None]
        notify = wake.set if wake is not None else None  # one bound method: removable below
        if notify is not None:
            for src in sources:
                src.add_listener(notify)
        try:
            start = sched.start()
            self.stats.started = start
            self.stats.missed_events = sched.missed_events  # the scheduler's, read at summary
            self.tick(start, 0.0)
            while not self.quit and not (stop and stop()):
                deadline = sched.advance()
                if seconds is not None and deadline - start >= seconds:
                    break
                if wake is not None:
                    self._serve_events(wake, deadline)
                jitter = sched.spin_until(deadline)
                self.stats.missed_ticks = sched.missed
                self.tick(deadline, jitter)
        finally:
            if notify is not None:
                for src in sources:
                    src.remove_listener(notify)
            sys.setswitchinterval(old_interval)
            gc.unfreeze()
            leave_fifo(old_policy)
            self.stats.ended = self.clock()
        return self.summary()

    def _serve_events(self, wake: threading.Event, deadline: float) -> None:
        """Until `event_guard_s` (or the spin) before `deadline`: whenever a source has
        delivered something new, run an event tick (at most one per `event_min_interval_s`).
        A frame arriving later is left to the grid tick, which is about to retarget it anyway
        (a source out of step with the loop: some frames wait up to the guard)."""
        clock = self.clock
        until = deadline - max(self.scheduler.spin_s, self.config.event_guard_s)
        gap = self.config.event_min_interval_s
        while True:
            now = clock()
            if now >= until:
                return
            if not self.has_fresh():
                wake.clear()
                if not self.has_fresh():  # (a delivery after this check sets `wake` again)
                    wake.wait(until - now)
                continue
            ready = self._last_event_tick + gap
            if now < ready:
                time.sleep(min(ready, until) - now)
                continue
            self.tick(now, None)
            self._last_event_tick = now

    def summary(self) -> dict:
        out = self.stats.summary()
        out["faults"] = dict(self.faults.counts)
        out["events"] = [f.as_dict() for f in self.faults.events[:200]]
        out["transitions"] = [
            {
                "time": round(t.time - self.stats.started, 3),
                "from": t.source,
                "to": t.target,
                "reason": t.reason,
            }
            for t in self.sm.transitions
        ]
        out["bus"] = {
            "failed_ticks": self.bus.failed_ticks,
            "outages_s": [round(o, 3) for o in self.bus.outages],
        }
        out["clamped_ticks"] = self.guard.clamped_ticks
        out["clamped_by"] = dict(sorted(self.guard.clamped_by.items()))
        out["phase_locked"] = bool(self.phase and self.phase.locked)
        out["realtime_priority"] = (
            self.config.realtime_priority if getattr(self, "realtime", False) else None
        )
        sources = {}
        for src in (self.body_source, self.hand_source):
            if src is not None:
                sources[src.name] = src.health.as_dict()
        out["sources"] = sources
        return out
