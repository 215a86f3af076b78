"""SimRobot: kinematic mode, hands, command validation, the stale-command watchdog, the bus loop."""

import numpy as np
import pytest

from humdex.bus import keys
from humdex.bus.inprocess import InProcessBus
from humdex.errors import HumdexError
from humdex.frames import RobotCommand
from humdex.robots import twist2 as tw
from humdex.robots.sim import SimRobot
from humdex.robots.sim_process import CommandWatchdog, SimLoop


@pytest.fixture(scope="module")
def kinematic():
    return SimRobot(mode="kinematic", hands=True, camera=False)


def _command(**overrides):
    body = tw.IDLE_COMMAND.copy()
    for index, value in overrides.items():
        body[int(index[1:])] = value
    return body


def test_kinematic_mode_sets_joints_and_root_from_the_command(kinematic):
    robot = kinematic
    robot.reset()
    body = _command(i2=0.7, i3=0.1, i0=0.5, i5=0.5)
    body[6 + 18] = 0.9  # left elbow
    body[6 + 3] = robot.joint_upper[3] + 0.2  # knee within the margin past its limit: clipped
    robot.apply(RobotCommand(0.0, body))
    far = body.copy()
    far[6 + 3] = 5.0  # far beyond: refused, counted, the last command stays
    with pytest.raises(HumdexError, match="joint 3 target"):
        robot.apply(RobotCommand(0.0, far))
    assert robot.rejected["body"] == 1 and robot.body_command[6 + 3] == robot.joint_upper[3]
    for _ in range(50):
        robot.step()
    state = robot.state()
    assert state.body.shape == (34,)
    assert state.body[5 + 18] == pytest.approx(0.9)
    assert state.body[5 + 3] == pytest.approx(robot.joint_upper[3])
    assert state.body[3] == pytest.approx(0.1, abs=1e-9)  # roll
    assert robot.pelvis_position[2] == pytest.approx(0.7, abs=1e-6)
    assert robot.roll_pitch_yaw[2] == pytest.approx(0.5, abs=1e-6)  # 1 s at 0.5 rad/s
    # root integrated from the local velocity while turning: travelled 0.5 m along an arc
    assert np.linalg.norm(robot.pelvis_position[:2]) == pytest.approx(
        0.5 * np.sinc(0.25 / np.pi) * 1.0, abs=0.02
    )
    assert robot.mode == "kinematic" and "humdex assets fetch twist2" in robot.describe_mode()


def test_hands_follow_within_limits_hold_and_default(kinematic):
    robot = kinematic
    robot.reset()
    lo, hi = robot.hand_lower["right"], robot.hand_upper["right"]
    mid = (lo + hi) / 2
    robot.apply(RobotCommand(0.0, tw.IDLE_COMMAND, hands={"right": mid, "left": hi + 1.0}))
    assert robot.rejected["hand_left"] == 1  # 1 rad past every limit: refused, never applied
    robot.apply(RobotCommand(0.0, tw.IDLE_COMMAND, hands={"right": mid, "left": hi + 0.2}))
    for _ in range(25):
        robot.step()
    state = robot.state()
    assert np.abs(state.hands["right"] - mid).max() < 0.05
    assert np.all(state.hands["left"] <= robot.hand_upper["left"] + 0.02)
    # a full fist: fingers close (some stop on each other, as real ones do), never past the limits
    assert state.hands["left"].mean() > robot.hand_default("left").mean() + 0.5
    robot.apply(
        RobotCommand(0.0, tw.IDLE_COMMAND, hands={"right": lo}, hand_mode={"right": "hold"})
    )
    for _ in range(10):
        robot.step()
    assert np.abs(robot.state().hands["right"] - mid).max() < 0.05  # held, target ignored
    robot.apply(RobotCommand(0.0, tw.IDLE_COMMAND, hand_mode={"right": "default"}))
    for _ in range(25):
        robot.step()
    assert np.abs(robot.state().hands["right"] - robot.hand_default("right")).max() < 0.05


def test_nan_or_short_command_is_refused(kinematic):
    kinematic.reset()
    before = kinematic.body_command.copy()
    bad = tw.IDLE_COMMAND.copy()
    bad[7] = np.nan
    with pytest.raises(HumdexError):
        kinematic.apply(RobotCommand(0.0, bad))
    with pytest.raises(HumdexError):
        kinematic.apply(RobotCommand(0.0, bad[:34]))
    np.testing.assert_array_equal(kinematic.body_command, before)


def test_watchdog_holds_then_blends_to_idle():
    dog = CommandWatchdog()
    cmd = _command(i2=0.6)
    t0 = 1_000_000
    assert dog.select(None, None, t0) == pytest.approx(tw.IDLE_COMMAND) and dog.status == "idle"
    assert dog.select(cmd, t0 - 1000, t0) == pytest.approx(
        tw.IDLE_COMMAND
    )  # never fresh: stays idle
    assert dog.select(cmd, t0, t0 + 10) == pytest.approx(cmd) and dog.status == "fresh"
    assert dog.select(cmd, t0, t0 + 500) == pytest.approx(cmd) and dog.status == "hold"
    assert dog.select(None, None, t0 + 900) == pytest.approx(cmd) and dog.status == "hold"
    half = dog.select(cmd, t0, t0 + 1500)
    assert dog.status == "blend" and half[2] == pytest.approx(0.7)
    assert (
        dog.select(None, None, t0 + 2500) == pytest.approx(tw.IDLE_COMMAND) and dog.status == "idle"
    )
    assert dog.select(cmd, t0, t0 + 3000) == pytest.approx(tw.IDLE_COMMAND)
    assert dog.select(_command(i2=0.65), t0 + 3000, t0 + 3000)[2] == pytest.approx(
        0.65
    )  # fresh at once


def test_loop_over_the_bus_applies_fresh_ignores_malformed_and_stale(kinematic):
    robot = kinematic
    robot.reset()
    bus = InProcessBus()
    clock = {"ms": 1_000_000}
    loop = SimLoop(robot, bus, clock_ms=lambda: clock["ms"])
    cmd = _command(i2=0.66)
    cmd[6 + 15] = 0.3
    bus.publish_command(RobotCommand(0.0, cmd), stamp_ms=clock["ms"])
    loop.tick()
    state = bus.read_state()
    assert state.body[5 + 15] == pytest.approx(0.3)
    assert state.hands["left"].shape == (20,)
    assert state.timestamp == pytest.approx(1000.0)

    bus.set_raw(keys.action_body(), "[" + ",".join(["NaN"] * 35) + "]")  # malformed: not applied
    clock["ms"] += 20
    loop.tick()
    assert bus.malformed[keys.action_body()] == 1
    assert bus.read_state().body[5 + 15] == pytest.approx(0.3)
    assert loop.watchdog.status == "hold"

    clock["ms"] += 3000  # no fresh command for 3 s: back to the idle command
    bus.publish_command(
        RobotCommand(0.0, None, hands={"left": np.full(20, 0.5)}), stamp_ms=clock["ms"] - 600
    )
    loop.tick()
    assert np.all(robot.hand_targets["left"] != 0.5)  # a 600 ms old hand target is not followed
    assert loop.watchdog.status == "idle"
    assert bus.read_state().body[5:] == pytest.approx(tw.Q_DEFAULT)


class _CountingBus(InProcessBus):
    """The in-process bus, counting the backend calls (one per Redis round trip)."""

    def __init__(self):
        super().__init__()
        self.round_trips = 0

    def _get_many(self, names):
        self.round_trips += 1
        return super()._get_many(names)

    def _set_many(self, values):
        self.round_trips += 1
        super()._set_many(values)

    def _set_then_get(self, values, names):
        self.round_trips += 1
        with self._lock:
            self._store.update(values)
            return [self._store.get(n) for n in names]


def test_fast_run_chains_ticks_with_the_same_result_as_tick_by_tick(kinematic):
    """`run(fast=True)` reads each next command in the round trip that publishes the state: one
    round trip per tick instead of two, and the same commands applied, the same states published."""
    results = {}
    for how in ("tick", "run"):
        kinematic.reset()
        bus = _CountingBus()
        loop = SimLoop(kinematic, bus, clock_ms=lambda: 1_000_000)
        cmd = _command(i2=0.7)
        cmd[6 + 18] = 0.9
        bus.publish_command(
            RobotCommand(0.0, cmd, hands={"right": np.full(20, 0.4)}), stamp_ms=1_000_000
        )
        bus.round_trips = 0
        if how == "tick":
            for _ in range(5):
                loop.tick()
        else:
            loop.run(seconds=5 * kinematic.control_dt, fast=True)
        results[how] = (
            bus.round_trips,
            dict(bus._store),
            kinematic.data.qpos.copy(),
            loop.stats.ticks,
        )
    assert results["tick"][0] == 10 and results["run"][0] == 6  # 1 read, 4 chained, 1 last publish
    assert results["run"][1] == results["tick"][1]
    np.testing.assert_array_equal(results["run"][2], results["tick"][2])
    assert results["run"][3] == results["tick"][3] == 5


def test_real_robot_bridge_drives_a_robot_on_the_other_side_of_redis(redis_server, kinematic):
    """RealRobot only speaks the bus; here the simulator plays the robot's TWIST2 server."""
    from humdex.bus.redis_bus import RedisBus
    from humdex.robots.real import RealRobot, RobotLinkError

    real = RealRobot(RedisBus.from_url(redis_server.url))
    with pytest.raises(RobotLinkError, match="no robot state"):
        real.state()
    kinematic.reset()
    server = SimLoop(kinematic, RedisBus.from_url(redis_server.url))
    cmd = _command(i2=0.7)
    cmd[6 + 22] = 0.4  # right shoulder pitch
    from humdex.robots.limits import hand_bounds

    near = hand_bounds("right")[1] - 0.01  # beyond the joint limits but inside the margin: clipped
    real.apply(RobotCommand(0.0, cmd, hands={"right": near}))
    with pytest.raises(HumdexError, match="right hand target refused"):
        real.apply(RobotCommand(0.0, cmd, hands={"right": np.full(20, 9.0)}))
    server.tick()
    state = real.state()
    assert state.body[5 + 22] == pytest.approx(0.4)
    assert np.all(kinematic.hand_targets["right"] <= kinematic.hand_upper["right"] + 1e-9)
    bad = cmd.copy()
    bad[0] = np.inf
    with pytest.raises(HumdexError):
        real.apply(RobotCommand(0.0, bad))


def test_model_mounts_hands_as_documented():
    import mujoco

    from humdex.robots.g1_model import CAMERA_LOD_GROUP, HEAD_CAMERA, load_g1_sim_model

    m = load_g1_sim_model(hands=True, camera=True)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert m.opt.timestep == 0.001 and m.nu == 29 + 40
    assert all(
        m.actuator_biastype[i] == 0 and m.actuator_gainprm[i, 0] == 1 for i in range(29)
    )  # motors
    for side, inward in (("left", -1.0), ("right", 1.0)):
        wrist = m.body(f"{side}_wrist_yaw_link").id
        palm = m.body(f"{side}_hand/{side}_palm_link").id
        rel = d.xmat[wrist].reshape(3, 3).T @ d.xmat[palm].reshape(
            3, 3
        )  # palm axes in the wrist frame
        np.testing.assert_allclose(rel[:, 2], [1, 0, 0], atol=1e-9)  # fingers along the forearm
        np.testing.assert_allclose(rel[:, 0], [0, inward, 0], atol=1e-9)  # palm towards the midline
        hand_mass = sum(
            m.body_mass[b] for b in range(m.nbody) if m.body(b).name.startswith(f"{side}_hand/")
        )
        assert 0.3 < hand_mass < 1.0
    assert m.camera(HEAD_CAMERA).id >= 0
    lod = m.geom_group == CAMERA_LOD_GROUP
    assert lod.sum() > 10 and np.all(m.geom_contype[lod] == 0) and np.all(m.body_mass >= 0)
    # physics options chosen for TWIST2's explicit PD and for speed (humdex.robots.g1_model)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    # joint damping integrated explicitly: fine because only the hand joints are damped, lightly
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    damped = np.nonzero(m.dof_damping)[0]
    assert all(m.body(m.dof_bodyid[i]).name.split("/")[0].endswith("_hand") for i in damped)
    assert np.all(m.opt.timestep * m.dof_damping[damped] / m.dof_armature[damped] < 0.05)
    sensors = {m.sensor(i).name: m.sensor_type[i] for i in range(m.nsensor)}
    assert mujoco.mjtSensor.mjSENS_ACCELEROMETER not in sensors.values()
    assert sensors["imu-pelvis-angular-velocity"] == mujoco.mjtSensor.mjSENS_GYRO


def test_vertex_clustering_cuts_triangles_and_keeps_the_shape():
    from humdex.assets.g1 import g1_xml_path
    from humdex.robots.mesh_lod import cluster_decimate, read_binary_stl

    verts, faces = read_binary_stl(g1_xml_path().parent / "assets" / "left_knee_link.STL")
    small_v, small_f = cluster_decimate(verts, faces, 0.005)
    assert len(small_f) < len(faces) / 3
    np.testing.assert_allclose(small_v.min(0), verts.min(0), atol=0.005)
    np.testing.assert_allclose(small_v.max(0), verts.max(0), atol=0.005)
    assert small_f.max() < len(small_v)


def test_unknown_pd_implementation_is_one_clear_error():
    with pytest.raises(HumdexError, match="native or python"):
        SimRobot(mode="kinematic", hands=False, camera=False, pd="cuda")
    assert (
        SimRobot(mode="kinematic", hands=False, camera=False).pd == "python"
    )  # motors stay unpowered
