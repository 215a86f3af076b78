"""The demo session: the synthetic operator -> T-pose calibration -> teleop loop -> bus ->
simulated G1 (its own thread), with a JSON summary at the end."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

from humdex.teleop.loop import LoopConfig


@dataclass
class DemoOptions:
    seconds: float | None = None
    redis_url: str | None = None
    robot_mode: str = "auto"
    fetch: bool = True
    hand_method: str = "mlp"
    hand_models: dict[str, str] = field(default_factory=dict)
    rate_hz: float = 100.0
    viz: bool = False
    viz_port: int = 8765
    stats_path: str | None = None
    realtime_robot: bool = True


def _say(message: str) -> None:
    print(f"humdex demo: {message}", file=sys.stderr, flush=True)


def run_demo(o: DemoOptions) -> dict:
    from humdex.mocap.synthetic import SyntheticOperator
    from humdex.robots.sim import SimRobot
    from humdex.teleop.calibration import capture_tpose
    from humdex.teleop.retargeting import BodyStage, build_hand_stages
    from humdex.teleop.session import (
        SimRobotRunner,
        StatusPrinter,
        build_loop,
        chain,
        choose_robot_mode,
        make_bus,
    )
    from humdex.teleop.stats import write_json

    mode, why = choose_robot_mode(o.robot_mode, o.fetch)
    _say(f"robot: simulated G1, {mode} mode ({why})")
    bus = make_bus(o.redis_url)
    _say(f"bus: {'Redis ' + o.redis_url if o.redis_url else 'in-process'}")
    robot = SimRobot(mode=mode, hands="auto", camera=False)
    body = BodyStage()
    hands, hands_desc = build_hand_stages(o.hand_method, o.hand_models)
    _say(hands_desc)
    operator = SyntheticOperator(rate_hz=100.0)
    runner = SimRobotRunner(robot, bus, realtime=o.realtime_robot)
    view = None
    loop = None
    started = time.monotonic()
    try:
        runner.start()
        operator.start()
        _say("calibrating: operator in T-pose")
        calibration = capture_tpose(operator, seconds=1.0, timeout_s=10.0)
        body.calibrate(calibration.rest)
        _say(f"calibrated: operator height {calibration.height_m:.2f} m; following")
        config = LoopConfig(rate_hz=o.rate_hz, auto_follow=True)
        loop = build_loop(operator, operator.hands, body, hands, bus, config)
        if o.viz:
            from humdex.viz.live import LiveView

            view = LiveView(port=o.viz_port, robot_qpos=runner.snapshot,
                            status=lambda: loop.stats.status_line(loop.sm.mode, 0, loop.bus.up))
            view.start()
            _say(f"live view: {view.url}")
        loop.on_tick = chain(StatusPrinter(loop), view.update if view else None)
        remaining = None if o.seconds is None else max(o.seconds - (time.monotonic() - started), 0.5)
        try:
            loop.run(seconds=remaining)
        except KeyboardInterrupt:
            _say("stopped (Ctrl-C)")
    finally:
        operator.stop()
        runner.stop()
        if view is not None:
            view.stop()
        if StatusPrinter(loop).enabled if loop else False:
            print(file=sys.stderr)
    summary = {"robot_mode": mode, "robot_mode_reason": why, "hands": hands_desc,
               "bus": "redis" if o.redis_url else "in-process"}
    summary.update(runner.tracker.summary())
    loop_summary = loop.summary()
    summary["loop_rate_hz"] = loop_summary["rate_hz"]
    summary["latency_ms"] = loop_summary["latency_ms"]
    summary["jitter_ms"] = loop_summary["jitter_ms"]
    summary["missed_ticks"] = loop_summary["missed_ticks"]
    summary["faults"] = {k: v for k, v in loop_summary["faults"].items() if k != "transition"}
    summary["transitions"] = loop_summary["transitions"]
    summary["robot_error"] = runner.error
    summary["loop"] = loop_summary
    if o.stats_path:
        write_json(o.stats_path, summary)
    return summary
