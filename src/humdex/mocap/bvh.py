"""BVH motion files: a parser, forward kinematics over all frames at once, and HumanMotion output.

Conventions (what `Bvh.forward_kinematics` and `load_bvh_motion` return):

- A joint's local transform is its translation (the OFFSET, with any position channels on that
  joint *replacing* the matching OFFSET components, as BVH exporters write them) followed by its
  rotation channels composed in the order they are listed (intrinsic Euler: "Zrotation Yrotation
  Xrotation" means R = Rz @ Ry @ Rx). Angles are degrees in the file.
- Output is the humdex world: Z-up, right-handed, metres. The source's up axis (Y or Z) is turned
  onto +Z by a proper rotation C: for Y-up sources (x, y, z) -> (z, x, y), so a character facing the
  BVH convention's +Z faces +X (the robot's forward); Z-up sources are left as they are.
- Orientations are global rotations with the joint's local axes converted as well
  (R_world = C R_source C^T), returned as unit quaternions (w, x, y, z) with w >= 0. The zero-rotation
  pose of the skeleton therefore has identity orientations on every joint, and a rest-pose offset
  computed by a consumer is the same whatever the source's up axis or units.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humdex.errors import ParseError, SkeletonError
from humdex.frames import CANONICAL_JOINTS, HumanFrame, HumanMotion
from humdex.geometry import axis_rotation, matrix_to_quat
from humdex.mocap.skeletons import Profile, detect_profile, load_profile, resolve_profile

#: Metres per source unit for the `units=` argument of `load_bvh_motion`.
#: "cmu" is the CMU database's ASF scale (1/0.45 inch), which its BVH conversions keep.
UNIT_SCALES: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    "cmu": 0.0254 / 0.45,
}

#: Height a human skeleton is assumed to have when units are detected (metres).
TYPICAL_HEIGHT_M = 1.7

_ROTATION_CHANNELS = {"Xrotation": 0, "Yrotation": 1, "Zrotation": 2}
_POSITION_CHANNELS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
#: Plausible Frame Time range: 10 kHz down to 0.1 Hz (a 1e-300 s frame time gave NaN motion).
MIN_FRAME_TIME_S, MAX_FRAME_TIME_S = 1e-4, 10.0
#: Largest |value| accepted in OFFSET and channel data: 10 km in cm, or a million degrees.
MAX_ABS_VALUE = 1e6
#: Deepest JOINT nesting accepted (the parser recurses once per level).
MAX_JOINT_DEPTH = 256

#: Source-to-humdex axis rotations, by source up axis (rows: humdex x, y, z).
_UP_TO_ZUP: dict[str, np.ndarray] = {
    "y": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "z": np.eye(3),
}


@dataclass
class Bvh:
    """A parsed BVH file, in the file's own units and axes.

    `channels[j]` lists joint j's channel names in file order; its values are the columns
    `motion[:, channel_start[j] : channel_start[j] + len(channels[j])]`. End Sites are kept apart
    (`end_sites`: (parent joint index, offset)) because they carry no motion.
    """

    path: str
    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    channel_start: np.ndarray
    frame_time: float
    motion: np.ndarray
    end_sites: list[tuple[int, np.ndarray]]

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])

    def index(self, name: str) -> int:
        return self.names.index(name)

    def local_translations(self) -> np.ndarray:
        """(T, J, 3) local translations: OFFSET with position channels replacing their axes."""
        t = np.broadcast_to(self.offsets, (self.num_frames, *self.offsets.shape)).copy()
        for j, chans in enumerate(self.channels):
            for k, name in enumerate(chans):
                axis = _POSITION_CHANNELS.get(name)
                if axis is not None:
                    t[:, j, axis] = self.motion[:, self.channel_start[j] + k]
        return t

    def local_rotations(self) -> np.ndarray:
        """(T, J, 3, 3) local rotation matrices, channels composed in file order (intrinsic)."""
        T, J = self.num_frames, len(self.names)
        out = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
        for j, chans in enumerate(self.channels):
            rot = None
            for k, name in enumerate(chans):
                axis = _ROTATION_CHANNELS.get(name)
                if axis is None:
                    continue
                step = axis_rotation(axis, np.radians(self.motion[:, self.channel_start[j] + k]))
                rot = step if rot is None else rot @ step
            if rot is not None:
                out[:, j] = rot
        return out

    def forward_kinematics(
        self,
        frames: slice | np.ndarray | None = None,
        *,
        units: str | float = "auto",
        up: str = "auto",
        zero_rotation: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Global joint positions (T, J, 3) and orientations (T, J, 4, wxyz) in humdex's world.

        `units` and `up` are as for `load_bvh_motion` (detected by default; without a known
        skeleton the up axis defaults to BVH's usual Y); `units=1, up="z"` keeps the file's own
        units and axes. `frames` selects a subset of frames. `zero_rotation=True` gives the rest
        pose instead: one frame with every rotation zero and every translation its OFFSET.
        """
        scale = resolve_units(units, self)
        positions, rotations = self.global_transforms(frames, zero_rotation=zero_rotation)
        return to_world(positions, rotations, scale, resolve_up(up, self))

    def global_transforms(
        self, frames: slice | np.ndarray | None = None, *, zero_rotation: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Global positions (T, J, 3) and rotation matrices (T, J, 3, 3) in the file's units/axes."""
        if zero_rotation:
            local_t = self.offsets[None].copy()
            local_r = np.broadcast_to(np.eye(3), (1, len(self.names), 3, 3))
        else:
            sub = self if frames is None else self._subset(frames)
            local_t, local_r = sub.local_translations(), sub.local_rotations()
        T, J = local_t.shape[:2]
        pos = np.empty((T, J, 3))
        rot = np.empty((T, J, 3, 3))
        for j in range(J):  # parents precede children: one batched product per joint
            p = self.parents[j]
            if p < 0:
                pos[:, j] = local_t[:, j]
                rot[:, j] = local_r[:, j]
            else:
                pos[:, j] = pos[:, p] + np.einsum("tab,tb->ta", rot[:, p], local_t[:, j])
                rot[:, j] = rot[:, p] @ local_r[:, j]
        return pos, rot

    def _subset(self, frames: slice | np.ndarray) -> Bvh:
        return Bvh(
            self.path,
            self.names,
            self.parents,
            self.offsets,
            self.channels,
            self.channel_start,
            self.frame_time,
            self.motion[frames],
            self.end_sites,
        )


def to_world(positions: np.ndarray, rotations: np.ndarray, scale: float, up: str):
    """File-frame positions (..., 3) and rotation matrices (..., 3, 3) to humdex's Z-up metres:
    (scale C p, quaternion of C R C^T), C turning the source's `up` axis onto +Z."""
    conv = _UP_TO_ZUP[_check_up(up)]
    return scale * positions @ conv.T, matrix_to_quat(conv @ rotations @ conv.T)


def _check_up(up: str) -> str:
    key = up.lower()
    if key not in _UP_TO_ZUP:
        raise ParseError(f"unknown up axis {up!r}: expected 'y', 'z' or 'auto'")
    return key


class _Lines:
    """The file's lines with 1-based numbers, skipping blank ones, for error messages."""

    def __init__(self, path: str, lines: list[str]):
        self.name = Path(path).name
        self.lines = lines
        self.i = 0

    def error(self, lineno: int, message: str) -> ParseError:
        return ParseError(f"{self.name}:{lineno}: {message}")

    def next(self, expected: str) -> tuple[int, list[str], str]:
        """Next non-blank line: (line number, tokens, stripped text); EOF is an error."""
        while self.i < len(self.lines):
            text = self.lines[self.i].strip()
            self.i += 1
            if text:
                return self.i, text.split(), text
        raise self.error(len(self.lines), f"unexpected end of file, expected {expected}")


class _Parser:
    """Recursive-descent reader of the hierarchy, then the MOTION block in bulk."""

    def __init__(self, path: str, text: str):
        self.path = path
        self.src = _Lines(path, text.splitlines())
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[np.ndarray] = []
        self.channels: list[tuple[str, ...]] = []
        self.end_sites: list[tuple[int, np.ndarray]] = []

    def parse(self) -> Bvh:
        src = self.src
        lineno, tokens, _ = src.next("'HIERARCHY'")
        if tokens != ["HIERARCHY"]:
            raise src.error(lineno, f"expected 'HIERARCHY', got {tokens[0]!r}")
        lineno, tokens, text = src.next("'ROOT'")
        if tokens[0] != "ROOT":
            raise src.error(lineno, f"expected 'ROOT', got {tokens[0]!r}")
        while True:
            self._joint(lineno, text, parent=-1)
            lineno, tokens, text = src.next("'MOTION'")
            if tokens[0] != "ROOT":  # several hierarchies in one file are allowed
                break
        if tokens != ["MOTION"]:
            raise src.error(lineno, f"expected 'MOTION' after the hierarchy, got {tokens[0]!r}")
        num_frames = self._header_value("Frames:", int)
        frame_time = self._header_value("Frame Time:", float)
        if not MIN_FRAME_TIME_S <= frame_time <= MAX_FRAME_TIME_S:  # NaN fails too
            raise src.error(
                src.i,
                f"expected a Frame Time in seconds from {MIN_FRAME_TIME_S:g} to "
                f"{MAX_FRAME_TIME_S:g} (1/fps), got {frame_time}",
            )
        counts = [len(c) for c in self.channels]
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
        motion = self._motion(num_frames, int(sum(counts)))
        return Bvh(
            self.path,
            self.names,
            np.array(self.parents, dtype=int),
            np.array(self.offsets, dtype=float).reshape(-1, 3),
            self.channels,
            starts,
            frame_time,
            motion,
            self.end_sites,
        )

    def _name(self, lineno: int, text: str, keyword: str) -> tuple[str, bool]:
        """The joint name after ROOT/JOINT (may contain spaces or ':'); True if '{' follows on the line."""
        rest = text[len(keyword) :].strip()
        brace = rest.endswith("{")
        if brace:
            rest = rest[:-1].strip()
        if not rest:
            raise self.src.error(lineno, f"expected a joint name after {keyword}")
        return rest, brace

    def _open(self, brace_on_line: bool, what: str) -> None:
        if brace_on_line:
            return
        lineno, tokens, _ = self.src.next(f"'{{' after {what}")
        if tokens[0] != "{":
            raise self.src.error(lineno, f"expected '{{' after {what}, got {tokens[0]!r}")

    def _offset(self, what: str) -> np.ndarray:
        lineno, tokens, _ = self.src.next(f"OFFSET of {what}")
        if tokens[0] != "OFFSET":
            raise self.src.error(lineno, f"expected OFFSET of {what}, got {tokens[0]!r}")
        if len(tokens) != 4:
            raise self.src.error(lineno, f"expected 3 numbers after OFFSET, got {len(tokens) - 1}")
        try:
            values = np.array([float(v) for v in tokens[1:]])
        except ValueError:
            got = " ".join(tokens[1:])
            raise self.src.error(lineno, f"expected 3 numbers after OFFSET, got {got!r}") from None
        if not np.isfinite(values).all():
            raise self.src.error(lineno, "expected finite numbers after OFFSET")
        if np.abs(values).max() > MAX_ABS_VALUE:
            raise self.src.error(
                lineno,
                f"expected OFFSET values within ±{MAX_ABS_VALUE:g} "
                f"(file units), got {np.abs(values).max():g}",
            )
        return values

    def _channels(self, lineno: int, tokens: list[str]) -> tuple[str, ...]:
        try:
            count = int(tokens[1]) if len(tokens) > 1 else -1
        except ValueError:
            count = -1
        if count < 0:
            raise self.src.error(lineno, "expected a channel count after CHANNELS")
        names = tuple(tokens[2:])
        if len(names) != count:
            raise self.src.error(
                lineno, f"expected {count} channel names after 'CHANNELS {count}', got {len(names)}"
            )
        for n in names:
            if n not in _ROTATION_CHANNELS and n not in _POSITION_CHANNELS:
                raise self.src.error(
                    lineno, f"expected a channel name (X/Y/Z position or rotation), got {n!r}"
                )
        if len(set(names)) != len(names):
            raise self.src.error(lineno, "expected each channel at most once")
        return names

    def _joint(self, lineno: int, text: str, parent: int, depth: int = 0) -> None:
        keyword = text.split()[0]
        if depth > MAX_JOINT_DEPTH:
            raise self.src.error(
                lineno,
                f"expected at most {MAX_JOINT_DEPTH} nested JOINT levels "
                "(a human skeleton has a few dozen)",
            )
        name, brace = self._name(lineno, text, keyword)
        self._open(brace, f"{keyword} name")
        index = len(self.names)
        self.names.append(name)
        self.parents.append(parent)
        self.offsets.append(self._offset(f"joint {name!r}"))
        self.channels.append(())
        while True:
            lineno, tokens, text = self.src.next(
                f"CHANNELS, JOINT, End Site or '}}' in joint {name!r}"
            )
            head = tokens[0]
            if head == "CHANNELS":
                if self.channels[index]:
                    raise self.src.error(lineno, f"expected one CHANNELS line in joint {name!r}")
                self.channels[index] = self._channels(lineno, tokens)
            elif head == "JOINT":
                self._joint(lineno, text, index, depth + 1)
            elif head == "End":
                self._end_site(lineno, tokens, index)
            elif head == "}":
                return
            else:
                raise self.src.error(
                    lineno,
                    f"expected CHANNELS, JOINT, End Site or '}}' in joint {name!r}, got {head!r}",
                )

    def _end_site(self, lineno: int, tokens: list[str], parent: int) -> None:
        brace = tokens[-1] == "{"
        if tokens[:2] != ["End", "Site"]:
            raise self.src.error(lineno, f"expected 'End Site', got {' '.join(tokens)!r}")
        self._open(brace and len(tokens) == 3, "End Site")
        offset = self._offset("End Site")
        lineno, tokens, _ = self.src.next("'}' closing End Site")
        if tokens[0] != "}":
            raise self.src.error(lineno, f"expected '}}' closing End Site, got {tokens[0]!r}")
        self.end_sites.append((parent, offset))

    def _header_value(self, label: str, kind: type):
        lineno, _tokens, text = self.src.next(f"'{label}'")
        if not text.startswith(label):
            raise self.src.error(lineno, f"expected '{label}', got {text[:30]!r}")
        value = text[len(label) :].strip()
        try:
            return kind(value)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise self.src.error(
                lineno, f"expected {what} after '{label}', got {value!r}"
            ) from None

    def _motion(self, num_frames: int, num_channels: int) -> np.ndarray:
        """Frame lines as a (T, C) array; the fast path converts all values in one call."""
        src = self.src
        first = src.i  # index of the first line after 'Frame Time'
        rows = [
            (n, line) for n, line in enumerate(src.lines[first:], start=first + 1) if line.strip()
        ]
        if len(rows) < num_frames:
            last = rows[-1][0] if rows else first
            raise src.error(
                last,
                f"truncated MOTION data: expected {num_frames} frames as "
                f"'Frames:' says, got {len(rows)}",
            )
        if len(rows) > num_frames:
            raise src.error(
                rows[num_frames][0],
                f"expected {num_frames} frames as 'Frames:' says, found {len(rows)} frame lines",
            )
        if num_frames == 0:
            return np.zeros((0, num_channels))
        tokens = [line.split() for _, line in rows]
        lengths = np.fromiter(map(len, tokens), dtype=int, count=len(tokens))
        bad = np.flatnonzero(lengths != num_channels)
        if bad.size:
            n = int(bad[0])
            raise src.error(
                rows[n][0], f"expected {num_channels} values on frame {n + 1}, got {lengths[n]}"
            )
        try:
            motion = np.fromiter(
                map(float, itertools.chain.from_iterable(tokens)),
                dtype=float,
                count=num_frames * num_channels,
            )
        except ValueError:
            for (lineno, _), line_tokens in zip(rows, tokens, strict=True):
                for tok in line_tokens:
                    try:
                        float(tok)
                    except ValueError:
                        raise src.error(lineno, f"expected a number, got {tok!r}") from None
            raise
        motion = motion.reshape(num_frames, num_channels)
        if not np.isfinite(motion).all():
            r = int(np.flatnonzero(~np.isfinite(motion).all(axis=1))[0])
            raise src.error(rows[r][0], "expected finite numbers, got NaN or infinity")
        huge = np.abs(motion) > MAX_ABS_VALUE
        if huge.any():
            r, c = (int(v[0]) for v in np.nonzero(huge))
            raise src.error(
                rows[r][0],
                f"expected channel values within ±{MAX_ABS_VALUE:g} "
                f"(file units; degrees for rotations), got {motion[r, c]:g}",
            )
        return motion


def read_bvh(path: str | Path) -> Bvh:
    """Parse a BVH file (any whitespace or line endings); errors name the file and line."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ParseError(f"{path}: cannot read BVH file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    if not text.strip():
        raise ParseError(f"{path.name}:1: expected 'HIERARCHY', got an empty file")
    return _Parser(str(path), text).parse()


# ----------------------------------------------------------------------------------------------
# Units, up axis and HumanMotion


def _reference_poses(bvh: Bvh) -> list[np.ndarray]:
    """Joint positions (file units and axes) in the rest pose and in frame 0.

    Both are used because some exporters' zero pose is not a human stance (Bandai-Namco's bones
    all point along their local x), while frame 0 of a capture almost always is one.
    """
    poses = [bvh.global_transforms(zero_rotation=True)[0][0]]
    if bvh.num_frames:
        poses.append(bvh.global_transforms(slice(0, 1))[0][0])
    return poses


def _body_axis(bvh: Bvh, mapping: dict[str, str], pose: np.ndarray) -> np.ndarray:
    """Vector from the mean of the ankles to the head (or the highest mapped upper-body joint)."""
    top = next(mapping[j] for j in ("head", "neck", "chest", "left_shoulder") if j in mapping)
    if top == mapping.get("left_shoulder"):
        upper = 0.5 * (pose[bvh.index(top)] + pose[bvh.index(mapping["right_shoulder"])])
    else:
        upper = pose[bvh.index(top)]
    feet = 0.5 * (pose[bvh.index(mapping["left_ankle"])] + pose[bvh.index(mapping["right_ankle"])])
    return upper - feet


def detect_up_axis(bvh: Bvh, mapping: dict[str, str]) -> str:
    """'y' or 'z': the axis the feet-to-head direction follows best in the rest pose and frame 0.

    `mapping` is {canonical: source joint} from a skeleton profile (it names the head and ankles).
    """
    score = np.zeros(3)
    for pose in _reference_poses(bvh):
        axis = _body_axis(bvh, mapping, pose)
        score += axis / (np.linalg.norm(axis) or 1.0)
    return "z" if score[2] > score[1] else "y"


def detect_scale(bvh: Bvh) -> float:
    """Metres per file unit: the UNIT_SCALES entry that makes the body closest to 1.7 m in size.

    The size is the largest extent of the rest pose or frame 0 along any axis (height standing,
    arm span in a T-pose, leg-to-leg in Bandai's zero pose), so a wrong up axis does not matter.
    """
    size = max(float(np.ptp(pose, axis=0).max()) for pose in _reference_poses(bvh))
    if size <= 0:
        return 1.0
    return min(UNIT_SCALES.values(), key=lambda s: abs(math.log(s * size / TYPICAL_HEIGHT_M)))


def resolve_units(units: str | float, bvh: Bvh) -> float:
    """Metres per file unit for `units` ("auto", a UNIT_SCALES name or a number)."""
    if isinstance(units, (int, float)) and not isinstance(units, bool):
        if not (units > 0 and math.isfinite(units)):
            raise ParseError(f"units must be a positive scale in metres per unit, got {units}")
        return float(units)
    key = str(units).lower()
    if key == "auto":
        return detect_scale(bvh)
    if key in ("meter", "meters", "metre", "metres"):
        key = "m"
    if key in ("in", "inches"):
        key = "inch"
    if key not in UNIT_SCALES:
        raise ParseError(
            f"unknown units {units!r}: expected auto, {', '.join(UNIT_SCALES)} or a number"
        )
    return UNIT_SCALES[key]


def resolve_up(up: str, bvh: Bvh, mapping: dict[str, str] | None = None) -> str:
    """The source's up axis for `up` ("auto", "y" or "z").

    Detection needs the head and ankles: from `mapping`, else from the detected profile; a
    skeleton no profile knows gets BVH's customary Y.
    """
    key = str(up).lower()
    if key != "auto":
        return _check_up(key)
    if mapping is None:
        try:
            mapping = detect_profile(bvh.names).resolve(bvh.names)
        except SkeletonError:
            return "y"
    return detect_up_axis(bvh, mapping)


def load_bvh_motion(
    path: str | Path,
    profile: str | Path | Profile = "auto",
    units: str | float = "auto",
    up: str = "auto",
) -> HumanMotion:
    """A BVH file as a HumanMotion of the canonical joints, Z-up metres, timestamps from Frame Time.

    `profile` is a name from humdex.mocap.skeletons.PROFILES, "auto" (detected from the joint
    names), a YAML mapping file or a Profile; `units` is "auto", "m", "cm", "mm", "inch", "cmu"
    or metres per unit; `up` is "auto", "y" or "z". `rest` holds the zero-rotation pose (root at
    its OFFSET), converted the same way. Missing optional joints are NaN with present False.
    """
    bvh = read_bvh(path)
    if isinstance(profile, Profile):
        chosen = resolve_profile(bvh.names, profile)
    else:
        chosen = resolve_profile(
            bvh.names, None if str(profile) == "auto" else load_profile(profile)
        )
    mapping = chosen.resolve(bvh.names)
    up_axis = resolve_up(up, bvh, mapping)
    scale = resolve_units(units, bvh)
    rows = np.array([bvh.index(mapping[j]) if j in mapping else -1 for j in CANONICAL_JOINTS])
    present = rows >= 0
    out_pos, out_quat = _canonical_pose(bvh.global_transforms(), rows, scale, up_axis)
    rest_p, rest_q = _canonical_pose(
        bvh.global_transforms(zero_rotation=True), rows, scale, up_axis
    )
    motion = HumanMotion(
        timestamps=np.arange(bvh.num_frames) * bvh.frame_time,
        positions=out_pos,
        quaternions=out_quat,
        present=present,
        source=f"bvh:{Path(path).name}:{chosen.name}",
        rest=HumanFrame(0.0, rest_p[0], rest_q[0], present),
    )
    return motion


def _canonical_pose(
    transforms: tuple[np.ndarray, np.ndarray], rows: np.ndarray, scale: float, up: str
) -> tuple[np.ndarray, np.ndarray]:
    """Canonical-joint arrays (T, J, 3), (T, J, 4) from file-frame transforms; NaN where absent."""
    pos, rot = transforms
    present = rows >= 0
    out_p = np.full((pos.shape[0], len(rows), 3), np.nan)
    out_q = np.full((pos.shape[0], len(rows), 4), np.nan)
    out_p[:, present], out_q[:, present] = to_world(
        pos[:, rows[present]], rot[:, rows[present]], scale, up
    )
    return out_p, out_q


__all__ = [
    "UNIT_SCALES",
    "Bvh",
    "detect_scale",
    "detect_up_axis",
    "load_bvh_motion",
    "read_bvh",
    "to_world",
]
