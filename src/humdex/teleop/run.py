"""Running a teleop session end to end (what `humdex teleop` and `humdex demo` do):
sources -> calibration -> loop -> bus -> robot, then a JSON summary.

The robot is either the simulated G1 stepping in its own thread against the bus (`sim`), or
whatever listens on a Redis server (`redis://...`: a real G1 under TWIST2's low-level server, or a
simulator in another process), which this process then only publishes to.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path

from humdex.errors import ConfigError
from humdex.teleop.keys import KeyConfig
from humdex.teleop.loop import LoopConfig

log = logging.getLogger("humdex.teleop")


@dataclass
class SessionOptions:
    body: str = "synthetic"
    hands: str | None = "synthetic"
    robot: str = "sim"  #: "sim" or a redis:// URL
    redis_url: str | None = None  #: bus of the sim robot (default: in-process)
    seconds: float | None = None
    robot_mode: str = "auto"
    fetch: bool = True
    hand_method: str = "auto"
    hand_models: dict[str, str] = field(default_factory=dict)
    calibration: str | None = None  #: load from this file when it exists, else save there
    height_m: float | None = None  #: operator height for VMC bone lengths (no calibration)
    follow: bool = False  #: start following without a key press
    loop: LoopConfig = field(default_factory=LoopConfig)
    keys: KeyConfig = field(default_factory=KeyConfig)
    viz: bool = False
    viz_port: int = 8765
    stats_path: str | None = None
    label: str = "teleop"
    #: play this episode folder or motion .npz instead of the body/hand sources (humdex replay)
    playback: str | None = None


def _say(label: str, message: str) -> None:
    print(f"humdex {label}: {message}", file=sys.stderr, flush=True)


CALIBRATION_TIMEOUT_S = 30.0  #: longest wait for the operator's T-pose
CALIBRATION_WINDOW_S = 1.0  #: seconds of still T-pose averaged into the rest pose


def calibration_timeout(seconds: float | None) -> float:
    """How long a session waits for the T-pose: CALIBRATION_TIMEOUT_S, or the run's own length
    when `--seconds` is shorter (a 5 s run must not hang 30 s on an operator who is not there),
    but never less than the capture window plus half a second, so a short run can calibrate."""
    if seconds is None:
        return CALIBRATION_TIMEOUT_S
    return min(CALIBRATION_TIMEOUT_S, max(seconds, CALIBRATION_WINDOW_S + 0.5))


def _calibrate(o: SessionOptions, source, body_stage, say):
    """Load or capture the T-pose calibration and calibrate the IK on it."""
    from humdex.teleop.calibration import TPoseCalibration, capture_tpose

    if o.calibration and Path(o.calibration).is_file():
        cal = TPoseCalibration.load(o.calibration)
        say(f"calibration loaded from {o.calibration} (height {cal.height_m:.2f} m)")
    elif hasattr(source, "rest"):  # a recording: its own zero-rotation pose
        body_stage.calibrate(source.rest)
        say("calibrated on the recording's rest pose")
        return None
    else:
        timeout = calibration_timeout(o.seconds)
        say(
            f"calibrating: stand in a T-pose (arms straight out to the sides); waiting up to "
            f"{timeout:g} s"
        )
        cal = capture_tpose(source, seconds=CALIBRATION_WINDOW_S, timeout_s=timeout)
        say(f"calibrated: operator height {cal.height_m:.2f} m")
        if o.calibration:
            cal.save(o.calibration)
            say(f"calibration saved to {o.calibration}")
    body_stage.calibrate(cal.rest)
    return cal


def _log_to_stderr() -> None:
    """Show every transition and fault as it happens (timestamped), unless logging is set up."""
    if not log.handlers and not logging.getLogger().handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("humdex %(levelname)s %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: the session ends as on Ctrl-C (sources stopped, summary printed/written)."""


def _terminate_like_ctrl_c():
    """Make SIGTERM (kill, docker stop, systemd) stop the loop the way Ctrl-C does, so the JSON
    summary and --stats file are not lost; returns the previous handler (None off the main thread)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise Terminated()

    return signal.signal(signal.SIGTERM, handler)


def check_options(o: SessionOptions) -> None:
    """Refuse options that cannot work before anything starts (a robot, a port, a T-pose wait):
    a NaN duration would never end, a negative one would end before the first tick, and a hand
    model file that is not there must not be silently ignored."""
    import math

    if o.seconds is not None and not (math.isfinite(o.seconds) and o.seconds > 0):
        raise ConfigError(f"--seconds must be a positive number, got {o.seconds}")
    if o.hand_models and (o.hands in (None, "none") or o.hand_method == "none"):
        raise ConfigError(
            "--hand-model given but no hands are retargeted (--hands none or --hand-method none)"
        )
    for side, path in o.hand_models.items():
        if not Path(path).is_file():
            raise ConfigError(f"--hand-model {side}={path}: file not found")
    if o.height_m is not None and not (math.isfinite(o.height_m) and 0.5 < o.height_m < 2.6):
        raise ConfigError(
            f"--height is the operator's height in metres (0.5 to 2.6), got {o.height_m}"
        )
    if not 0 <= o.viz_port <= 65535:
        raise ConfigError(f"--viz-port must be 0..65535, got {o.viz_port}")


def _open_view(o: SessionOptions, loop, runner, say):
    """The 3D view: viser's (robot meshes, camera, timelines) when installed, else the plain
    stick-figure page."""
    try:
        import viser  # noqa: F401

        from humdex.viz.viewer import LiveViewer as View
    except ImportError:
        from humdex.viz.live import LiveView as View

        say("viser is not installed (pip install viser): the plain stick-figure view")
    return View(
        port=o.viz_port,
        loop=loop,
        robot_qpos=runner.snapshot if runner else None,
        robot_model=runner.robot.model if runner else None,
    ).start()


START_STATE_MAX_AGE_S = 0.5  #: a robot state older than this is not where the robot is


def start_from_robot(loop, bus, say) -> str:
    """Begin the loop's output at the robot's measured pose when the bus has a fresh state (a
    real robot, or the sim), so the first command blends from where it stands; else from idle."""
    import time

    from humdex.runtime.command import command_from_state

    state = bus.read_state()
    if state is None or abs(time.time() - state.timestamp) > START_STATE_MAX_AGE_S:
        return "idle (no fresh robot state)"
    loop.sm.start_from(command_from_state(state.body, state.hands), loop.clock())
    say("starting from the robot's measured pose")
    return "robot state"


def run_session(o: SessionOptions) -> dict:
    from humdex.mocap.body_model import Skeleton
    from humdex.mocap.synthetic import SyntheticOperator
    from humdex.realtime import realtime_scheduling
    from humdex.teleop.calibration import TPoseCalibration
    from humdex.teleop.keys import open_keys
    from humdex.teleop.retargeting import BodyStage, build_hand_stages
    from humdex.teleop.session import (
        SimRobotRunner,
        StatusPrinter,
        build_loop,
        chain,
        choose_robot_mode,
        make_bus,
    )
    from humdex.teleop.sources import open_body_source, open_hand_source
    from humdex.teleop.stats import write_json

    check_options(o)
    say = lambda m: _say(o.label, m)  # noqa: E731
    _log_to_stderr()
    summary: dict = {}
    runner = outcome = None
    if o.robot == "sim":
        mode, why = choose_robot_mode(o.robot_mode, o.fetch)
        say(f"robot: simulated G1, {mode} mode ({why})")
        bus = make_bus(o.redis_url)
        from humdex.robots.sim import SimRobot

        runner = SimRobotRunner(SimRobot(mode=mode, hands="auto", camera=False), bus)
        summary.update(robot="sim", robot_mode=mode, robot_mode_reason=why)
    elif o.robot.startswith("redis://"):
        from humdex.robots.outcome import BusOutcome

        bus = make_bus(o.robot)
        say(f"robot: whatever listens on Redis {o.robot}")
        summary.update(robot="redis", robot_mode="external")
        outcome = BusOutcome(make_bus(o.robot))  # its own connection, off the loop's thread
    else:
        raise ConfigError(f"--robot must be sim or redis://HOST:PORT, got {o.robot!r}")
    summary["bus"] = "redis" if (o.redis_url or o.robot != "sim") else "in-process"
    say(f"bus: {summary['bus']}")

    skeleton = None
    if o.calibration and Path(o.calibration).is_file():
        skeleton = TPoseCalibration.load(o.calibration).skeleton()
    elif o.height_m:
        skeleton = Skeleton.from_height(o.height_m)
    if o.playback:
        from humdex.teleop.playback import open_playback

        body_source, hand_source, body_stage, hands, playback = open_playback(o.playback)
        say(f"playing {playback.what}")
        if playback.stale_frames:
            say(f"warning: {playback.stale_frames} of its actions were recorded stale")
        hands_desc = f"hands: {'recorded targets' if hands else 'off (none recorded)'}"
        summary["playback"] = {"source": str(o.playback), "seconds": round(playback.seconds, 3)}
    else:
        synthetic = SyntheticOperator(rate_hz=100.0) if "synthetic" in (o.body, o.hands) else None
        body_source = open_body_source(o.body, skeleton=skeleton, synthetic=synthetic)
        hand_source = open_hand_source(o.hands, synthetic=synthetic, body=body_source)
        body_stage = BodyStage()
        hands, hands_desc = (
            build_hand_stages(o.hand_method, o.hand_models)
            if hand_source
            else ({}, "hands: off (no hand source)")
        )
    say(hands_desc)
    summary["hands"] = hands_desc.removeprefix("hands: ")  # the value, not the log line
    keys = open_keys(o.keys)
    config = o.loop.model_copy(update={"auto_follow": o.follow or not keys.readers})
    if keys.readers:
        bound = ", ".join(f"{k!r}={v}" for k, v in o.keys.terminal.items())
        say(f"keys: {bound}" + (f"; device {o.keys.device}" if o.keys.device else ""))
    view = loop = None
    started = []
    realtime = realtime_scheduling(config.realtime_priority)  # threads started inside inherit it
    realtime.__enter__()
    previous_sigterm = _terminate_like_ctrl_c()  # before calibration: a kill then is "interrupted"
    try:
        if runner is not None:
            runner.start()
            started.append(runner)
        if outcome is not None:
            outcome.start()
            started.append(outcome)
        for src in (body_source, hand_source):
            if src is not None and src not in started:
                src.start()
                started.append(src)
        if not o.playback:
            _calibrate(o, body_source, body_stage, say)
        loop = build_loop(body_source, hand_source, body_stage, hands, bus, config, keys=keys)
        summary["started_from"] = start_from_robot(loop, bus, say)
        if o.viz:
            view = _open_view(o, loop, runner, say)
            say(f"live view: {view.url}")
        loop.on_tick = chain(StatusPrinter(loop), view.update if view else None)
        keys.start()
        say(
            "following"
            if config.auto_follow
            else "press f to follow, h hold, i idle, space e-stop, q quit"
        )
        try:
            loop.run(seconds=o.seconds)
        except KeyboardInterrupt as stop:
            say("stopped (SIGTERM)" if isinstance(stop, Terminated) else "stopped (Ctrl-C)")
    finally:
        if previous_sigterm is not None:
            import signal

            signal.signal(signal.SIGTERM, previous_sigterm)
        keys.stop()
        for item in reversed(started):
            item.stop()
        if view is not None:
            view.stop()
        realtime.__exit__(None, None, None)
    if StatusPrinter(loop).enabled:
        print(file=sys.stderr)
    if runner is not None:
        summary.update(runner.tracker.summary())
        summary["robot_error"] = runner.error
    if outcome is not None:
        summary.update(outcome.summary())
        outcome.bus.close()
    ls = loop.summary()
    summary.update(
        loop_rate_hz=ls["rate_hz"],
        latency_ms=ls["latency_ms"],
        jitter_ms=ls["jitter_ms"],
        missed_ticks=ls["missed_ticks"],
        faults={k: v for k, v in ls["faults"].items() if k != "transition"},
        transitions=ls["transitions"],
        loop=ls,
    )
    if o.stats_path:
        write_json(o.stats_path, summary)
    return summary
