"""Live teleoperation: the fixed-rate loop, its state machine and safety rules.

Names are resolved lazily so that `import humdex.teleop` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "TeleopLoop": "loop",
    "LoopConfig": "loop",
    "SessionOptions": "run",
    "run_session": "run",
}

__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
