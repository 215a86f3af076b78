"""Robots: the simulated G1 with Wuji hands, the TWIST2 low-level controller, real-robot bridges.

Names are resolved lazily so that `import humdex.robots` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "Robot": "base",
    "SimRobot": "sim",
    "RealRobot": "real",
    "Twist2Policy": "twist2",
    "Twist2Controller": "twist2",
    "SimConfig": "sim_process",
}

__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
