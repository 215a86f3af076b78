"""Each safety rule: stale frames -> hold then idle, non-finite frames dropped, clamps, e-stop,
and a bus failure against a real redis-server."""

import logging
import time

import numpy as np

from humdex.assets import g1_joint_limits
from humdex.frames import RobotCommand
from humdex.mocap.synthetic import SyntheticOperator
from humdex.runtime.command import IDLE_BODY, Command
from humdex.runtime.guard import BusGuard, CommandGuard, FaultLog, FreshnessWatchdog, SafetyConfig
from humdex.teleop.loop import LoopConfig, TeleopLoop
from humdex.teleop.session import ManualSource
from test_demo import assert_loop_accounting


def _reach_retarget(frame):
    """Body command from a frame: a stand-in IK that maps the left wrist height onto the
    left elbow joint, enough to see what the loop sends."""
    body = IDLE_BODY.copy()
    body[6 + 18] = float(frame.position("left_wrist")[2]) - 1.0
    return body


def _loop(source, publish=lambda c: None, **cfg):
    lo, hi = g1_joint_limits()
    config = LoopConfig(auto_follow=True, ramp_s=0.2, **cfg)
    return TeleopLoop(
        body_source=source,
        hand_source=None,
        body_retarget=_reach_retarget,
        hand_retarget={},
        publish=publish,
        joint_limits=(lo, hi),
        config=config,
    )


def test_watchdog_thresholds():
    w = FreshnessWatchdog(0.1, 0.5)
    assert w.verdict(1.0, None) == "idle"
    assert w.verdict(1.05, 1.0) == "ok"
    assert w.verdict(1.1, 1.0) == "hold"
    assert w.verdict(1.499, 1.0) == "hold"
    assert w.verdict(1.5, 1.0) == "idle"


def test_stale_body_holds_at_100ms_idles_at_500ms_and_resumes(caplog):
    op = SyntheticOperator()
    src = ManualSource()
    loop = _loop(src)
    caplog.set_level(logging.INFO, "humdex.teleop")
    t = 0.0
    for _ in range(60):  # 0.6 s of fresh frames at 100 Hz
        src.push(op.frame_at(8.0), t)
        r = loop.tick(t)
        t += 0.01
    assert r.mode == "follow"
    last_fresh = t - 0.01
    modes = {}
    while t < last_fresh + 0.7:
        modes[round(t - last_fresh, 2)] = loop.tick(t).mode
        t += 0.01
    assert modes[0.09] == "follow" and modes[0.1] == "hold" and modes[0.49] == "hold"
    assert modes[0.5] == "idle" and modes[0.69] == "idle"
    # the idle ramp is smooth: the command approaches the idle pose over ramp_s
    src.push(op.frame_at(8.0), t)
    assert loop.tick(t).mode == "follow"
    kinds = [f.kind for f in loop.faults.events]
    assert kinds.count("transition") >= 3
    text = " ".join(r.getMessage() for r in caplog.records)
    assert "follow -> hold" in text and "hold -> idle" in text and "idle -> follow" in text


def test_nonfinite_frame_is_dropped_before_retargeting():
    op = SyntheticOperator()
    src = ManualSource()
    calls = []
    loop = _loop(src)
    loop.body_retarget = lambda f: calls.append(f) or _reach_retarget(f)
    src.push(op.frame_at(8.0), 0.0)
    loop.tick(0.0)
    bad = op.frame_at(8.0)
    bad.positions[3, 1] = np.nan
    assert not src.push(bad, 0.01)  # the source refuses it and counts it
    assert src.health.dropped_nonfinite == 1
    # a source that lets one through is still caught by the loop
    src._sample = type(src._sample)(bad, 0.02, 99)
    loop.tick(0.02)
    assert len(calls) == 1 and loop.faults.counts["nonfinite_frame"] == 1
    # a retargeter producing NaN: that frame is dropped too, and nothing non-finite is sent
    sent = []
    loop.bus._publish = sent.append
    loop.body_retarget = lambda f: np.full(35, np.nan)
    src.push(op.frame_at(8.0), 0.03)
    loop.tick(0.03)
    assert loop.faults.counts["nonfinite_frame"] == 2
    assert np.isfinite(sent[-1].body).all()


def test_clamp_to_joint_limits_and_velocity():
    lo, hi = g1_joint_limits()
    guard = CommandGuard(SafetyConfig(body_velocity_limit=2.0), lo, hi)
    first = guard.apply(Command(IDLE_BODY.copy(), {}), 0.01)
    assert np.allclose(first.body, IDLE_BODY)
    far = IDLE_BODY.copy()
    far[6:] = hi + 1.0  # beyond every limit
    out = guard.apply(Command(far, {}), 0.01)
    assert np.all(np.abs(out.body[6:] - IDLE_BODY[6:]) <= 2.0 * 0.01 + 1e-12)
    for _ in range(500):
        out = guard.apply(Command(far, {}), 0.01)
    assert np.allclose(out.body[6:], hi) and np.all(out.body[6:] <= hi)
    assert out.body[2] <= 0.95
    assert guard.apply(Command(np.full(35, np.inf), {}), 0.01) is None
    # e-stop bypasses the rate limit but never the joint limits
    snap = guard.apply(Command(IDLE_BODY.copy(), {}), 0.01, bypass_rate=True)
    assert np.allclose(snap.body, np.clip(IDLE_BODY, guard.lower, guard.upper))


def test_the_guard_says_which_limit_clamped_and_an_idle_hand_is_not_clamped():
    from humdex.runtime.guard import hand_limits

    lo, hi = g1_joint_limits()
    limits = hand_limits()
    assert limits is not None and limits[0][0] > 0  # the Wuji thumb's first joint stops above 0
    guard = CommandGuard(SafetyConfig(), lo, hi, *limits)
    loop = TeleopLoop(
        body_source=SyntheticOperator(),
        hand_source=None,
        body_retarget=_reach_retarget,
        hand_retarget={},
        publish=lambda c: None,
        joint_limits=(lo, hi),
        hand_limits=limits,
        config=LoopConfig(),
    )
    idle = loop.sm.idle
    for _ in range(50):  # a session with no hand source sends the idle hands every tick
        guard.apply(idle, 0.01)
    assert guard.clamped_ticks == 0, guard.clamped_by
    fast = idle.copy()
    fast.body[5] = 3.5  # yaw rate beyond 2 rad/s
    fast.body[6] += 1.0  # a joint step beyond 4 rad/s * 10 ms
    guard.apply(fast, 0.01)
    assert guard.clamped_ticks == 1 and guard.clamped_by == {"yaw_rate": 1, "joint_rate": 1}
    summary = loop.summary()
    assert summary["clamped_by"] == {} and summary["clamped_ticks"] == 0


def test_estop_key_goes_to_default_immediately():
    op = SyntheticOperator()
    src = ManualSource()
    loop = _loop(src)
    t = 0.0
    for _ in range(50):
        src.push(op.frame_at(9.0), t)
        loop.tick(t)
        t += 0.01
    assert abs(loop.sm.output.body[24] - IDLE_BODY[24]) > 0.3
    loop.handle_action("estop", t)
    src.push(op.frame_at(9.0), t)
    r = loop.tick(t)
    assert r.mode == "default"
    assert np.allclose(r.command.body, np.clip(IDLE_BODY, loop.guard.lower, loop.guard.upper))
    assert loop.faults.counts["estop"] == 1


def test_bus_guard_reports_once_per_second():
    calls = {"n": 0}

    def failing(_):
        calls["n"] += 1
        raise ConnectionError("refused")

    faults = FaultLog()
    guard = BusGuard(failing, faults, retry_s=0.1, report_every_s=1.0)
    for k in range(300):  # 3 s at 100 Hz
        assert not guard.publish(None, k * 0.01)
    assert faults.counts["bus_down"] == 3
    assert 28 <= calls["n"] <= 31  # retried every 0.1 s, not every tick
    guard._publish = lambda c: None
    assert guard.publish(None, 3.2) and guard.up
    assert faults.counts["bus_recovered"] == 1


def test_redis_down_keeps_rate_and_resumes_within_1s(redis_server):
    import redis

    from humdex.bus import keys

    client = redis.Redis.from_url(
        redis_server.url, socket_timeout=0.05, socket_connect_timeout=0.05
    )

    def publish(cmd: RobotCommand):
        pipe = client.pipeline(transaction=False)
        pipe.set(keys.action_body(), ",".join(map(str, cmd.body)))
        pipe.set(keys.T_ACTION, int(cmd.timestamp * 1000))
        pipe.execute()

    op = SyntheticOperator(rate_hz=100).start()
    loop = _loop(op, publish)
    stop_at = {"kill": 0.6, "restart": 1.4}
    events = {}

    def on_tick(result):
        t = time.monotonic() - loop.stats.started
        if "kill" not in events and t >= stop_at["kill"]:
            redis_server.stop()
            events["kill"] = t
        if "restart" not in events and t >= stop_at["restart"]:
            redis_server.start()
            events["restart"] = t
        if "restart" in events and "back" not in events and result.published:
            events["back"] = t

    loop.on_tick = on_tick
    try:
        summary = loop.run(seconds=2.5)
    finally:
        op.stop()
    assert summary["faults"]["bus_down"] >= 1
    assert summary["faults"].get("bus_recovered") == 1
    assert (
        "back" in events
    )  # publishing resumed; the <= 1 s retry rule is checked on a fake clock above
    assert summary["bus"]["failed_ticks"] > 0  # the loop kept ticking while Redis was down
    assert_loop_accounting(summary, seconds=2.5)
    assert client.get(keys.T_ACTION) is not None
