"""TWIST2 low-level controller: observation layout on a known state, action mapping, standing."""

import numpy as np
import pytest

from conftest import shared_path
from humdex.robots import twist2 as tw


class _RecordingPolicy:
    """Wraps the real ONNX policy and keeps the observations it was given."""

    def __init__(self):
        self.inner = tw.Twist2Policy(shared_path("assets", "twist2", "twist2_1017_20k.onnx"))
        self.seen = []

    def __call__(self, obs):
        self.seen.append(np.array(obs))
        return self.inner(obs)


def _known_state(seed=0):
    rng = np.random.default_rng(seed)
    command = rng.normal(size=35)
    ang_vel, rp = rng.normal(size=3), rng.normal(size=2) * 0.1
    q, dq = tw.Q_DEFAULT + rng.normal(size=29) * 0.1, rng.normal(size=29)
    return command, ang_vel, rp, q, dq


def test_constants_match_design():
    assert tw.OBS_DIM == 1432 and tw.FRAME_DIM == 127 and tw.PROPRIO_DIM == 92
    assert tw.IDLE_COMMAND.shape == (35,) and tw.IDLE_COMMAND[2] == 0.8
    assert (
        tw.KP[19:22].tolist() == [4.0] * 3
        and tw.KP[3] == 150
        and tw.KD[12:15].tolist() == [4.0] * 3
    )
    assert tw.Q_INITIAL[16] == 0.2 and tw.Q_DEFAULT[16] == 0.4


def test_observation_layout_on_a_known_state():
    policy = _RecordingPolicy()
    ctl = tw.Twist2Controller(policy)
    command, ang_vel, rp, q, dq = _known_state()
    target = ctl.act(command, ang_vel, rp, q, dq)
    obs = policy.seen[0]
    assert obs.shape == (1432,)
    np.testing.assert_allclose(obs[:35], command)
    np.testing.assert_allclose(obs[35:38], ang_vel * 0.25)
    np.testing.assert_allclose(obs[38:40], rp)
    np.testing.assert_allclose(obs[40:69], q - tw.Q_DEFAULT)
    expected_dq = dq * 0.05
    expected_dq[[4, 5, 10, 11]] = 0.0
    np.testing.assert_allclose(obs[69:98], expected_dq)
    np.testing.assert_allclose(obs[98:127], 0.0)  # no previous action yet
    np.testing.assert_allclose(obs[127:1397], 0.0)  # empty history
    np.testing.assert_allclose(obs[1397:], command)
    raw = ctl.last_action
    np.testing.assert_allclose(target, tw.Q_DEFAULT + np.clip(raw, -10, 10) * 0.5)

    command2, ang_vel2, rp2, q2, dq2 = _known_state(1)
    ctl.act(command2, ang_vel2, rp2, q2, dq2)
    obs2 = policy.seen[1]
    np.testing.assert_allclose(obs2[98:127], raw)  # the unclipped last action
    np.testing.assert_allclose(
        obs2[127 + 9 * 127 : 127 + 10 * 127], obs[:127]
    )  # newest history slot
    np.testing.assert_allclose(obs2[127 : 127 + 9 * 127], 0.0)


def test_pd_torque_is_clipped_to_kp():
    tau = tw.pd_torque(tw.Q_DEFAULT + 10.0, tw.Q_DEFAULT, np.zeros(29))
    np.testing.assert_allclose(tau, tw.TORQUE_LIMIT)


def test_quaternion_roll_pitch():
    half = 0.3 / 2
    np.testing.assert_allclose(
        tw.quat_to_roll_pitch_yaw(np.array([np.cos(half), np.sin(half), 0, 0])),
        [0.3, 0, 0],
        atol=1e-12,
    )
    np.testing.assert_allclose(
        tw.quat_to_roll_pitch_yaw(np.array([np.cos(half), 0, np.sin(half), 0])),
        [0, 0.3, 0],
        atol=1e-12,
    )


def test_nan_action_becomes_default_pose():
    ctl = tw.Twist2Controller(lambda obs: np.full(29, np.nan))
    target = ctl.act(*_known_state())
    np.testing.assert_allclose(target, tw.Q_DEFAULT)


def test_stands_still_for_20_seconds_on_the_idle_command():
    shared_path("assets", "twist2", "twist2_1017_20k.onnx")
    from humdex.robots.sim import SimRobot

    robot = SimRobot(mode="policy", camera=False)
    worst = 0.0
    for _ in range(int(20 / robot.control_dt)):
        robot.step()
        roll, pitch, _ = robot.roll_pitch_yaw
        worst = max(worst, abs(roll), abs(pitch))
        assert robot.pelvis_position[2] > 0.6
    assert worst < 0.3
    assert robot.sim_time == pytest.approx(20.0, abs=0.01)


def test_policy_call_times_are_kept_bounded_and_counted(monkeypatch):
    shared_path("assets", "twist2", "twist2_1017_20k.onnx")
    from humdex.robots import sim

    monkeypatch.setattr(sim, "POLICY_TIMES_KEPT", 5)
    robot = sim.SimRobot(mode="policy", camera=False)
    for _ in range(12):
        robot.step()
    assert robot.policy_calls == 12 and len(robot.policy_ms) == 5  # a long run does not grow
    assert all(t > 0 for t in robot.policy_ms)


def _pd_twins_trajectories():
    """The same 1.2 s (walking, then PD targets that saturate the torques) under both PD paths."""
    from humdex.frames import RobotCommand
    from humdex.robots.replay import load_reference_motion, motion_commands
    from humdex.robots.sim import SimRobot

    commands, _, _ = motion_commands(
        load_reference_motion(shared_path("assets", "twist2", "0807_yanjie_walk_001.npz"))
    )
    robots = {
        pd: SimRobot(mode="policy", hands=True, camera=False, pd=pd) for pd in ("python", "native")
    }
    body_act = robots["native"]._act_slice
    trajectories = {pd: [] for pd in robots}
    saturated = False
    for k in range(60):
        for pd, robot in robots.items():
            if k == 50:  # PD targets 2 rad off: |kp·e| far above the torque limits
                extreme = tw.Q_DEFAULT + np.where(np.arange(tw.NUM_JOINTS) % 2 == 0, 2.0, -2.0)
                robot.controller.act = lambda *state, targets=extreme: targets
            robot.apply(
                RobotCommand(0.0, commands[k], hands={"left": robot.hand_upper["left"] * 0.6})
            )
            robot.step()
            trajectories[pd].append(robot.data.qpos.copy())
        saturated |= bool(
            np.any(
                np.isclose(
                    np.abs(robots["native"].data.actuator_force[body_act]),
                    robots["native"].gains[2],
                )
            )
        )
    return robots["native"], {pd: np.array(t) for pd, t in trajectories.items()}, saturated


def test_native_pd_is_twist2s_pd_law_exactly():
    """The default (native) PD and the NumPy reference integrate the same forces under the model's
    explicit integrator: one trajectory, torque saturation included."""
    import mujoco

    robot, traj, saturated = _pd_twins_trajectories()
    assert robot.pd == "native" and robot.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert saturated  # the torque limit was exercised, not only the linear part
    np.testing.assert_allclose(traj["native"], traj["python"], rtol=0, atol=1e-9)
