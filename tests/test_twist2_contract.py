"""The TWIST2 read set on a real redis-server: after one tick of each humdex publisher of robot
commands, every key TWIST2's low-level server reads (and t_action) is there and parses as JSON of
the right length; `humdex sim` names the key a TWIST2 server would crash on; recorded frames carry
the neck command HumDex's converter reads."""

import json
import math

import numpy as np
import pytest
import redis

from conftest import shared_path
from humdex.bus import keys
from humdex.bus.inprocess import InProcessBus
from humdex.bus.redis_bus import RedisBus
from humdex.frames import RobotCommand
from humdex.robots import twist2 as tw


def assert_twist2_read_set(url: str, robot: str = keys.ROBOT_KEY) -> None:
    """What TWIST2's server does with each key each tick: GET it and json.loads it."""
    client = redis.Redis.from_url(url)
    for name, dim in keys.twist2_read_set(robot).items():
        raw = client.get(name)
        assert raw is not None, f"{name} is missing: a TWIST2 low-level server would crash on it"
        value = json.loads(raw)
        if dim is None:
            assert isinstance(value, int) and value > 0, f"{name}: {value!r} is not an int-ms stamp"
        else:
            assert isinstance(value, list) and len(value) == dim, (
                f"{name}: {raw!r} is not {dim} numbers"
            )
            assert all(isinstance(v, float) and math.isfinite(v) for v in value), name


@pytest.fixture
def empty_bus(redis_server):
    """The server flushed, and a humdex bus on it."""
    redis.Redis.from_url(redis_server.url).flushdb()
    bus = RedisBus.from_url(redis_server.url)
    yield bus
    bus.close()


def test_the_read_set_is_twist2s(empty_bus, redis_server):
    assert list(keys.twist2_command_keys()) == [
        "action_body_unitree_g1_with_hands",
        "action_hand_left_unitree_g1_with_hands",
        "action_hand_right_unitree_g1_with_hands",
        "action_neck_unitree_g1_with_hands",
    ]
    neck = np.array([0.2, -0.1])
    empty_bus.publish_command(
        RobotCommand(0.0, tw.IDLE_COMMAND, neck=neck, dex3={"right": np.full(7, 0.5)})
    )
    assert_twist2_read_set(redis_server.url)
    client = redis.Redis.from_url(redis_server.url)
    assert json.loads(client.get(keys.action_neck())) == neck.tolist()
    assert json.loads(client.get(keys.dex3_hand_action("right"))) == [0.5] * 7
    assert json.loads(client.get(keys.dex3_hand_action("left"))) == [0.0] * 7
    with pytest.raises(ValueError):  # never a NaN on the robot's keys
        empty_bus.publish_command(RobotCommand(0.0, tw.IDLE_COMMAND, neck=np.array([np.nan, 0.0])))


def test_teleop_loop_tick(empty_bus, redis_server):
    from humdex.assets import g1_joint_limits
    from humdex.mocap.synthetic import SyntheticOperator
    from humdex.runtime.command import IDLE_BODY
    from humdex.teleop.loop import LoopConfig, TeleopLoop
    from humdex.teleop.session import bus_publisher

    op = SyntheticOperator(rate_hz=100)
    loop = TeleopLoop(
        body_source=op,
        hand_source=None,
        body_retarget=lambda f: IDLE_BODY,
        hand_retarget={},
        publish=bus_publisher(empty_bus),
        joint_limits=g1_joint_limits(),
        config=LoopConfig(),
    )
    assert loop.tick().published
    assert_twist2_read_set(redis_server.url)


def test_deploy_tick(tmp_path, empty_bus, redis_server):
    from humdex.policy.act.deploy import DeployConfig, DeployLoop
    from test_act_deploy import FakeRobot, _checkpoint

    loop = DeployLoop(
        _checkpoint(tmp_path),
        empty_bus,
        None,
        DeployConfig(policy="-", seconds=1.0, inference="thread"),
    )
    with FakeRobot(RedisBus.from_url(redis_server.url)):
        loop.wait_until_ready()
        report = loop.run()
    loop.close()
    assert report["published"] >= 1
    assert_twist2_read_set(redis_server.url)


def test_sim_replay_tick(empty_bus, redis_server):
    from humdex.robots.replay import replay
    from humdex.robots.sim import SimRobot

    motion = shared_path("assets", "twist2", "accad_A3___Swing_t2.npz")
    robot = SimRobot(mode="kinematic", hands=False, camera=False)
    replay(robot, empty_bus, motion, seconds=robot.control_dt, fast=True)
    assert_twist2_read_set(redis_server.url)


def test_real_robot_bridge_apply(empty_bus, redis_server):
    from humdex.robots.real import RealRobot

    RealRobot(empty_bus).apply(
        RobotCommand(0.0, tw.IDLE_COMMAND, hands={"left": np.zeros(20)}, neck=np.array([0.1, 0.0]))
    )
    assert_twist2_read_set(redis_server.url)
    assert json.loads(redis.Redis.from_url(redis_server.url).get(keys.action_neck())) == [0.1, 0.0]


def test_sim_says_once_which_key_a_twist2_server_would_crash_on():
    from humdex.robots.sim import SimRobot
    from humdex.robots.sim_process import SimLoop

    bus = InProcessBus()
    lines = []
    loop = SimLoop(SimRobot(mode="kinematic", hands=False, camera=False), bus, warn=lines.append)
    loop.tick()  # nothing published yet: no publisher to blame
    bus.publish_command(RobotCommand(0.0, tw.IDLE_COMMAND))
    loop.tick()
    assert lines == [] and loop.stats.twist2_gap_ticks == {}
    # a publisher that writes only the body (as humdex once did): the sim runs on, says it once
    bus = InProcessBus()
    loop.bus = bus
    for _ in range(5):
        bus.set_raw(keys.action_body(), json.dumps(tw.IDLE_COMMAND.tolist()))
        bus.set_raw(keys.T_ACTION, str(10**12))
        loop.tick()
    assert len(lines) == 1
    assert "would crash on action_hand_left_unitree_g1_with_hands (missing" in lines[0]
    assert "action_neck_unitree_g1_with_hands" in lines[0]
    assert loop.stats.twist2_gap_ticks[keys.action_neck()] == 5
    bus.set_raw(keys.action_neck(), "[0.0]")  # wrong length: TWIST2 gets no valid neck either
    loop.tick()
    assert bus.read_command().twist2_gaps[keys.action_neck()] == "malformed" and len(lines) == 1


def test_recorded_frames_carry_the_published_neck():
    from humdex.record.recorder import BusSampler

    bus = InProcessBus()
    sampler = BusSampler(bus, "robot")
    bus.set_raw(keys.action_body(), json.dumps(tw.IDLE_COMMAND.tolist()))
    assert sampler.sample()["action_neck"] == [0.0, 0.0]  # a publisher without a neck: zeros
    bus.publish_command(RobotCommand(0.0, tw.IDLE_COMMAND, neck=np.array([0.3, -0.2])))
    assert sampler.sample()["action_neck"] == [0.3, -0.2]
    bus.set_raw(keys.action_neck(), "[0.3]")
    assert sampler.sample()["action_neck"] is None and sampler.malformed["action_neck"] == 1
