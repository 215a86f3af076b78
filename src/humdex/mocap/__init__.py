"""Mocap sources: BVH files, IMU suits, gloves, replay and the synthetic operator, all producing
HumanFrames or hand keypoints.

Names are resolved lazily so that `import humdex.mocap` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "MocapSource": "base",
    "Sample": "base",
    "Skeleton": "body_model",
    "read_bvh": "bvh",
    "load_bvh_motion": "bvh",
    "SyntheticOperator": "synthetic",
    "SyntheticConfig": "synthetic",
}

__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
