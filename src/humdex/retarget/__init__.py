"""Retargeting human motion onto the robot: body IK, the TWIST2 command, and the hands.

Names are resolved lazily so that `import humdex.retarget` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "BodyRetargeter": "body",
    "BodyRetargetConfig": "body_config",
    "load_body_config": "body_config",
    "Calibration": "calibration",
    "build_commands": "command",
    "CommandStream": "command",
    "CommandError": "command",
}

__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
