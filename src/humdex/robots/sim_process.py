"""The simulated robot as a process on the bus: the loop `humdex sim` runs.

Each control tick (50 Hz) it reads the command keys, judges the command's age, applies it, steps
the robot, publishes the state keys and hands qpos to the camera process, exactly in the order
of TWIST2's low-level server. Ticks are paced on a deadline schedule (tick k starts at
start + k·dt, so sleep jitter never accumulates into drift), or run back to back with `fast`.

Stale commands: the operator's process can die or stall. A command older than 200 ms is held (the
robot keeps doing the last thing it was told); after 1 s without a fresh one the command blends
linearly, over 1 s, to the idle command (stand still at the default pose). A fresh command takes
over at once.

Contract check: each tick also reads the rest of TWIST2's command keys. Where a publisher leaves
one out, the sim still runs (it needs only the body), but says once, in one line, which key a
TWIST2 low-level server would crash on, and counts the ticks per key in its summary.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from humdex.bus.base import Bus, CommandSample, now_ms
from humdex.bus.camera_codec import DEFAULT_CAMERA_ENDPOINT
from humdex.config import StrictModel
from humdex.frames import RobotCommand
from humdex.robots import twist2 as tw
from humdex.robots.base import Robot

STALE_AFTER_S = 0.2
BLEND_AFTER_S = 1.0
BLEND_DURATION_S = 1.0
HAND_STALE_AFTER_S = 0.5  # the real hand server's cutoff (humdex.robots.hand_server)


class SimConfig(StrictModel):
    """Settings of `humdex sim` (YAML via --config; command-line flags override)."""

    redis: str = "redis://127.0.0.1:6379/0"
    robot_key: str = "unitree_g1_with_hands"
    camera: str | None = None  # "640x480@30"; None: no camera stream
    camera_endpoint: str = DEFAULT_CAMERA_ENDPOINT
    jpeg_quality: int = 80
    fast: bool = False
    policy: bool = True  # False: kinematic mode even when the policy file is present
    hands: bool = True
    seconds: float | None = Field(None, gt=0, allow_inf_nan=False)


class CommandWatchdog:
    """Chooses the body command to apply from the last fresh one and the age of the newest."""

    def __init__(
        self,
        idle: np.ndarray = tw.IDLE_COMMAND,
        stale_after_s: float = STALE_AFTER_S,
        blend_after_s: float = BLEND_AFTER_S,
        blend_duration_s: float = BLEND_DURATION_S,
    ):
        self.idle = np.asarray(idle, dtype=np.float64)
        self.stale_after_s = stale_after_s
        self.blend_after_s = blend_after_s
        self.blend_duration_s = blend_duration_s
        self.last_fresh = self.idle.copy()
        self.last_fresh_ms = 0
        self.status = "idle"

    def select(self, body: np.ndarray | None, stamp_ms: int | None, now_ms: int) -> np.ndarray:
        """The command to apply now; sets `status` to fresh / hold / blend / idle.

        A missing or malformed value (body None) is not news: the age is that of the last
        fresh command, so one bad write never snaps the robot to idle.
        """
        if (
            body is not None
            and stamp_ms is not None
            and (now_ms - stamp_ms) / 1000.0 <= self.stale_after_s
        ):
            self.last_fresh = body
            self.last_fresh_ms = stamp_ms
            self.status = "fresh"
            return body
        if self.status == "idle":
            return self.idle.copy()
        age_s = (now_ms - self.last_fresh_ms) / 1000.0
        if age_s <= self.blend_after_s:
            self.status = "hold"
            return self.last_fresh.copy()
        w = min(1.0, (age_s - self.blend_after_s) / self.blend_duration_s)
        self.status = "blend" if w < 1.0 else "idle"
        return (1.0 - w) * self.last_fresh + w * self.idle


@dataclass
class LoopStats:
    ticks: int = 0
    overruns: int = 0
    wall_s: float = 0.0
    sim_s: float = 0.0
    status_ticks: Counter = field(default_factory=Counter)
    twist2_gap_ticks: Counter = field(
        default_factory=Counter
    )  #: ticks each TWIST2 key was unusable

    def as_dict(self) -> dict:
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "wall_s": round(self.wall_s, 3),
            "sim_s": round(self.sim_s, 3),
            "real_time_factor": round(self.sim_s / self.wall_s, 3) if self.wall_s > 0 else None,
            "command_status_ticks": dict(self.status_ticks),
            "twist2_gap_ticks": dict(self.twist2_gap_ticks),
        }


def _stderr_line(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


class SimLoop:
    """Bridges a Robot and a Bus (and optionally a camera stream) tick by tick."""

    def __init__(
        self,
        robot: Robot,
        bus: Bus,
        camera=None,
        watchdog: CommandWatchdog | None = None,
        clock_ms: Callable[[], int] = now_ms,
        warn: Callable[[str], None] = _stderr_line,
    ):
        self.robot = robot
        self.bus = bus
        self.camera = camera
        self.watchdog = watchdog or CommandWatchdog()
        self.clock_ms = clock_ms
        self.warn = warn
        self.stats = LoopStats()
        self._warned = False

    def tick(self) -> None:
        """Read → judge age → apply → step → publish (one control period of robot time)."""
        self._advance(self.bus.read_command())
        self.bus.publish_state(
            self.robot.state(), stamp_ms=self.clock_ms()
        )  # stamped when measured
        self._after_publish()

    def _tick_chained(self, sample: CommandSample, last: bool) -> CommandSample | None:
        """The same tick with its command already read; unless it is the last, it reads the next
        tick's command in the same bus round trip as it publishes its state (back-to-back ticks:
        nothing runs between the two, so the bus sees exactly the sequence `tick` gives)."""
        self._advance(sample)
        state, stamp = self.robot.state(), self.clock_ms()
        if last:
            self.bus.publish_state(state, stamp_ms=stamp)
            sample = None
        else:
            sample = self.bus.publish_state_read_command(state, stamp_ms=stamp)
        self._after_publish()
        return sample

    def _check_twist2(self, sample: CommandSample) -> None:
        """Count the TWIST2 keys this tick lacks; the first time, say which one in one line."""
        self.stats.twist2_gap_ticks.update(sample.twist2_gaps.keys())
        if sample.twist2_gaps and not self._warned:
            self._warned = True
            name, why = next(iter(sample.twist2_gaps.items()))  # the first one TWIST2 reads
            others = [n for n in sample.twist2_gaps if n != name]
            self.warn(
                f"humdex sim: warning: a TWIST2 low-level server would crash on {name} "
                f"({why} on the bus){'; also ' + ', '.join(others) if others else ''}: the "
                f"publisher must write the full key set each tick (see humdex.bus.keys); "
                f"the sim keeps running"
            )

    def _advance(self, sample: CommandSample) -> None:
        self._check_twist2(sample)
        now = self.clock_ms()
        body = self.watchdog.select(sample.body, sample.body_stamp_ms, now)
        self.stats.status_ticks[self.watchdog.status] += 1
        # Hands behave like the real hand server: a target older than 500 ms is not followed (hold).
        hands = {
            side: q
            for side, q in sample.hands.items()
            if side in sample.hand_stamp_ms
            and now - sample.hand_stamp_ms[side] <= HAND_STALE_AFTER_S * 1000
        }
        self.robot.apply(RobotCommand(now / 1000.0, body, hands=hands, hand_mode=sample.hand_mode))
        self.robot.step()

    def _after_publish(self) -> None:
        if self.camera is not None:
            self.camera.update(self.robot.data.qpos)
        self.stats.ticks += 1
        self.stats.sim_s += self.robot.control_dt

    def run(
        self,
        seconds: float | None = None,
        fast: bool = False,
        before_tick: Callable[[int], bool | None] | None = None,
        progress: bool = False,
    ) -> LoopStats:
        """Run for `seconds` of robot time (forever when None); `before_tick(k)` returning False stops.

        Paced: tick k starts at t0 + k·dt (deadline schedule); a tick that overruns is counted and
        the schedule restarts from now rather than bursting to catch up. Fast without `before_tick`:
        ticks are chained (`_tick_chained`), one bus round trip each instead of two.
        """
        dt = self.robot.control_dt
        total = None if seconds is None else round(seconds / dt)
        bar = None
        if progress and total is not None:
            from tqdm import tqdm

            bar = tqdm(total=total, unit="tick", desc="sim", leave=False)
        # Fast and uninterrupted: chain the ticks (state of one and command of the next in one
        # round trip). Paced, a command is read at its tick's start, never one sleep earlier.
        chained = fast and before_tick is None
        start = time.perf_counter()
        sample = self.bus.read_command() if chained and total != 0 else None
        schedule = start
        k = 0
        try:
            while total is None or k < total:
                if before_tick is not None and before_tick(k) is False:
                    break
                if chained:
                    sample = self._tick_chained(sample, last=total is not None and k == total - 1)
                else:
                    self.tick()
                k += 1
                if bar is not None:
                    bar.update(1)
                if not fast:
                    schedule += dt
                    delay = schedule - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    else:
                        self.stats.overruns += 1
                        if delay < -dt:  # more than a tick behind: restart the schedule from now
                            schedule = time.perf_counter()
        finally:
            self.stats.wall_s += time.perf_counter() - start
            if bar is not None:
                bar.close()
        return self.stats
