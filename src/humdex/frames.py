"""The types that flow through humdex (data flows one way: sources -> retargeting -> commands -> robot).

Conventions, everywhere in the project:
- world frame Z-up, right-handed, metres;
- quaternions are (w, x, y, z), unit length;
- timestamps are seconds (float) on the producer's clock unless a name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Canonical body joints of a HumanFrame, in this fixed order. Sources map their own
#: joint names onto these (see humdex.mocap.skeletons); optional ones may be absent.
CANONICAL_JOINTS: tuple[str, ...] = (
    "pelvis",
    "spine",
    "chest",
    "neck",
    "head",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_toe",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_toe",
)

#: Canonical joints every body source must provide; the rest are optional.
REQUIRED_JOINTS: tuple[str, ...] = (
    "pelvis",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_hip",
    "right_knee",
    "right_ankle",
)

JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(CANONICAL_JOINTS)}


@dataclass
class HumanFrame:
    """Global pose of the canonical body joints at one instant.

    `positions` is (J, 3) and `quaternions` (J, 4) wxyz in the world frame, J = len(CANONICAL_JOINTS);
    rows of joints the source does not have are NaN and `present[j]` is False.
    """

    timestamp: float
    positions: np.ndarray
    quaternions: np.ndarray
    present: np.ndarray = field(default_factory=lambda: np.ones(len(CANONICAL_JOINTS), dtype=bool))

    def position(self, joint: str) -> np.ndarray:
        return self.positions[JOINT_INDEX[joint]]

    def quaternion(self, joint: str) -> np.ndarray:
        return self.quaternions[JOINT_INDEX[joint]]

    def is_finite(self) -> bool:
        """True when every present joint has a finite pose (NaN frames must be dropped)."""
        p = self.present
        return bool(np.isfinite(self.positions[p]).all() and np.isfinite(self.quaternions[p]).all())


@dataclass
class HumanMotion:
    """A sequence of HumanFrames stored as arrays: positions (T, J, 3), quaternions (T, J, 4)."""

    timestamps: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    present: np.ndarray
    source: str = ""
    rest: HumanFrame | None = None

    def __len__(self) -> int:
        return len(self.timestamps)

    def frame(self, i: int) -> HumanFrame:
        return HumanFrame(
            float(self.timestamps[i]), self.positions[i], self.quaternions[i], self.present
        )


#: Hand keypoint formats understood by humdex.retarget.hand.keypoints.
HAND_FORMATS: tuple[str, ...] = ("mediapipe21", "openxr26", "manus25", "vdhand20", "fingertips5")


@dataclass
class HandKeypoints:
    """One hand's keypoints at one instant, in the format named by `format` (see HAND_FORMATS).

    `points` is (N, 3) metres; `side` is "left" or "right"; `rotations` (N, 4) wxyz when the
    source provides them (OpenXR, Manus), else None.
    """

    timestamp: float
    side: str
    format: str
    points: np.ndarray
    rotations: np.ndarray | None = None


@dataclass
class RobotCommand:
    """What the operator (or a policy) asks of the robot at one instant.

    body: the 35-D TWIST2 command [vx, vy, root z, roll, pitch, yaw rate, 29 joints];
    hands: {"left": (20,), "right": (20,)} Wuji joint targets; hand_mode per side.
    neck: (2,) [yaw, pitch] and dex3: {"left": (7,), "right": (7,)} Unitree Dex3 targets, the
    rest of TWIST2's command keys; None / absent sides are published as zeros.
    """

    timestamp: float
    body: np.ndarray
    hands: dict[str, np.ndarray] = field(default_factory=dict)
    hand_mode: dict[str, str] = field(default_factory=dict)
    neck: np.ndarray | None = None
    dex3: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class RobotState:
    """What the robot reports: body (34-D: base angular velocity 3, roll, pitch, 29 joints)
    and measured hand joints per side (20,)."""

    timestamp: float
    body: np.ndarray
    hands: dict[str, np.ndarray] = field(default_factory=dict)
