"""The deadline scheduler and the loop: fixed rate without drift, skipped (never burst) ticks,
only fresh frames retargeted, latency measured from receive to publish."""

import time

import numpy as np
import pytest

from humdex.assets import g1_joint_limits
from humdex.mocap.base import MocapSource
from humdex.mocap.synthetic import SyntheticOperator
from humdex.runtime.command import IDLE_BODY
from humdex.teleop.loop import DeadlineScheduler, LoopConfig, TeleopLoop
from test_demo import assert_loop_accounting


class FakeClock:
    """A clock that advances only when slept on (plus programmable work time)."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t

    def sleep(self, d):
        self.t += d


def test_scheduler_deadlines_do_not_drift():
    clock = FakeClock()
    s = DeadlineScheduler(100.0, spin_s=0.0, clock=clock, sleep=clock.sleep)
    t0 = s.start()
    for k in range(1, 1001):
        clock.t += 0.003  # each tick works 3 ms
        deadline, jitter = s.wait_next()
        assert deadline == pytest.approx(t0 + k * 0.01)
        assert jitter == pytest.approx(0.0, abs=1e-9)
    assert s.missed == 0


def test_scheduler_skips_missed_ticks_instead_of_bursting():
    clock = FakeClock()
    s = DeadlineScheduler(100.0, spin_s=0.0, clock=clock, sleep=clock.sleep)
    t0 = s.start()
    clock.t += 0.035  # a 35 ms stall
    deadline, _ = s.wait_next()
    assert s.missed == 3
    assert deadline == pytest.approx(t0 + 0.04)
    ((noticed, skipped, late),) = s.missed_events  # when, how many, how late: for attribution
    assert noticed == pytest.approx(t0 + 0.035) and skipped == 3 and late == pytest.approx(0.025)
    deadline, _ = s.wait_next()
    assert deadline == pytest.approx(t0 + 0.05)


def test_real_clock_deadlines_are_never_early_and_on_the_grid():
    """On the real clock (however loaded the machine): a tick never starts before its deadline,
    deadlines sit on the fixed grid t0 + k * period, and late ticks are skipped and counted."""
    s = DeadlineScheduler(200.0)
    start = s.start()
    previous = start
    for _ in range(40):
        deadline, jitter = s.wait_next()
        assert time.monotonic() >= deadline and jitter >= 0
        k = (deadline - start) / s.period
        assert k == pytest.approx(round(k), abs=1e-6) and deadline > previous
        previous = deadline
    assert round((previous - start) / s.period) == 40 + s.missed


class CountingSource(MocapSource):
    name = "counting"

    def push(self, value, t):
        self._deliver(value, t)


def test_only_fresh_frames_are_retargeted_and_latency_measured():
    op = SyntheticOperator()
    src = CountingSource()
    calls = []
    hand_calls = []
    sent = []
    lo, hi = g1_joint_limits()
    loop = TeleopLoop(
        body_source=src,
        hand_source=op.hands,
        body_retarget=lambda f: calls.append(f) or IDLE_BODY,
        hand_retarget={
            "left": lambda k: hand_calls.append(k) or np.zeros(20),
            "right": lambda k: np.zeros(20),
        },
        publish=sent.append,
        joint_limits=(lo, hi),
        config=LoopConfig(auto_follow=True),
    )
    now = time.monotonic()
    src.push(op.frame_at(5.0), now)
    op.hands._deliver(op.hands_at(5.0), now)
    loop.tick(now + 0.001)
    loop.tick(now + 0.011)  # nothing new: nothing retargeted
    loop.tick(now + 0.021)
    assert len(calls) == 1 and len(hand_calls) == 1
    assert len(sent) == 3 and loop.stats.fresh_body == 1
    assert len(loop.stats.latency_body) == 1 and loop.stats.latency_body[0] > 0
    assert set(sent[-1].hands) == {"left", "right"}
    assert sent[-1].hand_mode["left"] == "follow"


def test_loop_runs_at_rate_with_synthetic_operator():
    op = SyntheticOperator(rate_hz=100).start()
    sent = []
    lo, hi = g1_joint_limits()
    loop = TeleopLoop(
        body_source=op,
        hand_source=op.hands,
        body_retarget=lambda f: IDLE_BODY,
        hand_retarget={},
        publish=sent.append,
        joint_limits=(lo, hi),
        config=LoopConfig(auto_follow=True, rate_hz=100),
    )
    try:
        summary = loop.run(seconds=1.0)
    finally:
        op.stop()
    assert_loop_accounting(summary, seconds=1.0)  # how fast it ran is bench/teleop.py's job
    # every tick publishes: one per period on the grid, plus event ticks woken by fresh frames
    assert 0 < summary["fresh_body_frames"] <= summary["ticks"] + summary["event_ticks"]
    assert len(sent) == summary["ticks"] + summary["event_ticks"] == summary["published"]
    assert 0 < summary["latency_ms"]["p50"] <= summary["latency_ms"]["p99"]
    assert summary["transitions"][0]["to"] == "follow"
    assert all(np.isfinite(c.body).all() for c in sent)


def _run_with_off_grid_source(event_driven: bool, seconds: float = 0.6):
    """A 40 Hz source (never phase-locked to the 100 Hz grid) pushing from its own thread;
    returns the loop summary and, per retargeted frame, (was it an event tick, its latency)."""
    import threading

    op = SyntheticOperator()
    src = CountingSource()
    frame = op.frame_at(5.0)
    done = threading.Event()

    def feed():
        while not done.wait(0.025):
            src.push(frame, time.monotonic())

    lo, hi = g1_joint_limits()
    loop = TeleopLoop(
        body_source=src,
        hand_source=None,
        body_retarget=lambda f: IDLE_BODY,
        hand_retarget={},
        publish=lambda c: None,
        joint_limits=(lo, hi),
        config=LoopConfig(auto_follow=True, event_driven=event_driven),
    )
    served = []
    tick = loop.tick

    def spy(now=None, jitter=0.0):
        n = len(loop.stats.latency_body)
        result = tick(now, jitter)
        if len(loop.stats.latency_body) > n:
            served.append((jitter is None, loop.stats.latency_body[-1]))
        return result

    loop.tick = spy
    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        summary = loop.run(seconds=seconds)
    finally:
        done.set()
        feeder.join(1)
    assert src.seq > 0
    return summary, served, src


def test_event_driven_loop_retargets_frames_on_arrival_and_keeps_the_grid():
    summary, served, src = _run_with_off_grid_source(event_driven=True)
    assert_loop_accounting(summary, seconds=0.6)  # the grid still ticks every period
    assert summary["event_ticks"] > 0 and len(served) >= 10
    by_event = [lat for ev, lat in served if ev]
    # frames are picked up when they arrive, not at the next grid tick (however loaded the
    # machine, most of them: a frame landing in the spin just before a grid tick is left to it)
    assert len(by_event) >= len(served) / 2
    assert np.median(by_event) < 0.5 * 0.01  # well under the up-to-a-period wait of polling
    assert summary["published"] == summary["ticks"] + summary["event_ticks"]
    assert not src._listeners  # the loop stopped listening when it ended


def test_polling_loop_picks_frames_up_at_grid_ticks_only():
    summary, served, _ = _run_with_off_grid_source(event_driven=False)
    assert summary["event_ticks"] == 0 and served and not any(ev for ev, _ in served)


# --- keys ----------------------------------------------------------------------------------------


def test_evdev_keys_parse_kernel_input_events(tmp_path):
    import os
    import struct

    from humdex.teleop.keys import EVENT_FORMAT, KEY_CODES, EvdevKeys

    fifo = tmp_path / "event0"
    os.mkfifo(fifo)
    writer_fd = os.open(fifo, os.O_RDWR)  # keep the pipe open on both ends
    keys = EvdevKeys(str(fifo), {"KEY_B": "follow", "KEY_C": "estop", "30": "hold"}).start()
    try:

        def ev(t, code, value):
            return struct.pack(EVENT_FORMAT, 1, 0, t, code, value)

        data = (
            ev(1, KEY_CODES["KEY_B"], 1)
            + ev(0, 0, 0)  # press + SYN
            + ev(1, KEY_CODES["KEY_B"], 2)  # auto-repeat: ignored
            + ev(1, KEY_CODES["KEY_B"], 0)  # release: ignored
            + ev(1, KEY_CODES["KEY_A"], 1)
            + ev(1, KEY_CODES["KEY_Q"], 1)  # unbound
            + ev(1, KEY_CODES["KEY_C"], 1)
        )
        os.write(writer_fd, data[:30])  # a record split across reads
        time.sleep(0.05)
        os.write(writer_fd, data[30:])
        deadline = time.monotonic() + 2
        got = []
        while len(got) < 3 and time.monotonic() < deadline:
            got += keys.poll()
            time.sleep(0.01)
    finally:
        keys.stop()
        os.close(writer_fd)
    assert got == ["follow", "hold", "estop"]


def test_key_config_errors_are_one_line():
    from humdex.errors import ConfigError, HumdexError
    from humdex.teleop.keys import EvdevKeys, TerminalKeys

    with pytest.raises(ConfigError):
        TerminalKeys({"x": "dance"})
    with pytest.raises(ConfigError):
        EvdevKeys("/dev/null", {"KEY_NOPE": "follow"})
    with pytest.raises(HumdexError, match="cannot open key device"):
        EvdevKeys("/nonexistent/event9", {"KEY_A": "follow"})


def test_terminal_keys_drive_the_loop():
    from humdex.teleop.keys import TerminalKeys

    keys = TerminalKeys({"f": "follow", " ": "estop", "q": "quit"})
    keys.feed(b"Fx q")
    assert keys.poll() == ["follow", "estop", "quit"]
    lo, hi = g1_joint_limits()
    loop = TeleopLoop(
        body_source=None,
        hand_source=None,
        body_retarget=None,
        hand_retarget={},
        publish=lambda c: None,
        joint_limits=(lo, hi),
        keys=keys,
    )
    keys.feed(b" ")
    assert loop.tick(1.0).mode == "default"
    keys.feed(b"q")
    loop.tick(1.01)
    assert loop.quit


def test_phase_lock_moves_ticks_just_after_arrivals_without_changing_the_period():
    from humdex.teleop.loop import PhaseLock

    period = 0.01
    lock = PhaseLock(period, lead=0.0005)
    t0 = 0.0
    arrival_phase = 0.0062  # frames arrive 6.2 ms after each deadline: they wait 3.8 ms
    shifts = []
    for k in range(400):
        r = k * period + arrival_phase
        s = lock.observe(r, k + 1, t0)
        assert abs(s) <= lock.max_slew + 1e-12  # bounded: the period stays 10 ms +- 1 %
        t0 += s
        shifts.append(s)
    assert lock.locked
    wait = (t0 - arrival_phase) % period  # deadline after the arrival
    assert wait == pytest.approx(0.0005, abs=1e-4)
    # a source at 120 Hz never locks: nothing is slewed
    other = PhaseLock(period, lead=0.0005)
    assert all(other.observe(k / 120, k + 1, 0.0) == 0.0 for k in range(200))
    assert not other.locked


def test_realtime_scheduling_is_inherited_and_restored():
    import os
    import threading

    from humdex.realtime import realtime_scheduling

    if not hasattr(os, "sched_getscheduler"):
        pytest.skip("no POSIX scheduling API on this platform")
    before = os.sched_getscheduler(0)
    seen = {}
    with realtime_scheduling(5) as active:
        if not active:
            pytest.skip("SCHED_FIFO not permitted here (needs root or CAP_SYS_NICE)")
        t = threading.Thread(target=lambda: seen.update(policy=os.sched_getscheduler(0)))
        t.start()
        t.join()
        assert os.sched_getscheduler(0) == os.SCHED_FIFO
    assert seen["policy"] == os.SCHED_FIFO  # a source thread started inside inherits it
    assert os.sched_getscheduler(0) == before


def test_teleop_hands_close_the_operators_pinches_by_default():
    """The default teleop hand stage (auto: the shipped MLP + pinch closure) makes the robot's thumb
    meet the finger the operator pinches; the bare MLP misses most such contacts by millimetres."""
    from humdex.frames import HandKeypoints
    from humdex.retarget.hand import human_hand as hh
    from humdex.retarget.hand.kinematics import WujiHandKinematics
    from humdex.teleop.retargeting import build_hand_stages

    stages, desc = build_hand_stages("auto")
    assert "pinch closure" in desc and set(stages) == {"left", "right"}
    kin = WujiHandKinematics("right")
    poses = hh.canonical_keypoints(side="right")
    for finger, name in enumerate(("pinch_index", "pinch_middle", "pinch_ring", "pinch_little"), 1):
        q = stages["right"](HandKeypoints(0.0, "right", "mediapipe21", poses[name]))
        tips = kin.fingertips(q)
        assert np.linalg.norm(tips[finger] - tips[0]) < 0.01, name


def test_recent_samples_keep_the_latest_in_order_in_constant_memory():
    from humdex.teleop.stats import LoopStats, RecentSamples, percentiles

    ring = RecentSamples(capacity=4)
    for v in range(1, 4):
        ring.append(float(v))
    np.testing.assert_array_equal(np.asarray(ring), [1, 2, 3])
    for v in range(4, 11):
        ring.append(float(v))
    assert len(ring) == 4 and ring.total == 10
    np.testing.assert_array_equal(np.asarray(ring), [7, 8, 9, 10])  # oldest first after wrapping
    assert ring[-1] == 10 and ring[0] == 7
    np.testing.assert_array_equal(ring.latest(2), [9, 10])
    np.testing.assert_array_equal(ring.latest(10), [7, 8, 9, 10])  # no more than are kept
    assert percentiles(ring, (50,)) == {"p50": 8.5}
    # LoopStats reads them as arrays: summary and status line work on a fresh and a used one.
    stats = LoopStats(100.0)
    assert "nan" in stats.status_line("idle", 0, True) and stats.summary()["latency_ms"] == {}
    stats.latency_body.append(0.002)
    stats.jitter.append(-0.0001)
    assert (
        stats.summary()["latency_ms"]["p50"] == 2.0 and stats.summary()["jitter_ms"]["p50"] == 0.1
    )
