"""Simulated tasks: predicates on hand-built states, the episode monitor, seeded variants, the
kinematic refusal, the task CLI, and one short scripted episode through the whole stack."""

import numpy as np
import pytest

from humdex.cli import main
from humdex.errors import ConfigError
from humdex.tasks import get_task
from humdex.tasks.base import EpisodeMonitor, Verdict
from humdex.tasks.pick_bread import (
    BASKET_POS,
    POSITION_BOX_CENTRE,
    POSITION_BOX_HALF,
    SEEN_POS,
    SEEN_RADIUS,
    TABLE_Z,
    ItemState,
)


def _bread(pos, contacts=0, speed=0.0, fell=False):
    return ItemState(
        np.asarray(pos, float), speed, 0.025, np.asarray(BASKET_POS, float), contacts, fell
    )


IN_BASKET = (*BASKET_POS, TABLE_Z + 0.03)
ON_TABLE = (*SEEN_POS, TABLE_Z + 0.025)


def test_pick_bread_predicate_success_and_each_failure_kind():
    task = get_task("pick_bread")
    none = dict.fromkeys(task.subgoal_names, False)
    lifted = dict(none, grasped=True, lifted=True)
    ok = task.judge(_bread(IN_BASKET), lifted)
    assert ok.goal and ok.failure is None and ok.subgoals["placed"]
    # held in the basket, or still moving: not yet a success
    assert not task.judge(_bread(IN_BASKET, contacts=3), lifted).goal
    assert not task.judge(_bread(IN_BASKET, speed=0.3), lifted).goal
    # resting on the table untouched before any lift: neither success nor failure
    v = task.judge(_bread(ON_TABLE), none)
    assert not v.goal and v.failure is None
    # the same after a lift: it was dropped
    assert task.judge(_bread(ON_TABLE), lifted).failure == "dropped"
    assert task.judge(_bread((0.3, -0.2, 0.02)), none).failure == "dropped"  # on the floor
    assert task.judge(_bread(IN_BASKET, fell=True), lifted).failure == "fell"
    # held and 5 cm up: grasped and lifted
    held = task.judge(_bread((*SEEN_POS, TABLE_Z + 0.08), contacts=4), none)
    assert held.subgoals["grasped"] and held.subgoals["lifted"] and not held.subgoals["placed"]
    # outside the basket's walls by 1 cm is not inside
    outside = (BASKET_POS[0] + 0.1, BASKET_POS[1], TABLE_Z + 0.03)
    assert not task.judge(_bread(outside), lifted).subgoals["placed"]


def test_monitor_needs_the_goal_held_and_ends_on_failure_or_timeout():
    task = get_task("pick_bread")
    goal = Verdict(True, {"placed": True})
    miss = Verdict(False, {"grasped": True})
    m = EpisodeMonitor(task)
    assert m.update(goal, 1.0) is None
    assert m.update(miss, 1.5) is None  # interrupted: the hold restarts
    assert m.update(goal, 2.0) is None and m.update(goal, 2.9) is None
    out = m.update(goal, 3.0)
    assert (
        out.success
        and out.subgoals["grasped"]
        and out.subgoals["placed"]
        and not out.subgoals["lifted"]
    )
    m = EpisodeMonitor(task)
    assert m.update(Verdict(False, {}, "fell"), 0.5).failure == "fell"
    m = EpisodeMonitor(task)
    out = m.update(miss, task.time_limit_s)
    assert not out.success and out.failure == "timeout"


@pytest.fixture(scope="module")
def still_scene():
    from humdex.tasks.episode import TaskScene

    return TaskScene(get_task("pick_bread"), still=True, camera=False)


def test_seeds_fix_the_scene_and_variants_change_what_they_say(still_scene):
    scene = still_scene
    a = scene.reset("position", 5)
    qa = scene.data.qpos.copy()
    b = scene.reset("position", 5)
    assert a == b and np.array_equal(qa, scene.data.qpos)
    assert scene.reset("position", 6)["item_xy"] != a["item_xy"]
    seen = [scene.reset("seen", s) for s in range(5)]
    assert all(p["item"] == "bread" and p["cloth"] == "plain" for p in seen)
    assert all(np.abs(np.subtract(p["item_xy"], SEEN_POS)).max() <= 0.01 for p in seen)
    box = [scene.reset("position", s)["item_xy"] for s in range(20)]
    assert all(
        np.all(np.abs(np.subtract(xy, POSITION_BOX_CENTRE)) <= POSITION_BOX_HALF) for xy in box
    )
    assert np.ptp(np.array(box)[:, 0]) > 0.1  # spread over the box, not the seen spot
    unseen = [scene.reset("unseen_position", s)["item_xy"] for s in range(20)]
    assert all(np.linalg.norm(np.subtract(xy, SEEN_POS)) >= SEEN_RADIUS for xy in unseen)
    items = {scene.reset("object", s)["item"] for s in range(12)}
    assert items == {"apple", "banana", "leaf"}
    params = scene.reset("object", 0)
    item = scene.model.body(params["item"]).id
    assert (
        abs(scene.data.xpos[item][0] - params["item_xy"][0]) < 1e-4
    )  # the chosen item is on the table
    assert scene.data.xpos[scene.model.body("bread").id][0] > 2.0  # the bread is parked away
    table = scene.model.geom("table_top").id
    cloths = set()
    for s in range(12):
        p = scene.reset("background", s)
        cloths.add(p["cloth"])
        assert scene.model.material(scene.model.geom_matid[table]).name == f"cloth_{p['cloth']}"
        assert scene.data.xpos[scene.model.body("cup").id][2] > TABLE_Z  # distractors on the table
    assert cloths == {"pink", "blue", "green"}
    scene.reset("seen", 0)
    assert scene.model.material(scene.model.geom_matid[table]).name == "cloth_plain"
    with pytest.raises(ConfigError, match="no variant"):
        scene.reset("nope", 0)


def test_kinematic_mode_refuses_tasks_with_one_line():
    from humdex.tasks.episode import TaskScene

    with pytest.raises(ConfigError, match="physics"):
        TaskScene(get_task("pick_bread"), mode="kinematic", camera=False)


def test_task_list_and_bad_names(capsys):
    assert main(["task", "list"]) == 0
    out = capsys.readouterr().out
    assert "pick_bread" in out and "unseen_background" in out
    assert main(["task", "list", "--task", "fly"]) == 2
    assert capsys.readouterr().err.strip() == (
        "humdex: error: unknown task 'fly'; use one of "
        "pick_bread, place_basket, open_door, scan_pack, hang_towel, "
        "scanner_triggering, hanger_stabilization, doll_grasping"
    )


def test_scripted_episode_runs_the_whole_stack_and_ends_with_an_outcome(shared):
    shared("assets", "twist2", "twist2_1017_20k.onnx")
    from humdex.tasks.episode import TaskScene, run_scripted_episode

    task = get_task("pick_bread")
    task.time_limit_s = 4.0  # CI smoke: settle and the first reach
    scene = TaskScene(task, camera=False)
    steps = []
    result = run_scripted_episode(scene, "seen", 0, on_step=lambda sc, t: steps.append(t))
    assert result.outcome.failure == "timeout" and not result.outcome.success
    assert abs(steps[-1] - 4.0) < 0.03 and len(steps) == pytest.approx(200, abs=2)
    assert result.faults == {}
    assert float(scene.robot.pelvis_position[2]) > 0.6  # standing
    # the operator reached for the bread: the right hand rose from its resting height
    pos, _ = scene.grasp_pose("right")
    assert pos[2] > 0.7


def test_sim_serves_a_task_scene_with_its_head_camera(redis_server, shared, capsys):
    shared("assets", "twist2", "twist2_1017_20k.onnx")
    import json

    from humdex.bus.redis_bus import RedisBus

    assert (
        main(
            [
                "sim",
                "--task",
                "pick_bread",
                "--variant",
                "background",
                "--seed",
                "3",
                "--redis",
                redis_server.url,
                "--seconds",
                "1.5",
                "--camera",
                "160x120@10",
            ]
        )
        == 0
    )
    # paced to the wall clock (not --fast): the camera renders on the wall clock too, so a loaded
    # machine cannot finish the robot's seconds before the camera's first frame
    captured = capsys.readouterr()
    assert "task pick_bread, variant background, seed 3" in captured.err
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert summary["camera_frames"] >= 1
    state = RedisBus.from_url(redis_server.url).read_state()
    assert state is not None and np.isfinite(state.body).all()


def test_sim_task_bad_inputs_are_one_line_errors(capsys):
    assert main(["sim", "--task", "fly", "--seconds", "1"]) == 2
    assert "unknown task 'fly'" in capsys.readouterr().err
    assert main(["sim", "--task", "pick_bread", "--variant", "moon", "--seconds", "1"]) == 2
    assert "no variant 'moon'" in capsys.readouterr().err
    assert main(["sim", "--task", "pick_bread", "--no-policy", "--seconds", "1"]) == 2
    assert "physics (policy) mode" in capsys.readouterr().err
    assert main(["sim", "--task", "pick_bread", "--seed", "x"]) == 2
    assert "argument --seed" in capsys.readouterr().err


def test_collect_figures_count_attempts_successes_and_reasons(shared, tmp_path, capsys):
    shared("assets", "twist2", "twist2_1017_20k.onnx")

    from humdex.tasks.base import Outcome
    from humdex.tasks.collect import collection_figures
    from humdex.tasks.episode import EpisodeResult

    def result(ok, failure, t):
        subgoals = {"grasped": True, "lifted": ok, "placed": ok}
        return EpisodeResult("pick_bread", "seen", 0, Outcome(ok, failure, subgoals, t), {})

    fig = collection_figures(
        [
            result(True, None, 10.0),
            result(False, "dropped", 12.0),
            result(True, None, 14.0),
            result(False, "timeout", 24.0),
        ],
        wall_s=30.0,
    )
    assert fig["attempts"] == 4 and fig["successes"] == 2 and fig["success_rate"] == 0.5
    assert fig["total_time_s"] == 60.0 and fig["time_per_success_s"] == 30.0
    assert fig["failures"] == {"dropped": 1, "timeout": 1}
    assert fig["subgoal_rates"] == {"grasped": 1.0, "lifted": 0.5, "placed": 0.5}
    assert main(["collect", "--task", "pick_bread", "--episodes", "0"]) == 2
    assert main(["collect", "--task", "pick_bread", "--variant", "moon"]) == 2
