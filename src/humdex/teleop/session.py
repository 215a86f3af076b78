"""A whole teleop session wired together: sources -> calibration -> loop -> bus -> robot.

`humdex demo`, `humdex teleop` and bench/teleop.py all build their session here, so the three
share one path. The simulated robot runs in its own thread against the bus, exactly as the TWIST2
sim server (or the real robot) would run in its own process: it reads the command keys, steps,
and writes the state keys; nothing calls back into the loop.
"""

from __future__ import annotations

import logging
import sys
import threading
from typing import TextIO

from humdex.errors import HumdexError
from humdex.frames import RobotCommand
from humdex.mocap.base import MocapSource
from humdex.robots.outcome import FALL_HEIGHT_M as FALL_HEIGHT_M  # old import path
from humdex.robots.outcome import FALL_TILT_RAD as FALL_TILT_RAD  # old import path
from humdex.runtime.sim import SimRobotRunner
from humdex.teleop.loop import LoopConfig, TeleopLoop, TickResult

log = logging.getLogger("humdex.teleop")


REACH_TIMEOUT_S = 3.0  #: how long the demo waits to learn whether the policy's host answers


def _check_reachable(url: str, timeout_s: float = REACH_TIMEOUT_S) -> None:
    """Raise AssetError unless `url`'s host resolves and accepts a TCP connection within `timeout_s`.

    The download's own socket timeout bounds neither name resolution nor the sum of tries over
    several addresses, so on a network that drops packets the demo could wait minutes before
    saying it runs offline. The probe runs in a daemon thread, so a stuck resolver is abandoned.
    """
    import socket
    from urllib.parse import urlsplit

    from humdex.errors import AssetError

    parts = urlsplit(url)
    host, port = parts.hostname, parts.port or (443 if parts.scheme == "https" else 80)
    outcome: list[BaseException | None] = []

    def probe() -> None:
        try:
            socket.create_connection((host, port), timeout=timeout_s).close()
            outcome.append(None)
        except OSError as exc:
            outcome.append(exc)

    thread = threading.Thread(target=probe, name="humdex-reach", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if not outcome:
        raise AssetError(
            f"cannot download the TWIST2 policy: {host} did not answer within {timeout_s:g} s"
        )
    if outcome[0] is not None:
        raise AssetError(f"cannot download the TWIST2 policy: cannot reach {host}: {outcome[0]}")


def choose_robot_mode(requested: str = "auto", fetch: bool = True) -> tuple[str, str]:
    """("policy" | "kinematic", why): policy when the TWIST2 policy is present or can be fetched
    and verified now; kinematic otherwise, with the reason."""
    from humdex.assets.twist2 import TWIST2_POLICY_URL, fetch_twist2, twist2_policy_available

    if requested == "kinematic":
        return "kinematic", "kinematic mode requested"
    if twist2_policy_available():
        return "policy", "TWIST2 policy found in the asset cache (checksum verified)"
    if fetch:
        try:
            _check_reachable(TWIST2_POLICY_URL, REACH_TIMEOUT_S)
            fetch_twist2(progress=False)
            return "policy", "TWIST2 policy fetched and verified just now"
        except HumdexError as exc:
            reason = str(exc)
    else:
        reason = "the TWIST2 policy is not in the asset cache and fetching is off"
    if requested == "policy":
        raise HumdexError(f"policy mode needs the TWIST2 policy: {reason}")
    return "kinematic", f"offline: {reason}; `humdex assets fetch twist2` enables policy mode"


def make_bus(redis_url: str | None):
    """The in-process bus by default; Redis (checked now, one-line error) with a URL."""
    if redis_url:
        from humdex.bus.redis_bus import RedisBus

        bus = RedisBus.from_url(redis_url, timeout_s=0.05)
        bus.ping()
        return bus
    from humdex.bus.inprocess import InProcessBus

    return InProcessBus()


def bus_publisher(bus):
    """publish(command) for the loop that raises when the bus lost the write (the Redis client
    swallows connection errors and counts them; the loop's BusGuard needs to know)."""

    def publish(command: RobotCommand) -> None:
        before = getattr(bus, "connection_errors", 0)
        bus.publish_command(command)
        if getattr(bus, "connection_errors", 0) != before:
            raise ConnectionError("bus write failed")

    return publish


class StatusPrinter:
    """Prints the loop's one-line status to a terminal once per `every_s`."""

    def __init__(
        self, loop: TeleopLoop, every_s: float = 1.0, stream: TextIO | None = None
    ) -> None:
        self.loop = loop
        self.every_s = every_s
        self.stream = sys.stderr if stream is None else stream  # the stderr of now, not of import
        self._next = 0.0
        self.enabled = bool(getattr(stream, "isatty", lambda: False)())

    def __call__(self, result: TickResult) -> None:
        if not self.enabled or result.time < self._next:
            return
        self._next = result.time + self.every_s
        line = self.loop.stats.status_line(
            result.mode,
            sum(v for k, v in self.loop.faults.counts.items() if k != "transition"),
            self.loop.bus.up,
        )
        self.stream.write("\r" + line)
        self.stream.flush()


def chain(*callbacks):
    """One on_tick callback calling several (None entries skipped)."""
    live = [c for c in callbacks if c is not None]

    def call(result: TickResult) -> None:
        for c in live:
            c(result)

    return call


def build_loop(
    body_source: MocapSource | None,
    hand_source: MocapSource | None,
    body_stage,
    hand_stages: dict,
    bus,
    config: LoopConfig,
    keys=None,
    on_tick=None,
) -> TeleopLoop:
    from humdex.assets import g1_joint_limits
    from humdex.runtime.guard import hand_limits

    return TeleopLoop(
        body_source=body_source,
        hand_source=hand_source,
        body_retarget=body_stage,
        hand_retarget=hand_stages,
        publish=bus_publisher(bus),
        joint_limits=g1_joint_limits(),
        hand_limits=hand_limits(),
        config=config,
        keys=keys,
        on_tick=on_tick,
    )


class ManualSource(MocapSource):
    """A source fed by the caller with explicit receive times (simulated-time runs, drills)."""

    name = "manual"

    def __init__(self, kind: str = "body", name: str = "manual") -> None:
        super().__init__()
        self.kind, self.name = kind, name

    def push(self, value, receive_time: float) -> bool:
        return self._deliver(value, receive_time)


def run_fast(
    frame_at,
    hands_at,
    duration_s: float,
    rest,
    robot_mode: str = "auto",
    hand_method: str = "auto",
    rate_hz: float = 100.0,
    source_hz: float = 100.0,
    progress: bool = False,
) -> dict:
    """The full loop against the physics robot in simulated time, as fast as the CPU allows.

    `frame_at(t)` / `hands_at(t)` give the operator at time t (None: no frame); the source ticks
    at `source_hz`, the loop at `rate_hz` and the robot at its control rate, all on one
    simulated clock, so the result does not depend on the machine's load.
    """
    from humdex.bus.inprocess import InProcessBus
    from humdex.robots.sim import SimRobot
    from humdex.teleop.retargeting import BodyStage, build_hand_stages

    mode, why = choose_robot_mode(robot_mode, fetch=False)  # a benchmark never downloads
    robot = SimRobot(mode=mode, hands="auto", camera=False)
    bus = InProcessBus()
    runner = SimRobotRunner(robot, bus, realtime=False)
    body_stage = BodyStage()
    body_stage.calibrate(rest)
    hands, hands_desc = build_hand_stages(hand_method) if hands_at else ({}, "hands: off")
    body_src, hand_src = ManualSource("body"), ManualSource("hands", "manual-hands")
    loop = build_loop(
        body_src,
        hand_src,
        body_stage,
        hands,
        bus,
        LoopConfig(rate_hz=rate_hz, auto_follow=True, ramp_s=1.0),
    )
    loop.clock = lambda: t  # the simulated clock below
    dt = 1.0 / rate_hz
    steps_per_robot = max(round(robot.control_dt / dt), 1)
    t = 0.0
    next_frame = 0.0
    ticks = int(duration_s * rate_hz)
    iterator = range(ticks)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="fast run", unit="tick", leave=False)
    for k in iterator:
        t = k * dt
        while next_frame <= t + 1e-9:
            frame = frame_at(next_frame)
            if frame is not None:
                frame.timestamp = next_frame
                body_src.push(frame, next_frame)
            if hands_at is not None:
                h = hands_at(next_frame)
                if h is not None:
                    hand_src.push(h, next_frame)
            next_frame += 1.0 / source_hz
        loop.tick(t)
        if k % steps_per_robot == steps_per_robot - 1:
            runner.step_once()
    out = {
        "robot_mode": mode,
        "robot_mode_reason": why,
        "hands": hands_desc,
        "sim_seconds": round(duration_s, 3),
    }
    out.update(runner.tracker.summary())
    out["faults"] = {k: v for k, v in loop.faults.counts.items() if k != "transition"}
    return out
