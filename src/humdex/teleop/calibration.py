"""The T-pose calibration step at the start of a session, saved to a file and reusable.

The operator stands in a T-pose for a moment; the frames are averaged into one rest pose, from
which the operator's height and bone lengths are measured. The body retargeter calibrates its
rotation offsets and limb scales on that rest pose, and sources that stream local rotations
(VMC) take their bone lengths from it. Saving it means the next session can skip the T-pose.
File format: JSON (positions/quaternions per canonical joint, height, bone lengths).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humdex.errors import ConfigError, SkeletonError
from humdex.frames import CANONICAL_JOINTS, JOINT_INDEX, HumanFrame
from humdex.mocap.base import MocapSource
from humdex.mocap.body_model import Skeleton, bone_lengths, rest_offsets_from_positions

FORMAT = "humdex-tpose-calibration/1"


class CalibrationError(SkeletonError):
    """The operator was not in a usable T-pose, or a calibration file is unusable."""


@dataclass
class TPoseCalibration:
    rest: HumanFrame
    height_m: float
    bone_lengths: dict[str, float]

    @classmethod
    def from_frame(cls, rest: HumanFrame) -> TPoseCalibration:
        check_tpose(rest)
        p = rest.positions
        feet = min(p[JOINT_INDEX["left_ankle"], 2], p[JOINT_INDEX["right_ankle"], 2])
        # head joint to ankle is about 86 % of standing height (average proportions)
        height = (
            float((p[JOINT_INDEX["head"], 2] - feet) / 0.86)
            if rest.present[JOINT_INDEX["head"]]
            else float((p[JOINT_INDEX["pelvis"], 2] - feet) / 0.51)
        )
        offsets = rest_offsets_from_positions(np.where(rest.present[:, None], p, 0.0))
        lengths = {k: v for k, v in bone_lengths(offsets).items() if rest.present[JOINT_INDEX[k]]}
        return cls(rest, height, lengths)

    def skeleton(self) -> Skeleton:
        """A skeleton with the operator's measured bones (missing joints from the height)."""
        measured = rest_offsets_from_positions(self.rest.positions)
        fallback = Skeleton.from_height(self.height_m).offsets
        ok = self.rest.present.copy()
        return Skeleton(np.where(ok[:, None] & np.isfinite(measured), measured, fallback))

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        data = {
            "format": FORMAT,
            "height_m": self.height_m,
            "bone_lengths": self.bone_lengths,
            "joints": {
                name: {
                    "position": self.rest.positions[i].tolist(),
                    "quaternion": self.rest.quaternions[i].tolist(),
                }
                for i, name in enumerate(CANONICAL_JOINTS)
                if self.rest.present[i]
            },
        }
        path.write_text(json.dumps(data, indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path) -> TPoseCalibration:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"calibration file not found: {path}")
        try:
            data = json.loads(path.read_text())
            if data.get("format") != FORMAT:
                raise ValueError(f"format is {data.get('format')!r}, expected {FORMAT}")
            n = len(CANONICAL_JOINTS)
            pos = np.full((n, 3), np.nan)
            quat = np.full((n, 4), np.nan)
            present = np.zeros(n, dtype=bool)
            for name, joint in data["joints"].items():
                i = JOINT_INDEX[name]
                pos[i], quat[i], present[i] = joint["position"], joint["quaternion"], True
            rest = HumanFrame(0.0, pos, quat, present)
        except (ValueError, KeyError, TypeError) as exc:
            raise CalibrationError(f"{path}: not a humdex calibration file ({exc})") from exc
        return cls.from_frame(rest)


def check_tpose(frame: HumanFrame, tolerance_m: float = 0.15) -> None:
    """One clear error unless the arms are spread roughly horizontally (a usable T-pose)."""
    if not frame.is_finite():
        raise CalibrationError("calibration frame has non-finite values")
    for side in ("left", "right"):
        names = [f"{side}_shoulder", f"{side}_wrist"]
        if not all(frame.present[JOINT_INDEX[n]] for n in names):
            raise CalibrationError(f"calibration needs the {side} shoulder and wrist")
        shoulder, wrist = (frame.position(n) for n in names)
        reach = np.linalg.norm(wrist - shoulder)
        if abs(wrist[2] - shoulder[2]) > tolerance_m or reach < 0.3:
            raise CalibrationError(
                f"not a T-pose: the {side} wrist is {wrist[2] - shoulder[2]:+.2f} m from shoulder "
                "height; stand with both arms straight out to the sides"
            )


def average_frames(frames: list[HumanFrame]) -> HumanFrame:
    """Mean positions; quaternions of the middle frame (averaging rotations is not needed for a
    still pose)."""
    pos = np.mean([f.positions for f in frames], axis=0)
    mid = frames[len(frames) // 2]
    return HumanFrame(mid.timestamp, pos, mid.quaternions.copy(), mid.present.copy())


def capture_tpose(
    source: MocapSource, seconds: float = 1.0, timeout_s: float = 10.0, poll_s: float = 0.005
) -> TPoseCalibration:
    """Collect `seconds` of fresh frames in a T-pose from a running source and calibrate.

    Frames that are not a T-pose restart the window, so the operator can get into pose; after
    `timeout_s` without a full window the last reason is raised.
    """
    deadline = time.monotonic() + timeout_s
    window: list[HumanFrame] = []
    started = 0.0
    seen = 0
    reason = "no body frames arrived"
    while time.monotonic() < deadline:
        sample = source.latest()
        if sample is not None and sample.seq != seen:
            seen = sample.seq
            try:
                check_tpose(sample.value)
            except CalibrationError as exc:
                reason, window = str(exc), []
            else:
                if not window:
                    started = sample.receive_time
                window.append(sample.value)
                if sample.receive_time - started >= seconds and len(window) >= 3:
                    return TPoseCalibration.from_frame(average_frames(window))
        time.sleep(poll_s)
    raise CalibrationError(f"calibration timed out after {timeout_s:g} s: {reason}")
