"""ACT deployment: chunk combination, asynchronous inference at 30 Hz, safety on the published
keys (real redis-server), and a short run against the simulated robot."""

import json
import threading
import time

import numpy as np
import pytest
import torch

from humdex.assets.g1 import g1_joint_limits
from humdex.bus import keys
from humdex.bus.inprocess import InProcessBus
from humdex.bus.redis_bus import RedisBus
from humdex.frames import RobotState
from humdex.policy.act.checkpoint import load_checkpoint, save_checkpoint
from humdex.policy.act.configuration_act import act_config
from humdex.policy.act.deploy import (
    ChunkPlayer,
    DeployConfig,
    DeployError,
    DeployLoop,
    TemporalEnsembler,
    deploy,
)
from humdex.policy.act.modeling_act import ACTPolicy
from humdex.policy.act.normalization import Normalizer, compute_stats

torch.set_num_threads(1)


def _checkpoint(tmp_path, embodiment="robot", action_offset=0.0):
    cfg = act_config("tiny", use_images=False)
    rng = np.random.default_rng(0)
    actions = rng.normal(size=(64, 75)) * 0.05 + action_offset
    actions[:, 6:35] += np.concatenate(
        [[0.0, 0.0, 0.0, 0.3, 0.0, 0.0]] * 2 + [[0, 0, 0]] + [[0, 0.3, 0, 1.0, 0, 0, 0]] * 2
    )
    actions[:, 2] += 0.8
    stats = compute_stats(rng.normal(size=(64, 71)) * 0.1, actions)
    path = save_checkpoint(
        tmp_path / f"ckpt_{embodiment}",
        ACTPolicy(cfg, Normalizer({embodiment: stats})),
        deploy_embodiment=embodiment,
    )
    return load_checkpoint(path)


class FakeRobot:
    """Publishes a fresh robot state on the bus at 50 Hz (the other side of the contract)."""

    def __init__(self, bus):
        self.bus, self._stop = bus, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.bus.publish_state(
                RobotState(time.time(), np.zeros(34), {"left": np.zeros(20), "right": np.zeros(20)})
            )
            time.sleep(0.02)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(1)


def test_temporal_ensembling_weights_older_chunks_more():
    ens = TemporalEnsembler(k=0.5)
    ens.add(0, np.full((4, 2), 1.0))
    ens.add(1, np.full((4, 2), 3.0))
    w = np.exp(-0.5)
    np.testing.assert_allclose(ens.action(1), (1.0 + 3.0 * w) / (1 + w))
    np.testing.assert_allclose(ens.action(0), 1.0)
    np.testing.assert_allclose(ens.action(4), 3.0)  # the first chunk has ended
    assert len(ens.chunks) == 1 and ens.action(9) is None


def test_chunk_execution_replans_and_holds_the_last_action():
    player = ChunkPlayer(replan_every=2)
    assert player.wants_plan(0) and player.action(0) is None
    player.add(0, np.arange(3)[:, None] * 1.0)
    assert player.action(1)[0] == 1 and not player.wants_plan(1) and player.wants_plan(2)
    assert player.action(7)[0] == 2  # past its end: hold
    player.add(5, np.full((3, 1), 9.0))
    player.add(4, np.zeros((3, 1)))  # an older plan arriving late is ignored
    assert player.action(5)[0] == 9


def test_slow_inference_never_stalls_the_30hz_output(tmp_path):
    ckpt = _checkpoint(tmp_path)
    original = ckpt.policy.predict_chunk

    def slow(*args):
        time.sleep(0.15)  # 4.5 periods per forward pass
        return original(*args)

    ckpt.policy.predict_chunk = slow
    bus = InProcessBus()
    loop = DeployLoop(
        ckpt,
        bus,
        None,
        DeployConfig(
            policy="-", seconds=1.5, execution="chunk", replan_every=5, inference="thread"
        ),
    )
    with FakeRobot(bus):
        loop.wait_until_ready()
        report = loop.run()
    loop.close()
    assert report["ticks"] == 45
    assert 1 <= report["predictions"] <= 10  # inference ran at its own pace...
    assert report["published"] >= 45 - 8  # ...while every tick after the first chunk published
    assert abs(report["period_ms_p50"] - 1000 / 30) < 3
    assert report["inference_ms_p50"] >= 150


def test_the_deadline_only_sends_what_the_previous_tick_prepared(tmp_path, monkeypatch):
    from humdex.runtime.scheduling import DeadlineScheduler

    calls = []

    class LoggingBus(InProcessBus):
        def publish_command(self, *args, **kwargs):
            calls.append("publish")
            return super().publish_command(*args, **kwargs)

        def read_state(self, *args, **kwargs):
            calls.append("read")
            return super().read_state(*args, **kwargs)

    wait_next = DeadlineScheduler.wait_next

    def logged_wait_next(self):
        result = wait_next(self)
        calls.append("deadline")
        return result

    monkeypatch.setattr(DeadlineScheduler, "wait_next", logged_wait_next)
    bus = LoggingBus()
    loop = DeployLoop(
        _checkpoint(tmp_path), bus, None, DeployConfig(policy="-", seconds=0.6, inference="thread")
    )
    guard_apply = loop.guard.apply

    def logged_apply(*args, **kwargs):
        calls.append("guard")
        return guard_apply(*args, **kwargs)

    loop.guard.apply = logged_apply
    with FakeRobot(bus):
        loop.wait_until_ready()
        calls.clear()
        report = loop.run()
    loop.close()
    # once a command exists, each deadline is followed at once by its write; reading the robot
    # and preparing (guarding) the next command come after it
    first = calls.index("publish") - 1
    ticks = " ".join(calls[first:]).split("deadline")[1:]
    assert report["published"] >= 5 and len(ticks) == report["published"]
    assert all(t.split()[:2] == ["publish", "read"] for t in ticks)
    assert sum(t.split() == ["publish", "read", "guard"] for t in ticks) >= len(ticks) - 3


def test_published_commands_are_clamped_and_finite_on_redis(tmp_path, redis_server):
    ckpt = _checkpoint(tmp_path, action_offset=50.0)  # a policy asking for absurd joint angles
    bus = RedisBus.from_url(redis_server.url)
    loop = DeployLoop(ckpt, bus, None, DeployConfig(policy="-", seconds=0.6))
    with FakeRobot(RedisBus.from_url(redis_server.url)):
        loop.wait_until_ready()
        report = loop.run()
        ended_ms = time.time() * 1000  # before close(), which may wait on a busy machine
    loop.close()
    assert report["published"] > 5 and report["clamped_ticks"] > 0
    import redis

    raw = redis.Redis.from_url(redis_server.url)
    body = np.array(json.loads(raw.get(keys.action_body())))
    lo, hi = g1_joint_limits()
    assert body.shape == (35,) and np.isfinite(body).all()
    assert np.all(body[6:] >= lo - 1e-9) and np.all(body[6:] <= hi + 1e-9)
    for side in keys.SIDES:
        assert len(json.loads(raw.get(keys.hand_action(side)))) == 20
        assert int(raw.get(keys.t_hand_action(side))) > 0
    assert 0 <= ended_ms - int(raw.get(keys.T_ACTION)) < 2000  # stamped by the loop's last write

    nan_ckpt = _checkpoint(tmp_path / "nan")
    nan_ckpt.policy.normalizer.action_std.fill_(float("nan"))
    loop = DeployLoop(
        nan_ckpt, bus, None, DeployConfig(policy="-", seconds=0.4, inference="thread")
    )  # edited in memory
    with FakeRobot(RedisBus.from_url(redis_server.url)):
        report = loop.run()
    loop.close()
    assert report["rejected_nonfinite"] > 0
    assert np.isfinite(np.array(json.loads(raw.get(keys.action_body())))).all()


def test_camera_frames_reach_the_policy_and_a_frozen_stream_holds(tmp_path):
    from conftest import free_port
    from humdex.bus.camera import CameraPublisher, CameraSubscriber

    cfg = act_config("tiny", image_height=32, image_width=32)
    rng = np.random.default_rng(0)
    stats = compute_stats(rng.normal(size=(32, 71)), rng.normal(size=(32, 75)) * 0.05)
    ckpt = load_checkpoint(
        save_checkpoint(tmp_path / "img", ACTPolicy(cfg, Normalizer({"robot": stats})))
    )
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    publisher, camera = CameraPublisher(endpoint), CameraSubscriber(endpoint)
    streaming = threading.Event()
    streaming.set()
    done = threading.Event()

    def stream():
        frame = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
        while not done.is_set():
            if streaming.is_set():
                publisher.publish(frame)
            time.sleep(1 / 30)

    feeder = threading.Thread(target=stream, daemon=True)
    feeder.start()
    bus = InProcessBus()
    video = tmp_path / "rollout.mp4"
    loop = DeployLoop(
        ckpt,
        bus,
        camera,
        DeployConfig(policy="-", seconds=0.7, camera_timeout_s=0.2, video=str(video)),
    )
    filmed = None
    try:
        with FakeRobot(bus):
            loop.wait_until_ready()
            live = loop.run()
            assert live["predictions"] > 0 and live["stale_camera_ticks"] <= 2
            streaming.clear()
            frozen = loop.run(seconds=0.7)
    finally:
        done.set()
        feeder.join(1)
        filmed = loop.close()
        camera.close()
        publisher.close()
    assert frozen["stale_camera_ticks"] - live["stale_camera_ticks"] >= 10
    # the rollout video holds the head camera's frames of the live run, each once
    import av

    assert filmed["path"] == str(video) and filmed["error"] is None and filmed["dropped"] == 0
    with av.open(str(video)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == filmed["frames"] and 10 <= len(frames) <= 30
    assert frames[0].shape == (48, 64, 3) and frames[0].std() > 20
    assert frozen["held_ticks"] - live["held_ticks"] >= 10


def test_human_only_policies_are_refused_unless_asked(tmp_path):
    ckpt = _checkpoint(tmp_path, embodiment="human")
    with pytest.raises(DeployError, match="human"):
        DeployLoop(ckpt, InProcessBus(), None, DeployConfig(policy="-"))
    DeployLoop(
        ckpt, InProcessBus(), None, DeployConfig(policy="-", embodiment="human", inference="thread")
    ).close()
    with pytest.raises(DeployError, match="no fresh robot state"):
        loop = DeployLoop(
            ckpt,
            InProcessBus(),
            None,
            DeployConfig(policy="-", embodiment="human", start_timeout_s=0.2, inference="thread"),
        )
        try:
            loop.wait_until_ready()
        finally:
            loop.close()


def test_short_run_against_the_simulated_robot(tmp_path):
    ckpt_dir = _checkpoint(tmp_path).path
    report = deploy(
        DeployConfig(
            policy=str(ckpt_dir), robot="sim", seconds=1.5, sim_mode="kinematic", start_timeout_s=60
        )
    )
    assert report["robot"].startswith("sim") and report["ticks"] == 45
    assert report["published"] >= 40 and report["predictions"] >= 5
    assert report["stale_state_ticks"] < 15  # the robot kept publishing fresh state
    assert report["inference_ms_p50"] is not None and report["period_jitter_ms_p99"] is not None
    assert report["send_period_jitter_ms_p99"] is not None
    # the outcome, from the robot's own reports: standing, tracking what it was sent
    assert report["fell"] is False and report["robot_states_seen"] > 20
    assert report["joint_tracking_error_rad"]["mean"] is not None
