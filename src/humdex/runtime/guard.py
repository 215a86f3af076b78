"""What stands between a command producer and the robot: limits, freshness and a failing bus."""

from __future__ import annotations

from humdex.teleop.retargeting import hand_limits
from humdex.teleop.safety import (
    BusGuard,
    CommandGuard,
    Fault,
    FaultLog,
    FreshnessWatchdog,
    SafetyConfig,
    all_finite,
)

__all__ = ["BusGuard", "CommandGuard", "Fault", "FaultLog", "FreshnessWatchdog", "SafetyConfig",
           "all_finite", "hand_limits"]
