"""What a SlimeVR server would output for a motion if the operator wore only K trackers: the
model behind the HumDex paper's tracker-density study (14, 10 and 7 nodes against a full suit).

`TrackerSetModel.apply(motion)` takes a full skeleton (a BVH take, the synthetic operator) and
returns the HumanMotion SlimeVR would reconstruct; `online(rest)` does the same frame by frame,
for an operator that reacts to what the robot does:

1. each worn tracker measures its segment's global orientation, with its IMU's faults: a
   heading (yaw) drift at a constant rate drawn per tracker (N(0, `drift_deg_per_min`)) plus a
   random walk of the heading (`walk_deg_per_sqrt_s`), and white orientation noise
   (`noise_deg` per axis, every frame);
2. segments without a tracker are inferred as SlimeVR-Server's `HumanSkeleton` does (its
   default skeleton settings): the chest falls back to the waist or hip tracker; a missing
   waist is interpolated between chest and hip (30 %), or chest and the averaged thighs (30 %);
   a missing hip between the waist and the thighs (40 %) or the chest and the thighs (50 %),
   then the "extended pelvis" blend (25 %) toward the thighs' yaw and roll; an untracked thigh
   takes the hip's heading only, an untracked shin its thigh's heading only (the leg hangs
   straight), an untracked foot its shin's rotation; an upper arm falls back to the lower-arm
   tracker and vice versa, else to the chest; an untracked hand takes its lower arm's rotation;
   the head and neck follow the chest when untracked;
3. joint positions are forward kinematics of those orientations over the skeleton's own bone
   vectors in its rest pose (SlimeVR knows the body's proportions, not its joint positions), from
   the true pelvis position (SlimeVR without an HMD has no position; what humdex retargets is
   relative to the pelvis).

Assumptions (the paper lists no placement): `TRACKER_SETS` nests the sets, each dropping the
segments SlimeVR can infer best: 14 = chest, hip, upper arms, lower arms, hands, thighs, shins,
feet; 10 = without hands and feet; 7 = chest, upper arms, lower arms, thighs (the hip inferred
from the chest and thighs, the shins from the thighs). Mounting is taken as perfectly reset at
the start (no mounting error), the extended-knee blend is left out (SlimeVR's default weight for
it is 0), and the yaw drift is about the world vertical. The defaults (drift 1 deg/min, noise
0.5 deg) are typical of the paper's ICM-45686 nodes after SlimeVR's fusion, not measured here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from humdex.errors import ConfigError
from humdex.frames import CANONICAL_JOINTS, JOINT_INDEX, HumanFrame, HumanMotion
from humdex.geometry import (
    IDENTITY_QUAT,
    quat_conjugate,
    quat_mul,
    quat_mul_scalar,
    quat_rotate_scalar,
)
from humdex.mocap.body_model import PARENTS

#: SlimeVR body trackers, and the canonical joint whose segment (the bone starting at that
#: joint, as in a BVH) each one measures.
TRACKER_SEGMENT = {
    "head": "head",
    "chest": "chest",
    "waist": "spine",
    "hip": "pelvis",
    "left_upper_arm": "left_shoulder",
    "right_upper_arm": "right_shoulder",
    "left_lower_arm": "left_elbow",
    "right_lower_arm": "right_elbow",
    "left_hand": "left_wrist",
    "right_hand": "right_wrist",
    "left_upper_leg": "left_hip",
    "right_upper_leg": "right_hip",
    "left_lower_leg": "left_knee",
    "right_lower_leg": "right_knee",
    "left_foot": "left_ankle",
    "right_foot": "right_ankle",
}
_ARMS = ("left_upper_arm", "right_upper_arm", "left_lower_arm", "right_lower_arm")
_THIGHS = ("left_upper_leg", "right_upper_leg")
TRACKER_SETS: dict[int, tuple[str, ...]] = {
    14: (
        "chest",
        "hip",
        *_ARMS,
        "left_hand",
        "right_hand",
        *_THIGHS,
        "left_lower_leg",
        "right_lower_leg",
        "left_foot",
        "right_foot",
    ),
    10: ("chest", "hip", *_ARMS, *_THIGHS, "left_lower_leg", "right_lower_leg"),
    7: ("chest", *_ARMS, *_THIGHS),
}
assert all(len(v) == k for k, v in TRACKER_SETS.items())
ALL_TRACKERS = tuple(TRACKER_SEGMENT)

# SlimeVR-Server's default skeleton values (SkeletonConfigValues)
WAIST_FROM_CHEST_HIP = 0.30
WAIST_FROM_CHEST_LEGS = 0.30
HIP_FROM_CHEST_LEGS = 0.50
HIP_FROM_WAIST_LEGS = 0.40
HIP_LEGS = 0.25


# --- quaternion helpers over (T, 4) wxyz arrays --------------------------------------------------


def _unit(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def slerp(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    """Spherical interpolation from a (t = 0) to b (t = 1), shortest way, row by row."""
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0, -b, b)
    dot = np.abs(dot).clip(max=1.0)
    theta = np.arccos(dot)
    small = theta < 1e-6
    s = np.sin(theta)
    wa = np.where(small, 1 - t, np.sin((1 - t) * theta) / np.where(small, 1.0, s))
    wb = np.where(small, t, np.sin(t * theta) / np.where(small, 1.0, s))
    return _unit(wa * a + wb * b)


def yaw_only(q: np.ndarray) -> np.ndarray:
    """The twist of q about the world vertical (SlimeVR's `project(POS_Y)`, Z-up here)."""
    twist = np.zeros_like(q)
    twist[..., 0], twist[..., 3] = q[..., 0], q[..., 3]
    n = np.linalg.norm(twist, axis=-1, keepdims=True)
    return np.where(n > 1e-9, twist / np.where(n > 1e-9, n, 1.0), np.array([1.0, 0, 0, 0]))


def _about_z(angle: np.ndarray) -> np.ndarray:
    half = 0.5 * np.asarray(angle, dtype=float)
    return np.stack([np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)], -1)


def _small_rotations(rng: np.random.Generator, n: int, sigma_rad: float) -> np.ndarray:
    """n rotations by rotation vectors with N(0, sigma) components."""
    v = rng.normal(0.0, sigma_rad, (n, 3))
    angle = np.linalg.norm(v, axis=1, keepdims=True)
    axis = v / np.where(angle > 0, angle, 1.0)
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=1)


def _extended_pelvis(left: np.ndarray, right: np.ndarray, hip: np.ndarray) -> np.ndarray:
    """SlimeVR's extendedPelvisYawRoll: the hip turned to the thighs' mean yaw and roll (its
    pitch, about the body's lateral axis (y here), removed from the correction)."""
    r = quat_mul(quat_conjugate(hip), left + right)
    c = np.zeros_like(r)
    c[..., 0], c[..., 2] = r[..., 0], -r[..., 2]
    out = quat_mul(quat_mul(hip, r), c)
    n = np.linalg.norm(out, axis=-1, keepdims=True)
    return np.where(n > 1e-9, out / np.where(n > 1e-9, n, 1.0), hip)


@dataclass
class TrackerSetModel:
    """K trackers' view of a full skeleton (see the module docstring): the configuration;
    `online(rest)` gives the per-frame filter a closed-loop operator feeds, `apply(motion)` runs
    it over a recorded motion."""

    trackers: tuple[str, ...]
    drift_deg_per_min: float = 1.0
    walk_deg_per_sqrt_s: float = 0.05
    noise_deg: float = 0.5
    seed: int = 0

    @classmethod
    def with_count(cls, k: int, **kwargs) -> TrackerSetModel:
        if k not in TRACKER_SETS:
            raise ConfigError(
                f"no tracker set of {k} nodes; known: "
                f"{', '.join(str(n) for n in sorted(TRACKER_SETS))}"
            )
        return cls(TRACKER_SETS[k], **kwargs)

    def __post_init__(self) -> None:
        self.trackers = tuple(self.trackers)
        unknown = set(self.trackers) - set(TRACKER_SEGMENT)
        if unknown:
            raise ConfigError(
                f"unknown trackers {', '.join(sorted(unknown))}; known: "
                f"{', '.join(TRACKER_SEGMENT)}"
            )
        for name in ("drift_deg_per_min", "walk_deg_per_sqrt_s", "noise_deg"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be a number >= 0, got {value}")

    def online(self, rest: HumanFrame) -> TrackerSetFilter:
        return TrackerSetFilter(self, rest)

    def apply(self, motion: HumanMotion, rest: HumanFrame | None = None) -> HumanMotion:
        """The motion as SlimeVR with these trackers would output it. `rest` (default
        `motion.rest`) gives the bone vectors and the orientations they belong to."""
        rest = rest if rest is not None else motion.rest
        if rest is None:
            raise ConfigError("the tracker-set model needs the skeleton's rest pose")
        f = self.online(rest)
        frames = [f(motion.frame(i)) for i in range(len(motion))]
        return HumanMotion(
            motion.timestamps.copy(),
            np.stack([x.positions for x in frames]),
            np.stack([x.quaternions for x in frames]),
            motion.present.copy(),
            source=f"{motion.source}+slimevr{len(self.trackers)}",
            rest=rest,
        )


class TrackerSetFilter:
    """One session of the model: full-skeleton HumanFrames in, SlimeVR's reconstruction out,
    the IMU faults evolving with the frames' timestamps. Every tracker draws its faults in a
    fixed order whether it is worn or not, so runs with different sets and the same seed share
    their random numbers (paired comparisons across K)."""

    def __init__(self, model: TrackerSetModel, rest: HumanFrame) -> None:
        self.model = model
        self.rest = rest
        self.rng = np.random.default_rng(model.seed)
        #: tracker -> heading drift rate (rad/s), drawn once per session
        self.drift_rates = dict(
            zip(
                ALL_TRACKERS,
                np.radians(self.rng.normal(0.0, model.drift_deg_per_min, len(ALL_TRACKERS))) / 60.0,
                strict=True,
            )
        )
        self._walk = np.zeros(len(ALL_TRACKERS))
        self._t0: float | None = None
        self._last_t = 0.0
        self._worn = [i for i, n in enumerate(ALL_TRACKERS) if n in model.trackers]
        self._skeleton(rest)

    def measure(self, frame: HumanFrame) -> dict[str, np.ndarray]:
        """Tracker name -> measured global orientation (4,) for one frame (advances the faults)."""
        m = self.model
        if self._t0 is None:
            self._t0 = self._last_t = frame.timestamp
        t = frame.timestamp - self._t0
        dt = max(frame.timestamp - self._last_t, 0.0)
        self._last_t = frame.timestamp
        n = len(ALL_TRACKERS)
        self._walk += self.rng.normal(0.0, np.radians(m.walk_deg_per_sqrt_s), n) * np.sqrt(dt)
        noise = _small_rotations(self.rng, n, np.radians(m.noise_deg))
        rates = np.array([self.drift_rates[name] for name in ALL_TRACKERS])
        drift = _about_z(rates * t + self._walk)
        out = {}
        for i in self._worn:
            name = ALL_TRACKERS[i]
            true = _unit(frame.quaternions[JOINT_INDEX[TRACKER_SEGMENT[name]]])
            out[name] = _unit(quat_mul(quat_mul(drift[i], true), noise[i]))
        return out

    def __call__(self, frame: HumanFrame) -> HumanFrame:
        """SlimeVR's reconstruction of one full-skeleton frame."""
        q = infer(self.measure(frame))
        present = frame.present
        n = len(CANONICAL_JOINTS)
        positions: list = [None] * n
        quats: list = [None] * n
        for j, name in enumerate(CANONICAL_JOINTS):
            if not present[j]:
                continue
            quats[j] = q[name].tolist()
            p = self._parent[j]
            if p < 0:
                positions[j] = frame.positions[j].tolist()
                continue
            # the bone rotates with its parent segment from where it was in the rest pose
            o = quat_rotate_scalar(quat_mul_scalar(quats[p], self._rest_inv[p]), self._bones[j])
            positions[j] = [positions[p][0] + o[0], positions[p][1] + o[1], positions[p][2] + o[2]]
        nan3, nan4 = [np.nan] * 3, [np.nan] * 4
        return HumanFrame(
            frame.timestamp,
            np.array([p or nan3 for p in positions]),
            np.array([r or nan4 for r in quats]),
            present.copy(),
        )

    def _skeleton(self, rest: HumanFrame) -> None:
        """Per joint: the present ancestor it hangs from, its rest bone vector from there, and
        the inverse rest orientation of every joint."""
        present = rest.present
        self._parent, self._bones = [], []
        for j, name in enumerate(CANONICAL_JOINTS):
            parent = PARENTS[name]
            p = -1 if parent is None else JOINT_INDEX[parent]
            while p >= 0 and not present[p]:  # a skipped optional joint: the next one up
                parent = PARENTS[CANONICAL_JOINTS[p]]
                p = -1 if parent is None else JOINT_INDEX[parent]
            self._parent.append(p)
            self._bones.append((rest.positions[j] - rest.positions[p]).tolist() if p >= 0 else None)
        self._rest_inv = [
            quat_conjugate(_unit(r)).tolist() if ok else None
            for r, ok in zip(rest.quaternions, present, strict=True)
        ]


def infer(m: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Canonical joint -> the global orientation SlimeVR gives its segment, from the worn
    trackers' measured orientations (see the module docstring for the rules)."""

    def first(*names, default=IDENTITY_QUAT):
        return next((m[n] for n in names if n in m), default)

    q: dict[str, np.ndarray] = {}
    thighs = "left_upper_leg" in m and "right_upper_leg" in m
    legs = _unit(0.5 * (m["left_upper_leg"] + m["right_upper_leg"])) if thighs else None
    q["chest"] = first("chest", "waist", "hip")
    if "waist" in m:
        q["spine"] = m["waist"]
    elif "chest" in m and "hip" in m:
        q["spine"] = slerp(m["chest"], m["hip"], WAIST_FROM_CHEST_HIP)
    elif "chest" in m and thighs:
        q["spine"] = slerp(m["chest"], legs, WAIST_FROM_CHEST_LEGS)
    else:
        q["spine"] = first("chest", "hip")
    if "hip" in m:
        q["pelvis"] = m["hip"]
    else:
        if "waist" in m and thighs:
            hip = slerp(m["waist"], legs, HIP_FROM_WAIST_LEGS)
        elif "chest" in m and thighs:
            hip = slerp(m["chest"], legs, HIP_FROM_CHEST_LEGS)
        else:
            hip = first("waist", "chest")
        if thighs:  # the extended pelvis model
            hip = slerp(
                hip, _extended_pelvis(m["left_upper_leg"], m["right_upper_leg"], hip), HIP_LEGS
            )
        q["pelvis"] = hip
    q["head"] = m.get("head", q["chest"])
    q["neck"] = q["head"] if "head" in m else q["chest"]
    for side in ("left", "right"):
        q[f"{side}_shoulder"] = first(f"{side}_upper_arm", f"{side}_lower_arm", default=q["chest"])
        q[f"{side}_elbow"] = first(f"{side}_lower_arm", f"{side}_upper_arm", default=q["chest"])
        q[f"{side}_wrist"] = m.get(f"{side}_hand", q[f"{side}_elbow"])
        thigh = m.get(f"{side}_upper_leg", yaw_only(q["pelvis"]))
        shin = m.get(f"{side}_lower_leg", yaw_only(thigh))
        q[f"{side}_hip"], q[f"{side}_knee"] = thigh, shin
        q[f"{side}_ankle"] = m.get(f"{side}_foot", shin)
        q[f"{side}_toe"] = q[f"{side}_ankle"]
    return q


__all__ = ["TRACKER_SEGMENT", "TRACKER_SETS", "TrackerSetModel", "slerp", "yaw_only"]
