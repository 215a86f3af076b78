"""The bus against a real redis-server: key contract both ways, validation, reconnect."""

import json
import time

import numpy as np
import pytest
import redis

from humdex.bus import keys
from humdex.bus.inprocess import InProcessBus
from humdex.bus.redis_bus import BusConnectionError, RedisBus, parse_redis_url, resp_command
from humdex.errors import ConfigError
from humdex.frames import RobotCommand, RobotState


def _command(seed=0):
    """A random command inside the robot's bounds (humdex.robots.limits)."""
    from humdex.robots.limits import BODY_HIGH, BODY_LOW, hand_bounds

    rng = np.random.default_rng(seed)
    hands = {side: rng.uniform(*hand_bounds(side)) for side in ("left", "right")}
    return RobotCommand(
        0.0,
        rng.uniform(BODY_LOW, BODY_HIGH),
        hands=hands,
        hand_mode={"left": "follow", "right": "hold"},
    )


def test_url_parsing():
    assert parse_redis_url("redis://:secret@10.0.0.2:6390/3") == {
        "host": "10.0.0.2",
        "port": 6390,
        "db": 3,
        "password": "secret",
        "username": None,
    }
    assert parse_redis_url("redis://localhost")["port"] == 6379
    for bad in (
        "http://localhost:6379",
        "redis://",
        "redis://host:notaport/0",
        "redis://host:6379/x",
    ):
        with pytest.raises(ConfigError):
            parse_redis_url(bad)


def test_command_keys_as_a_twist2_server_reads_them(redis_server):
    bus = RedisBus.from_url(redis_server.url)
    raw = redis.Redis(port=redis_server.port)
    cmd = _command()
    bus.publish_command(cmd, stamp_ms=1_700_000_000_123)
    body = json.loads(raw.get("action_body_unitree_g1_with_hands"))
    assert len(body) == 35 and np.allclose(body, cmd.body)
    assert int(raw.get("t_action")) == 1_700_000_000_123
    right = json.loads(raw.get("action_wuji_qpos_target_right_unitree_g1_with_hands"))
    assert np.allclose(right, cmd.hands["right"])
    assert int(raw.get("t_action_wuji_hand_left_unitree_g1_with_hands")) == 1_700_000_000_123
    assert raw.get("wuji_hand_mode_right_unitree_g1_with_hands") == b"hold"

    sample = bus.read_command()
    np.testing.assert_allclose(sample.body, cmd.body)
    assert sample.body_stamp_ms == 1_700_000_000_123
    np.testing.assert_allclose(sample.hands["left"], cmd.hands["left"])
    assert sample.hand_mode == {"left": "follow", "right": "hold"}


def test_state_keys_written_by_a_twist2_server_are_read(redis_server):
    raw = redis.Redis(port=redis_server.port)
    state = np.arange(34) * 0.01
    hand = np.linspace(0, 1, 20)
    raw.set("state_body_unitree_g1_with_hands", json.dumps(state.tolist()))
    raw.set("t_state", 1_700_000_000_500)
    raw.set("state_wuji_hand_left_unitree_g1_with_hands", json.dumps(hand.tolist()))
    bus = RedisBus.from_url(redis_server.url)
    got = bus.read_state()
    np.testing.assert_allclose(got.body, state)
    assert got.timestamp == pytest.approx(1_700_000_000.5)
    np.testing.assert_allclose(got.hands["left"], hand)
    assert "right" not in got.hands

    bus.publish_state(RobotState(0.0, state + 1, hands={"right": hand}), stamp_ms=42)
    assert json.loads(raw.get("state_body_unitree_g1_with_hands"))[0] == pytest.approx(1.0)
    assert int(raw.get("t_state")) == 42
    assert int(raw.get("t_state_wuji_hand_right_unitree_g1_with_hands")) == 42


@pytest.fixture(params=["redis", "inprocess"])
def any_bus(request, tmp_path):
    if request.param == "inprocess":
        yield InProcessBus()
        return
    server = request.getfixturevalue("redis_server")
    yield RedisBus.from_url(server.url)


@pytest.mark.parametrize(
    "bad",
    [
        "not json",
        json.dumps([0.0] * 34),
        "[" + ",".join(["NaN"] * 35) + "]",
        json.dumps({"a": 1}),
        json.dumps(["x"] * 35),
        "[1e999" + ",0" * 34 + "]",
    ],
)
def test_malformed_body_is_ignored_and_counted(any_bus, bad):
    any_bus.publish_command(_command())
    any_bus.set_raw(keys.action_body(), bad)
    sample = any_bus.read_command()
    assert sample.body is None
    assert any_bus.malformed[keys.action_body()] == 1
    assert sample.hands["left"].shape == (20,)  # the good keys are still read


def test_malformed_hand_values_and_modes_are_ignored(any_bus):
    any_bus.publish_command(_command())
    any_bus.set_raw(keys.hand_action("left"), json.dumps([0.1] * 19))
    any_bus.set_raw(keys.hand_mode("right"), "dance")
    any_bus.set_raw(keys.T_ACTION, "yesterday")
    sample = any_bus.read_command()
    assert "left" not in sample.hands and "right" in sample.hands
    assert sample.hand_mode == {"left": "follow"}
    assert sample.body is None  # a body without a valid stamp cannot be judged fresh
    assert sum(any_bus.malformed.values()) == 3


def test_json_string_mode_is_accepted(any_bus):
    any_bus.set_raw(keys.hand_mode("left"), json.dumps("default"))
    assert any_bus.read_command().hand_mode == {"left": "default"}


def test_publishing_nan_is_refused(any_bus):
    cmd = _command()
    cmd.body[3] = np.nan
    with pytest.raises(ValueError):
        any_bus.publish_command(cmd)


def test_reconnects_after_redis_restarts(redis_server):
    bus = RedisBus.from_url(redis_server.url, timeout_s=0.2)
    bus.publish_command(_command())
    redis_server.stop()
    t0 = time.monotonic()
    assert bus.read_command().body is None
    assert time.monotonic() - t0 < 0.5  # fails fast: a control loop must not stall on a dead server
    assert bus.connection_errors >= 1
    with pytest.raises(BusConnectionError):
        bus.ping()
    redis_server.start()
    bus.publish_command(_command(1))
    np.testing.assert_allclose(bus.read_command().body, _command(1).body)


def test_unreachable_server_is_one_clear_error():
    from conftest import free_port

    bus = RedisBus.from_url(f"redis://127.0.0.1:{free_port()}/0", timeout_s=0.2)
    with pytest.raises(BusConnectionError, match="cannot reach Redis"):
        bus.ping()


def test_packed_commands_are_the_wire_bytes_redis_py_would_send(redis_server):
    args = ("MSET", "state_body_x", "[0.5, -1e-07]", "mode_é", "follow")
    assert resp_command(*args) == b"".join(redis.Connection().pack_command(*args))
    bus = RedisBus.from_url(redis_server.url)
    bus._set_many({"mode_é": "hold", "empty": ""})
    assert bus._get_many(["mode_é", "empty", "absent"]) == [b"hold", b"", None]
    bus.close()


def test_state_publish_and_next_command_read_share_one_round_trip(any_bus):
    cmd = _command(3)
    any_bus.publish_command(cmd, stamp_ms=77)
    state = RobotState(0.0, np.linspace(-1, 1, 34), hands={"left": np.full(20, 0.25)})
    sends = []
    if isinstance(any_bus, RedisBus):  # count the writes on the held connection
        any_bus.read_command()
        conn = any_bus._connection
        send = conn.send_packed_command
        conn.send_packed_command = lambda packed, **kw: (
            sends.append(len(packed)),
            send(packed, **kw),
        )[1]
    sample = any_bus.publish_state_read_command(state, stamp_ms=88)
    np.testing.assert_allclose(sample.body, cmd.body)
    assert sample.body_stamp_ms == 77 and sample.hand_mode == {"left": "follow", "right": "hold"}
    got = any_bus.read_state()
    np.testing.assert_allclose(got.body, state.body)
    assert got.timestamp == pytest.approx(0.088) and set(got.hands) == {"left"}
    if isinstance(any_bus, RedisBus):
        assert sends[0] == 2  # MSET and MGET in one write


def test_pipelined_round_trip_survives_a_redis_restart(redis_server):
    bus = RedisBus.from_url(redis_server.url, timeout_s=0.2)
    state = RobotState(0.0, np.zeros(34))
    redis_server.stop()
    assert bus.publish_state_read_command(state).body is None
    assert bus.connection_errors >= 1
    redis_server.start()
    bus.publish_command(_command(2))
    np.testing.assert_allclose(
        bus.publish_state_read_command(state, stamp_ms=5).body, _command(2).body
    )
    assert bus.read_state().timestamp == pytest.approx(0.005)
