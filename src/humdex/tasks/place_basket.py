"""PlaceBasketOnShelf (the HumDex paper): squat, pick a basket up, stand, turn, place it on a shelf.

Scene (metres, world frame: the robot stands at the origin facing +x):
- a low stool in front of the robot, its top STOOL_Z high;
- a basket on it: an open box 28 x 20 x 12 cm outside (6 mm walls), 0.4 kg, with an arched
  handle across its width (two posts and a bar, the bar BASKET_HANDLE_Z above the basket's
  floor); its body origin is the centre of its bottom;
- a small shelf to the robot's left (two boards on four legs); the top board, SHELF_Z high, is
  where the basket goes.
Success: the basket rests on the top board (its bottom on the board, its centre over it), tilted
less than 15 degrees, touching no hand, for 1 s. Sub-goals: grasped (hand contacts on the basket),
lifted (5 cm above the stool while held), placed (on the board). Failures: fell (the robot),
dropped (the basket on the floor, or at rest untouched off the board, or tilted, after a lift),
timeout.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from humdex.tasks.base import Task, Verdict
from humdex.tasks.scene import (
    FreeBody,
    add_free_object,
    add_static_box,
    contacts_between,
)

STOOL_Z = 0.30
STOOL_POS = (0.40, 0.0)  #: stool centre (x, y)
STOOL_HALF = (0.20, 0.20)
BASKET_OUTER = (0.14, 0.10, 0.06)  #: half sizes of the basket's outer box
BASKET_WALL = 0.006
BASKET_HANDLE_Z = 0.20
BASKET_MASS = 0.4
SHELF_Z = 0.75  #: top of the shelf's top board
SHELF_POS = (0.25, 0.60)  #: shelf centre (x, y), `seen`
SHELF_HALF = (0.20, 0.16)  #: top board half sizes (x, y)
SEEN_POS = (0.38, 0.0)  #: the basket's `seen` position on the stool
SEEN_JITTER = 0.01
POSITION_HALF = (0.05, 0.08)  #: `position`: the basket anywhere in this box around SEEN_POS
SHELF_SHIFT = 0.05  #: `position`: the shelf moves up to this much in x and y
SEEN_RADIUS = 0.03
LIFT_M = 0.05
MAX_TILT = np.deg2rad(15.0)
REST_SPEED = 0.05  #: m/s
ON_BOARD_M = 0.02  #: the basket's bottom within this of the board's top counts as resting on it


@dataclass
class BasketState:
    """What the PlaceBasketOnShelf predicate judges."""

    pos: np.ndarray  #: centre of the basket's bottom, world
    tilt: float  #: rad between the basket's up axis and the world's
    speed: float
    shelf_xy: np.ndarray  #: centre of the shelf's top board (x, y)
    hand_contacts: int
    board_contacts: int  #: contacts between the basket and the shelf's top board
    fell: bool


def on_board(s: BasketState) -> bool:
    """Does the basket stand on the shelf's top board (bottom on it, centre over it)?"""
    over = np.all(np.abs(s.pos[:2] - s.shelf_xy) < SHELF_HALF)
    return bool(over and abs(s.pos[2] - SHELF_Z) < ON_BOARD_M and s.board_contacts > 0)


def _basket_geoms() -> list[dict]:
    hx, hy, hz = BASKET_OUTER
    w = BASKET_WALL
    wicker = [0.70, 0.55, 0.30, 1]
    geoms = [
        {
            "type": "box",
            "size": [hx, hy, w / 2],
            "pos": [0, 0, w / 2],
            "rgba": wicker,
            "name": "basket_bottom",
        }
    ]
    for name, pos, size in (
        ("px", (hx - w / 2, 0, hz), (w / 2, hy, hz)),
        ("nx", (-hx + w / 2, 0, hz), (w / 2, hy, hz)),
        ("py", (0, hy - w / 2, hz), (hx, w / 2, hz)),
        ("ny", (0, -hy + w / 2, hz), (hx, w / 2, hz)),
    ):
        geoms.append(
            {
                "type": "box",
                "size": list(size),
                "pos": list(pos),
                "rgba": wicker,
                "name": f"basket_wall_{name}",
            }
        )
    post_h = (BASKET_HANDLE_Z - 2 * hz) / 2
    for name, y in (("l", hy - w / 2), ("r", -hy + w / 2)):
        geoms.append(
            {
                "type": "capsule",
                "size": [0.006, post_h, 0],
                "pos": [0, y, 2 * hz + post_h],
                "rgba": [0.45, 0.32, 0.18, 1],
                "name": f"basket_post_{name}",
            }
        )
    geoms.append(
        {
            "type": "capsule",
            "size": [0.009, hy - w / 2, 0],
            "pos": [0, 0, BASKET_HANDLE_Z],
            "quat": [0.7071, 0.7071, 0, 0],
            "rgba": [0.45, 0.32, 0.18, 1],
            "name": "basket_handle",
        }
    )
    return geoms


class PlaceBasketOnShelf(Task):
    name = "place_basket"
    title = "PlaceBasketOnShelf"
    success_text = (
        "the basket rests on the shelf's top board, tilted less than 15 degrees, touching no hand, "
        "for 1 s"
    )
    variants: ClassVar[dict[str, str]] = {
        "seen": "the basket at a fixed spot on the stool (1 cm jitter), the shelf at its spot",
        "position": f"the basket anywhere in a {2 * POSITION_HALF[0] * 100:g} x {2 * POSITION_HALF[1] * 100:g} cm "
        f"box on the stool, the shelf shifted up to {SHELF_SHIFT * 100:g} cm",
        "unseen_position": "basket positions in that box at least 3 cm from the seen spot",
    }
    subgoal_names = ("grasped", "lifted", "placed")
    time_limit_s = 30.0

    # ---- scene -------------------------------------------------------------------------
    def build(self, spec) -> None:
        grey = (0.55, 0.55, 0.58, 1)
        stool = spec.worldbody.add_body(name="stool", pos=[*STOOL_POS, STOOL_Z - 0.015])
        add_static_box(
            stool, "stool_top", (0, 0, 0), (*STOOL_HALF, 0.015), rgba=(0.35, 0.35, 0.40, 1)
        )
        self._legs(stool, "stool", STOOL_HALF, STOOL_Z - 0.03, grey)
        shelf = spec.worldbody.add_body(name="shelf", pos=[*SHELF_POS, SHELF_Z - 0.015])
        oak = (0.80, 0.66, 0.45, 1)
        add_static_box(shelf, "shelf_board", (0, 0, 0), (*SHELF_HALF, 0.015), rgba=oak)
        add_static_box(
            shelf, "shelf_lower_board", (0, 0, -SHELF_Z / 2), (*SHELF_HALF, 0.015), rgba=oak
        )
        self._legs(shelf, "shelf", SHELF_HALF, SHELF_Z - 0.03, grey)
        add_free_object(spec, "basket", _basket_geoms(), BASKET_MASS)

    @staticmethod
    def _legs(body, name: str, half, height: float, rgba) -> None:
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            add_static_box(
                body,
                f"{name}_leg{i}",
                (sx * (half[0] - 0.02), sy * (half[1] - 0.02), -0.015 - height / 2),
                (0.015, 0.015, height / 2),
                rgba=rgba,
            )

    def setup(self, model, data, variant: str, rng: np.random.Generator) -> dict:
        shelf_xy = np.array(SHELF_POS, float)
        if variant == "position":
            xy = np.array(SEEN_POS) + rng.uniform(-1, 1, 2) * POSITION_HALF
            shelf_xy = shelf_xy + rng.uniform(-1, 1, 2) * SHELF_SHIFT
        elif variant == "unseen_position":
            while True:
                xy = np.array(SEEN_POS) + rng.uniform(-1, 1, 2) * POSITION_HALF
                if np.linalg.norm(xy - SEEN_POS) >= SEEN_RADIUS:
                    break
        else:
            xy = np.array(SEEN_POS) + rng.uniform(-1, 1, 2) * SEEN_JITTER
        yaw = float(rng.uniform(-0.05, 0.05))
        model.body_pos[model.body("shelf").id, :2] = shelf_xy
        FreeBody.find(model, "basket").set_pose(data, (*xy, STOOL_Z + 0.001), yaw)
        return {
            "basket_xy": [round(float(v), 4) for v in xy],
            "basket_yaw": round(yaw, 4),
            "shelf_xy": [round(float(v), 4) for v in shelf_xy],
        }

    # ---- predicate -----------------------------------------------------------------------
    def observe(self, model, data, fell: bool) -> BasketState:
        from humdex.tasks.scene import hand_geoms

        body = FreeBody.find(model, "basket")
        if getattr(self, "_geoms", (None,))[0] is not model:
            self._geoms = (
                model,
                np.concatenate(list(hand_geoms(model).values())),
                np.array([model.geom("shelf_board").id]),
            )
        _, hands, board = self._geoms
        up = body.rotation(data)[:, 2]
        return BasketState(
            body.position(data),
            float(np.arccos(np.clip(up[2], -1.0, 1.0))),
            float(np.linalg.norm(data.qvel[body.vadr : body.vadr + 3])),
            model.body_pos[model.body("shelf").id, :2].copy(),
            contacts_between(data, hands, body.geoms),
            contacts_between(data, board, body.geoms),
            fell,
        )

    def judge(self, s: BasketState, reached: dict[str, bool]) -> Verdict:
        placed = on_board(s)
        held = s.hand_contacts >= 2
        resting = s.hand_contacts == 0 and s.speed < REST_SPEED
        goal = placed and s.tilt < MAX_TILT and resting
        failure = None
        if s.fell:
            failure = "fell"
        elif s.pos[2] < STOOL_Z / 2 and s.hand_contacts == 0:
            failure = "dropped"  # on (or falling to) the floor
        elif reached.get("lifted") and resting and not goal:
            failure = "dropped"  # let go of after a lift: off the board, or tilted on its edge
        subgoals = {
            "grasped": held,
            "lifted": held and s.pos[2] > STOOL_Z + LIFT_M,
            "placed": placed,
        }
        return Verdict(goal, subgoals, failure)

    # ---- operator ------------------------------------------------------------------------
    def phases(self, scene) -> list:
        from humdex.errors import ConfigError

        raise ConfigError(
            f"task {self.name} has no scripted operator yet (its scene, variants and "
            "success predicate are in place)"
        )
