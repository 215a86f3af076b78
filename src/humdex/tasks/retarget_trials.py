"""The HumDex paper's hand-retargeting trials (its table B2) as tasks: Scanner Triggering, Hanger
Stabilization and Doll Grasping, with its stricter success criteria.

Each trial task carries `hand_input`, the hand input error model its operator's keypoints pass
through (humdex.mocap.hand_input_models: glove or vision tracking; None: clean), so the same
scripted operator can be replayed through every retargeter and input (humdex.tasks.experiment).
Counting happens in the task from the physics (trigger angle, hanger orientation, contacts),
never from the operator's script:

- Scanner Triggering: the right hand takes the scanner from its cradle (the Scan&Pack scanner)
  and pulls the trigger five times, each pull held 3 s. An actuation registers when the trigger
  stays past its threshold for REGISTER_HOLD_S without a break (the 3 s hold less the robot's lag
  at either end). Success: five registered, the scanner never dropped.
- Hanger Stabilization: the right hand takes the hanger off its rod (the HangTowel rod) and rolls
  the wrist back and forth five times (+-ROLL_AMPLITUDE about the forearm). A cycle counts when the
  hanger itself turned past +ROLL_COUNT and then past -ROLL_COUNT. Success: five cycles, the hanger
  held (hand contact) throughout.
- Doll Grasping: a soft, rounded doll three times the Scan&Pack toy's size (26 cm tall, 150 g) on
  the table; the right hand envelops its body and lifts it. Success: lifted 5 cm and held 3 s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from humdex.tasks.base import Task, Verdict
from humdex.tasks.hang_towel import (
    ROD_HEIGHT,
    ROD_XY,
    add_rod_and_hanger,
    hanger_grasp_phases,
    hanger_rest_pose,
)
from humdex.tasks.mechanisms import SCANNER_REST_Z, TRIGGER_THRESHOLD, Scanner
from humdex.tasks.operator import HandGoal, Phase
from humdex.tasks.pick_bread import TABLE_NEAR_X, TABLE_Z
from humdex.tasks.scan_pack import (
    RIGHT_HANDSHAKE,
    SCANNER_XY,
    add_cloths,
    add_scanner_in_cradle,
    add_table,
    place_scanner,
    scanner_grasp_phases,
)
from humdex.tasks.scene import FreeBody, add_free_object, contacts_between

ACTUATIONS = 5
PULL_HOLD_S = 3.0  #: the operator holds each pull this long
REGISTER_HOLD_S = 2.5
CYCLES = 5
ROLL_AMPLITUDE = 0.6  #: rad of wrist roll each way
ROLL_COUNT = 0.25  #: rad the hanger must turn each way for a cycle to count
DOLL_XY = (0.36, -0.17)
DOLL_BODY = (0.055, 0.045, 0.075)  #: ellipsoid half sizes
DOLL_HEAD = 0.045
DOLL_MASS = 0.15
DOLL_LIFT_M = 0.05
DROP_GAP_S = 0.3  #: no hand contact this long with a held object counts as dropping it
SEEN_JITTER = 0.01


@dataclass
class HeldState:
    """What a trial predicate judges: the held object and the trial's own count."""

    hand_contacts: int
    height: float  #: the object's centre height above the table
    count: int  #: registered actuations / counted cycles (Doll Grasping: 0)
    released_s: float  #: how long no hand has touched it (0 while touched)
    fell: bool


class _Trial(Task):
    """What the three trials share: the input model, the operator, drop detection."""

    hand_input = None
    variants: ClassVar[dict[str, str]] = {"seen": "the fixed layout (1 cm jitter)"}
    hold_s = 0.0
    #: the object is held once it is this high above its rest (metres)
    held_above_m = 0.02
    rest_height = 0.0

    def operator(self, scene, rng):
        from humdex.tasks.finger_operator import FingerOperator

        return FingerOperator(
            self.phases(scene),
            scene,
            rng,
            index_plan=getattr(self, "index_plan", None),
            hand_input=self.hand_input,
            occluders=lambda: self._occluders(scene),
        )

    def _occluders(self, scene) -> dict:
        body = FreeBody.find(scene.model, self.object_name)
        return {"right": [(body.position(scene.data), self.occluder_radius)]}

    def _reset_counters(self) -> None:
        self._count = 0
        self._since_touch: float | None = None
        self._handles = None

    def _held_state(self, model, data, fell: bool) -> HeldState:
        from humdex.tasks.scene import hand_geoms

        if self._handles is None or self._handles[0] is not model:
            geoms = FreeBody.find(model, self.object_name).geoms
            if self.object_name == "scanner":
                geoms = Scanner.find(model).geoms
            self._handles = (
                model,
                FreeBody.find(model, self.object_name),
                geoms,
                np.concatenate(list(hand_geoms(model).values())),
            )
        _, body, geoms, hands = self._handles
        contacts = contacts_between(data, hands, geoms)
        if contacts:
            self._since_touch = None
        elif self._since_touch is None:
            self._since_touch = float(data.time)
        released = 0.0 if self._since_touch is None else float(data.time) - self._since_touch
        return HeldState(
            contacts, float(body.position(data)[2] - TABLE_Z), self._count, released, fell
        )

    def _verdict(self, s: HeldState, reached: dict[str, bool], goal: bool, extra: dict) -> Verdict:
        held = s.hand_contacts >= 2 and s.height > self.rest_height + self.held_above_m
        failure = None
        if s.fell:
            failure = "fell"
        elif s.height < -0.05 or (reached.get("held") and s.released_s > DROP_GAP_S):
            failure = "dropped"
        return Verdict(
            goal and not failure, {"grasped": s.hand_contacts >= 2, "held": held, **extra}, failure
        )


class ScannerTriggering(_Trial):
    name = "scanner_triggering"
    title = "Scanner Triggering (hand-retargeting trial)"
    success_text = (
        f"{ACTUATIONS} trigger actuations registered (each past the threshold for "
        f"{REGISTER_HOLD_S:g} s), the scanner never dropped"
    )
    subgoal_names = ("grasped", "held", *(f"pull{k + 1}" for k in range(ACTUATIONS)))
    time_limit_s = 50.0
    object_name = "scanner"
    occluder_radius = 0.05
    rest_height = SCANNER_REST_Z
    index_plan: ClassVar[dict[str, dict[str, float]]] = {
        "grasp_scanner": {"right": 0.35},
        **{f"pull{k + 1}": {"right": 1.0} for k in range(ACTUATIONS)},
        **{f"release{k + 1}": {"right": 0.35} for k in range(ACTUATIONS)},
    }

    def build(self, spec) -> None:
        add_cloths(spec)
        add_table(spec)
        add_scanner_in_cradle(spec)

    def setup(self, model, data, variant, rng) -> dict:
        xy = np.array(SCANNER_XY) + rng.uniform(-1, 1, 2) * SEEN_JITTER
        place_scanner(model, data, xy)
        self._reset_counters()
        self._pulled_since: float | None = None
        self._registered = False
        return {"scanner_xy": [round(float(v), 4) for v in xy]}

    def observe(self, model, data, fell: bool) -> HeldState:
        s = self._held_state(model, data, fell)
        scanner = Scanner.find(model)
        t = float(data.time)
        if scanner.trigger(data) > TRIGGER_THRESHOLD:
            if self._pulled_since is None:
                self._pulled_since, self._registered = t, False
            if not self._registered and t - self._pulled_since >= REGISTER_HOLD_S:
                self._registered = True
                self._count += 1
        else:
            self._pulled_since = None
        scanner.update_light(model, self._pulled_since is not None)
        s.count = self._count
        return s

    def judge(self, s: HeldState, reached: dict[str, bool]) -> Verdict:
        pulls = {f"pull{k + 1}": s.count > k for k in range(ACTUATIONS)}
        return self._verdict(s, reached, s.count >= ACTUATIONS, pulls)

    def phases(self, scene) -> list[Phase]:
        grasp, lifted = scanner_grasp_phases(scene)

        def hold(op):
            return {"right": HandGoal(lifted, RIGHT_HANDSHAKE, 1.0)}

        pulls = []
        for k in range(ACTUATIONS):
            pulls += [
                Phase(f"pull{k + 1}", 0.5, hold),
                Phase(f"hold{k + 1}", PULL_HOLD_S, hold),
                Phase(f"release{k + 1}", 0.5, hold),
                Phase(f"rest{k + 1}", 1.0, hold),
            ]
        return [*grasp, Phase("settle_grip", 1.0, hold), *pulls]


class HangerStabilization(_Trial):
    name = "hanger_stabilization"
    title = "Hanger Stabilization (hand-retargeting trial)"
    success_text = f"{CYCLES} wrist-roll cycles of the hanger, held throughout"
    subgoal_names = ("grasped", "held", *(f"cycle{k + 1}" for k in range(CYCLES)))
    time_limit_s = 40.0
    object_name = "hanger"
    occluder_radius = 0.04

    def build(self, spec) -> None:
        add_cloths(spec)
        add_table(spec)
        add_rod_and_hanger(spec)

    def setup(self, model, data, variant, rng) -> dict:
        z = TABLE_Z + ROD_HEIGHT
        pose = hanger_rest_pose(ROD_XY, z)
        pose[1] += rng.uniform(-1, 1) * SEEN_JITTER  # along the rod
        FreeBody.find(model, "hanger").set_pose(data, pose)
        self.rest_height = float(pose[2] - TABLE_Z)
        self._reset_counters()
        self._sign = 0  #: +1 after the hanger passed +ROLL_COUNT, -1 after -ROLL_COUNT
        self._went_up = False
        return {"hanger_y": round(float(pose[1]), 4)}

    def observe(self, model, data, fell: bool) -> HeldState:
        s = self._held_state(model, data, fell)
        roll = Rotation.from_matrix(FreeBody.find(model, "hanger").rotation(data)).as_euler("xyz")[
            0
        ]
        if roll > ROLL_COUNT and self._sign <= 0:
            self._sign, self._went_up = 1, True
        elif roll < -ROLL_COUNT and self._sign >= 0:
            if self._went_up:
                self._count += 1
            self._sign, self._went_up = -1, False
        s.count = self._count
        return s

    def judge(self, s: HeldState, reached: dict[str, bool]) -> Verdict:
        cycles = {f"cycle{k + 1}": s.count > k for k in range(CYCLES)}
        return self._verdict(s, reached, s.count >= CYCLES and s.hand_contacts >= 1, cycles)

    def phases(self, scene) -> list[Phase]:
        take, grasp_at = hanger_grasp_phases(scene)
        held = grasp_at + np.array([-0.08, 0.0, 0.05])

        def roll(angle):
            rot = Rotation.from_rotvec([angle, 0.0, 0.0]).as_matrix() @ RIGHT_HANDSHAKE
            return lambda op: {"right": HandGoal(held, rot, 1.0)}

        cycles = []
        for k in range(CYCLES):
            cycles += [
                Phase(f"roll_out{k + 1}", 1.0, roll(ROLL_AMPLITUDE)),
                Phase(f"roll_back{k + 1}", 1.0, roll(-ROLL_AMPLITUDE)),
            ]
        return [
            *take,
            Phase("hold_hanger", 1.5, roll(0.0)),
            *cycles,
            Phase("level", 1.0, roll(0.0)),
            Phase("wait", 2.0, roll(0.0)),
        ]


class DollGrasping(_Trial):
    name = "doll_grasping"
    title = "Doll Grasping (hand-retargeting trial)"
    success_text = f"the doll lifted {DOLL_LIFT_M * 100:g} cm and held for 3 s"
    subgoal_names = ("grasped", "held")
    time_limit_s = 25.0
    hold_s = 3.0
    held_above_m = DOLL_LIFT_M
    object_name = "doll"
    occluder_radius = 0.08
    rest_height = DOLL_BODY[2] + 0.007  #: the seat's bottom is 7 mm below the body's

    def build(self, spec) -> None:
        add_cloths(spec)
        add_table(spec)
        doll = add_free_object(
            spec,
            "doll",
            [
                {"type": "ellipsoid", "size": list(DOLL_BODY), "rgba": [0.85, 0.6, 0.75, 1]},
                {
                    "type": "sphere",
                    "size": [DOLL_HEAD, 0, 0],
                    "pos": [0, 0, DOLL_BODY[2] + DOLL_HEAD * 0.8],
                    "rgba": [0.9, 0.7, 0.8, 1],
                },
                # the seat it sits on (a flat bottom, so it stands on the table)
                {
                    "type": "cylinder",
                    "size": [0.045, 0.012, 0],
                    "pos": [0, 0, -DOLL_BODY[2] + 0.005],
                    "rgba": [0.85, 0.6, 0.75, 1],
                },
            ],
            DOLL_MASS,
        )
        for geom in doll.geoms:  # plush: a softer, deeper contact than the other objects'
            geom.solref = [0.02, 1.0]
            geom.solimp = [0.8, 0.95, 0.01, 0.5, 2.0]

    def setup(self, model, data, variant, rng) -> dict:
        xy = np.array(DOLL_XY) + rng.uniform(-1, 1, 2) * SEEN_JITTER
        FreeBody.find(model, "doll").set_pose(data, (*xy, TABLE_Z + self.rest_height + 0.001))
        self._reset_counters()
        return {"doll_xy": [round(float(v), 4) for v in xy]}

    def observe(self, model, data, fell: bool) -> HeldState:
        return self._held_state(model, data, fell)

    def judge(self, s: HeldState, reached: dict[str, bool]) -> Verdict:
        held = s.hand_contacts >= 2 and s.height > self.rest_height + DOLL_LIFT_M
        return self._verdict(s, reached, held, {})

    def phases(self, scene) -> list[Phase]:
        body = FreeBody.find(scene.model, "doll").position(scene.data)
        grasp_at = body + np.array([0.0, 0.0, 0.0])
        R = RIGHT_HANDSHAKE

        def right(pos, grasp):
            return lambda op: {"right": HandGoal(np.asarray(pos, float), R, grasp)}

        return [
            Phase(
                "raise_right",
                2.0,
                right((TABLE_NEAR_X - 0.06, grasp_at[1] - 0.12, TABLE_Z + 0.12), 0.0),
            ),
            Phase("approach_doll", 1.8, right(grasp_at + (0.0, -0.10, 0.0), 0.0)),
            Phase("pre_grasp_doll", 1.2, right(grasp_at + (0.0, -0.01, 0.0), 0.0), tolerance=0.015),
            Phase("grasp_doll", 1.2, right(grasp_at + (0.0, -0.01, 0.0), 1.0)),
            Phase("lift_doll", 1.5, right(grasp_at + (0.0, -0.01, 0.10), 1.0)),
            Phase("hold_doll", 5.0, right(grasp_at + (0.0, -0.01, 0.10), 1.0)),
        ]


TRIALS = (ScannerTriggering, HangerStabilization, DollGrasping)
