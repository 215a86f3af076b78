"""Scan&Pack, HangTowel and the hand-retargeting trials: predicates on hand-built states, counting
from the physics state, variants and seeds, the B2 table, the CLI, and a short smoke episode of
each trial through the whole stack with a hand input model."""

from __future__ import annotations

import mujoco  # a dependency of humdex: no skip
import numpy as np
import pytest

from humdex.tasks import get_task, task_names
from humdex.tasks.hang_towel import HangTowelState
from humdex.tasks.mechanisms import TRIGGER_THRESHOLD, HangerState, Scanner
from humdex.tasks.pick_bread import TABLE_Z
from humdex.tasks.retarget_trials import DROP_GAP_S, REGISTER_HOLD_S, HeldState
from humdex.tasks.scan_pack import BAG_INNER, ScanPackState, inside_bag
from humdex.tasks.scene import FreeBody


def test_tasks_are_registered():
    names = task_names()
    for name in (
        "scan_pack",
        "hang_towel",
        "scanner_triggering",
        "hanger_stabilization",
        "doll_grasping",
    ):
        assert name in names


def _sp(**kw) -> ScanPackState:
    base = {
        "scanning": False,
        "scanner_hand_contacts": 3,
        "toy_hand_contacts": 0,
        "toy_in_bag": True,
        "bag_floor_above_table": 0.05,
        "lowest": TABLE_Z + 0.01,
        "fell": False,
    }
    base.update(kw)
    return ScanPackState(**base)


def test_scan_pack_predicate_on_hand_built_states():
    task = get_task("scan_pack")
    assert task.judge(_sp(), {"scanned": True}).goal  # scanned earlier, packed, lifted
    assert not task.judge(_sp(), {}).goal  # never scanned
    v = task.judge(_sp(scanning=True), {})
    assert v.goal and v.subgoals["scanned"]  # the scan now counts too
    assert not task.judge(_sp(toy_in_bag=False), {"scanned": True}).goal
    assert not task.judge(
        _sp(bag_floor_above_table=0.0), {"scanned": True}
    ).goal  # bag on the table
    assert task.judge(_sp(lowest=TABLE_Z - 0.3), {}).failure == "dropped"
    assert task.judge(_sp(fell=True), {}).failure == "fell"
    bag, rot = np.array([0.3, 0.2, TABLE_Z]), np.eye(3)
    assert inside_bag(bag + (0.02, 0.0, 0.04), bag, rot)
    assert not inside_bag(bag + (0.0, 0.0, 2 * BAG_INNER[2] + 0.05), bag, rot)  # above the rim
    assert not inside_bag(bag + (0.0, BAG_INNER[1] + 0.02, 0.04), bag, rot)  # beside it
    tipped = np.array(
        [[1, 0, 0], [0, 0, -1], [0, 1, 0]], float
    )  # bag on its side: its "up" is world -y
    assert not inside_bag(bag + (0.0, 0.0, 0.04), bag, tipped)


def _ht(**kw) -> HangTowelState:
    hanger = HangerState(hook_rod_contacts=2, hand_contacts=0, speed=0.0, bar_below_rod=True)
    base = {
        "hanger": hanger,
        "hanger_hand_contacts": 0,
        "hanger_on_rod_now": True,
        "towel_hand_contacts": 0,
        "towel_over_bar": True,
        "towel_top": TABLE_Z + 0.2,
        "hanger_z": TABLE_Z + 0.3,
        "fell": False,
    }
    base.update(kw)
    return HangTowelState(**base)


def test_hang_towel_predicate_on_hand_built_states():
    task = get_task("hang_towel")
    assert task.judge(_ht(), {"hanger_taken": True}).goal
    assert task.judge(_ht(), {"hanger_taken": True}).subgoals["hanger_returned"]
    assert not task.judge(_ht(towel_over_bar=False), {}).goal
    assert not task.judge(_ht(hanger_on_rod_now=False), {}).goal
    assert task.judge(_ht(hanger_z=TABLE_Z - 0.5), {}).failure == "dropped"
    assert task.judge(_ht(towel_top=0.05), {}).failure == "dropped"  # towel on the floor
    taken = task.judge(
        _ht(hanger_hand_contacts=3, hanger=HangerState(0, 3, 0.1, True), hanger_on_rod_now=False),
        {},
    )
    assert taken.subgoals["hanger_taken"] and not taken.goal


@pytest.fixture(scope="module")
def still_scenes():
    """Scenes for setting states by hand (nothing is stepped, so the kinematic robot will do)."""
    from humdex.tasks.episode import TaskScene

    return {
        name: TaskScene(get_task(name), camera=False, still=True)
        for name in ("scan_pack", "hang_towel", "scanner_triggering", "hanger_stabilization")
    }


def test_seeds_fix_the_scene_and_variants_change_what_they_say(still_scenes):
    scene = still_scenes["scan_pack"]
    assert scene.reset("seen", 4) == scene.reset("seen", 4)
    seen = [scene.reset("seen", s)["toy_xy"] for s in range(8)]
    pos = [scene.reset("position", s)["toy_xy"] for s in range(8)]
    assert np.ptp(np.array(pos), axis=0).min() > 3 * np.ptp(np.array(seen), axis=0).max()
    scene.reset("background", 1)
    mat = scene.model.geom_matid[scene.model.geom("table_top").id]
    assert scene.model.material(mat).name != "cloth_plain"
    towel = still_scenes["hang_towel"]
    assert towel.reset("seen", 2) == towel.reset("seen", 2)
    with pytest.raises(Exception, match="no variant"):
        towel.reset("object", 0)


def test_hanger_starts_on_the_rod_and_towel_folds_over_the_table_edge(still_scenes):
    from humdex.tasks.mechanisms import towel_vertices
    from humdex.tasks.pick_bread import TABLE_NEAR_X

    scene = still_scenes["hang_towel"]
    scene.reset("seen", 0)
    state = scene.task.observe(scene.model, scene.data, False)
    gap = mujoco.mj_geomDistance(
        scene.model,
        scene.data,
        scene.model.geom("hanger_hook_top").id,
        scene.model.geom("rod").id,
        0.05,
        None,
    )
    assert 0.0 <= gap < 0.004 and state.hanger.bar_below_rod  # the hook rests (2 mm up) on the rod
    v = towel_vertices(scene.model, scene.data)
    assert (v[:, 0] >= TABLE_NEAR_X).all() and (v[:, 2] < TABLE_Z - 0.02).any()
    assert not state.towel_over_bar


def test_trigger_actuations_register_only_when_held_long_enough(still_scenes):
    scene = still_scenes["scanner_triggering"]
    task, model, data = scene.task, scene.model, scene.data
    scene.reset("seen", 0)
    trig = Scanner.find(model).trigger_qadr

    def at(t, angle):
        data.time = t
        data.qpos[trig] = angle
        mujoco.mj_forward(model, data)
        return task.observe(model, data, False)

    t = 10.0
    for dt in np.arange(0, REGISTER_HOLD_S - 0.2, 0.1):  # a pull released too early
        s = at(t + dt, TRIGGER_THRESHOLD + 0.1)
    s = at(t + REGISTER_HOLD_S, 0.0)
    assert s.count == 0
    for k in range(5):  # five proper pulls with releases between them
        t0 = 20.0 + 5 * k
        for dt in np.arange(0, REGISTER_HOLD_S + 0.3, 0.1):
            s = at(t0 + dt, TRIGGER_THRESHOLD + 0.1)
        s = at(t0 + 4.0, 0.0)
    assert s.count == 5
    assert task.judge(s, {}).goal
    s = at(60.0, TRIGGER_THRESHOLD + 0.1)
    for dt in np.arange(0, 8.0, 0.1):  # one long hold counts once
        s = at(60.0 + dt, TRIGGER_THRESHOLD + 0.1)
    assert s.count == 6


def test_hanger_cycles_are_counted_from_its_orientation(still_scenes):
    from scipy.spatial.transform import Rotation

    scene = still_scenes["hanger_stabilization"]
    task, model, data = scene.task, scene.model, scene.data
    scene.reset("seen", 0)
    hanger = FreeBody.find(model, "hanger")

    def roll(angle):
        x, y, z, w = Rotation.from_rotvec([angle, 0, 0]).as_quat()
        data.qpos[hanger.qadr + 3 : hanger.qadr + 7] = (w, x, y, z)
        mujoco.mj_forward(model, data)
        return task.observe(model, data, False)

    s = None
    for _ in range(3):
        roll(0.5)
        s = roll(-0.5)
    assert s.count == 3
    roll(0.1)  # small wobbles are not cycles
    s = roll(-0.1)
    assert s.count == 3


def test_trial_verdicts_drop_and_hold():
    doll = get_task("doll_grasping")
    up = doll.rest_height + 0.08
    assert doll.judge(HeldState(4, up, 0, 0.0, False), {}).goal
    assert not doll.judge(HeldState(4, doll.rest_height, 0, 0.0, False), {}).goal  # not lifted
    v = doll.judge(HeldState(0, doll.rest_height, 0, DROP_GAP_S + 0.1, False), {"held": True})
    assert v.failure == "dropped"
    assert (
        doll.judge(HeldState(0, doll.rest_height, 0, DROP_GAP_S + 0.1, False), {}).failure is None
    )
    assert doll.judge(HeldState(3, up, 0, 0.0, True), {}).failure == "fell"
    scanner = get_task("scanner_triggering")
    assert not scanner.judge(HeldState(3, 0.2, 4, 0.0, False), {}).goal
    assert scanner.judge(HeldState(3, 0.2, 5, 0.0, False), {}).goal


def test_b2_table_puts_the_papers_row_beside():
    from humdex.tasks.experiment import table

    grid = {
        "cells": [
            {
                "subtask": "hanger_stabilization",
                "input": "glove",
                "method": "mlp_pinch",
                "trials": 2,
                "successes": 1,
            },
            {
                "subtask": "hanger_stabilization",
                "input": "glove",
                "method": "mlp",
                "trials": 2,
                "successes": 0,
            },
            {
                "subtask": "hanger_stabilization",
                "input": "vision",
                "method": "optimizer",
                "trials": 2,
                "successes": 2,
            },
        ]
    }
    md = table(grid).splitlines()
    assert md[0] == (
        "| sub-task | source | Glove+mlp_pinch | Glove+mlp | Glove+optimizer | Vision+mlp_pinch | "
        "Vision+mlp | Vision+optimizer |"
    )
    sim = next(r for r in md if "simulation" in r)
    paper = next(r for r in md if "paper" in r)
    cells = [c.strip() for c in sim.split("|")[3:-1]]
    assert cells == ["1 / 2", "0 / 2", "", "", "", "2 / 2"]  # cells not run stay empty
    pcells = [c.strip() for c in paper.split("|")[3:-1]]
    # the paper's hanger column: glove learned 20, glove optimizer 21, vision learned 15, vision opt 18
    assert pcells == ["20 / 30", "-", "21 / 30", "15 / 30", "-", "18 / 30"]


def test_experiment_cli_bad_input(capsys):
    from humdex.cli import main

    assert main(["experiment", "hand-retargeting", "--trials", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "argument --trials: expected an integer >= 1" in err[0]


class _CountingVision:
    """The vision model, counting the frames its channels see and lose."""

    def __init__(self) -> None:
        from humdex.mocap.hand_input_models import VisionModel

        self.model = VisionModel()
        self.channels = []

    def channel(self, side, rng):
        ch = self.model.channel(side, rng)
        self.channels.append(ch)
        return ch


@pytest.mark.parametrize("name", ["scanner_triggering", "hanger_stabilization", "doll_grasping"])
def test_trial_smoke_through_the_stack_with_vision_input(name, shared):
    """The first seconds of one trial: operator -> vision input model -> retargeting -> teleop
    loop -> bus -> TWIST2 -> physics; the episode ends by the (shortened) time limit, nothing fell,
    and every operator hand frame went through the input model."""
    shared("assets", "twist2", "twist2_1017_20k.onnx")
    from humdex.tasks.episode import TaskScene, run_scripted_episode

    task = get_task(name)
    task.time_limit_s = 4.0
    task.hand_input = _CountingVision()
    scene = TaskScene(task, camera=False)
    result = run_scripted_episode(scene, "seen", 0, hand_method="mlp_pinch")
    assert result.outcome.failure == "timeout" and not result.outcome.success
    assert result.outcome.time_s == pytest.approx(4.0, abs=0.1)
    assert not result.faults
    frames = [ch.counts["frames"] for ch in task.hand_input.channels]
    assert len(frames) == 2 and min(frames) >= 150  # both hands, 50 Hz for ~4 s


def test_trigger_finger_moves_alone():
    from humdex.mocap.synthetic import hand_points
    from humdex.tasks.finger_operator import finger_points

    for side in ("left", "right"):
        assert np.allclose(finger_points(0.7, None, side), hand_points(0.7, 0.0, 0.0, side))
        grip, pull = finger_points(1.0, 0.3, side), finger_points(1.0, 1.0, side)
        moved = np.flatnonzero(np.abs(grip - pull).max(axis=1) > 1e-9)
        assert set(moved) == {6, 7, 8}  # the index PIP, DIP and tip only (its MCP stays)
        assert np.linalg.norm(pull[8] - pull[0]) < np.linalg.norm(grip[8] - grip[0])  # curled in
