"""Scan&Pack (the HumDex paper): scan a toy's barcode with a handheld scanner, put the toy into a
shopping bag, and lift the bag by its handle.

Scene (metres, world frame: the robot stands at the origin facing +x), on the PickBread table
(humdex.tasks.pick_bread: its height and position):
- the scanner (humdex.tasks.mechanisms) to the robot's right, nose forward (+x), standing in its
  cradle: the grip's foot on the table and the head on a pedestal under the nose;
- the toy (a 7 x 6 x 8 cm box, 60 g) in the middle, its barcode patch facing the robot;
- the shopping bag to the left: an open box (inner 18 x 14 x 10 cm, 100 g) with a handle bar
  across it (along y, 8 cm above the rim, over the bag's middle).
Success: a scan happened (the trigger past its threshold while the nose ray hit the barcode),
the toy is inside the bag's inner volume, and the bag is off the table (its floor 2 cm above the
table top), held for 1 s. Sub-goals: scanner_grasped, scanned, toy_grasped, packed (toy in the
bag), bag_lifted. Failures: fell (the robot), dropped (the scanner, the toy or the bag below the
table top), timeout.

The operator: the right hand takes the scanner by its grip in the handshake posture, index
finger on the trigger, brings the nose 4 cm in front of the barcode, pulls and releases the
trigger, and keeps the scanner there; the left hand grasps the toy from its left side, puts it
into the bag's near half, lets go, then takes the handle palm down and lifts the bag.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from humdex.tasks.base import Task, Verdict
from humdex.tasks.mechanisms import (
    HEAD_HALF_Z,
    NOSE_X,
    SCANNER_REST_Z,
    TOY_HALF,
    Scanner,
    add_scanner,
    add_toy,
    scan_event,
)
from humdex.tasks.operator import HandGoal, Phase
from humdex.tasks.pick_bread import TABLE_CENTRE, TABLE_HALF, TABLE_NEAR_X, TABLE_Z
from humdex.tasks.scene import (
    FreeBody,
    add_free_object,
    add_material,
    add_static_box,
    contacts_between,
)

SCANNER_XY = (0.33, -0.22)
TOY_XY = (0.44, -0.02)
SCAN_GAP_M = 0.04  #: the nose this far in front of the barcode when scanning
BAG_XY = (0.36, 0.24)
BAG_INNER = (0.09, 0.07, 0.05)  #: half sizes of the bag's inner volume
BAG_WALL = 0.004
BAG_MASS = 0.10
HANDLE_Z = 2 * BAG_INNER[2] + 0.08  #: the handle bar's height above the bag's floor
SEEN_JITTER = 0.01
#: where the right grasp point goes relative to the grip's centre (world: the palm 1 cm into the
#: grip from its right side, 1 cm behind it, the index finger level with the trigger)
GRIP_GRASP_OFFSET = np.array([-0.01, 0.01, 0.005])
POSITION_HALF = (0.04, 0.05)  #: the toy anywhere in this box around TOY_XY (`position`)
BAG_LIFT_M = 0.02
CLOTHS = ("plain", "pink", "blue", "green")
#: palm rotations (columns: out of the palm, thumb side (right) / little side (left), fingers)
RIGHT_HANDSHAKE = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
LEFT_HANDSHAKE = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
LEFT_PALM_DOWN = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def add_table(spec, material: str = "cloth_plain") -> None:
    """The PickBread table (top, four legs) with its top in `material`."""
    table = spec.worldbody.add_body(name="table", pos=[*TABLE_CENTRE, TABLE_Z - TABLE_HALF[2]])
    add_static_box(table, "table_top", (0, 0, 0), TABLE_HALF, material=material)
    leg_h = (TABLE_Z - 2 * TABLE_HALF[2]) / 2
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        add_static_box(
            table,
            f"table_leg{i}",
            (sx * (TABLE_HALF[0] - 0.03), sy * (TABLE_HALF[1] - 0.03), -TABLE_HALF[2] - leg_h),
            (0.02, 0.02, leg_h),
            rgba=(0.45, 0.35, 0.25, 1),
        )


def add_cloths(spec) -> None:
    """The tablecloth materials of the `background` variants."""
    add_material(spec, "cloth_plain", (0.82, 0.80, 0.74))
    add_material(spec, "cloth_pink", (0.93, 0.55, 0.70), "checker", (0.98, 0.75, 0.85))
    add_material(spec, "cloth_blue", (0.25, 0.40, 0.80), "checker", (0.45, 0.60, 0.92))
    add_material(spec, "cloth_green", (0.30, 0.62, 0.35), "gradient", (0.55, 0.80, 0.50))


def add_scanner_in_cradle(spec) -> None:
    """The scanner standing in its cradle (a post under the nose) on the table."""
    cradle = spec.worldbody.add_body(name="scanner_cradle", pos=[*SCANNER_XY, TABLE_Z])
    top = SCANNER_REST_Z - HEAD_HALF_Z  # under the head's floor, below the nose
    add_static_box(
        cradle,
        "scanner_pedestal",
        (NOSE_X - 0.009, 0.0, top / 2),
        (0.008, 0.035, top / 2),
        rgba=(0.35, 0.35, 0.4, 1),
    )
    add_scanner(spec)


def place_scanner(model, data, xy) -> None:
    """Cradle and scanner at `xy` on the table, the trigger released."""
    model.body_pos[model.body("scanner_cradle").id, :2] = xy
    FreeBody.find(model, "scanner").set_pose(data, (*xy, TABLE_Z + SCANNER_REST_Z + 0.001))
    data.qpos[Scanner.find(model).trigger_qadr] = 0.0


def scanner_grasp_phases(scene, lift_m: float = 0.06) -> tuple[list[Phase], np.ndarray]:
    """The right hand's phases from rest to holding the scanner `lift_m` above its cradle, and the
    grasp point it ends at."""
    grip = scene.data.geom_xpos[scene.model.geom("scanner_grip").id].copy() + GRIP_GRASP_OFFSET

    def right(pos, grasp):
        return lambda op: {"right": HandGoal(np.asarray(pos, float), RIGHT_HANDSHAKE, grasp)}

    lifted = grip + (0.0, 0.0, lift_m)
    return [
        Phase(
            "raise_right", 2.0, right((TABLE_NEAR_X - 0.06, grip[1] - 0.08, TABLE_Z + 0.12), 0.0)
        ),
        Phase("approach_scanner", 1.8, right(grip + (0.0, -0.07, 0.0), 0.0)),
        Phase("pre_grasp_scanner", 1.2, right(grip, 0.0), tolerance=0.015),
        Phase("grasp_scanner", 1.0, right(grip, 1.0)),
        Phase("lift_scanner", 1.2, right(lifted, 1.0)),
    ], lifted


def _bag_geoms() -> list[dict]:
    hx, hy, hz = BAG_INNER
    w = BAG_WALL
    paper = [0.85, 0.75, 0.55, 1]
    geoms = [
        {
            "type": "box",
            "size": [hx + w, hy + w, w / 2],
            "pos": [0, 0, w / 2],
            "rgba": paper,
            "name": "bag_floor",
        }
    ]
    for name, pos, size in (
        ("px", (hx + w / 2, 0, hz + w), (w / 2, hy + w, hz)),
        ("nx", (-hx - w / 2, 0, hz + w), (w / 2, hy + w, hz)),
        ("py", (0, hy + w / 2, hz + w), (hx, w / 2, hz)),
        ("ny", (0, -hy - w / 2, hz + w), (hx, w / 2, hz)),
    ):
        geoms.append(
            {
                "type": "box",
                "size": list(size),
                "pos": list(pos),
                "rgba": paper,
                "name": f"bag_wall_{name}",
            }
        )
    post_h = (HANDLE_Z - 2 * hz) / 2
    for sy in (-1, 1):
        geoms.append(
            {
                "type": "capsule",
                "size": [0.004, post_h, 0],
                "pos": [0, sy * (hy + w / 2), 2 * hz + w + post_h],
                "rgba": [0.3, 0.2, 0.1, 1],
                "name": f"bag_post_{'l' if sy > 0 else 'r'}",
            }
        )
    geoms.append(
        {
            "type": "capsule",
            "size": [0.008, hy + w, 0],
            "pos": [0, 0, HANDLE_Z + w],
            "quat": [0.7071068, 0.7071068, 0, 0],
            "rgba": [0.3, 0.2, 0.1, 1],
            "name": "bag_handle",
        }
    )
    return geoms


@dataclass
class ScanPackState:
    """What the Scan&Pack predicate judges."""

    scanning: bool  #: a scan event now
    scanner_hand_contacts: int
    toy_hand_contacts: int
    toy_in_bag: bool
    bag_floor_above_table: float  #: metres
    lowest: float  #: lowest centre height of the scanner, toy and bag
    fell: bool


def inside_bag(toy_pos: np.ndarray, bag_pos: np.ndarray, bag_rot: np.ndarray) -> bool:
    """Is the toy's centre inside the bag's inner volume (below its rim)?"""
    p = bag_rot.T @ (np.asarray(toy_pos) - bag_pos)
    return bool(
        abs(p[0]) < BAG_INNER[0]
        and abs(p[1]) < BAG_INNER[1]
        and BAG_WALL < p[2] < 2 * BAG_INNER[2] + BAG_WALL
    )


class ScanPack(Task):
    name = "scan_pack"
    title = "Scan&Pack"
    success_text = (
        "a scan event happened, the toy is inside the bag and the bag is off the table "
        "(held for 1 s)"
    )
    variants: ClassVar[dict[str, str]] = {
        "seen": "the fixed layout (1 cm jitter), plain table",
        "position": "the toy anywhere in an 8 x 10 cm box around its spot",
        "background": "a pink, blue or green tablecloth",
    }
    subgoal_names = ("scanner_grasped", "scanned", "toy_grasped", "packed", "bag_lifted")
    time_limit_s = 40.0

    def build(self, spec) -> None:
        add_cloths(spec)
        add_table(spec)
        add_scanner_in_cradle(spec)
        add_toy(spec)
        add_free_object(spec, "bag", _bag_geoms(), BAG_MASS)

    def setup(self, model, data, variant: str, rng: np.random.Generator) -> dict:
        from humdex.tasks.scene import set_material

        cloth = (
            ("pink", "blue", "green")[int(rng.integers(3))] if variant == "background" else "plain"
        )
        set_material(model, ["table_top"], f"cloth_{cloth}")

        def jitter():
            return rng.uniform(-1, 1, 2) * SEEN_JITTER

        toy_xy = np.array(TOY_XY) + (
            rng.uniform(-1, 1, 2) * POSITION_HALF if variant == "position" else jitter()
        )
        scanner_xy = np.array(SCANNER_XY) + jitter()
        bag_xy = np.array(BAG_XY) + jitter()
        place_scanner(model, data, scanner_xy)
        FreeBody.find(model, "toy").set_pose(data, (*toy_xy, TABLE_Z + TOY_HALF[2] + 0.001))
        FreeBody.find(model, "bag").set_pose(data, (*bag_xy, TABLE_Z + 0.001))
        self._handles = None
        return {
            "cloth": cloth,
            "toy_xy": [round(float(v), 4) for v in toy_xy],
            "scanner_xy": [round(float(v), 4) for v in scanner_xy],
            "bag_xy": [round(float(v), 4) for v in bag_xy],
        }

    def _find(self, model):
        from humdex.tasks.scene import hand_geoms

        if self._handles is None or self._handles[0] is not model:
            self._handles = (
                model,
                Scanner.find(model),
                FreeBody.find(model, "toy"),
                FreeBody.find(model, "bag"),
                np.concatenate(list(hand_geoms(model).values())),
                [model.geom("toy_barcode").id],
            )
        return self._handles[1:]

    def observe(self, model, data, fell: bool) -> ScanPackState:
        scanner, toy, bag, hands, barcode = self._find(model)
        hit, _ = scanner.ray_hit(model, data)
        scanning = scan_event(scanner.trigger(data), hit, barcode)
        scanner.update_light(model, scanning)
        bag_pos = bag.position(data)
        return ScanPackState(
            scanning,
            contacts_between(data, hands, scanner.geoms),
            contacts_between(data, hands, toy.geoms),
            inside_bag(toy.position(data), bag_pos, bag.rotation(data)),
            float(bag_pos[2] - TABLE_Z),
            float(min(data.xpos[scanner.body][2], toy.position(data)[2], bag_pos[2])),
            fell,
        )

    def judge(self, s: ScanPackState, reached: dict[str, bool]) -> Verdict:
        scanned = reached.get("scanned", False) or s.scanning
        lifted = s.bag_floor_above_table > BAG_LIFT_M
        goal = scanned and s.toy_in_bag and lifted
        failure = "fell" if s.fell else ("dropped" if s.lowest < TABLE_Z - 0.05 else None)
        return Verdict(
            goal,
            {
                "scanner_grasped": s.scanner_hand_contacts >= 2,
                "scanned": s.scanning,
                "toy_grasped": s.toy_hand_contacts >= 2,
                "packed": s.toy_in_bag,
                "bag_lifted": lifted and s.toy_in_bag,
            },
            failure,
        )

    # ---- operator ------------------------------------------------------------------------
    def operator(self, scene, rng):
        from humdex.tasks.finger_operator import FingerOperator

        return FingerOperator(self.phases(scene), scene, rng, index_plan=self.index_plan)

    #: the trigger finger: resting on the trigger while grasping, pulled to scan, then let go
    index_plan: ClassVar[dict[str, dict[str, float]]] = {
        "grasp_scanner": {"right": 0.35},
        "pull": {"right": 1.0},
        "let_go": {"right": 0.35},
    }

    def phases(self, scene) -> list[Phase]:
        model, data = scene.model, scene.data
        scanner = FreeBody.find(model, "scanner")
        toy = FreeBody.find(model, "toy")
        bag = FreeBody.find(model, "bag")
        grasp_phases, lifted = scanner_grasp_phases(scene)
        grip_start = lifted - (0.0, 0.0, 0.06)
        toy_start = toy.position(data)
        bag_start = bag.position(data)
        # where the scanner's nose should be: 6 cm in front of the barcode, level with it
        barcode = data.geom_xpos[model.geom("toy_barcode").id].copy()
        grip_in_scanner = scanner.rotation(data).T @ (grip_start - scanner.position(data))
        scan_grip = barcode + np.array([-SCAN_GAP_M - NOSE_X, 0.0, 0.0]) + grip_in_scanner
        R, L = RIGHT_HANDSHAKE, LEFT_HANDSHAKE

        def right(pos, grasp):
            return lambda op: {"right": HandGoal(np.asarray(pos, float), R, grasp)}

        def left(pos, grasp, rot=L):
            return lambda op: {"left": HandGoal(np.asarray(pos, float), rot, grasp)}

        above = np.array([0.0, 0.0, 0.10])
        bag_drop = bag_start + np.array([-0.045, 0.0, 2 * BAG_INNER[2] + TOY_HALF[2] + 0.03])
        handle = bag_start + np.array([0.0, 0.0, HANDLE_Z + BAG_WALL])
        return [
            *grasp_phases,
            Phase("aim", 2.0, right(scan_grip, 1.0), tolerance=0.015),
            Phase("pull", 0.8, right(scan_grip, 1.0)),
            Phase("hold_pull", 0.6, right(scan_grip, 1.0)),
            Phase("let_go", 0.6, right(scan_grip, 1.0)),
            Phase("scanner_aside", 1.5, right(scan_grip + (-0.03, -0.10, 0.03), 1.0)),
            Phase(
                "raise_left",
                2.0,
                left((TABLE_NEAR_X - 0.06, toy_start[1] + 0.10, TABLE_Z + 0.12), 0.0),
            ),
            Phase("approach_toy", 1.8, left(toy_start + (0.0, 0.08, 0.02), 0.0)),
            Phase("pre_grasp_toy", 1.2, left(toy_start + (0.0, 0.005, 0.0), 0.0), tolerance=0.02),
            Phase("grasp_toy", 1.0, left(toy_start + (0.0, 0.005, 0.0), 1.0)),
            Phase("lift_toy", 1.2, left(toy_start + (0.0, 0.005, 2 * BAG_INNER[2] + 0.06), 1.0)),
            Phase("over_bag", 2.0, left(bag_drop, 1.0), tolerance=0.02),
            Phase("lower_toy", 1.0, left(bag_drop - (0, 0, 0.05), 1.0)),
            Phase("release_toy", 0.8, left(bag_drop - (0, 0, 0.05), 0.0)),
            Phase("up_from_bag", 1.0, left(bag_drop + (0, 0, 0.04), 0.0)),
            Phase("over_handle", 1.8, left(handle + above, 0.0, LEFT_PALM_DOWN)),
            Phase(
                "to_handle", 1.2, left(handle + (0, 0, 0.01), 0.0, LEFT_PALM_DOWN), tolerance=0.02
            ),
            Phase("grasp_handle", 1.0, left(handle + (0, 0, 0.01), 1.0, LEFT_PALM_DOWN)),
            Phase("lift_bag", 1.5, left(handle + (0, 0, 0.10), 1.0, LEFT_PALM_DOWN)),
            Phase("hold_bag", 4.0, left(handle + (0, 0, 0.10), 1.0, LEFT_PALM_DOWN)),
        ]
