"""Soak: the simulated robot fed random finite and non-finite commands over a real Redis.

For a minute (HUMDEX_SOAK_SECONDS), tick by tick in lockstep, a random body command and hand
target are written to Redis with fresh stamps, then the sim loop runs one tick: a bad value
(outside the physical bounds, non-finite, the wrong length, not JSON) must be counted exactly
once and never applied (the robot keeps the last good command), a good one applied, and the
robot's state stays finite. A real `humdex sim` process then gets the issue's reproducer (a
35-D command of 1e20, which segfaulted MuJoCo) and must stay alive and count it.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import redis

from humdex.bus import keys
from humdex.bus.redis_bus import RedisBus
from humdex.frames import RobotCommand
from humdex.robots.limits import BODY_HIGH, BODY_LOW, hand_bounds
from humdex.robots.sim_process import SimLoop

SOAK_SECONDS = float(os.environ.get("HUMDEX_SOAK_SECONDS", "60"))
BODY_KEY = keys.action_body()
HAND_KEY = keys.hand_action("right")


def _random_value(rng, low: np.ndarray, high: np.ndarray) -> tuple[str, np.ndarray | None]:
    """(text for Redis, the vector when the bus must accept it, else None)."""
    good = rng.uniform(low, high)
    kind = rng.choice(
        ["good", "good", "huge", "outside", "nan", "inf", "short", "garbage", "nested"]
    )
    if kind == "good":
        return json.dumps(good.tolist()), good
    values = good.tolist()
    i = int(rng.integers(len(values)))
    if kind == "huge":
        values[i] = float(rng.choice([1e20, -1e20, 1e308]))
    elif kind == "outside":
        values[i] = float(high[i] + rng.uniform(0.01, 10.0))
    elif kind == "nan":
        values[i] = math.nan
    elif kind == "inf":
        values[i] = -math.inf
    elif kind == "short":
        values = values[:i]
    elif kind == "nested":
        values[i] = [values[i]]
    else:
        return rng.choice(["", "[", "null", '{"a": 1}', "1e20", "\x00\xff"]), None
    return json.dumps(values), None


def test_soak_random_commands_over_redis_are_applied_only_when_good(redis_server, kinematic):
    client = redis.Redis(port=redis_server.port)
    bus = RedisBus.from_url(redis_server.url)
    kinematic.reset()
    clock = {"ms": 1_700_000_000_000}  # robot time: a loaded CI machine must not make a fresh
    loop = SimLoop(kinematic, bus, clock_ms=lambda: clock["ms"])  # command look stale
    hand_low, hand_high = hand_bounds("right")
    rng = np.random.default_rng(17)
    expected_bad = {BODY_KEY: 0, HAND_KEY: 0}
    applied_body = kinematic.body_command.copy()
    applied_hand = kinematic.hand_targets["right"].copy()
    ticks, seen_good = 0, False
    deadline = time.monotonic() + SOAK_SECONDS
    while time.monotonic() < deadline:
        body_text, body = _random_value(rng, BODY_LOW, BODY_HIGH)
        hand_text, hand = _random_value(rng, hand_low, hand_high)
        clock["ms"] += 20
        now = clock["ms"]
        client.mset(
            {
                BODY_KEY: body_text,
                keys.T_ACTION: now,
                HAND_KEY: hand_text,
                keys.t_hand_action("right"): now,
            }
        )
        loop.tick()
        ticks += 1
        if body is None:
            expected_bad[BODY_KEY] += 1
        else:
            applied_body = body.copy()
            applied_body[6:] = np.clip(body[6:], kinematic.joint_lower, kinematic.joint_upper)
        if hand is None:
            expected_bad[HAND_KEY] += 1
        else:
            applied_hand = np.clip(
                hand, kinematic.hand_lower["right"], kinematic.hand_upper["right"]
            )
        seen_good = seen_good or body is not None
        assert loop.watchdog.status in (("fresh", "hold") if seen_good else ("idle",))
        np.testing.assert_array_equal(kinematic.body_command, applied_body)  # never a bad one
        np.testing.assert_array_equal(kinematic.hand_targets["right"], applied_hand)
        state = kinematic.state()
        assert np.isfinite(state.body).all() and np.isfinite(state.hands["right"]).all()
    assert ticks > 100
    assert {
        k: bus.malformed[k] for k in expected_bad
    } == expected_bad  # each bad value counted once
    assert sum(bus.malformed.values()) == sum(expected_bad.values())


def test_sim_process_survives_the_1e20_command_and_counts_it(redis_server):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "humdex",
            "sim",
            "--redis",
            redis_server.url,
            "--no-policy",
            "--seconds",
            "3",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    client = redis.Redis(port=redis_server.port)
    try:
        deadline = time.monotonic() + 60
        while client.get(keys.state_body()) is None and time.monotonic() < deadline:
            time.sleep(0.05)
        for _ in range(20):
            client.mset({BODY_KEY: json.dumps([1e20] * 35), keys.T_ACTION: int(time.time() * 1000)})
            time.sleep(0.02)
        state = json.loads(client.get(keys.state_body()))
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err  # was -11 (SIGSEGV): MuJoCo got a 1e20 root height
    assert np.isfinite(state).all() and max(abs(v) for v in state[5:]) < 4.0
    assert "out of bounds" in err
    assert json.loads(out.strip().splitlines()[-1])["malformed_values"] >= 1


@pytest.fixture(scope="module")
def kinematic():
    from humdex.robots.sim import SimRobot

    return SimRobot(mode="kinematic", camera=False)


def test_direct_apply_refuses_what_the_bus_would(kinematic):
    kinematic.reset()
    before = kinematic.body_command.copy()
    for bad in (1e20, math.nan, 5.0):
        command = BODY_LOW + (BODY_HIGH - BODY_LOW) / 2
        command[2] = bad
        with pytest.raises(Exception, match="refused"):
            kinematic.apply(RobotCommand(0.0, command))
    np.testing.assert_array_equal(kinematic.body_command, before)


def test_non_finite_policy_outputs_are_counted_and_never_become_targets():
    from humdex.robots import twist2 as tw

    outputs = iter(
        [np.full(tw.NUM_JOINTS, np.nan), np.full(tw.NUM_JOINTS, 1e30), np.zeros(tw.NUM_JOINTS)]
    )
    controller = tw.Twist2Controller(policy=lambda obs: next(outputs))
    q, zeros3 = tw.Q_DEFAULT.copy(), np.zeros(3)
    targets = [
        controller.act(tw.IDLE_COMMAND, zeros3, zeros3[:2], q, np.zeros(tw.NUM_JOINTS))
        for _ in range(3)
    ]
    assert controller.rejected_outputs == 1
    np.testing.assert_array_equal(targets[0], tw.Q_DEFAULT)  # NaN: the default pose instead
    bound = tw.ACTION_CLIP * tw.ACTION_SCALE  # a finite 1e30 is clipped into the action range
    assert np.all(np.abs(targets[1] - tw.Q_DEFAULT) <= bound + 1e-12)
