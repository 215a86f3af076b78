"""Start/stop/discard input for recording: terminal keys, or a USB foot pedal through evdev.

Both give `poll() -> list[str]` of actions ("toggle", "discard", "quit") without blocking, so
the 30 Hz sampler can call it every tick. Keys are configurable: characters for the terminal,
evdev key names (e.g. KEY_B, the code many USB foot pedals send) for a pedal. The terminal
source also reads a pipe, which is how scripts and tests drive a recorder child process.
"""

from __future__ import annotations

import os
import select
import sys
from typing import Literal

from pydantic import Field

from humdex.config import StrictModel
from humdex.errors import HumdexError
from humdex.teleop.keys import (
    ESTOP_TERMINAL,
    RECORD_EVDEV,
    RECORD_TERMINAL,
    check_recording_keys,
)

ACTIONS = ("toggle", "discard", "quit")


def stdin_can_carry_keys(stream=None) -> bool:
    """Whether stdin can deliver key presses: a terminal, or a pipe/file a script writes keys
    to; not /dev/null or a closed stdin (a service, `cmd &`, nohup), where nothing ever comes."""
    import stat

    stream = stream or sys.stdin
    try:
        fd = stream.fileno()
        mode = os.fstat(fd).st_mode
    except (AttributeError, OSError, ValueError):
        return False
    return os.isatty(fd) or stat.S_ISFIFO(mode) or stat.S_ISREG(mode) or stat.S_ISSOCK(mode)


class InputError(HumdexError):
    """The configured start/stop input cannot be opened."""


class InputConfig(StrictModel):
    kind: Literal["keyboard", "evdev", "none"] = "keyboard"
    #: terminal characters per action; never an e-stop key of teleop (space, e)
    keys: dict[str, list[str]] = Field(
        default_factory=lambda: {a: list(k) for a, k in RECORD_TERMINAL.items()}
    )
    device: str = ""  #: evdev device, e.g. /dev/input/by-id/usb-...-event-kbd
    #: evdev key names per action (a three-pedal unit often sends KEY_A / KEY_B / KEY_C)
    codes: dict[str, list[str]] = Field(
        default_factory=lambda: {a: list(k) for a, k in RECORD_EVDEV.items()}
    )

    def model_post_init(self, context) -> None:
        check_recording_keys(self.keys, self.codes)


class NoInput:
    def poll(self) -> list[str]:
        return []

    def close(self) -> None:
        pass


class KeyboardInput:
    """Single key presses from stdin (cbreak mode on a terminal; plain reads from a pipe)."""

    def __init__(self, keys: dict[str, list[str]], stream=None):
        self._map = {ch: action for action, chars in keys.items() for ch in chars}
        self._stream = stream or sys.stdin
        self._fd = self._stream.fileno()
        self._saved = None
        self._eof = False
        if os.isatty(self._fd):
            import termios
            import tty

            self._saved = termios.tcgetattr(self._fd)
            tty.setcbreak(self._fd)

    def poll(self) -> list[str]:
        if self._eof:
            return []
        actions = []
        while select.select([self._fd], [], [], 0)[0]:
            data = os.read(self._fd, 64)
            if not data:
                self._eof = True
                break
            for ch in data.decode(errors="ignore"):
                if ch in self._map:
                    actions.append(self._map[ch])
                elif ch in ESTOP_TERMINAL:
                    actions.append("estop_key")  # the recorder says which key records
        return actions

    def close(self) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            self._saved = None


class EvdevInput:
    """Key-down events of an input device (foot pedal) through the `evdev` package."""

    def __init__(self, device: str, codes: dict[str, list[str]]):
        try:
            import evdev
        except ImportError as exc:
            raise InputError("foot-pedal input needs the evdev package: pip install evdev") from exc
        if not device:
            raise InputError("evdev input needs a device path (input.device, --pedal-device)")
        try:
            self._dev = evdev.InputDevice(device)
        except OSError as exc:
            raise InputError(f"cannot open input device {device}: {exc}") from exc
        self._ecodes = evdev.ecodes
        self._map = {}
        for action, names in codes.items():
            for name in names:
                code = getattr(evdev.ecodes, name, None)
                if code is None:
                    raise InputError(f"unknown evdev key name {name!r} for {action}")
                self._map[code] = action

    def poll(self) -> list[str]:
        actions = []
        while select.select([self._dev.fd], [], [], 0)[0]:
            for event in self._dev.read():
                if (
                    event.type == self._ecodes.EV_KEY
                    and event.value == 1
                    and event.code in self._map
                ):
                    actions.append(self._map[event.code])
        return actions

    def close(self) -> None:
        self._dev.close()


def open_input(config: InputConfig):
    """The input source described by `config`."""
    if config.kind == "none":
        return NoInput()
    if config.kind == "evdev":
        return EvdevInput(config.device, config.codes)
    return KeyboardInput(config.keys)
