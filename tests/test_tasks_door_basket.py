"""OpenDoor and PlaceBasketOnShelf: the door's latch and return spring in physics, both success
predicates on hand-built states, and their seeded variants."""

import mujoco
import numpy as np
import pytest

from humdex.cli import main
from humdex.errors import ConfigError
from humdex.tasks import get_task
from humdex.tasks.open_door import CLEAR_RAD, OPEN_RAD, UNLATCH_RAD, DoorState
from humdex.tasks.place_basket import (
    SEEN_POS,
    SHELF_HALF,
    SHELF_POS,
    SHELF_Z,
    STOOL_Z,
    BasketState,
)


@pytest.fixture(scope="module")
def door_world():
    """The door and its frame alone on a floor (the robot plays no part in the latch)."""
    task = get_task("open_door")
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    task.build(spec)
    model = spec.compile()
    return task, model, mujoco.MjData(model)


def _drive(task, model, data, seconds, push_n=0.0, handle_nm=0.0):
    """Step with a push on the panel near its latch edge and a torque pressing the handle down."""
    door = model.body("door").id
    handle_dof = model.joint("door_handle_hinge").dofadr[0]
    for _ in range(int(seconds / model.opt.timestep)):
        data.qfrc_applied[:] = 0.0
        point = data.xpos[door] + data.xmat[door].reshape(3, 3) @ np.array([-0.04, -0.6, 0.95])
        mujoco.mj_applyFT(
            model, data, np.array([push_n, 0.0, 0.0]), np.zeros(3), point, door, data.qfrc_applied
        )
        data.qfrc_applied[handle_dof] += handle_nm
        mujoco.mj_step(model, data)

    def q(name):
        return float(data.qpos[model.joint(name).qposadr[0]])

    return q("door_hinge"), q("door_handle_hinge")


def test_the_latch_holds_the_door_until_the_handle_is_pressed_and_the_spring_returns_it(door_world):
    task, model, data = door_world
    mujoco.mj_resetData(model, data)
    task.setup(model, data, "seen", np.random.default_rng(0))
    # pushed hard (200 N) with the handle up: the bolt stops it on the strike plate
    door, handle = _drive(task, model, data, 1.0, push_n=200.0)
    assert (
        0.0 <= door < CLEAR_RAD and abs(handle) < UNLATCH_RAD / 4
    )  # the push barely moves the bolt
    # the handle pressed only part way (short of the threshold): still latched
    door, handle = _drive(task, model, data, 1.0, push_n=200.0, handle_nm=0.7)
    assert 0.05 < handle < UNLATCH_RAD and door < CLEAR_RAD
    # pressed past the threshold: the same push opens it past 45 degrees
    door, handle = _drive(task, model, data, 1.5, push_n=40.0, handle_nm=2.0)
    assert handle > UNLATCH_RAD and door > OPEN_RAD
    # let go: the spring brings the handle back up, the door stays open
    door, handle = _drive(task, model, data, 0.5)
    assert abs(handle) < 0.02 and door > OPEN_RAD


def test_open_door_predicate():
    task = get_task("open_door")
    none = dict.fromkeys(task.subgoal_names, False)
    closed = task.judge(DoorState(0.0, 0.0, 0, False), none)
    assert not closed.goal and closed.failure is None and not any(closed.subgoals.values())
    grasped = task.judge(DoorState(0.01, 0.1, 3, False), none)
    assert grasped.subgoals == {"grasped": True, "unlatched": False, "opened": False}
    assert task.judge(DoorState(0.0, UNLATCH_RAD + 0.01, 3, False), none).subgoals["unlatched"]
    assert task.judge(DoorState(0.3, 0.0, 0, False), none).subgoals["unlatched"]  # past the plate
    ajar = task.judge(DoorState(np.deg2rad(40), 0.0, 2, False), none)
    assert not ajar.goal and not ajar.subgoals["opened"]
    wide = task.judge(DoorState(np.deg2rad(46), 0.0, 0, False), none)
    assert wide.goal and wide.subgoals["opened"] and wide.failure is None
    fell = task.judge(DoorState(np.deg2rad(60), 0.0, 0, True), none)
    assert fell.failure == "fell" and not fell.goal


def _basket(pos, tilt=0.0, speed=0.0, hands=0, board=4, fell=False, shelf=SHELF_POS):
    return BasketState(
        np.asarray(pos, float), tilt, speed, np.asarray(shelf, float), hands, board, fell
    )


ON_SHELF = (*SHELF_POS, SHELF_Z + 0.002)
ON_STOOL = (*SEEN_POS, STOOL_Z + 0.001)


def test_place_basket_predicate_success_and_each_failure_kind():
    task = get_task("place_basket")
    none = dict.fromkeys(task.subgoal_names, False)
    lifted = dict(none, grasped=True, lifted=True)
    ok = task.judge(_basket(ON_SHELF), lifted)
    assert ok.goal and ok.failure is None and ok.subgoals["placed"]
    assert not task.judge(_basket(ON_SHELF, hands=3), lifted).goal  # still held
    assert not task.judge(_basket(ON_SHELF, speed=0.2), lifted).goal  # still moving
    tilted = task.judge(_basket(ON_SHELF, tilt=np.deg2rad(20)), lifted)
    assert not tilted.goal and tilted.failure == "dropped"  # let go of, resting tilted on the board
    assert task.judge(_basket(ON_SHELF, tilt=np.deg2rad(10)), lifted).goal
    # on the stool before any lift: neither; after a lift, let go of there: dropped
    start = task.judge(_basket(ON_STOOL, board=0), none)
    assert not start.goal and start.failure is None
    assert task.judge(_basket(ON_STOOL, board=0), lifted).failure == "dropped"
    assert task.judge(_basket((0.4, 0.3, 0.0), board=0), none).failure == "dropped"  # on the floor
    # its centre off the board (hanging over the edge) is not placed
    edge = (SHELF_POS[0] + SHELF_HALF[0] + 0.01, SHELF_POS[1], SHELF_Z + 0.002)
    assert not task.judge(_basket(edge), lifted).subgoals["placed"]
    assert not task.judge(_basket(ON_SHELF, board=0), lifted).subgoals[
        "placed"
    ]  # hovering, no contact
    held_up = task.judge(_basket((0.3, 0.2, STOOL_Z + 0.2), hands=4, board=0), none)
    assert (
        held_up.subgoals == {"grasped": True, "lifted": True, "placed": False}
        and held_up.failure is None
    )
    assert task.judge(_basket(ON_SHELF, fell=True), lifted).failure == "fell"


@pytest.mark.parametrize("name, key", [("open_door", "door_x"), ("place_basket", "basket_xy")])
def test_seeds_fix_the_scene_and_position_variants_move_it(name, key):
    from humdex.tasks.episode import TaskScene

    scene = TaskScene(get_task(name), still=True, camera=False)
    a = scene.reset("position", 4)
    qa, pa = scene.data.qpos.copy(), scene.model.body_pos.copy()
    scene.reset("seen", 1)
    assert scene.reset("position", 4) == a
    assert np.array_equal(qa, scene.data.qpos) and np.array_equal(pa, scene.model.body_pos)
    seen = [scene.reset("seen", s)[key] for s in range(6)]
    moved = [scene.reset("position", s)[key] for s in range(6)]
    assert np.ptp(np.array(moved), axis=0).max() > 3 * np.ptp(np.array(seen), axis=0).max()
    body = "door" if name == "open_door" else "shelf"
    scene.reset("position", 2)
    p2 = scene.model.body_pos[scene.model.body(body).id].copy()
    scene.reset("position", 3)
    assert not np.allclose(
        p2, scene.model.body_pos[scene.model.body(body).id]
    )  # fixed bodies move too
    mujoco.mj_forward(scene.model, scene.data)
    task_bodies = scene.model.body("stool" if name == "place_basket" else "door_frame").id
    geoms = np.flatnonzero(scene.model.geom_bodyid >= task_bodies)
    con = scene.data.contact[: scene.data.ncon]
    assert not any(
        (c.geom1 in geoms and c.geom2 not in geoms) or (c.geom2 in geoms and c.geom1 not in geoms)
        for c in con
        if scene.model.geom(c.geom1).name != "floor" and scene.model.geom(c.geom2).name != "floor"
    )  # nothing starts inside the robot
    with pytest.raises(ConfigError, match="no variant"):
        scene.reset("moon", 0)


def test_task_list_shows_the_new_tasks(capsys):
    assert main(["task", "list"]) == 0
    out = capsys.readouterr().out
    assert "open_door (OpenDoor)" in out and "place_basket (PlaceBasketOnShelf)" in out
    assert "more than 45 degrees" in out and "tilted less than 15 degrees" in out


def test_open_door_scripted_episode_smoke(shared):
    """CI smoke: the door scene under the policy with the scripted operator's first reach."""
    shared("assets", "twist2", "twist2_1017_20k.onnx")
    from humdex.tasks.episode import TaskScene, run_scripted_episode
    from humdex.tasks.open_door import grip_point

    task = get_task("open_door")
    task.time_limit_s = 4.0
    scene = TaskScene(task, camera=False)
    result = run_scripted_episode(scene, "seen", 0)
    assert result.outcome.failure == "timeout" and result.faults == {}
    assert float(scene.robot.pelvis_position[2]) > 0.6  # standing
    pos, _ = scene.grasp_pose("right")
    # the right hand rose from its resting height toward the lever, the door still shut
    assert pos[2] > 0.8 and np.linalg.norm(pos - grip_point(scene.model, scene.data)) < 0.25
    assert scene.data.qpos[scene.model.joint("door_hinge").qposadr[0]] < CLEAR_RAD


def test_place_basket_says_it_has_no_scripted_operator_yet():
    from humdex.tasks.episode import TaskScene

    scene = TaskScene(get_task("place_basket"), still=True, camera=False)
    with pytest.raises(ConfigError, match="no scripted operator yet"):
        scene.task.phases(scene)
