"""PickBread (the HumDex paper): grasp a bread roll from the table, put it into the basket, return.

Scene (metres, world frame: the robot stands at the origin facing +x):
- a table, top surface TABLE_Z high, its near edge TABLE_NEAR_X in front of the robot;
- a bread roll 9 x 6 x 5 cm, 50 g (a domed ellipsoid on a flat-bottomed core), soft contacts
  (humdex.tasks.scene);
- a basket: an open box 20 x 15 x 8 cm outside (5 mm walls), fixed on the table to the robot's
  left of the bread; its inner volume is what the predicate checks;
- for the `object` variants an apple (sphere), a banana (capsule) or a leaf-like flat item
  (a thin box) instead of the bread; for the `background` variants a pink, blue or green
  tablecloth texture and three distractors (a cup, a box, a ball) at the far corners.
Success: the item rests inside the basket's inner volume, touching no hand, for 1 s. Sub-goals:
grasped (hand contacts on the item), lifted (3 cm above its resting height while held), placed
(inside the basket). Failures: fell (the robot), dropped (the item left the table or came to rest
outside the basket after being lifted), timeout.

The operator script uses the right hand in its mounted handshake posture (palm toward the
midline, thumb up, fingers forward): it comes in from the item's right side, presses the palm on
it and wraps the fingers round its far side, lifts, rolls the palm up a little and carries it
over the basket, lowers it, opens and withdraws.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from humdex.tasks.base import Task, Verdict
from humdex.tasks.operator import HandGoal, Phase
from humdex.tasks.scene import (
    FreeBody,
    add_free_object,
    add_material,
    add_static_box,
    contacts_between,
    set_material,
)

TABLE_Z = 0.80
TABLE_NEAR_X = 0.18
TABLE_HALF = (0.20, 0.42, 0.02)  #: table top half sizes (x depth, y width, thickness)
TABLE_CENTRE = (TABLE_NEAR_X + TABLE_HALF[0], 0.0)
BASKET_OUTER = (0.10, 0.075, 0.04)  #: half sizes of the basket's outer box
BASKET_WALL = 0.005
BASKET_POS = (0.30, 0.03)  #: basket centre (x, y) on the table
SEEN_POS = (0.27, -0.17)  #: the bread's `seen` position (x, y)
SEEN_JITTER = 0.01
#: The `position` box (the human-data range): 22.5 x 18 cm around this centre.
POSITION_BOX_CENTRE = (0.30, -0.17)
POSITION_BOX_HALF = (0.1125, 0.09)
SEEN_RADIUS = 0.03  #: `unseen_position` keeps at least this far from the seen position
ITEMS = ("bread", "apple", "banana", "leaf")
CLOTHS = ("plain", "pink", "blue", "green")
DISTRACTORS = ("cup", "block", "ball")
DISTRACTOR_SPOTS = ((0.50, -0.33), (0.50, 0.30), (0.24, 0.33))
LIFT_M = 0.03
ACROSS_YAW = 0.45  #: rad: the right hand turns in this much over the basket
REST_SPEED = 0.05  #: m/s: an item slower than this rests
CARRY_ROLL = 0.35  #: rad: the right palm turns up by this much while carrying
PALM_PRESS_M = (
    0.012  #: how far past the item's centre the grasp point goes (the palm presses on it)
)


def _item_geoms() -> dict[str, tuple[list[dict], float, float]]:
    """Item name -> (geoms, mass kg, resting centre height above the table)."""
    return {
        # a roll with a flat bottom: a low box core under a domed (ellipsoid) crust
        "bread": (
            [
                {
                    "type": "box",
                    "size": [0.04, 0.026, 0.012],
                    "pos": [0, 0, -0.013],
                    "rgba": [0.70, 0.45, 0.20, 1],
                },
                {"type": "ellipsoid", "size": [0.045, 0.03, 0.025], "rgba": [0.78, 0.52, 0.25, 1]},
            ],
            0.05,
            0.025,
        ),
        "apple": (
            [{"type": "sphere", "size": [0.035, 0, 0], "rgba": [0.8, 0.1, 0.1, 1]}],
            0.08,
            0.035,
        ),
        "banana": (
            [
                {
                    "type": "capsule",
                    "size": [0.018, 0.05, 0],
                    "quat": [0.7071, 0, 0.7071, 0],
                    "rgba": [0.95, 0.85, 0.2, 1],
                }
            ],
            0.07,
            0.018,
        ),
        "leaf": (
            [{"type": "box", "size": [0.05, 0.035, 0.008], "rgba": [0.3, 0.65, 0.25, 1]}],
            0.02,
            0.008,
        ),
    }


@dataclass
class ItemState:
    """What the PickBread predicate judges."""

    item_pos: np.ndarray  #: item centre, world
    item_speed: float
    rest_height: float  #: the item's centre height above the table when it lies on it
    basket_pos: np.ndarray  #: basket centre (x, y) on the table
    hand_contacts: int  #: contacts between the item and either hand
    fell: bool


def inside_basket(pos: np.ndarray, basket_xy: np.ndarray) -> bool:
    """Is a point inside the basket's inner volume (above its floor, below its rim)?"""
    inner = np.array(BASKET_OUTER[:2]) - BASKET_WALL
    d = np.abs(np.asarray(pos[:2]) - basket_xy)
    floor = TABLE_Z + BASKET_WALL
    return bool(np.all(d < inner) and floor < pos[2] < TABLE_Z + 2 * BASKET_OUTER[2])


class PickBread(Task):
    name = "pick_bread"
    title = "PickBread"
    success_text = "the item rests inside the basket's inner volume, touching no hand, for 1 s"
    variants: ClassVar[dict[str, str]] = {
        "seen": "the bread at a fixed spot (1 cm jitter), plain table",
        "position": "the bread anywhere in a 22.5 x 18 cm box (the human-data range)",
        "unseen_position": "positions in that box at least 3 cm from the seen spot",
        "object": "an apple, a banana or a leaf-like flat item instead of the bread",
        "unseen_object": "the same three items (the protocol's unseen-object set)",
        "background": "a pink, blue or green tablecloth and three distractors",
        "unseen_background": "the same cloths and distractors (the protocol's unseen-background set)",
    }
    subgoal_names = ("grasped", "lifted", "placed")
    time_limit_s = 24.0

    # ---- scene -------------------------------------------------------------------------
    def build(self, spec) -> None:
        add_material(spec, "cloth_plain", (0.82, 0.80, 0.74))
        add_material(spec, "cloth_pink", (0.93, 0.55, 0.70), "checker", (0.98, 0.75, 0.85))
        add_material(spec, "cloth_blue", (0.25, 0.40, 0.80), "checker", (0.45, 0.60, 0.92))
        add_material(spec, "cloth_green", (0.30, 0.62, 0.35), "gradient", (0.55, 0.80, 0.50))
        table = spec.worldbody.add_body(name="table", pos=[*TABLE_CENTRE, TABLE_Z - TABLE_HALF[2]])
        add_static_box(table, "table_top", (0, 0, 0), TABLE_HALF, material="cloth_plain")
        leg_h = (TABLE_Z - 2 * TABLE_HALF[2]) / 2
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            add_static_box(
                table,
                f"table_leg{i}",
                (sx * (TABLE_HALF[0] - 0.03), sy * (TABLE_HALF[1] - 0.03), -TABLE_HALF[2] - leg_h),
                (0.02, 0.02, leg_h),
                rgba=(0.45, 0.35, 0.25, 1),
            )
        basket = spec.worldbody.add_body(name="basket", pos=[*BASKET_POS, TABLE_Z])
        hx, hy, hz = BASKET_OUTER
        w = BASKET_WALL
        rgba = (0.55, 0.40, 0.22, 1)
        add_static_box(basket, "basket_floor", (0, 0, w / 2), (hx, hy, w / 2), rgba=rgba)
        add_static_box(basket, "basket_wall_px", (hx - w / 2, 0, hz), (w / 2, hy, hz), rgba=rgba)
        add_static_box(basket, "basket_wall_nx", (-hx + w / 2, 0, hz), (w / 2, hy, hz), rgba=rgba)
        add_static_box(basket, "basket_wall_py", (0, hy - w / 2, hz), (hx, w / 2, hz), rgba=rgba)
        add_static_box(basket, "basket_wall_ny", (0, -hy + w / 2, hz), (hx, w / 2, hz), rgba=rgba)
        for name, (geoms, mass, _) in _item_geoms().items():
            add_free_object(spec, name, geoms, mass)
        for name, geom in zip(
            DISTRACTORS,
            (
                {"type": "cylinder", "size": [0.035, 0.05, 0], "rgba": [0.9, 0.9, 0.95, 1]},
                {"type": "box", "size": [0.03, 0.03, 0.03], "rgba": [0.2, 0.3, 0.7, 1]},
                {"type": "sphere", "size": [0.03, 0, 0], "rgba": [0.9, 0.5, 0.1, 1]},
            ),
            strict=True,
        ):
            add_free_object(spec, name, [geom], 0.1)

    def setup(self, model, data, variant: str, rng: np.random.Generator) -> dict:
        item = "bread"
        cloth = "plain"
        if variant in ("object", "unseen_object"):
            item = ("apple", "banana", "leaf")[int(rng.integers(3))]
        if variant in ("background", "unseen_background"):
            cloth = ("pink", "blue", "green")[int(rng.integers(3))]
        if variant == "position":
            xy = np.array(POSITION_BOX_CENTRE) + rng.uniform(-1, 1, 2) * POSITION_BOX_HALF
        elif variant == "unseen_position":
            while True:
                xy = np.array(POSITION_BOX_CENTRE) + rng.uniform(-1, 1, 2) * POSITION_BOX_HALF
                if np.linalg.norm(xy - SEEN_POS) >= SEEN_RADIUS:
                    break
        else:
            xy = np.array(SEEN_POS) + rng.uniform(-1, 1, 2) * SEEN_JITTER
        yaw = float(rng.uniform(-0.1, 0.1))
        basket_xy = np.array(BASKET_POS) + rng.uniform(-1, 1, 2) * 0.005
        model.body_pos[model.body("basket").id, :2] = basket_xy
        set_material(model, ["table_top"], f"cloth_{cloth}")
        rest = _item_geoms()
        for slot, name in enumerate(ITEMS + DISTRACTORS):
            FreeBody.find(model, name).park(data, slot)
        FreeBody.find(model, item).set_pose(data, (*xy, TABLE_Z + rest[item][2] + 0.001), yaw)
        if cloth != "plain":
            for name, spot in zip(DISTRACTORS, DISTRACTOR_SPOTS, strict=True):
                FreeBody.find(model, name).set_pose(
                    data, (*spot, TABLE_Z + 0.051), float(rng.uniform(0, 3))
                )
        self._item = item
        return {
            "item": item,
            "cloth": cloth,
            "item_xy": [round(float(v), 4) for v in xy],
            "item_yaw": round(yaw, 4),
            "basket_xy": [round(float(v), 4) for v in basket_xy],
        }

    # ---- predicate -----------------------------------------------------------------------
    def observe(self, model, data, fell: bool) -> ItemState:
        from humdex.tasks.scene import hand_geoms

        body = FreeBody.find(model, self._item)
        if not hasattr(self, "_hands") or self._hands[0] is not model:
            self._hands = (model, np.concatenate(list(hand_geoms(model).values())))
        speed = float(np.linalg.norm(data.qvel[body.vadr : body.vadr + 3]))
        return ItemState(
            body.position(data),
            speed,
            _item_geoms()[self._item][2],
            model.body_pos[model.body("basket").id, :2].copy(),
            contacts_between(data, self._hands[1], body.geoms),
            fell,
        )

    def judge(self, s: ItemState, reached: dict[str, bool]) -> Verdict:
        inside = inside_basket(s.item_pos, s.basket_pos)
        held = s.hand_contacts >= 2
        lifted = held and s.item_pos[2] > TABLE_Z + s.rest_height + LIFT_M
        goal = inside and s.hand_contacts == 0 and s.item_speed < REST_SPEED
        failure = None
        if s.fell:
            failure = "fell"
        elif s.item_pos[2] < TABLE_Z - 0.05:
            failure = "dropped"  # off the table
        elif (
            reached.get("lifted")
            and not inside
            and s.hand_contacts == 0
            and s.item_speed < REST_SPEED
            and s.item_pos[2] < TABLE_Z + s.rest_height + 0.01
        ):
            failure = "dropped"  # lifted, then came to rest on the table outside the basket
        return Verdict(goal, {"grasped": held, "lifted": lifted, "placed": inside}, failure)

    # ---- operator ------------------------------------------------------------------------
    def phases(self, scene) -> list[Phase]:
        item = FreeBody.find(scene.model, self._item)
        rest_h = _item_geoms()[self._item][2]
        # right palm in the mounted handshake posture: fingers +x, palm normal +y, thumb up
        rot = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

        def basket():
            return np.r_[scene.model.body_pos[scene.model.body("basket").id, :2], TABLE_Z]

        start_item = item.position(scene.data)

        def raised(op):  # lift the hand above the table before reaching over it
            return {
                "right": HandGoal(
                    np.array([TABLE_NEAR_X - 0.08, start_item[1] - 0.08, TABLE_Z + 0.10]), rot, 0.0
                )
            }

        def at(offset, grasp, follow=False):
            def goals(op):
                base = item.position(scene.data) if follow else start_item
                return {"right": HandGoal(base + np.asarray(offset), rot, grasp)}

            return goals

        # reaching across the body a person turns the hand in (fingers forward-left)
        c, s_ = np.cos(ACROSS_YAW), np.sin(ACROSS_YAW)
        rot_across = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ rot

        # carrying, a person rolls the palm up a little (about the fingers' direction) so the
        # item rests on the curled fingers instead of hanging from their grip; lowering into the
        # basket it rolls back, so the opening hand lets the item go
        c, s_ = np.cos(CARRY_ROLL), np.sin(CARRY_ROLL)
        palm_up = np.array([[1.0, 0.0, 0.0], [0.0, c, -s_], [0.0, s_, c]])

        def over_basket(dz, grasp, hand=rot_across):
            def goals(op):
                return {"right": HandGoal(basket() + np.array([0.0, 0.0, dz]), hand, grasp)}

            return goals

        def hold(grasp):  # stay where the phase began, closing or opening the hand
            def goals(op):
                return {"right": HandGoal(op.start_goal["right"].pos, rot, grasp)}

            return goals

        def carry(dz, grasp, hand=rot):
            def goals(op):
                return {
                    "right": HandGoal(
                        op.start_goal["right"].pos * (1, 1, 0) + (0, 0, dz), hand, grasp
                    )
                }

            return goals

        # the fingers under the item clear the rim; no higher, or the human wrist rises past the
        # shoulder crossing toward the midline, where the robot arm can flip
        carry_h = 2 * BASKET_OUTER[2] + rest_h + 0.07
        # the palm presses on the item's side: its grasp point goes PALM_PRESS_M past the item's
        # centre toward the midline, so the closing fingers wrap round the item's far side
        # (with the palm off the item they hooked its far end and dragged it toward the robot)
        grasp_at = PALM_PRESS_M * rot[:, 0]

        def missed(op):  # the item did not come up with the hand: open, back off, grasp again
            return bool(item.position(scene.data)[2] < TABLE_Z + rest_h + 0.02)

        def regrasp(op):
            pos = item.position(scene.data) + np.array([0.0, -0.07, 0.03])
            return {"right": HandGoal(pos, rot, 0.0)}

        return [
            Phase("raise", 2.2, raised),
            Phase("approach", 1.8, at((0.0, -0.08, 0.03), 0.0)),
            Phase("pre_grasp", 1.2, at(grasp_at, 0.0, follow=True)),
            Phase("align", 0.6, at(grasp_at, 0.0, follow=True), tolerance=0.012, max_wait=2.5),
            Phase("grasp", 1.3, hold(1.0)),
            Phase("lift_check", 0.8, carry(TABLE_Z + rest_h + 0.06, 1.0), redo=(missed, "open")),
            Phase("lift", 0.8, carry(TABLE_Z + carry_h, 1.0, palm_up @ rot)),
            Phase("transport", 1.8, over_basket(carry_h, 1.0, palm_up @ rot_across)),
            Phase("lower", 0.8, over_basket(rest_h + 0.04, 1.0)),
            Phase("release", 0.8, over_basket(rest_h + 0.04, 0.0)),
            Phase("retreat", 1.0, over_basket(carry_h + 0.04, 0.0)),
            Phase("withdraw", 1.2, raised),
            Phase(
                "return",
                1.4,
                lambda op: {
                    "right": HandGoal(
                        op.neutral_goal["right"].pos, op.neutral_goal["right"].rot, 0.0
                    )
                },
            ),
            Phase("wait", 4.0),
            # a missed grasp comes here: open, back off to the item's side, and grasp again
            Phase("open", 0.6, hold(0.0)),
            Phase("back_off", 1.0, regrasp, redo=(lambda op: True, "pre_grasp")),
        ]
