"""Moved to `humdex.runtime.command`; this module keeps the old import path working."""

from __future__ import annotations

from humdex.runtime.command import IDLE_BODY as IDLE_BODY
from humdex.runtime.command import MODES as MODES
from humdex.runtime.command import OPEN_HAND as OPEN_HAND
from humdex.runtime.command import Q_DEFAULT as Q_DEFAULT
from humdex.runtime.command import Command as Command
from humdex.runtime.command import StateMachine as StateMachine
from humdex.runtime.command import Transition as Transition
from humdex.runtime.command import command_from_state as command_from_state
from humdex.runtime.command import cosine_weight as cosine_weight
from humdex.runtime.command import idle_command as idle_command
