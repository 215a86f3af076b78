"""Configuration of the whole-body retargeter: the link mapping, task weights, scales and limits.

Everything a user may want to tune for a new suit or robot lives here (and in the YAML file next
to this module), not in code: which robot link follows which canonical human joint, how much each
task counts, and how the human is scaled onto the robot.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from humdex.config import StrictModel, load_config
from humdex.errors import ConfigError

DEFAULT_CONFIG_PATH = Path(__file__).with_name("body_default.yaml")


class LimbScale(StrictModel):
    """Per-limb factors multiplied onto the automatic human-to-robot scale (1.0 = automatic)."""

    arm: float = Field(1.0, gt=0)
    leg: float = Field(1.0, gt=0)
    torso: float = Field(1.0, gt=0)


class CollisionAvoidance(StrictModel):
    """Keep elbows and wrists outside a vertical capsule around the torso (linearised constraint)."""

    enabled: bool = False
    torso_radius: float = Field(0.11, gt=0)
    margin: float = Field(0.02, ge=0)


class FloorTracking(StrictModel):
    """Follow the floor of a capture whose root drifts over it (see humdex.retarget.floor)."""

    enabled: bool = True
    #: seconds the lower foot must hold its height to count as standing on the floor
    still_time: float = Field(0.15, gt=0)
    #: metres (human) its height may vary over still_time and still count as standing
    still_range: float = Field(0.015, gt=0)
    #: seconds: how fast the floor moves to a standing foot's height
    time_constant: float = Field(0.1, gt=0)


class BodyRetargetConfig(StrictModel):
    """Whole-body IK of the G1 onto a canonical human (see humdex.retarget.body)."""

    #: robot body -> canonical human joint whose global orientation it follows (after calibration)
    orientation_links: dict[str, str]
    #: robot body -> weight of its orientation task (per radian); missing bodies use 1.0
    orientation_weights: dict[str, float] = Field(default_factory=dict)
    #: links assumed flat on the ground and pointing along the toes at calibration (the feet)
    flat_at_calibration: list[str] = Field(
        default_factory=lambda: ["left_ankle_roll_link", "right_ankle_roll_link"]
    )
    #: canonical keypoint -> robot body whose origin plays that keypoint (metric and segment tasks)
    keypoints: dict[str, str]
    #: weight of the limb-direction tasks (per metre of segment-vector error)
    segment_weight: float = Field(10.0, ge=0)
    #: end effector robot body -> canonical joint; position relative to the pelvis, scaled
    end_effectors: dict[str, str] = Field(default_factory=dict)
    end_effector_weight: float = Field(1.0, ge=0)
    #: pull towards the standing pose (per radian), keeps redundant joints quiet
    posture_weight: float = Field(0.02, ge=0)
    #: Levenberg-Marquardt damping of each step (per radian of step)
    damping: float = Field(0.01, ge=0)
    #: Gauss-Newton steps per frame, warm-started from the previous frame's solution
    iterations_per_frame: int = Field(1, ge=1)
    #: steps for the first frame and for calibration (from the standing pose)
    warm_start_iterations: int = Field(20, ge=1)
    #: joint speed limit (rad/s), applied between consecutive frames from their timestamps
    max_joint_velocity: float = Field(25.0, gt=0)
    #: operator height in metres; None estimates the scale from the calibration pose
    height: float | None = Field(None, gt=0.5, lt=2.6, allow_inf_nan=False)
    #: the robot's standing height used with `height` (G1, feet to head top)
    robot_height: float = Field(1.32, gt=0)
    limb_scale: LimbScale = Field(default_factory=LimbScale)
    #: put the lower (human) foot on the ground each frame; False keeps the scaled pelvis height
    ground_contact: bool = True
    #: ground contact follows the floor of a drifting capture from its standing foot
    floor_tracking: FloorTracking = Field(default_factory=FloorTracking)
    collision: CollisionAvoidance = Field(default_factory=CollisionAvoidance)


def load_body_config(path: str | Path | None = None, **overrides) -> BodyRetargetConfig:
    """The default configuration, or `path` (YAML) laid over it key by key at the top level."""
    import yaml

    defaults = yaml.safe_load(DEFAULT_CONFIG_PATH.read_text())
    if path is None:
        return load_config(BodyRetargetConfig, None, **{**defaults, **overrides})
    user = load_config(_PartialConfig, path)
    merged = {**defaults, **user.model_dump(exclude_unset=True), **overrides}
    try:
        return load_config(BodyRetargetConfig, None, **merged)
    except ConfigError as exc:  # name the user's file, not the merged defaults
        raise ConfigError(str(exc).replace("config:", f"{path}:", 1)) from None


class _PartialConfig(StrictModel):
    """Same keys as BodyRetargetConfig, all optional: a user file overrides only what it names."""

    orientation_links: dict[str, str] | None = None
    orientation_weights: dict[str, float] | None = None
    flat_at_calibration: list[str] | None = None
    keypoints: dict[str, str] | None = None
    segment_weight: float | None = None
    end_effectors: dict[str, str] | None = None
    end_effector_weight: float | None = None
    posture_weight: float | None = None
    damping: float | None = None
    iterations_per_frame: int | None = None
    warm_start_iterations: int | None = None
    max_joint_velocity: float | None = None
    height: float | None = None
    robot_height: float | None = None
    limb_scale: LimbScale | None = None
    ground_contact: bool | None = None
    floor_tracking: FloorTracking | None = None
    collision: CollisionAvoidance | None = None
