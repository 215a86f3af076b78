"""A parametric human hand that produces MediaPipe-21 keypoints, for generating training data.

Why: the learned retargeter needs many (human keypoints -> robot joints) pairs covering the whole
range of human finger motion, including exact pinches, and a real glove recording that long is not
available. This model is a kinematic chain per finger with anatomical bone lengths scaled by the
hand's size, realistic joint ranges and the usual coupling (DIP ~ 2/3 PIP), so that what it draws
looks like what a glove or a hand tracker reports.

Frame of the keypoints (a right hand): origin at the wrist, +z toward the fingers, +y toward the
thumb, +x out of the palm (the side the fingers curl to). A left hand is the mirror image (y -> -y).

Joint angles are (..., 5, 4) radians, fingers thumb, index, middle, ring, little:
- thumb: CMC flexion (across the palm), CMC abduction (away from the palm), MCP flexion, IP flexion;
- other fingers: MCP flexion, MCP abduction (+ toward the thumb), PIP flexion, DIP flexion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from humdex.errors import HumdexError
from humdex.geometry import axis_rotation

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")

#: Keypoint indices (MediaPipe-21 order) of each finger's four points, base to tip.
FINGER_KEYPOINTS: tuple[tuple[int, int, int, int], ...] = (
    (1, 2, 3, 4),
    (5, 6, 7, 8),
    (9, 10, 11, 12),
    (13, 14, 15, 16),
    (17, 18, 19, 20),
)
FINGERTIP_KEYPOINTS: tuple[int, ...] = (4, 8, 12, 16, 20)

#: Joint ranges (radians), (5, 4, 2) as [low, high], for an adult hand.
JOINT_RANGES = np.array(
    [
        [[-0.60, 1.05], [-0.60, 0.75], [-0.30, 0.80], [-0.30, 1.20]],  # thumb CMC f/a, MCP, IP
        [[-0.30, 1.55], [-0.40, 0.40], [0.00, 1.85], [0.00, 1.30]],  # index
        [[-0.30, 1.55], [-0.30, 0.30], [0.00, 1.90], [0.00, 1.35]],  # middle
        [[-0.30, 1.55], [-0.30, 0.30], [0.00, 1.90], [0.00, 1.35]],  # ring
        [[-0.30, 1.55], [-0.45, 0.45], [0.00, 1.85], [0.00, 1.30]],  # little
    ]
)

#: Ranges random poses are drawn from: the thumb's full flexion across the palm is left to the
#: contact poses (a relaxed thumb stays mostly radial, as real recordings show).
SAMPLE_RANGES = JOINT_RANGES.copy()
SAMPLE_RANGES[0, 0, 1], SAMPLE_RANGES[0, 2, 1] = 0.6, 0.6

# Reference right hand (scale 1: wrist to middle MCP 9.5 cm, middle finger 9.6 cm), metres.
_BASES = np.array(  # CMC of the thumb, MCP of the other fingers
    [
        [0.010, 0.028, 0.028],
        [0.000, 0.024, 0.094],
        [0.000, 0.000, 0.095],
        [0.007, -0.020, 0.089],
        [0.014, -0.037, 0.079],
    ]
)
_BONES = np.array(  # thumb: metacarpal, proximal, distal; fingers: proximal, middle, distal
    [
        [0.042, 0.032, 0.028],
        [0.040, 0.024, 0.022],
        [0.044, 0.028, 0.024],
        [0.041, 0.027, 0.023],
        [0.033, 0.020, 0.021],
    ]
)
_FAN = np.array([0.0, 0.10, 0.0, -0.10, -0.22])  # rest spread of the fingers toward +y (rad)
# Twist of each finger's flexion plane about its own axis: curled fingers converge toward the
# middle of the palm (ring and little toward +y, index slightly toward -y), as real ones do.
_CONVERGE = np.array([0.0, -0.10, 0.0, 0.22, 0.40])


def _thumb_base() -> np.ndarray:
    """Rest orientation of the thumb metacarpal: columns x (curl side), y (flexion axis), z (along)."""
    z = np.array([0.18, 0.55, 0.82])
    z /= np.linalg.norm(z)
    v = np.array([0.55, -0.83, 0.0])  # the thumb curls across the palm toward the little finger
    x = v - (v @ z) * z
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


_FINGER_BASES = np.stack(
    [_thumb_base()]
    + [
        axis_rotation(0, -f) @ axis_rotation(2, g)
        for f, g in zip(_FAN[1:], _CONVERGE[1:], strict=True)
    ]
)


@dataclass
class HandShape:
    """One person's hand: overall `scale` (1 = reference adult) and per-bone length factors (5, 3)."""

    scale: float = 1.0
    bone_factors: np.ndarray = field(default_factory=lambda: np.ones((5, 3)))

    @property
    def bone_lengths(self) -> np.ndarray:
        """(5, 3) metres."""
        return _BONES * self.scale * self.bone_factors

    @property
    def bases(self) -> np.ndarray:
        """(5, 3) metres: thumb CMC and the other fingers' MCP joints in the wrist frame."""
        return _BASES * self.scale

    @classmethod
    def random(cls, rng: np.random.Generator, scale_range=(0.85, 1.15), jitter: float = 0.08):
        scale = float(rng.uniform(*scale_range))
        return cls(scale, rng.uniform(1 - jitter, 1 + jitter, size=(5, 3)))


def keypoints(
    angles: np.ndarray, shape: HandShape | None = None, side: str = "right"
) -> np.ndarray:
    """MediaPipe-21 keypoints (..., 21, 3) in the wrist frame for joint angles (..., 5, 4)."""
    angles = np.asarray(angles, dtype=float)
    if angles.shape[-2:] != (5, 4):
        raise HumdexError(f"hand angles must have shape (..., 5, 4), got {angles.shape}")
    if side not in ("left", "right"):
        raise HumdexError(f"side must be 'left' or 'right', got {side!r}")
    shape = shape or HandShape()
    lengths, bases = shape.bone_lengths, shape.bases
    batch = angles.shape[:-2]
    out = np.zeros((*batch, 21, 3))
    for f in range(5):
        a = angles[..., f, :]
        rot = _FINGER_BASES[f] @ axis_rotation(0, -a[..., 1]) @ axis_rotation(1, a[..., 0])
        point = np.broadcast_to(bases[f], (*batch, 3)).copy()
        idx = FINGER_KEYPOINTS[f]
        out[..., idx[0], :] = point
        for k, joint_angle in enumerate((None, a[..., 2], a[..., 3])):
            if joint_angle is not None:
                rot = rot @ axis_rotation(1, joint_angle)  # +z toward +x: flexion toward the palm
            point = point + rot[..., :, 2] * lengths[f, k]
            out[..., idx[k + 1], :] = point
    if side == "left":
        out[..., 1] *= -1.0
    return out


def clip_to_ranges(angles: np.ndarray) -> np.ndarray:
    return np.clip(angles, JOINT_RANGES[..., 0], JOINT_RANGES[..., 1])


def couple(
    angles: np.ndarray, rng: np.random.Generator | None = None, spread: float = 0.08
) -> np.ndarray:
    """Impose the human DIP ~ 2/3 PIP coupling on fingers 2-5 (with a little natural scatter)."""
    out = np.array(angles, dtype=float, copy=True)
    noise = 0.0 if rng is None else rng.normal(0.0, spread, size=out[..., 1:, 3].shape)
    out[..., 1:, 3] = (2.0 / 3.0) * out[..., 1:, 2] + noise
    return clip_to_ranges(out)


# --- random motion ---------------------------------------------------------------------------


def random_poses(n: int, rng: np.random.Generator) -> np.ndarray:
    """n independent poses (n, 5, 4): uniform over SAMPLE_RANGES, with coupling."""
    lo, hi = SAMPLE_RANGES[..., 0], SAMPLE_RANGES[..., 1]
    return couple(rng.uniform(lo, hi, size=(n, 5, 4)), rng)


def random_motion(
    frames: int,
    rng: np.random.Generator,
    fps: float = 30.0,
    key_seconds: tuple[float, float] = (0.3, 1.2),
) -> np.ndarray:
    """A smooth random finger motion (frames, 5, 4): keyframes at random times, joined smoothly.

    Part of each keyframe is a whole-hand closure (a grasp synergy) so that fingers tend to move
    together as real hands do; the rest is per finger.
    """
    from scipy.interpolate import PchipInterpolator

    times = [0.0]
    duration = frames / fps
    while times[-1] < duration:
        times.append(times[-1] + rng.uniform(*key_seconds))
    keys = random_poses(len(times), rng)
    closure = rng.uniform(0.0, 1.0, size=(len(times), 1, 1))
    lo, hi = JOINT_RANGES[..., 0], JOINT_RANGES[..., 1]
    synergy = lo + np.clip(closure, 0, 1) * (hi - lo) * np.array([0.7, 0.3, 0.9, 0.9])
    synergy[:, :, 1] = 0.0  # the synergy does not spread the fingers
    mix = rng.uniform(0.0, 1.0, size=(len(times), 1, 1))
    keys = clip_to_ranges(mix * keys + (1 - mix) * synergy)
    t = np.arange(frames) / fps
    motion = PchipInterpolator(np.array(times), keys, axis=0)(t)
    return couple(motion)


# --- canonical poses -------------------------------------------------------------------------

_OPEN = np.array([[0.15, 0.25, 0.05, 0.05]] + [[0.05, 0.0, 0.05, 0.03]] * 4)
_CURLED = np.array([1.35, 0.0, 1.55, 1.03])
_THUMB_TUCKED = np.array([0.85, 0.0, 0.55, 0.55])


@dataclass(frozen=True)
class CanonicalPose:
    """A named pose and what it means: fingers it moves (vs the open hand) and its contact, if any.

    `contact` is (finger, keypoint) the thumb tip touches: keypoint 3 = fingertip, 2 = the DIP
    joint (a touch on the finger's side, not a pinch).
    """

    name: str
    moved: tuple[int, ...]
    contact: tuple[int, int] | None = None


CANONICAL_POSES: tuple[CanonicalPose, ...] = (
    CanonicalPose("open", ()),
    CanonicalPose("fist", (0, 1, 2, 3, 4)),
    CanonicalPose("pinch_index", (0, 1), (1, 3)),
    CanonicalPose("pinch_middle", (0, 2), (2, 3)),
    CanonicalPose("pinch_ring", (0, 3), (3, 3)),
    CanonicalPose("pinch_little", (0, 4), (4, 3)),
    CanonicalPose("touch_index", (0, 1), (1, 2)),
    CanonicalPose("touch_middle", (0, 2), (2, 2)),
    CanonicalPose("touch_ring", (0, 3), (3, 2)),
    CanonicalPose("extend_index", (0, 2, 3, 4)),
    CanonicalPose("extend_middle", (0, 1, 3, 4)),
    CanonicalPose("extend_ring", (0, 1, 2, 4)),
    CanonicalPose("extend_little", (0, 1, 2, 3)),
    CanonicalPose("rock", (0, 2, 3)),
    CanonicalPose("ok", (0, 1), (1, 3)),
)
CANONICAL_NAMES: tuple[str, ...] = tuple(p.name for p in CANONICAL_POSES)

#: Thumb-tip to target gap of a contact (metres): keypoints sit inside the finger pads.
CONTACT_GAP = 0.006


def canonical_pose(
    name: str, shape: HandShape | None = None, rng: np.random.Generator | None = None
) -> np.ndarray:
    """Joint angles (5, 4) of the canonical pose `name` for this hand shape.

    Contacts are solved on this hand (least squares over the thumb and the touched finger), so a
    pinch is a real pinch whatever the hand's size. With `rng`, a variant for training data: the
    other fingers' angles and the touched finger's flexion vary and the contact gap is random
    (3-12 mm), so the data covers the neighbourhood of each pose, not one point.
    """
    spec = {p.name: p for p in CANONICAL_POSES}.get(name)
    if spec is None:
        raise HumdexError(f"unknown canonical pose {name!r}; known: {', '.join(CANONICAL_NAMES)}")
    shape = shape or HandShape()
    q = _OPEN.copy()
    if name == "fist":
        q[1:] = _CURLED
        q[0] = _THUMB_TUCKED
    elif name.startswith("extend_"):
        keep = FINGERS.index(name.split("_")[1])
        q[1:] = _CURLED
        q[keep] = _OPEN[keep]
        q[0] = _THUMB_TUCKED
    elif name == "rock":
        q[2] = q[3] = _CURLED
        q[0] = _THUMB_TUCKED
    flex, gap = 1.0, CONTACT_GAP
    spread: float | None = 0.0  # None: keep the (randomised) abduction
    if rng is not None:
        q = clip_to_ranges(q + rng.normal(0.0, 0.08, size=q.shape))
        flex, gap, spread = rng.uniform(0.6, 1.4), rng.uniform(0.003, 0.012), None
    if spec.contact is not None:
        q = _solve_contact(q, spec.contact, shape, flex, gap, spread)
    return q


def _solve_contact(
    q: np.ndarray,
    contact: tuple[int, int],
    shape: HandShape,
    flex: float = 1.0,
    gap: float = CONTACT_GAP,
    spread: float | None = 0.0,
) -> np.ndarray:
    """Move the thumb (and the touched finger's flexion) until the thumb tip is `gap` from the target.

    `flex` scales the touched finger's preset flexion (where along its range the contact happens);
    `spread` is its abduction (None: keep the one in `q`).
    """
    from scipy.optimize import least_squares

    finger, keypoint = contact
    target_index = FINGER_KEYPOINTS[finger][keypoint]
    preset = (
        np.array([0.75, 0.0, 0.55, 0.37]) if keypoint == 3 else np.array([0.95, 0.0, 0.95, 0.63])
    )
    preset = clip_to_ranges(np.tile(preset * flex, (5, 1)))[finger]
    preset[1] = q[finger, 1] if spread is None else spread
    q = q.copy()
    q[finger] = preset
    free = [(0, 0), (0, 1), (0, 2), (0, 3), (finger, 0), (finger, 2)]
    lo = np.array([JOINT_RANGES[i, j, 0] for i, j in free])
    hi = np.array([JOINT_RANGES[i, j, 1] for i, j in free])

    def pose(x):
        p = q.copy()
        for (i, j), v in zip(free, x, strict=True):
            p[i, j] = v
        p[finger, 3] = (2.0 / 3.0) * p[finger, 2]
        return p

    x0 = np.array([0.6, 0.2, 0.4, 0.3, preset[0], preset[2]])
    # Start from the best of a fixed grid of thumb poses (one batched FK call), then refine:
    # a cold least-squares start needs hundreds of FK calls on this ill-conditioned problem.
    grid = np.repeat(q[None], len(_THUMB_GRID), axis=0)
    grid[:, 0] = _THUMB_GRID
    kp = keypoints(grid, shape)
    miss = np.abs(np.linalg.norm(kp[:, 4] - kp[:, target_index], axis=-1) - gap)
    start = x0.copy()
    start[:4] = _THUMB_GRID[np.argmin(miss + 0.002 * np.abs(_THUMB_GRID - x0[:4]).sum(axis=1))]

    def residual(x):
        p = pose(x)
        kp = keypoints(p, shape)
        miss = np.linalg.norm(kp[4] - kp[target_index]) - gap
        # Stay near the preset finger flexion, keep the thumb relaxed: a unique, natural contact.
        return np.concatenate([[miss], 1e-3 * (x - x0)])

    sol = least_squares(residual, np.clip(start, lo, hi), bounds=(lo, hi), max_nfev=20)
    return pose(sol.x)


def _thumb_grid(n: int = 2048) -> np.ndarray:
    lo, hi = JOINT_RANGES[0, :, 0], JOINT_RANGES[0, :, 1]
    return lo + np.random.default_rng(12345).random((n, 4)) * (hi - lo)


_THUMB_GRID = _thumb_grid()


def canonical_keypoints(
    shape: HandShape | None = None, side: str = "right"
) -> dict[str, np.ndarray]:
    """Keypoints (21, 3) of every canonical pose for one hand shape, by name."""
    return {name: keypoints(canonical_pose(name, shape), shape, side) for name in CANONICAL_NAMES}


def transition(a: np.ndarray, b: np.ndarray, frames: int) -> np.ndarray:
    """A smooth (ease-in-out) move from pose a to pose b over `frames` frames (frames, 5, 4)."""
    s = np.linspace(0.0, 1.0, frames)
    s = (3 * s**2 - 2 * s**3)[:, None, None]
    return (1 - s) * a + s * b
