"""HangTowel (the HumDex paper): take the hanger from its rod, thread a towel over the hanger's bar
with the other hand, and return the hanger to the rod.

Scene (metres, world frame: the robot at the origin facing +x), on the PickBread table:
- a rod stand to the robot's right: a horizontal rod along y, ROD_HEIGHT above the table, on two
  posts; the hanger (humdex.tasks.mechanisms) hangs on it, its bar parallel to the rod;
- a towel (a flexcomp cloth, 30 x 30 cm, 80 g) lying on the table to the left, its near edge
  hanging over the table's edge toward the robot (where a hand can take it).
Success: the towel drapes over the hanger's bar (cloth vertices resting on the bar and hanging
below it on both sides) and the hanger hangs on the rod touching no hand, held for 1 s.
Sub-goals: hanger_taken (held off the rod), towel_grasped, towel_on_bar, hanger_returned.
Failures: fell, dropped (the hanger or the towel on the floor), timeout.

The cloth's cost: 25 vertices, a stretch-only membrane and flex-geom
contacts, each towel-table contact a convex (GJK) test; `bench/scan_towel.py` measures the simulated
seconds per wall second with and without the towel.

The operator: the right hand takes the hanger by its hook's stem, lifts it off the rod and holds
it in front of the robot, bar level; the left hand pinches the towel's hanging edge, lifts it,
carries it over the bar and down the far side (the cloth slides over the bar), and lets go; the
right hand puts the hanger back on the rod and withdraws.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from humdex.tasks.base import Task, Verdict
from humdex.tasks.mechanisms import (
    HANGER_HALF_WIDTH,
    HOOK_HEIGHT,
    HOOK_REACH,
    ROD_RADIUS,
    HangerState,
    add_hanger,
    add_rod,
    add_towel,
    hanger_bar,
    hanger_on_rod,
    towel_on_bar,
    towel_vertices,
)
from humdex.tasks.operator import HandGoal, Phase
from humdex.tasks.pick_bread import TABLE_NEAR_X, TABLE_Z
from humdex.tasks.scan_pack import (
    LEFT_HANDSHAKE,
    RIGHT_HANDSHAKE,
    add_cloths,
    add_table,
)
from humdex.tasks.scene import FreeBody, contacts_between, set_material

ROD_XY = (0.42, -0.22)  #: the rod's centre (x, y); it runs along y
ROD_HEIGHT = 0.32  #: above the table top
ROD_HALF_LENGTH = 0.13
#: the towel's centre as built: its near 7 cm past the table's edge (folded down over it in setup)
TOWEL_XY = (TABLE_NEAR_X + 0.08, 0.20)
SEEN_JITTER = 0.01


def hanger_rest_pose(rod_xy, rod_z: float) -> np.ndarray:
    """The hanger origin when its hook's top piece rests on the rod."""
    return np.array(
        [rod_xy[0] - HOOK_REACH / 2, rod_xy[1], rod_z + ROD_RADIUS + 0.004 - HOOK_HEIGHT + 0.002]
    )


def add_rod_and_hanger(spec) -> None:
    """The rod stand on the table and the hanger (placed on the rod by `hanger_rest_pose`)."""
    stand = spec.worldbody.add_body(name="rod_stand", pos=[0, 0, 0])
    add_rod(stand, "rod", (*ROD_XY, TABLE_Z + ROD_HEIGHT), ROD_HALF_LENGTH, TABLE_Z)
    add_hanger(spec)


def hanger_grasp_phases(scene) -> tuple[list[Phase], np.ndarray]:
    """The right hand's phases from rest to holding the hanger lifted off the rod (by the hook's
    stem, in the handshake posture), and the grasp point where it took it."""
    stem = scene.data.geom_xpos[scene.model.geom("hanger_hook_stem").id].copy()
    grasp_at = stem + np.array([0.0, 0.01, -0.005])

    def right(pos, grasp):
        return lambda op: {"right": HandGoal(np.asarray(pos, float), RIGHT_HANDSHAKE, grasp)}

    return [
        Phase(
            "raise_right",
            2.0,
            right((TABLE_NEAR_X - 0.04, grasp_at[1] - 0.08, TABLE_Z + ROD_HEIGHT - 0.05), 0.0),
        ),
        Phase("approach_hanger", 1.8, right(grasp_at + (0.0, -0.07, 0.0), 0.0)),
        Phase("pre_grasp_hanger", 1.2, right(grasp_at, 0.0), tolerance=0.015),
        Phase("grasp_hanger", 1.0, right(grasp_at, 1.0)),
        Phase("unhook", 1.2, right(grasp_at + (0.0, 0.0, 0.05), 1.0)),
    ], grasp_at


def flex_contacts(data, flex_id: int, geoms: np.ndarray) -> int:
    """Active contacts between a flex and a set of geoms."""
    n = data.ncon
    if n == 0:
        return 0
    c = data.contact
    flex, geom = c.flex[:n], c.geom[:n]
    hit = ((flex[:, 0] == flex_id) & np.isin(geom[:, 1], geoms)) | (
        (flex[:, 1] == flex_id) & np.isin(geom[:, 0], geoms)
    )
    return int(np.count_nonzero(hit))


@dataclass
class HangTowelState:
    """What the HangTowel predicate judges."""

    hanger: HangerState
    hanger_hand_contacts: int
    hanger_on_rod_now: bool
    towel_hand_contacts: int
    towel_over_bar: bool
    towel_top: float  #: the height of the towel's highest vertex (the towel is on the floor when it is low)
    hanger_z: float
    fell: bool


class HangTowel(Task):
    name = "hang_towel"
    title = "HangTowel"
    success_text = "the towel drapes over the hanger's bar and the hanger hangs on the rod touching no hand (1 s)"
    variants: ClassVar[dict[str, str]] = {
        "seen": "the fixed layout (1 cm jitter), plain table",
        "position": "the towel anywhere within 6 x 8 cm of its spot",
        "background": "a pink, blue or green tablecloth",
    }
    subgoal_names = ("hanger_taken", "towel_grasped", "towel_on_bar", "hanger_returned")
    time_limit_s = 45.0

    def build(self, spec) -> None:
        add_cloths(spec)
        add_table(spec)
        add_rod_and_hanger(spec)
        add_towel(spec, (*TOWEL_XY, TABLE_Z + 0.006))

    def setup(self, model, data, variant: str, rng: np.random.Generator) -> dict:
        import mujoco

        cloth = (
            ("pink", "blue", "green")[int(rng.integers(3))] if variant == "background" else "plain"
        )
        set_material(model, ["table_top"], f"cloth_{cloth}")
        shift = rng.uniform(-1, 1, 2) * ((0.03, 0.04) if variant == "position" else SEEN_JITTER)
        FreeBody.find(model, "hanger").set_pose(
            data, hanger_rest_pose(ROD_XY, TABLE_Z + ROD_HEIGHT)
        )
        # the towel: its grid as built, shifted, the near part draped over the table's edge
        self._towel = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_FLEX, "towel_flex")
        self._place_towel(model, data, shift)
        self._handles = None
        return {"cloth": cloth, "towel_shift": [round(float(v), 4) for v in shift]}

    def _place_towel(self, model, data, shift) -> None:
        """The towel's vertices at their built places + shift, the part past the table's near edge
        folded down over it (each vertex body moves on three slide joints from where it was built)."""
        f = self._towel
        a, n = model.flex_vertadr[f], model.flex_vertnum[f]
        for b in model.flex_vertbodyid[a : a + n]:
            built = model.body_pos[b]
            x, y, z = built[0] + shift[0], built[1] + shift[1], built[2]
            if x < TABLE_NEAR_X:
                z -= TABLE_NEAR_X - x
                x = TABLE_NEAR_X + 0.004
            jnt = model.body_jntadr[b]
            q, v = model.jnt_qposadr[jnt], model.jnt_dofadr[jnt]
            data.qpos[q : q + 3] = np.array([x, y, z]) - built
            data.qvel[v : v + 3] = 0.0

    def _find(self, model):
        from humdex.tasks.scene import hand_geoms

        if self._handles is None or self._handles[0] is not model:
            hook = np.array([model.geom(f"hanger_hook_{p}").id for p in ("stem", "top", "lip")])
            self._handles = (
                model,
                FreeBody.find(model, "hanger"),
                hook,
                np.array([model.geom("rod").id]),
                np.concatenate(list(hand_geoms(model).values())),
            )
        return self._handles[1:]

    def observe(self, model, data, fell: bool) -> HangTowelState:
        hanger, hook, rod, hands = self._find(model)
        bar, axis = hanger_bar(model, data)
        hand_contacts = contacts_between(data, hands, hanger.geoms)
        speed = float(np.linalg.norm(data.qvel[hanger.vadr : hanger.vadr + 3]))
        hs = HangerState(
            contacts_between(data, hook, rod),
            hand_contacts,
            speed,
            bool(bar[2] < TABLE_Z + ROD_HEIGHT),
        )
        verts = towel_vertices(model, data)
        return HangTowelState(
            hs,
            hand_contacts,
            hanger_on_rod(hs),
            flex_contacts(data, self._towel, hands),
            towel_on_bar(verts, bar, axis, HANGER_HALF_WIDTH),
            float(verts[:, 2].max()),
            float(hanger.position(data)[2]),
            fell,
        )

    def judge(self, s: HangTowelState, reached: dict[str, bool]) -> Verdict:
        taken = s.hanger_hand_contacts >= 2 and s.hanger.hook_rod_contacts == 0
        returned = bool(reached.get("hanger_taken")) and s.hanger_on_rod_now
        goal = s.towel_over_bar and s.hanger_on_rod_now
        failure = None
        if s.fell:
            failure = "fell"
        elif s.hanger_z < TABLE_Z - 0.05 or s.towel_top < TABLE_Z - 0.15:
            failure = "dropped"
        return Verdict(
            goal,
            {
                "hanger_taken": taken,
                "towel_grasped": s.towel_hand_contacts >= 2,
                "towel_on_bar": s.towel_over_bar,
                "hanger_returned": returned,
            },
            failure,
        )

    # ---- operator ------------------------------------------------------------------------
    def phases(self, scene) -> list[Phase]:
        model, data = scene.model, scene.data
        rod_z = TABLE_Z + ROD_HEIGHT
        R, L = RIGHT_HANDSHAKE, LEFT_HANDSHAKE
        take, grasp_at = hanger_grasp_phases(scene)
        hold = np.array([0.30, -0.10, rod_z - 0.02])  # hanger held in front, bar level
        verts = towel_vertices(model, data)
        edge = verts[np.argmin(verts[:, 2])]  # the lowest point of the hanging edge
        pinch_at = np.array([edge[0] - 0.005, edge[1], edge[2] + 0.03])
        bar_at = hold + (
            hanger_bar(model, data)[0] - grasp_at
        )  # the bar while the hand holds the hanger there

        def right(pos, grasp):
            return lambda op: {"right": HandGoal(np.asarray(pos, float), R, grasp)}

        def left(pos, grasp):
            return lambda op: {"left": HandGoal(np.asarray(pos, float), L, grasp)}

        back_on = grasp_at + np.array([0.0, 0.0, 0.005])
        return [
            *take,
            Phase("hold_hanger", 2.0, right(hold, 1.0), tolerance=0.02),
            Phase("raise_left", 1.8, left((TABLE_NEAR_X - 0.08, pinch_at[1] + 0.06, TABLE_Z), 0.0)),
            Phase("approach_towel", 1.6, left(pinch_at + (-0.05, 0.04, 0.0), 0.0)),
            Phase("pre_grasp_towel", 1.2, left(pinch_at, 0.0), tolerance=0.02),
            Phase("grasp_towel", 1.0, left(pinch_at, 1.0)),
            Phase(
                "lift_towel", 1.8, left(np.array([pinch_at[0], pinch_at[1], bar_at[2] + 0.22]), 1.0)
            ),
            Phase(
                "over_bar",
                2.0,
                left(np.array([bar_at[0] + 0.04, bar_at[1] + 0.03, bar_at[2] + 0.12]), 1.0),
            ),
            Phase(
                "down_far_side",
                1.6,
                left(np.array([bar_at[0] + 0.09, bar_at[1] + 0.03, bar_at[2] - 0.06]), 1.0),
            ),
            Phase(
                "release_towel",
                0.8,
                left(np.array([bar_at[0] + 0.09, bar_at[1] + 0.03, bar_at[2] - 0.06]), 0.0),
            ),
            Phase("left_away", 1.5, left((TABLE_NEAR_X - 0.06, 0.2, TABLE_Z + 0.05), 0.0)),
            Phase("over_rod", 2.0, right(back_on + (0.0, 0.0, 0.05), 1.0), tolerance=0.015),
            Phase("onto_rod", 1.2, right(back_on, 1.0)),
            Phase("release_hanger", 0.8, right(back_on, 0.0)),
            Phase("withdraw", 1.5, right(back_on + (0.0, -0.08, 0.0), 0.0)),
            Phase("wait", 3.0),
        ]
