"""The simulated robot behind the bus: read the command, judge its age, step, publish the state."""

from __future__ import annotations

from humdex.robots.sim_process import CommandWatchdog, SimLoop

__all__ = ["CommandWatchdog", "SimLoop"]
