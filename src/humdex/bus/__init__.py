"""The bus between operator, robot, recorder and policy: Redis keys of the TWIST2/HumDex contract and
the camera stream.

Names are resolved lazily so that `import humdex.bus` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "Bus": "base",
    "CommandSample": "base",
    "RedisBus": "redis_bus",
    "InProcessBus": "inprocess",
}

__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
