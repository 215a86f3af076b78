"""Moved to `humdex.runtime.guard`; this module keeps the old import path working."""

from __future__ import annotations

from humdex.runtime.guard import BODY_LIMITS as BODY_LIMITS
from humdex.runtime.guard import BusGuard as BusGuard
from humdex.runtime.guard import CommandGuard as CommandGuard
from humdex.runtime.guard import Fault as Fault
from humdex.runtime.guard import FaultLog as FaultLog
from humdex.runtime.guard import FreshnessWatchdog as FreshnessWatchdog
from humdex.runtime.guard import SafetyConfig as SafetyConfig
from humdex.runtime.guard import all_finite as all_finite
from humdex.runtime.guard import hand_limits as hand_limits
