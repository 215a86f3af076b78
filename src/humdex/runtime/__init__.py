"""What teleop, policy deployment, the tasks and the simulator share at run time.

- `scheduling`: `DeadlineScheduler`, fixed-rate ticks on a monotonic deadline grid.
- `command`: `Command` (35-D body + 20-D per hand), the idle command and the ramped
  idle/follow/hold/default `StateMachine`.
- `guard`: `SafetyConfig`, `CommandGuard` (limits, velocity bound, no non-finite command),
  `BusGuard`, `FreshnessWatchdog`, `FaultLog` and the Wuji `hand_limits`.
- `sim`: the simulated robot behind the bus (`SimLoop` and its `CommandWatchdog` in a process of
  its own, `SimRobotRunner` in a thread).

Code that produces or sends robot commands depends on this package, never on `humdex.teleop`.
Names are resolved lazily so that `import humdex.runtime` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "DeadlineScheduler": "scheduling",
    "Command": "command",
    "StateMachine": "command",
    "IDLE_BODY": "command",
    "OPEN_HAND": "command",
    "Q_DEFAULT": "command",
    "idle_command": "command",
    "SafetyConfig": "guard",
    "CommandGuard": "guard",
    "BusGuard": "guard",
    "FreshnessWatchdog": "guard",
    "FaultLog": "guard",
    "all_finite": "guard",
    "hand_limits": "guard",
    "SimLoop": "sim",
    "CommandWatchdog": "sim",
    "SimRobotRunner": "sim",
    "RobotTracker": "sim",
}

__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
