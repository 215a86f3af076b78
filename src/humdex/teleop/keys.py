"""Operator keys: a terminal keyboard and evdev input devices (USB foot pedals present
themselves as keyboards), mapped to the loop's actions follow / hold / idle / estop / quit.

One key scheme across commands (`SCHEME`): the same operator runs `teleop` and `record` side by
side, so the e-stop keys (space, e; a pedal's KEY_SPACE / KEY_ESC) are never recording keys (r
starts/stops, d discards) and a configuration that binds one to the other is refused.

Nothing is hard-coded: the bindings and the device path are configuration (`KeyConfig`). The
evdev reader parses the kernel's `struct input_event` itself (no python-evdev needed): on 64-bit
Linux 24 bytes, `struct timeval` (two longs), u16 type, u16 code, s32 value; a key press is
type EV_KEY (1) with value 1 (2 is auto-repeat, ignored).
"""

from __future__ import annotations

import contextlib
import os
import select
import struct
import sys
import threading
from collections import deque

from humdex.config import StrictModel
from humdex.errors import ConfigError, HumdexError

ACTIONS = ("follow", "hold", "idle", "estop", "quit")
EVENT_FORMAT = "llHHi"
EVENT_SIZE = struct.calcsize(EVENT_FORMAT)
EV_KEY = 1

#: Linux input-event-codes.h names of the keys a pedal or keyboard commonly sends.
KEY_CODES: dict[str, int] = {
    "KEY_ESC": 1,
    **{f"KEY_{d}": 2 + i for i, d in enumerate("1234567890")},
    **{f"KEY_{c}": 16 + i for i, c in enumerate("QWERTYUIOP")},
    **{f"KEY_{c}": 30 + i for i, c in enumerate("ASDFGHJKL")},
    **{f"KEY_{c}": 44 + i for i, c in enumerate("ZXCVBNM")},
    "KEY_ENTER": 28,
    "KEY_LEFTCTRL": 29,
    "KEY_LEFTSHIFT": 42,
    "KEY_SPACE": 57,
    **{f"KEY_F{n}": 58 + n for n in range(1, 11)},
    "KEY_F11": 87,
    "KEY_F12": 88,
    **{f"KEY_F{n}": 183 + n - 13 for n in range(13, 25)},
    "KEY_UP": 103,
    "KEY_LEFT": 105,
    "KEY_RIGHT": 106,
    "KEY_DOWN": 108,
}


#: every command's terminal keys: teleop's actions and the recorder's ("record" / "discard")
SCHEME: dict[str, str] = {
    "f": "follow",
    "h": "hold",
    "i": "idle",
    " ": "estop",
    "e": "estop",
    "r": "record",
    "d": "discard",
    "q": "quit",
}
TELEOP_TERMINAL = {k: v for k, v in SCHEME.items() if v in ACTIONS}
RECORD_TERMINAL = {"toggle": ["r"], "discard": ["d"], "quit": ["q"]}
TELEOP_EVDEV = {
    "KEY_F": "follow",
    "KEY_H": "hold",
    "KEY_I": "idle",
    "KEY_SPACE": "estop",
    "KEY_ESC": "estop",
}
RECORD_EVDEV = {"toggle": ["KEY_B"], "discard": ["KEY_A"], "quit": ["KEY_C"]}
ESTOP_TERMINAL = frozenset(k for k, v in SCHEME.items() if v == "estop")
ESTOP_EVDEV = frozenset(k for k, v in TELEOP_EVDEV.items() if v == "estop")
RECORDING_ACTIONS = ("toggle", "start", "stop", "discard")


def check_recording_keys(terminal: dict[str, list[str]], evdev: dict[str, list[str]]) -> None:
    """Refuse recording bindings that use an e-stop key of the scheme."""
    for chars, estop, what in ((terminal, ESTOP_TERMINAL, "key"), (evdev, ESTOP_EVDEV, "code")):
        clash = sorted(
            {
                k
                for action, ks in chars.items()
                if action in RECORDING_ACTIONS
                for k in ks
                if k in estop or (what == "key" and k.lower() in estop)
            }
        )
        if clash:
            raise ConfigError(
                f"recording {what}s {clash} are teleop e-stop keys; bind recording "
                "to other keys (default r starts/stops, d discards)"
            )


def check_estop_keys(terminal: dict[str, str], evdev: dict[str, str]) -> None:
    """Refuse e-stop bindings on the scheme's recording keys."""
    record = {k for a, ks in RECORD_TERMINAL.items() if a != "quit" for k in ks}
    record_codes = {k for a, ks in RECORD_EVDEV.items() if a != "quit" for k in ks}
    clash = sorted(k for k, v in terminal.items() if v == "estop" and k.lower() in record) + sorted(
        str(k) for k, v in evdev.items() if v == "estop" and k in record_codes
    )
    if clash:
        raise ConfigError(f"e-stop keys {clash} are recording keys; keep e-stop on space / e")


class KeyConfig(StrictModel):
    """Which key does what. Terminal bindings are characters; evdev ones key names or codes."""

    terminal: dict[str, str] = TELEOP_TERMINAL
    device: str | None = None  #: e.g. /dev/input/by-id/usb-...-event-kbd
    evdev: dict[str, str] = TELEOP_EVDEV

    def model_post_init(self, context) -> None:
        check_estop_keys(self.terminal, self.evdev)


def _check_actions(bindings: dict[str, str]) -> None:
    bad = {k: v for k, v in bindings.items() if v not in ACTIONS}
    if bad:
        raise ConfigError(f"unknown key actions {bad}; actions are {', '.join(ACTIONS)}")


def evdev_code(name: str | int) -> int:
    if isinstance(name, int) or str(name).isdigit():
        return int(name)
    if name not in KEY_CODES:
        raise ConfigError(f"unknown key name {name!r} (use KEY_* names or numeric codes)")
    return KEY_CODES[name]


class _Reader:
    """A daemon thread reading a file descriptor into a queue of actions."""

    def __init__(self) -> None:
        self.actions: deque[str] = deque()
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None

    def poll(self) -> list[str]:
        out = []
        while self.actions:
            out.append(self.actions.popleft())
        return out

    def _loop(self, fd: int, handle) -> None:
        while not self._halt.is_set():
            ready, _, _ = select.select([fd], [], [], 0.1)
            if not ready:
                continue
            try:
                data = os.read(fd, 4096)
            except OSError:
                return
            if not data:
                return
            handle(data)

    def _spawn(self, fd: int, handle, name: str) -> None:
        self._thread = threading.Thread(
            target=self._loop, args=(fd, handle), name=name, daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        self._halt.set()
        if self._thread is not None:
            self._thread.join(1.0)


class EvdevKeys(_Reader):
    """Key presses from an evdev device (or any file carrying input_event records)."""

    def __init__(self, path: str, bindings: dict[str, str]) -> None:
        super().__init__()
        _check_actions(bindings)
        self.codes = {evdev_code(k): v for k, v in bindings.items()}
        self.path = path
        self._pending = b""
        try:
            self.fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        except OSError as exc:
            raise HumdexError(
                f"cannot open key device {path}: {exc.strerror} (check the path "
                "and that you may read it, e.g. the 'input' group)"
            ) from exc

    def feed(self, data: bytes) -> None:
        data = self._pending + data
        whole = len(data) - len(data) % EVENT_SIZE
        for off in range(0, whole, EVENT_SIZE):
            _s, _us, etype, code, value = struct.unpack_from(EVENT_FORMAT, data, off)
            if etype == EV_KEY and value == 1 and code in self.codes:
                self.actions.append(self.codes[code])
        self._pending = data[whole:]

    def start(self) -> EvdevKeys:
        self._spawn(self.fd, self.feed, "evdev-keys")
        return self

    def stop(self) -> None:
        super().stop()
        with contextlib.suppress(OSError):
            os.close(self.fd)


class TerminalKeys(_Reader):
    """Single key presses from the terminal (cbreak mode while running, restored after)."""

    def __init__(self, bindings: dict[str, str], stream=None) -> None:
        super().__init__()
        _check_actions(bindings)
        self.bindings = dict(bindings)
        self.stream = stream or sys.stdin
        self._saved = None

    def feed(self, data: bytes) -> None:
        for ch in data.decode(errors="ignore"):
            action = self.bindings.get(ch) or self.bindings.get(ch.lower())
            if action:
                self.actions.append(action)

    def start(self) -> TerminalKeys:
        fd = self.stream.fileno()
        if os.isatty(fd):
            import termios
            import tty

            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
        self._spawn(fd, self.feed, "terminal-keys")
        return self

    def stop(self) -> None:
        super().stop()
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None


class KeySet:
    """Several key readers polled as one (what the loop's `keys` argument expects)."""

    def __init__(self, readers: list) -> None:
        self.readers = readers

    def poll(self) -> list[str]:
        return [a for r in self.readers for a in r.poll()]

    def start(self) -> KeySet:
        for r in self.readers:
            r.start()
        return self

    def stop(self) -> None:
        for r in self.readers:
            r.stop()


def open_keys(config: KeyConfig, terminal: bool = True) -> KeySet:
    readers: list = []
    if terminal and sys.stdin is not None and sys.stdin.isatty():
        readers.append(TerminalKeys(config.terminal))
    if config.device:
        readers.append(EvdevKeys(config.device, config.evdev))
    return KeySet(readers)
