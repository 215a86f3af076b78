"""A procedurally animated human operator: the embedded default source of `humdex demo` and the
tests, so nothing needs a suit, a glove or a file.

The program (deterministic, a pure function of time): a calibration T-pose, then reaching with
the left arm, the right arm, both arms, a squat, turning left and right, stepping in place, with
the hands opening/closing and pinching (thumb-index, thumb-middle). It yields HumanFrames (body,
via forward kinematics of `body_model.Skeleton`) AND MediaPipe-21 hand keypoints in the wrist
frame (wrist at the origin, fingers along +X, palm facing -Z, right thumb on +Y).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from humdex.frames import CANONICAL_JOINTS, JOINT_INDEX, HandKeypoints, HumanFrame
from humdex.geometry import IDENTITY_QUAT, quat_mul_scalar, quat_rotate_scalar
from humdex.mocap.base import MocapSource, PacedThread
from humdex.mocap.body_model import DEFAULT_HEIGHT_M, Skeleton

#: Pose parameters the program animates (radians unless noted; grasp/pinch/squat/step 0..1).
PARAMS = (
    "yaw",
    "squat",
    "step",
    "lean",
    "l_down",
    "l_fwd",
    "l_elbow",
    "r_down",
    "r_fwd",
    "r_elbow",
    "l_grasp",
    "r_grasp",
    "l_pinch",
    "r_pinch",
    "l_pinch_mid",
    "r_pinch_mid",
)

_TPOSE = dict.fromkeys(PARAMS, 0.0)
_NEUTRAL = dict(_TPOSE, l_down=1.35, r_down=1.35, l_fwd=0.1, r_fwd=0.1, l_elbow=0.3, r_elbow=0.3)

#: Keyframes (time from start, changed parameters): cosine interpolation between consecutive
#: keyframes; a parameter not named keeps its previous value.
_KEYFRAMES: list[tuple[float, dict[str, float]]] = [
    (0.0, {}),  # T-pose: calibration
    (3.0, {}),
    (4.5, _NEUTRAL),
    (5.5, {"l_grasp": 1.0, "r_grasp": 1.0}),  # hands close
    (6.5, {"l_grasp": 0.0, "r_grasp": 0.0}),  # and open
    (8.0, {"l_down": 0.25, "l_fwd": 1.35, "l_elbow": 0.15, "l_pinch": 1.0}),  # left reach + pinch
    (9.0, {}),
    (10.5, {"l_down": 1.35, "l_fwd": 0.1, "l_elbow": 0.3, "l_pinch": 0.0}),
    (12.0, {"r_down": 0.25, "r_fwd": 1.35, "r_elbow": 0.15, "r_pinch_mid": 1.0}),  # right reach
    (13.0, {}),
    (14.5, {"r_down": 1.35, "r_fwd": 0.1, "r_elbow": 0.3, "r_pinch_mid": 0.0}),
    (
        16.0,
        {
            "l_down": 0.4,
            "l_fwd": 1.2,
            "l_elbow": 0.6,
            "r_down": 0.4,
            "r_fwd": 1.2,
            "r_elbow": 0.6,
            "l_grasp": 0.8,
            "r_grasp": 0.8,
        },
    ),  # bimanual reach and grasp
    (17.0, {}),
    (18.5, dict(_NEUTRAL)),
    (
        20.5,
        {"squat": 1.0, "lean": 0.3, "l_down": 0.9, "r_down": 0.9, "l_fwd": 0.9, "r_fwd": 0.9},
    ),  # squat
    (21.5, {}),
    (23.5, {"squat": 0.0, "lean": 0.0, "l_down": 1.35, "r_down": 1.35, "l_fwd": 0.1, "r_fwd": 0.1}),
    (25.0, {"yaw": 0.6}),  # turn left
    (27.0, {"yaw": -0.6}),  # turn right
    (28.5, {"yaw": 0.0}),
    (29.5, {"step": 1.0, "l_pinch": 1.0, "r_pinch": 1.0}),  # step in place (pinching)
    (33.5, {"step": 1.0}),
    (34.5, {"step": 0.0, "l_pinch": 0.0, "r_pinch": 0.0}),
    (36.0, {}),
]

CALIBRATION_SECONDS = 3.0  #: the program starts with this long a T-pose
PROGRAM_SECONDS = _KEYFRAMES[-1][0]
_LOOP_START = 4.5  #: when looping, restart after the T-pose (from the neutral stance)
STEP_HZ = 1.0


def _keyframe_table() -> tuple[np.ndarray, np.ndarray]:
    times = np.array([t for t, _ in _KEYFRAMES])
    values = np.zeros((len(_KEYFRAMES), len(PARAMS)))
    current = dict(_TPOSE)
    for i, (_, changes) in enumerate(_KEYFRAMES):
        current.update(changes)
        values[i] = [current[p] for p in PARAMS]
    return times, values


_TIMES, _VALUES = _keyframe_table()


def program_time(t: float, loop: bool = True) -> float:
    """Map elapsed time onto the program clock (looping after the first pass)."""
    if t <= PROGRAM_SECONDS or not loop:
        return min(max(t, 0.0), PROGRAM_SECONDS)
    span = PROGRAM_SECONDS - _LOOP_START
    return _LOOP_START + (t - PROGRAM_SECONDS) % span


def params_at(t: float) -> dict[str, float]:
    """Pose parameters at program time t (cosine-eased between keyframes)."""
    i = int(np.searchsorted(_TIMES, t, side="right")) - 1
    i = min(max(i, 0), len(_TIMES) - 2)
    t0, t1 = _TIMES[i], _TIMES[i + 1]
    s = 0.0 if t1 <= t0 else min(max((t - t0) / (t1 - t0), 0.0), 1.0)
    w = 0.5 - 0.5 * np.cos(np.pi * s)
    v = _VALUES[i] + w * (_VALUES[i + 1] - _VALUES[i])
    return dict(zip(PARAMS, v.tolist(), strict=True))


_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)


def _rot(axis: tuple[float, float, float], angle: float) -> list[float]:
    """The rotation by `angle` about a unit `axis` (wxyz; plain floats: this runs ~15 times per
    frame in the source thread, where numpy's per-call cost would hold the GIL for longer)."""
    c, s = math.cos(0.5 * angle), math.sin(0.5 * angle)
    return [c, s * axis[0], s * axis[1], s * axis[2]]


def _mirror_quat(q) -> list[float]:
    """Reflect a rotation across the XZ plane (left side -> right side)."""
    return [q[0], -q[1], q[2], -q[3]]


def _pose(t: float, skeleton: Skeleton) -> tuple[list, list[float], HumanFrame]:
    """Local rotations, pelvis position and the HumanFrame at program time t, with the feet
    kept on the ground (one forward kinematics pass: placing the feet only translates it)."""
    return pose_from_params(params_at(t), t, skeleton)


def pose_from_params(
    p: dict[str, float], t: float, skeleton: Skeleton
) -> tuple[list, list[float], HumanFrame]:
    """`_pose` for explicit pose parameters (PARAMS; `t` phases the stepping and stamps the
    frame): what scripted operators (humdex.tasks.operator) start their own poses from."""
    local = [list(IDENTITY_QUAT) for _ in CANONICAL_JOINTS]
    j = JOINT_INDEX
    local[j["pelvis"]] = _rot(_Z, p["yaw"])
    local[j["spine"]] = _rot(_Y, 0.6 * p["lean"])
    local[j["chest"]] = _rot(_Y, 0.4 * p["lean"])
    for side, sign in (("left", 1.0), ("right", -1.0)):
        s = side[0]
        shoulder = quat_mul_scalar(_rot(_X, -p[f"{s}_down"]), _rot(_Z, -p[f"{s}_fwd"]))
        elbow = _rot(_Z, -p[f"{s}_elbow"])
        if sign < 0:
            shoulder, elbow = _mirror_quat(shoulder), _mirror_quat(elbow)
        local[j[f"{side}_shoulder"]] = shoulder
        local[j[f"{side}_elbow"]] = elbow
        # legs: squat flexes both; stepping lifts the legs in turn (knee up, foot flat)
        phase = math.sin(2 * math.pi * STEP_HZ * t + (0.0 if sign > 0 else math.pi))
        lift = p["step"] * max(phase, 0.0)
        hip = 0.9 * p["squat"] + 0.6 * lift
        knee = 1.6 * p["squat"] + 1.1 * lift
        local[j[f"{side}_hip"]] = _rot(_Y, -hip)
        local[j[f"{side}_knee"]] = _rot(_Y, knee)
        local[j[f"{side}_ankle"]] = _rot(_Y, hip - knee)
    root = skeleton.offsets[j["pelvis"]].tolist()
    frame = skeleton.fk(local, root, t)
    # keep the lowest ankle at its standing height: the operator stays on the floor
    # (the lower ankle keeps its standing place, turned with the heading)
    side = (
        "left"
        if frame.positions[j["left_ankle"], 2] <= frame.positions[j["right_ankle"], 2]
        else "right"
    )
    leg = skeleton.offsets[[j[f"{side}_hip"], j[f"{side}_knee"], j[f"{side}_ankle"]]].sum(axis=0)
    standing = quat_rotate_scalar(
        local[j["pelvis"]], leg.tolist()
    )  # upright: only the heading turns it
    shift = np.asarray(standing) + root - frame.positions[j[f"{side}_ankle"]]
    frame.positions += shift
    return local, (np.asarray(root) + shift).tolist(), frame


def body_locals(t: float, skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """Local joint rotations (J, 4) (identity = T-pose) and the pelvis position at program
    time t, with the feet kept on the ground."""
    local, pelvis, _ = _pose(t, skeleton)
    return np.array(local), np.array(pelvis)


def body_pose(t: float, skeleton: Skeleton) -> HumanFrame:
    """The operator's HumanFrame at program time t."""
    return _pose(t, skeleton)[2]


# --- hands (MediaPipe 21, right hand in its wrist frame; left mirrors Y) ----------------------

_MCP = {  # base (x, y) of each long finger, metres
    "index": (0.095, 0.025),
    "middle": (0.097, 0.003),
    "ring": (0.090, -0.017),
    "little": (0.080, -0.035),
}
_PHALANX = {
    "index": (0.045, 0.025, 0.020),
    "middle": (0.050, 0.030, 0.022),
    "ring": (0.046, 0.028, 0.020),
    "little": (0.036, 0.020, 0.018),
}
_THUMB_OPEN = np.array(
    [[0.025, 0.022, -0.010], [0.050, 0.048, -0.015], [0.072, 0.064, -0.020], [0.092, 0.074, -0.024]]
)
_THUMB_CLOSED = np.array(
    [[0.025, 0.022, -0.010], [0.045, 0.035, -0.030], [0.060, 0.020, -0.048], [0.070, 0.002, -0.055]]
)


def _finger(name: str, flex: tuple[float, float, float]) -> np.ndarray:
    """MCP, PIP, DIP, tip of a long finger bent by per-joint flexion (toward the palm, -Z)."""
    x, y = _MCP[name]
    points = [[x, y, 0.0]]
    angle, z = 0.0, 0.0
    for length, bend in zip(_PHALANX[name], flex, strict=True):
        angle += bend
        x += length * math.cos(angle)
        z -= length * math.sin(angle)
        points.append([x, y, z])
    return np.array(points)


_PINCH_FLEX = (0.75, 0.7, 0.45)


def _thumb_to(target: np.ndarray) -> np.ndarray:
    """A thumb chain from its CMC whose tip touches `target` (joints on a bulging arc)."""
    cmc = _THUMB_OPEN[0]
    chain = [cmc]
    for f in (1 / 3, 2 / 3):
        bulge = np.sin(np.pi * f) * np.array([0.0, 0.015, -0.012])
        chain.append(cmc + f * (target - cmc) + bulge)
    chain.append(target + np.array([0.0, 0.004, -0.004]))  # ~6 mm apart: touching skin
    return np.array(chain)


def hand_points(grasp: float, pinch: float, pinch_middle: float, side: str) -> np.ndarray:
    """(21, 3) MediaPipe keypoints of one hand in its wrist frame."""
    fingers = {}
    for name in ("index", "middle", "ring", "little"):
        flex = (grasp * 1.2, grasp * 1.5, grasp * 1.0)
        for weight, who in ((pinch, "index"), (pinch_middle, "middle")):
            if name == who:
                flex = tuple(
                    (1 - weight) * f + weight * g for f, g in zip(flex, _PINCH_FLEX, strict=True)
                )
        fingers[name] = _finger(name, flex)
    thumb = (1 - grasp) * _THUMB_OPEN + grasp * _THUMB_CLOSED
    for weight, who in ((pinch, "index"), (pinch_middle, "middle")):
        if weight > 0:
            thumb = (1 - weight) * thumb + weight * _thumb_to(fingers[who][-1])
    points = np.vstack(
        [
            np.zeros((1, 3)),
            thumb,
            fingers["index"],
            fingers["middle"],
            fingers["ring"],
            fingers["little"],
        ]
    )
    if side == "left":
        points = points * np.array([1.0, -1.0, 1.0])
    return points


def hands_pose(t: float) -> dict[str, HandKeypoints]:
    p = params_at(t)
    return {
        side: HandKeypoints(
            t,
            side,
            "mediapipe21",
            hand_points(
                p[f"{side[0]}_grasp"], p[f"{side[0]}_pinch"], p[f"{side[0]}_pinch_mid"], side
            ),
        )
        for side in ("left", "right")
    }


@dataclass
class SyntheticConfig:
    rate_hz: float = 100.0
    height_m: float = DEFAULT_HEIGHT_M
    loop: bool = True


class SyntheticOperator(MocapSource):
    """Body source of the procedural operator; `.hands` is its companion hand source, fed by the
    same thread so body and fingers stay in step."""

    kind = "body"
    name = "synthetic"

    def __init__(
        self, rate_hz: float = 100.0, height_m: float = DEFAULT_HEIGHT_M, loop: bool = True
    ) -> None:
        super().__init__()
        self.skeleton = Skeleton.from_height(height_m)
        self.rate_hz = rate_hz
        self.loop = loop
        self.hands = _HandChannel(self)
        self._thread: PacedThread | None = None
        self._t0 = 0.0

    def frame_at(self, t: float) -> HumanFrame:
        return body_pose(program_time(t, self.loop), self.skeleton)

    def hands_at(self, t: float) -> dict[str, HandKeypoints]:
        return hands_pose(program_time(t, self.loop))

    def _tick(self, k: int) -> bool:
        t = time.monotonic() - self._t0
        if not self.loop and t > PROGRAM_SECONDS:
            return False
        frame, hands = self.frame_at(t), self.hands_at(t)
        now = time.monotonic()  # "received" when available, as a network source's frame is
        frame.timestamp = now
        for h in hands.values():
            h.timestamp = now
        self._deliver(frame, now)
        self.hands._deliver(hands, now)
        return True

    def _start(self) -> None:
        self._t0 = time.monotonic()
        self._thread = PacedThread(self.rate_hz, self._tick, "synthetic-operator")
        self._thread.start()

    def _stop(self) -> None:
        if self._thread is not None:
            self._thread.stop()


class _HandChannel(MocapSource):
    kind = "hands"
    name = "synthetic-hands"

    def __init__(self, owner: SyntheticOperator) -> None:
        super().__init__()
        self._owner = owner

    def _start(self) -> None:
        self._owner.start()

    def _stop(self) -> None:
        self._owner.stop()
