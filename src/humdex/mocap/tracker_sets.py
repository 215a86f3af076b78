"""What a SlimeVR server would output for a motion if the operator wore only K trackers: the
model behind the HumDex paper's tracker-density study (14, 10 and 7 nodes against a full suit).

`TrackerSetModel.apply(motion)` takes a full skeleton (a BVH take, the synthetic operator) and
returns the HumanMotion SlimeVR would reconstruct:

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
from humdex.mocap.body_model import PARENTS, quat_mul, quat_rotate

#: SlimeVR body trackers, and the canonical joint whose segment (the bone starting at that
#: joint, as in a BVH) each one measures.
TRACKER_SEGMENT = {
    "head": "head", "chest": "chest", "waist": "spine", "hip": "pelvis",
    "left_upper_arm": "left_shoulder", "right_upper_arm": "right_shoulder",
    "left_lower_arm": "left_elbow", "right_lower_arm": "right_elbow",
    "left_hand": "left_wrist", "right_hand": "right_wrist",
    "left_upper_leg": "left_hip", "right_upper_leg": "right_hip",
    "left_lower_leg": "left_knee", "right_lower_leg": "right_knee",
    "left_foot": "left_ankle", "right_foot": "right_ankle",
}
_ARMS = ("left_upper_arm", "right_upper_arm", "left_lower_arm", "right_lower_arm")
_THIGHS = ("left_upper_leg", "right_upper_leg")
TRACKER_SETS: dict[int, tuple[str, ...]] = {
    14: ("chest", "hip", *_ARMS, "left_hand", "right_hand", *_THIGHS, "left_lower_leg",
         "right_lower_leg", "left_foot", "right_foot"),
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


def _conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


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
    r = quat_mul(_conj(hip), left + right)
    c = np.zeros_like(r)
    c[..., 0], c[..., 2] = r[..., 0], -r[..., 2]
    out = quat_mul(quat_mul(hip, r), c)
    n = np.linalg.norm(out, axis=-1, keepdims=True)
    return np.where(n > 1e-9, out / np.where(n > 1e-9, n, 1.0), hip)


@dataclass
class TrackerSetModel:
    """K trackers' view of a full skeleton (see the module docstring)."""

    trackers: tuple[str, ...]
    drift_deg_per_min: float = 1.0
    walk_deg_per_sqrt_s: float = 0.05
    noise_deg: float = 0.5
    seed: int = 0
    #: tracker -> heading drift rate (rad/s) drawn by the last `measure`
    last_drift_rates: dict | None = None

    @classmethod
    def with_count(cls, k: int, **kwargs) -> TrackerSetModel:
        if k not in TRACKER_SETS:
            raise ConfigError(f"no tracker set of {k} nodes; known: "
                              f"{', '.join(str(n) for n in sorted(TRACKER_SETS))}")
        return cls(TRACKER_SETS[k], **kwargs)

    def __post_init__(self) -> None:
        unknown = set(self.trackers) - set(TRACKER_SEGMENT)
        if unknown:
            raise ConfigError(f"unknown trackers {', '.join(sorted(unknown))}; known: "
                              f"{', '.join(TRACKER_SEGMENT)}")
        for name in ("drift_deg_per_min", "walk_deg_per_sqrt_s", "noise_deg"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be a number >= 0, got {value}")

    # --- 1. what the trackers measure -------------------------------------------------------------
    def measure(self, motion: HumanMotion) -> dict[str, np.ndarray]:
        """Tracker name -> (T, 4) measured global orientations (true orientation, drifted and
        noisy); also keeps the drawn drift rates in `last_drift_rates` (rad/s)."""
        rng = np.random.default_rng(self.seed)
        t = np.asarray(motion.timestamps, dtype=float) - float(motion.timestamps[0])
        dt = np.diff(t, prepend=t[0])
        out = {}
        rates = {}
        for name in ALL_TRACKERS:  # the same draws for a tracker whatever the set
            rate = np.radians(rng.normal(0.0, self.drift_deg_per_min)) / 60.0
            walk = np.cumsum(rng.normal(0.0, np.radians(self.walk_deg_per_sqrt_s), len(t))
                             * np.sqrt(dt))
            noise = _small_rotations(rng, len(t), np.radians(self.noise_deg))
            if name not in self.trackers:
                continue
            true = _unit(motion.quaternions[:, JOINT_INDEX[TRACKER_SEGMENT[name]]])
            out[name] = _unit(quat_mul(quat_mul(_about_z(rate * t + walk), true), noise))
            rates[name] = rate
        self.last_drift_rates = rates
        return out

    # --- 2. SlimeVR's inference -----------------------------------------------------------------
    def infer(self, measured: dict[str, np.ndarray], frames: int) -> dict[str, np.ndarray]:
        """Canonical joint -> (T, 4) global orientation SlimeVR assigns its segment."""
        ident = np.tile([1.0, 0.0, 0.0, 0.0], (frames, 1))
        m = measured

        def first(*names, default=ident):
            return next((m[n] for n in names if n in m), default)

        q: dict[str, np.ndarray] = {}
        thighs = m.get("left_upper_leg") is not None and m.get("right_upper_leg") is not None
        legs = (0.5 * (m["left_upper_leg"] + m["right_upper_leg"])) if thighs else None
        legs = _unit(legs) if legs is not None else None
        q["chest"] = first("chest", "waist", "hip")
        # waist
        if "waist" in m:
            q["spine"] = m["waist"]
        elif "chest" in m and "hip" in m:
            q["spine"] = slerp(m["chest"], m["hip"], WAIST_FROM_CHEST_HIP)
        elif "chest" in m and thighs:
            q["spine"] = slerp(m["chest"], legs, WAIST_FROM_CHEST_LEGS)
        else:
            q["spine"] = first("chest", "hip")
        # hip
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
                hip = slerp(hip, _extended_pelvis(m["left_upper_leg"], m["right_upper_leg"], hip),
                            HIP_LEGS)
            q["pelvis"] = hip
        q["head"] = m.get("head", q["chest"])
        q["neck"] = q["head"] if "head" in m else q["chest"]
        for side in ("left", "right"):
            upper, lower = m.get(f"{side}_upper_arm"), m.get(f"{side}_lower_arm")
            q[f"{side}_shoulder"] = upper if upper is not None else (lower if lower is not None else q["chest"])
            q[f"{side}_elbow"] = lower if lower is not None else (upper if upper is not None else q["chest"])
            q[f"{side}_wrist"] = m.get(f"{side}_hand", q[f"{side}_elbow"])
            thigh = m.get(f"{side}_upper_leg", yaw_only(q["pelvis"]))
            shin = m.get(f"{side}_lower_leg", yaw_only(thigh))
            q[f"{side}_hip"], q[f"{side}_knee"] = thigh, shin
            q[f"{side}_ankle"] = m.get(f"{side}_foot", shin)
            q[f"{side}_toe"] = q[f"{side}_ankle"]
        return q

    # --- 3. positions ---------------------------------------------------------------------------
    def apply(self, motion: HumanMotion, rest: HumanFrame | None = None) -> HumanMotion:
        """The motion as SlimeVR with these trackers would output it. `rest` (default
        `motion.rest`) gives the bone vectors and the orientations they belong to."""
        rest = rest if rest is not None else motion.rest
        if rest is None:
            raise ConfigError("the tracker-set model needs the skeleton's rest pose")
        frames = len(motion)
        q = self.infer(self.measure(motion), frames)
        n = len(CANONICAL_JOINTS)
        positions = np.full((frames, n, 3), np.nan)
        quats = np.full((frames, n, 4), np.nan)
        present = motion.present.copy()
        for j, name in enumerate(CANONICAL_JOINTS):
            if not present[j]:
                continue
            quats[:, j] = q[name]
            parent = PARENTS[name]
            if parent is None:
                positions[:, j] = motion.positions[:, j]
                continue
            p = JOINT_INDEX[parent]
            while not present[p]:  # a skipped optional joint: hang from the next one up
                p = JOINT_INDEX[PARENTS[CANONICAL_JOINTS[p]]]
            bone = rest.positions[j] - rest.positions[p]  # in the rest pose of the parent
            moved = quat_mul(quats[:, p], _conj(rest.quaternions[p]))
            positions[:, j] = positions[:, p] + quat_rotate(moved, np.broadcast_to(bone, (frames, 3)))
        return HumanMotion(motion.timestamps.copy(), positions, quats, present,
                           source=f"{motion.source}+slimevr{len(self.trackers)}", rest=rest)


__all__ = ["TRACKER_SEGMENT", "TRACKER_SETS", "TrackerSetModel", "slerp", "yaw_only"]
