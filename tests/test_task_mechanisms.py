"""Scan&Pack and HangTowel mechanisms in small scenes of their own: the trigger's return spring,
the scan event (ray + threshold), the hanger on its rod, and the towel-on-bar predicate on
hand-built cloth states and on a simulated drape."""

from __future__ import annotations

import mujoco  # a dependency of humdex: no skip
import numpy as np
import pytest

from humdex.tasks import mechanisms as mech


def _scanner_scene(toy_at=(0.3, 0.0, 0.0), wall: bool = False):
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.gravity = [0, 0, 0]
    mech.add_scanner(spec, free=False, pos=[0, 0, 0])
    mech.add_toy(spec)
    if wall:  # something between the nose and the barcode
        spec.worldbody.add_geom(
            name="wall", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.15, 0, 0], size=[0.005, 0.1, 0.1]
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    toy = model.body("toy").id
    adr = model.jnt_qposadr[model.body_jntadr[toy]]
    data.qpos[adr : adr + 3] = np.asarray(toy_at) + (
        mech.TOY_HALF[0] + 2 * mech.BARCODE_HALF[0],
        0,
        0,
    )
    data.qpos[adr + 3 : adr + 7] = (1, 0, 0, 0)
    mujoco.mj_forward(model, data)
    return model, data, mech.Scanner.find(model)


def _dof(model, scanner):
    return model.jnt_dofadr[model.joint("scanner_trigger_hinge").id]


def test_trigger_spring_returns_it_and_a_pull_holds_it_past_the_threshold():
    model, data, sc = _scanner_scene()
    data.qpos[sc.trigger_qadr] = 0.4
    for _ in range(int(0.5 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert sc.trigger(data) < 0.02  # released: the spring brings it back
    torque = 0.025  # a finger's pull: ~1.2 N at 2 cm under the hinge
    data.qfrc_applied[_dof(model, sc)] = torque
    for _ in range(int(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert sc.trigger(data) == pytest.approx(torque / mech.TRIGGER_STIFFNESS, rel=0.05)
    assert sc.trigger(data) > mech.TRIGGER_THRESHOLD
    data.qfrc_applied[_dof(model, sc)] = 0.01  # too weak a pull stays short of firing
    for _ in range(int(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert sc.trigger(data) < mech.TRIGGER_THRESHOLD
    data.qfrc_applied[_dof(model, sc)] = 0.2  # the limit stops a hard pull (~10 N)
    for _ in range(int(0.5 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert sc.trigger(data) <= mech.TRIGGER_RANGE + 0.02


def test_scan_event_needs_the_ray_on_the_barcode_and_the_trigger_past_threshold():
    model, data, sc = _scanner_scene()
    barcode = [model.geom("toy_barcode").id]
    hit, dist = sc.ray_hit(model, data)
    assert hit == barcode[0] and dist == pytest.approx(0.3 - mech.NOSE_X, abs=0.005)
    assert mech.scan_event(0.3, hit, barcode)
    assert not mech.scan_event(0.1, hit, barcode)  # trigger not pulled far enough
    # pointing elsewhere: the toy 20 cm to the side
    model2, data2, sc2 = _scanner_scene(toy_at=(0.3, 0.2, 0.0))
    hit2, _ = sc2.ray_hit(model2, data2)
    assert not mech.scan_event(0.3, hit2, [model2.geom("toy_barcode").id])
    # out of range
    model3, data3, sc3 = _scanner_scene(toy_at=(mech.SCAN_RANGE_M + 0.2, 0.0, 0.0))
    assert sc3.ray_hit(model3, data3)[0] == -1
    # a wall in between hides the barcode
    model4, data4, sc4 = _scanner_scene(wall=True)
    hit4, _ = sc4.ray_hit(model4, data4)
    assert hit4 == model4.geom("wall").id
    assert not mech.scan_event(0.3, hit4, [model4.geom("toy_barcode").id])


def test_scan_light():
    model, _, sc = _scanner_scene()
    sc.update_light(model, True)
    on = model.geom_rgba[sc.light].copy()
    sc.update_light(model, False)
    assert on[0] > 0.9 and model.geom_rgba[sc.light][0] < 0.5


def _hanger_scene():
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1])
    mech.add_rod(spec.worldbody, "rod", (0.0, 0.0, 1.0), 0.3, 0.0)
    mech.add_hanger(spec)
    model = spec.compile()
    return model, mujoco.MjData(model)


def _hang(model, data, x_offset: float, seconds: float = 2.0) -> mech.HangerState:
    from humdex.tasks.scene import FreeBody, contacts_between

    hanger = FreeBody.find(model, "hanger")
    # the hook's top piece rests on the rod: the rod sits under it, between the stem and the lip
    z = 1.0 + mech.ROD_RADIUS + 0.004 - mech.HOOK_HEIGHT + 0.002
    hanger.set_pose(data, (-mech.HOOK_REACH / 2 + x_offset, 0.0, z))
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    hook = [model.geom(n).id for n in ("hanger_hook_stem", "hanger_hook_top", "hanger_hook_lip")]
    bar, _ = mech.hanger_bar(model, data)
    return mech.HangerState(
        contacts_between(data, np.array(hook), np.array([model.geom("rod").id])),
        0,
        float(np.linalg.norm(data.qvel[hanger.vadr : hanger.vadr + 3])),
        bool(bar[2] < 1.0),
    )


def test_hanger_hangs_on_the_rod_and_falls_when_off_it():
    model, data = _hanger_scene()
    on = _hang(model, data, 0.0)
    assert mech.hanger_on_rod(on), on
    model, data = _hanger_scene()
    off = _hang(model, data, 0.15)  # hook beside the rod: it falls
    assert not mech.hanger_on_rod(off)


def test_hanger_on_rod_predicate_on_hand_built_states():
    ok = mech.HangerState(hook_rod_contacts=2, hand_contacts=0, speed=0.0, bar_below_rod=True)
    assert mech.hanger_on_rod(ok)
    assert not mech.hanger_on_rod(mech.HangerState(2, 1, 0.0, True))  # a hand still touches it
    assert not mech.hanger_on_rod(mech.HangerState(0, 0, 0.0, True))  # not on the rod
    assert not mech.hanger_on_rod(mech.HangerState(2, 0, 0.3, True))  # still swinging
    assert not mech.hanger_on_rod(mech.HangerState(2, 0, 0.0, False))  # upside down on it


def _grid(nx=9, ny=9, spacing=0.04) -> np.ndarray:
    x, y = np.meshgrid(
        (np.arange(nx) - (nx - 1) / 2) * spacing, (np.arange(ny) - (ny - 1) / 2) * spacing
    )
    return np.stack([x.ravel(), y.ravel(), np.zeros(nx * ny)], axis=1)


BAR = {"bar_centre": (0.0, 0.0, 1.0), "bar_axis": (0.0, 1.0, 0.0), "bar_half_length": 0.16}


def test_towel_on_bar_predicate_on_hand_built_cloth_states():
    g = _grid()
    flat_on_table = g + (0, 0, 0.76)
    assert not mech.towel_on_bar(flat_on_table, **BAR)
    flat_on_bar = g + (0, 0, 1.01)  # lying flat on the bar, nothing hangs
    assert not mech.towel_on_bar(flat_on_bar, **BAR)
    # draped: the cloth folded over the bar, each half hanging down one side
    x = g[:, 0]
    drape = np.stack([np.sign(x) * 0.012, g[:, 1], 1.012 - np.abs(x)], axis=1)
    assert mech.towel_on_bar(drape, **BAR)
    one_side = np.stack([np.full_like(x, 0.012), g[:, 1], 1.012 - (x + 0.16)], axis=1)
    assert not mech.towel_on_bar(one_side, **BAR)  # hangs on one side only
    beside = drape + (0.3, 0.0, 0.0)
    assert not mech.towel_on_bar(beside, **BAR)  # the same drape, but over nothing
    along = drape + (0.0, 0.4, 0.0)  # past the bar's end
    assert not mech.towel_on_bar(along, **BAR)


def test_towel_drops_over_a_bar_and_the_predicate_sees_it():
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1])
    spec.worldbody.add_geom(
        name="bar",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, -0.16, 0.8, 0, 0.16, 0.8],
        size=[0.007, 0, 0],
    )
    mech.add_towel(spec, (0.0, 0.0, 0.85))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert not mech.towel_on_bar(mech.towel_vertices(model, data), (0, 0, 0.8), (0, 1, 0), 0.16)
    for _ in range(int(1.5 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    v = mech.towel_vertices(model, data)
    assert v.shape == (mech.TOWEL_COUNT[0] * mech.TOWEL_COUNT[1], 3) and np.isfinite(v).all()
    assert mech.towel_on_bar(v, (0, 0, 0.8), (0, 1, 0), 0.16)
