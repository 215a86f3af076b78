"""Error models of the two hand inputs the HumDex paper compares: an inertial glove and a
headset's vision hand tracking, applied to clean MediaPipe-21 keypoints (wrist frame, metres).

Glove (`GloveModel`): a glove measures joint angles, so its errors grow along each finger chain:
every finger gets one 3-D error process, applied to the finger's keypoints weighted by their
distance along the finger (full at the tip). The process is the sum of
- a per-operator bias (`bias_m`: drawn once per operator, the calibration and hand-size mismatch),
- a slow drift (`drift_m`, `drift_tau_s`: an Ornstein-Uhlenbeck process, the inertial sensors'
  heading drift that a glove without an absolute reference accumulates and forgets),
- white jitter (`jitter_m`: sensor noise after the glove's own fusion filter).
Errors are zero at the wrist and the palm points (`finger_weights`). The project holds no glove
recording, so these numbers are assumptions, not measurements:
fused inertial joint angles are smooth (sub-degree noise: about 0.5 mm at a fingertip 10 cm from
the wrist), drift of a few degrees over tens of seconds (a few mm at the tip), calibration misfit
of about half a centimetre.

Vision (`VisionModel`): white jitter on every keypoint, measured from the project's real
hand-tracking recording (a monocular 30 fps video, keypoints in the wrist frame) by
`measure_jitter` (the residual of a local quadratic fit, corrected for the fit's own share of the
noise; the residual's lag-1 autocorrelation is ~0, so white at the frame rate): 2.7 mm per axis at
the fingertips (`jitter_m`), growing along each finger from its base, 0.6 mm on the palm points
(`palm_jitter_m`: the wrist frame is fitted to them); and tracking loss: while the fingers are
occluded from the headset (by the back of
the hand or a held object, `occluded_tips`), the tracker repeats its last pose (frozen frames) for
up to `freeze_s`, then loses the hand (no frame: the robot hand holds its last command) until the
fingers are visible again; plus spontaneous losses (`loss_rate_hz`, mean `loss_mean_s`) anywhere.

Each model's `channel(side, rng)` gives the stateful filter for one hand of one operator:
`channel(points, t, view) -> points | None` (None: no frame this instant).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: MediaPipe-21 chains (thumb, index, middle, ring, little), wrist (0) excluded.
CHAINS = tuple(tuple(range(1 + 4 * f, 5 + 4 * f)) for f in range(5))
TIPS = (4, 8, 12, 16, 20)
#: Palm disc of the occlusion test: the palm is a disc through the wrist and the MCPs of this
#: radius around their centroid (the part of the hand that hides curled fingers).
PALM_RADIUS_M = 0.045


@dataclass(frozen=True)
class HandView:
    """Where the headset sees one hand from: the eye and the occluding objects (spheres: centre,
    radius), all in the hand's wrist frame (humdex.retarget.hand.keypoints)."""

    eye: np.ndarray
    occluders: tuple[tuple[np.ndarray, float], ...] = ()


def finger_weights(points: np.ndarray) -> np.ndarray:
    """(21,) weight of each keypoint: its distance along its finger from the finger's base (the
    MCP, the thumb's CMC) over the finger's length; 0 on the wrist and the palm points, 1 at tips."""
    w = np.zeros(21)
    for chain in CHAINS:
        cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points[list(chain)], axis=0), axis=1))]
        w[list(chain)] = cum / max(cum[-1], 1e-9)
    return w


@dataclass(frozen=True)
class GloveModel:
    """Inertial glove errors (see the module docstring); lengths in metres, times in seconds."""

    jitter_m: float = 0.0005
    drift_m: float = 0.003
    drift_tau_s: float = 20.0
    bias_m: float = 0.004
    name: str = "glove"

    def channel(self, side: str, rng: np.random.Generator) -> GloveChannel:
        return GloveChannel(self, rng)


@dataclass
class GloveChannel:
    """One glove hand of one operator: bias drawn at creation, drift carried across calls."""

    model: GloveModel
    rng: np.random.Generator
    bias: np.ndarray = field(init=False)
    drift: np.ndarray = field(init=False)
    t_last: float | None = None

    def __post_init__(self) -> None:
        m = self.model
        self.bias = self.rng.normal(0.0, m.bias_m, (5, 3))
        self.drift = self.rng.normal(0.0, m.drift_m, (5, 3))  # start in the stationary law

    def error(self, t: float) -> np.ndarray:
        """(5, 3) error of each finger's tip at time t (advances the drift)."""
        m = self.model
        if self.t_last is not None and t > self.t_last and m.drift_tau_s > 0:
            a = np.exp(-(t - self.t_last) / m.drift_tau_s)
            self.drift = a * self.drift + np.sqrt(1 - a * a) * self.rng.normal(
                0.0, m.drift_m, (5, 3)
            )
        self.t_last = t if self.t_last is None else max(t, self.t_last)
        return self.bias + self.drift + self.rng.normal(0.0, m.jitter_m, (5, 3))

    def __call__(self, points: np.ndarray, t: float, view: HandView | None = None) -> np.ndarray:
        points = np.asarray(points, dtype=float)
        w = finger_weights(points)
        err = self.error(t)
        out = points.copy()
        for f, chain in enumerate(CHAINS):
            out[list(chain)] += w[list(chain), None] * err[f]
        return out


def _segment_hits_sphere(a: np.ndarray, b: np.ndarray, c: np.ndarray, r: float) -> bool:
    d = b - a
    s = np.clip(np.dot(c - a, d) / max(np.dot(d, d), 1e-12), 0.0, 1.0)
    return bool(np.linalg.norm(a + s * d - c) < r)


def occluded_tips(points: np.ndarray, view: HandView, side: str) -> np.ndarray:
    """(5,) bool: is each fingertip hidden from the eye by the palm disc (through the wrist and the
    MCPs, normal +x of the wrist frame) or an occluder sphere? `points`: MediaPipe-21, any frame."""
    from humdex.retarget.hand.keypoints import keypoints_in_wrist

    points = keypoints_in_wrist(points, "mediapipe21", side)
    centre = points[[0, 5, 9, 13, 17]].mean(axis=0)
    normal = np.array([1.0, 0.0, 0.0])
    eye = np.asarray(view.eye, dtype=float)
    out = np.zeros(5, dtype=bool)
    for k, tip in enumerate(TIPS):
        p = points[tip]
        sa, sb = np.dot(p - centre, normal), np.dot(eye - centre, normal)
        if sa * sb < 0:  # the segment crosses the palm plane: inside the disc?
            x = p + (eye - p) * (sa / (sa - sb))
            out[k] = np.linalg.norm(x - centre) < PALM_RADIUS_M
        out[k] |= any(
            _segment_hits_sphere(p, eye, np.asarray(c, float), r) for c, r in view.occluders
        )
    return out


@dataclass(frozen=True)
class VisionModel:
    """Headset hand-tracking errors (see the module docstring)."""

    jitter_m: float = 0.0027  #: at the fingertips; along a finger in proportion to finger_weights
    palm_jitter_m: float = 0.0006  #: the palm points (MCPs, thumb CMC)
    #: the tracker stops trusting the hand when this many of the five fingertips are hidden
    occluded_tips_lost: int = 3
    freeze_s: float = 0.5
    loss_rate_hz: float = 0.05
    loss_mean_s: float = 0.3
    name: str = "vision"

    def channel(self, side: str, rng: np.random.Generator) -> VisionChannel:
        return VisionChannel(self, side, rng)


@dataclass
class VisionChannel:
    """One tracked hand: jitter, frozen frames and losses (state carried across calls)."""

    model: VisionModel
    side: str
    rng: np.random.Generator
    last: np.ndarray | None = None
    occluded_since: float | None = None
    loss_until: float = -np.inf
    t_last: float | None = None
    #: counters of what the channel did (frames seen, frozen, lost)
    counts: dict = field(default_factory=lambda: {"frames": 0, "frozen": 0, "lost": 0})

    def __call__(
        self, points: np.ndarray, t: float, view: HandView | None = None
    ) -> np.ndarray | None:
        m = self.model
        points = np.asarray(points, dtype=float)
        self.counts["frames"] += 1
        dt = 0.0 if self.t_last is None else max(t - self.t_last, 0.0)
        self.t_last = t
        if t >= self.loss_until and self.rng.random() < 1.0 - np.exp(-m.loss_rate_hz * dt):
            self.loss_until = t + self.rng.exponential(m.loss_mean_s)
        if t < self.loss_until:
            self.counts["lost"] += 1
            return None
        hidden = (
            view is not None
            and int(occluded_tips(points, view, self.side).sum()) >= m.occluded_tips_lost
        )
        if hidden:
            if self.occluded_since is None:
                self.occluded_since = t
            if self.last is None or t - self.occluded_since >= m.freeze_s:
                self.counts["lost"] += 1
                return None
            self.counts["frozen"] += 1
            return self.last.copy()
        self.occluded_since = None
        w = finger_weights(points)
        std = np.where(w > 0, m.jitter_m * w, m.palm_jitter_m)[:, None]
        std[0] = 0.0  # the wrist is the frame's origin
        out = points + std * self.rng.normal(0.0, 1.0, (21, 3))
        self.last = out
        return out


@dataclass(frozen=True)
class CleanModel:
    """No error: the operator's keypoints as they are (the reference input)."""

    name: str = "clean"

    def channel(self, side: str, rng: np.random.Generator):
        return lambda points, t, view=None: np.asarray(points, dtype=float)


INPUT_MODELS = {"glove": GloveModel, "vision": VisionModel, "clean": CleanModel}


def input_model(name: str, **params):
    """The error model called `name` with its defaults overridden by `params`."""
    from humdex.errors import ConfigError

    if name not in INPUT_MODELS:
        raise ConfigError(f"unknown hand input {name!r}; use one of {', '.join(INPUT_MODELS)}")
    return INPUT_MODELS[name](**params)


def measure_jitter(points: np.ndarray, window: int = 9) -> np.ndarray:
    """(3,) white-noise std per axis of a keypoint recording (T, N, 3), averaged over keypoints.

    The residual of a local quadratic fit (Savitzky-Golay, `window` frames) keeps the noise and
    drops the motion; a fit of a white sequence keeps the share h0 (its centre coefficient) of the
    noise, so the residual's std is divided by sqrt(1 - h0).
    """
    from scipy.signal import savgol_coeffs, savgol_filter

    points = np.asarray(points, dtype=float)
    resid = points - savgol_filter(points, window, 2, axis=0)
    h0 = savgol_coeffs(window, 2)[window // 2]
    return resid.std(axis=(0, 1)) / np.sqrt(1.0 - h0)
