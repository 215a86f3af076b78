"""Hand server, Redis side against a real redis-server (the device side is untested here: no hand)."""

import json

import numpy as np
import pytest
import redis

from humdex.assets.wuji import wuji_joint_limits
from humdex.bus.redis_bus import RedisBus
from humdex.cli import main
from humdex.robots.hand_server import HandServer, LoopbackTestDriver

KEY = "action_wuji_qpos_target_right_unitree_g1_with_hands"


def _server(url, clock):
    return HandServer(
        RedisBus.from_url(url),
        LoopbackTestDriver(),
        "right",
        rate_hz=100,
        cutoff_hz=5,
        clock_ms=lambda: clock["ms"],
    )


def _write(client, target, stamp, mode="follow"):
    client.mset(
        {
            KEY: json.dumps(list(map(float, target))),
            "t_action_wuji_hand_right_unitree_g1_with_hands": stamp,
            "wuji_hand_mode_right_unitree_g1_with_hands": mode,
        }
    )


def test_follow_is_low_pass_filtered_clipped_and_state_written_back(redis_server):
    clock = {"ms": 5_000_000}
    server = _server(redis_server.url, clock)
    client = redis.Redis(port=redis_server.port)
    _lo, hi = wuji_joint_limits("right")
    target = hi + 0.2  # beyond the limits, inside the margin: clipped
    _write(client, target, clock["ms"])
    first = server.tick().copy()
    assert np.all(first < hi)  # one tick does not jump to the target (low-pass)
    for _ in range(100):
        clock["ms"] += 10
        _write(client, target, clock["ms"])
        sent = server.tick()
    np.testing.assert_allclose(sent, hi, atol=1e-3)  # converged, clipped at the limits
    state = json.loads(client.get("state_wuji_hand_right_unitree_g1_with_hands"))
    assert len(state) == 20 and np.allclose(state, hi, atol=0.01)
    assert int(client.get("t_state_wuji_hand_right_unitree_g1_with_hands")) > 0


def test_stale_target_holds_and_modes(redis_server):
    clock = {"ms": 5_000_000}
    server = _server(redis_server.url, clock)
    client = redis.Redis(port=redis_server.port)
    lo, hi = wuji_joint_limits("right")
    mid = (lo + hi) / 2
    for _ in range(100):
        clock["ms"] += 10
        _write(client, mid, clock["ms"])
        server.tick()
    held = server.tick().copy()
    clock["ms"] += 600  # the last target is now 600 ms old: not followed
    _write(client, hi, clock["ms"] - 600)
    for _ in range(20):
        server.tick()
    np.testing.assert_allclose(server.filtered, held, atol=1e-6)
    assert server.status["stale"] == 20

    _write(client, hi, clock["ms"], mode="hold")  # fresh, but hold mode ignores it
    server.tick()
    np.testing.assert_allclose(server.filtered, held, atol=1e-6)

    _write(client, hi, clock["ms"], mode="default")
    for _ in range(150):
        server.tick()
    np.testing.assert_allclose(server.filtered, server.default_pose, atol=1e-3)

    client.set(KEY, "[1, 2]")  # malformed: counted, never sent
    client.set("wuji_hand_mode_right_unitree_g1_with_hands", "follow")
    server.tick()
    assert server.bus.malformed[KEY] == 1
    assert np.all(np.isfinite(server.driver.sent[-1]))


def test_without_wujihandpy_it_exits_with_one_line(redis_server, capsys):
    pytest.importorskip("redis")
    try:
        import wujihandpy  # noqa: F401

        pytest.skip("wujihandpy is installed here")
    except ImportError:
        pass
    assert (
        main(["hand-server", "--side", "right", "--redis", redis_server.url, "--seconds", "0.1"])
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("humdex: error:") and "wujihandpy" in err[-1]


def test_loopback_test_driver_runs_from_the_cli(redis_server, capsys):
    assert (
        main(
            [
                "hand-server",
                "--side",
                "left",
                "--redis",
                redis_server.url,
                "--driver",
                "loopback-test",
                "--seconds",
                "0.2",
            ]
        )
        == 0
    )
    client = redis.Redis(port=redis_server.port)
    assert len(json.loads(client.get("state_wuji_hand_left_unitree_g1_with_hands"))) == 20


@pytest.mark.parametrize(
    "option, value", [("--rate", "nan"), ("--rate", "-5"), ("--cutoff", "-1"), ("--cutoff", "inf")]
)
def test_rates_that_would_make_the_filter_unsafe_are_one_line_errors(
    redis_server, capsys, option, value
):
    from humdex.cli import main

    code = main(
        [
            "hand-server",
            "--side",
            "right",
            "--redis",
            redis_server.url,
            "--driver",
            "loopback-test",
            "--seconds",
            "0.2",
            option,
            value,
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and option.lstrip("-") in err[0].replace("_hz", "")


@pytest.mark.parametrize("bad", [1e20, -1e20, 4.0])
def test_target_outside_the_physical_bounds_is_counted_and_never_sent(redis_server, bad):
    clock = {"ms": 5_000_000}
    server = _server(redis_server.url, clock)
    client = redis.Redis(port=redis_server.port)
    lo, hi = wuji_joint_limits("right")
    mid = (lo + hi) / 2
    for _ in range(50):
        clock["ms"] += 10
        _write(client, mid, clock["ms"])
        server.tick()
    before = server.tick().copy()
    target = mid.copy()
    target[7] = bad
    for _ in range(20):
        clock["ms"] += 10
        _write(client, target, clock["ms"])
        server.tick()
    assert server.bus.malformed[KEY] == 20
    sent = np.array(server.driver.sent[-20:])
    assert np.all(np.isfinite(sent)) and np.all(sent >= lo) and np.all(sent <= hi)
    np.testing.assert_allclose(sent[-1], before, atol=1e-5)  # held: the refused target is not news
