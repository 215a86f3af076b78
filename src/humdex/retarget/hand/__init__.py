"""Dexterous hand retargeting: glove keypoints to the five fingertips, then to 20 Wuji joints.

Names are resolved lazily so that `import humdex.retarget.hand` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "HandRetargeter": "base",
    "MLPRetargeter": "mlp",
    "PinchRefinedMLP": "mlp",
    "HandOptimizer": "optimizer",
    "WujiHandKinematics": "kinematics",
}

__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
