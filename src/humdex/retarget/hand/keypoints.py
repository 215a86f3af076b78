"""Glove and hand-tracking conventions: any supported keypoint format -> five fingertips in ONE
wrist frame.

The wrist frame (computed by `wrist_frame`, the only place it is defined, used both to build
training data and at run time):

- origin at the wrist point;
- +z from the wrist toward the middle-finger MCP (toward the fingers);
- +y toward the thumb on a right hand: the component of (index MCP - little MCP) orthogonal to z;
  mirrored on a left hand, where +y points toward the little finger;
- +x = y cross z: out of the palm, the side the fingers flex to (right-handed frame on both sides).

It coincides with the Wuji palm-link frame (humdex.assets.wuji: +z to the fingertips, +y to the
thumb on the right, mirrored on the left, +x to where the fingers flex), with the human wrist point
at the palm-link origin, so fingertip targets and robot fingertips live in the same frame
(`WUJI_PALM_IN_WRIST` is the identity). Source coordinates must be right-handed.

Formats (`HAND_FORMATS` in humdex.frames), each an (N, 3) point list per frame:

- ``mediapipe21``: 0 wrist; 1-4 thumb CMC, MCP, IP, tip; 5-8 index MCP, PIP, DIP, tip; 9-12
  middle; 13-16 ring; 17-20 little.
- ``openxr26``: XR_EXT_hand_tracking order, what HumDex's `hand_tracking_*` messages carry:
  0 Palm, 1 Wrist, 2-5 Thumb Metacarpal, Proximal, Distal, Tip, 6-10 Index Metacarpal, Proximal,
  Intermediate, Distal, Tip, 11-15 Middle, 16-20 Ring, 21-25 Little (`openxr26_from_message`).
- ``manus25``: Manus SDK raw skeleton of one hand: 0 hand root (wrist), 1-4 thumb metacarpal,
  proximal, distal, tip, then index, middle, ring, pinky with five nodes each (metacarpal,
  proximal, intermediate, distal, tip). This is the order that the public Manus-SDK ZMQ bridges
  (the LEAP-hand/Bidex ones, which this port-8000 CSV format comes from) document: "thumb to
  pinky, palm out to fingertip". Their authors warn that the Windows SDK orders joints
  differently; that, and the order on a real glove, could not be checked here.
- ``vdhand20``: VDHand joint chains, assumed as 5 fingers (thumb first) x 4 points from proximal
  to distal (thumb: CM base, CM, MP, IP; fingers: metacarpal base, MP, PIP, DIP), no fingertip and
  no wrist: the tip is extrapolated from the last segment by `VDHAND_TIP_EXTENSION` of its length,
  the wrist is the mean of the four finger bases.
- ``fingertips5``: the five fingertips (thumb first) already in the wrist frame (pass-through).

Every function accepts one frame (N, 3) or a sequence (T, N, 3). Non-finite input gives
non-finite output in that frame (callers hold the last good output); bad shapes and unknown
formats raise a `ParseError` with one line.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from humdex.errors import ParseError
from humdex.frames import HAND_FORMATS, HandKeypoints

SIDES = ("left", "right")

#: Number of points per frame of each format.
FORMAT_SIZES: dict[str, int] = {
    "mediapipe21": 21,
    "openxr26": 26,
    "manus25": 25,
    "vdhand20": 20,
    "fingertips5": 5,
}
assert set(FORMAT_SIZES) == set(HAND_FORMATS)

#: Fingertip point indices (thumb, index, middle, ring, little) of the formats that carry tips.
FINGERTIP_INDICES: dict[str, tuple[int, ...]] = {
    "mediapipe21": (4, 8, 12, 16, 20),
    "openxr26": (5, 10, 15, 20, 25),
    "manus25": (4, 9, 14, 19, 24),
    "fingertips5": (0, 1, 2, 3, 4),
}
#: Palm point indices (wrist, index MCP, middle MCP, little MCP) used by `wrist_frame`.
PALM_INDICES: dict[str, tuple[int, int, int, int]] = {
    "mediapipe21": (0, 5, 9, 17),
    "openxr26": (1, 7, 12, 22),
    "manus25": (0, 6, 11, 21),
}

_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Little")
#: OpenXR joint names without the "<Side>Hand" prefix, in XR_EXT_hand_tracking order.
OPENXR26_JOINTS: tuple[str, ...] = (
    "Palm",
    "Wrist",
    "ThumbMetacarpal",
    "ThumbProximal",
    "ThumbDistal",
    "ThumbTip",
    *(
        f"{f}{part}"
        for f in _FINGERS[1:]
        for part in ("Metacarpal", "Proximal", "Intermediate", "Distal", "Tip")
    ),
)
#: Fraction of the last VDHand segment added beyond its last joint to reach the fingertip
#: (distal phalanx about 0.8 of the middle one; for the thumb, of the proximal one).
VDHAND_TIP_EXTENSION = 0.8

#: The Wuji palm-link frame expressed in the wrist frame (4x4): the same frame.
WUJI_PALM_IN_WRIST = np.eye(4)


def _check_side(side: str) -> str:
    if side not in SIDES:
        raise ParseError(f"hand side must be 'left' or 'right', got {side!r}")
    return side


def _as_points(points, format: str) -> np.ndarray:
    if format not in FORMAT_SIZES:
        raise ParseError(
            f"unknown hand keypoint format {format!r}; expected one of {', '.join(HAND_FORMATS)}"
        )
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ParseError(
            f"{format} keypoints must be numbers, got {type(points).__name__}"
        ) from None
    n = FORMAT_SIZES[format]
    if arr.ndim not in (2, 3) or arr.shape[-2:] != (n, 3):
        raise ParseError(f"{format} keypoints need shape ({n}, 3) or (T, {n}, 3), got {arr.shape}")
    return arr


def _unit(v: np.ndarray) -> np.ndarray:
    """v / |v| along the last axis; NaN where |v| <= 1e-9. (Plain ufuncs: np.linalg.norm and
    np.errstate cost more than the arithmetic on one frame, which teleop converts at 100 Hz.)"""
    norm = np.sqrt((v * v).sum(axis=-1, keepdims=True))
    return np.divide(v, norm, out=np.full(v.shape, np.nan), where=norm > 1e-9)


_ROLL1, _ROLL2 = [1, 2, 0], [2, 0, 1]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b along the last axis (np.cross is several times slower on a single vector)."""
    return a[..., _ROLL1] * b[..., _ROLL2] - a[..., _ROLL2] * b[..., _ROLL1]


def wrist_frame(
    wrist, index_mcp, middle_mcp, little_mcp, side: str
) -> tuple[np.ndarray, np.ndarray]:
    """The wrist frame from four palm points (each (..., 3)): origin (..., 3), rotation (..., 3, 3).

    The rotation's columns are the frame's x, y, z axes in source coordinates, so a point p in
    the wrist frame is `(p - origin) @ rotation`. Degenerate palms give NaN.
    """
    _check_side(side)
    wrist = np.asarray(wrist, dtype=float)
    z = _unit(np.asarray(middle_mcp, dtype=float) - wrist)
    across = np.asarray(index_mcp, dtype=float) - np.asarray(little_mcp, dtype=float)
    if side == "left":
        across = -across
    y = _unit(across - np.sum(across * z, axis=-1, keepdims=True) * z)
    x = _cross(y, z)
    return wrist, np.stack([x, y, z], axis=-1)


def to_wrist_frame(points, origin, rotation) -> np.ndarray:
    """Express points (..., N, 3) in the frame (origin (..., 3), rotation (..., 3, 3))."""
    return (np.asarray(points, dtype=float) - origin[..., None, :]) @ rotation


def palm_points(points, format: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(wrist, index MCP, middle MCP, little MCP) of keypoints in `format`, each (..., 3)."""
    arr = _as_points(points, format)
    if format == "fingertips5":
        raise ParseError("fingertips5 carries no palm points: it is already in the wrist frame")
    if format == "vdhand20":
        chains = arr.reshape((*arr.shape[:-2], 5, 4, 3))
        return (
            chains[..., 1:, 0, :].mean(axis=-2),
            chains[..., 1, 1, :],
            chains[..., 2, 1, :],
            chains[..., 4, 1, :],
        )
    w, i, m, little = PALM_INDICES[format]
    return arr[..., w, :], arr[..., i, :], arr[..., m, :], arr[..., little, :]


def fingertips(points, format: str) -> np.ndarray:
    """The five fingertips (..., 5, 3) in the source coordinates (VDHand: extrapolated)."""
    arr = _as_points(points, format)
    if format == "vdhand20":
        chains = arr.reshape((*arr.shape[:-2], 5, 4, 3))
        last, before = chains[..., 3, :], chains[..., 2, :]
        return last + VDHAND_TIP_EXTENSION * (last - before)
    return arr[..., list(FINGERTIP_INDICES[format]), :]


def fingertips_in_wrist(points, format: str, side: str) -> np.ndarray:
    """Fingertips (..., 5, 3) in the wrist frame (see module docstring) from keypoints in `format`."""
    _check_side(side)
    tips = fingertips(points, format)
    if format == "fingertips5":
        return tips.copy()
    origin, rotation = wrist_frame(*palm_points(points, format), side)
    return to_wrist_frame(tips, origin, rotation)


#: Median wrist-to-fingertip distance of a human hand, metres (a child's to a large adult's).
HUMAN_TIP_REACH_M = (0.04, 0.35)


def check_metres(tips_in_wrist: np.ndarray, where: str) -> None:
    """Refuse fingertips that are not a human hand in metres: a glove SDK giving millimetres
    (or centimetres) would otherwise become joint angles that are silently wrong."""
    from humdex.errors import ParseError

    with np.errstate(all="ignore"):  # 1e200 squared overflows to inf: still refused below
        reach = np.linalg.norm(np.asarray(tips_in_wrist, dtype=np.float64), axis=-1)
    reach = reach[np.isfinite(reach)]
    if reach.size == 0:
        return
    median = float(np.median(reach))
    low, high = HUMAN_TIP_REACH_M
    if low <= median <= high:
        return
    guess = next(
        (
            f"; it looks like {unit}: divide by {factor}"
            for unit, factor in (("millimetres", 1000), ("centimetres", 100))
            if low <= median / factor <= high
        ),
        "",
    )
    raise ParseError(
        f"{where}: fingertips lie {median:.4g} from the wrist (median); expected "
        f"keypoints in metres, {low:g} to {high:g} for a human hand{guess}"
    )


def keypoints_in_wrist(points, format: str, side: str) -> np.ndarray:
    """All points (..., N, 3) of `format` in the wrist frame (for plots and hand-size estimates)."""
    _check_side(side)
    arr = _as_points(points, format)
    if format == "fingertips5":
        return arr.copy()
    origin, rotation = wrist_frame(*palm_points(arr, format), side)
    return to_wrist_frame(arr, origin, rotation)


def fingertips_from_keypoints(hand: HandKeypoints) -> np.ndarray:
    """Fingertips (5, 3) in the wrist frame of one `HandKeypoints` sample."""
    return fingertips_in_wrist(hand.points, hand.format, hand.side)


def openxr26_from_message(message: Mapping, side: str) -> np.ndarray:
    """The 26 joint positions (26, 3) of a HumDex `hand_tracking_<side>` message.

    The message maps "<Side>Hand<Joint>" to [[x, y, z], [qw, qx, qy, qz]] (HumDex's OpenXR hand-tracking message).
    """
    prefix = f"{_check_side(side).capitalize()}Hand"
    if not isinstance(message, Mapping):
        raise ParseError(
            f"hand tracking message must be a JSON object, got {type(message).__name__}"
        )
    out = np.empty((26, 3))
    for i, joint in enumerate(OPENXR26_JOINTS):
        value = message.get(prefix + joint)
        try:
            out[i] = np.asarray(value[0], dtype=float)
        except (TypeError, ValueError, IndexError):
            raise ParseError(
                f"hand tracking message: {prefix + joint} missing or not [[x, y, z], quat]"
            ) from None
    return out
