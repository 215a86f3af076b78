"""Checks that run before any work starts: argparse types for numbers and output paths.

A command's arguments are all checked at parse time, so a bad value or an unwritable output
path fails in the first millisecond with one line, not after a training run or a simulation
(and never leaves a partial output). The argparse types raise `argparse.ArgumentTypeError`,
which the command line prints as `humdex: error: ...`; the functions that take paths raise
`HumdexError` so library callers get the same message.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from humdex.errors import HumdexError


def _number(text: str, kind: type) -> float | int:
    try:
        value = kind(text)
    except ValueError:
        what = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def finite_float(text: str) -> float:
    """Any finite number (no nan, no inf)."""
    return _number(text, float)


def positive_float(text: str) -> float:
    """A finite number > 0 (a rate, a length of time, a learning rate)."""
    value = _number(text, float)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number >= 0 (a weight, a noise level)."""
    value = _number(text, float)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (a count of frames, steps, a batch size)."""
    value = int(_number(text, int))
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (an index, a thread count where 0 means the default)."""
    value = int(_number(text, int))
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def port(text: str) -> int:
    """A TCP port number, 1 to 65535."""
    value = int(_number(text, int))
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port from 1 to 65535, got {text!r}")
    return value


def open_fraction(text: str) -> float:
    """A fraction strictly between 0 and 1 (a validation share)."""
    value = _number(text, float)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"expected a fraction between 0 and 1, got {text!r}")
    return value


def bounded_float(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """A finite number in [low, high], the unit named in the message (e.g. a height in metres)."""

    def parse(text: str) -> float:
        value = _number(text, float)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(
                f"expected {low:g} to {high:g}{' ' + unit if unit else ''}, got {text!r}"
            )
        return value

    return parse


def operator_height(text: str) -> float:
    """An operator's height in metres (a value in centimetres is the usual slip)."""
    value = _number(text, float)
    if not 0.5 <= value <= 2.5:
        hint = f" (in metres: {value / 100:g}?)" if 50 <= value <= 250 else ""
        raise argparse.ArgumentTypeError(
            f"expected the operator's height in metres, 0.5 to 2.5, got {text!r}{hint}"
        )
    return value


def check_writable_file(path: str | Path, suffixes: Iterable[str] = ()) -> Path:
    """Refuse an output file that cannot be written (a folder, a missing or read-only parent,
    /proc) or has the wrong extension; creates nothing that was not there before."""
    path = Path(path)
    suffixes = tuple(suffixes)
    if suffixes and path.suffix.lower() not in suffixes:
        raise HumdexError(f"{path}: expected a file name ending in {' or '.join(suffixes)}")
    if path.is_dir():
        raise HumdexError(f"{path} is a folder; expected a file name to write")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise HumdexError(f"cannot write {path}: folder {parent} does not exist")
    existed = path.exists()
    try:
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise HumdexError(f"cannot write {path}: {exc.strerror or exc}") from None
    if not existed:
        path.unlink(missing_ok=True)
    return path


def check_writable_dir(path: str | Path) -> Path:
    """Refuse an output folder that is a file or lies where nothing can be created."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise HumdexError(f"{path} is a file; expected a folder to write into")
    probe = path
    while not probe.exists():
        probe = probe.parent
    try:  # access() says yes to root everywhere; only creating something tells (/proc, ro mounts)
        if not probe.is_dir():
            raise NotADirectoryError
        os.rmdir(tempfile.mkdtemp(prefix=".humdex-probe-", dir=probe))
    except OSError:
        raise HumdexError(f"cannot write into {path}: {probe} is not writable") from None
    return path


def refuse_overlap(out: str | Path, inputs: Iterable[str | Path], what: str = "output") -> None:
    """An output that is, contains or lies inside an input would destroy it: refuse it."""
    target = Path(out).resolve()
    for item in inputs:
        source = Path(item).resolve()
        if target == source or source.is_relative_to(target) or target.is_relative_to(source):
            raise HumdexError(f"{what} {out} overlaps the input {item}: choose a folder outside it")


def refuse_same_file(
    out: str | Path | None, inputs: Iterable[str | Path | None], option: str = "output"
) -> None:
    """An output file that is one of the command's input files would overwrite it: refuse."""
    if out is None:
        return
    target = Path(out).resolve()
    for item in inputs:
        if item is not None and Path(item).resolve() == target:
            raise HumdexError(
                f"{option} {out} is also an input of this command; it would be "
                "overwritten: choose another file"
            )


def output_file(*suffixes: str) -> Callable[[str], str]:
    """argparse type of an output file (optionally with one of `suffixes`), checked at parse;
    gives back the text unchanged."""

    def parse(text: str) -> str:
        try:
            check_writable_file(text, suffixes)
            return text
        except HumdexError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def output_dir(text: str) -> str:
    """argparse type of an output folder, checked at parse."""
    try:
        check_writable_dir(text)
        return text
    except HumdexError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def check_torch_device(name: str) -> str:
    """A torch device this machine has ("auto", "cpu", "cuda", "cuda:N", "mps"), checked before
    any work: `cuda:7` on a one-GPU machine used to fail after the data was loaded."""
    import torch

    if name == "auto":
        return name
    try:
        device = torch.device(name)
    except (RuntimeError, ValueError):
        raise HumdexError(f"unknown device {name!r}: expected auto, cpu, cuda or cuda:N") from None
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise HumdexError(f"device {name!r}: no CUDA GPU is available here (use cpu)")
        if device.index is not None and device.index >= count:
            raise HumdexError(
                f"device {name!r}: this machine has {count} CUDA GPU(s), cuda:0 to cuda:{count - 1}"
            )
    elif device.type == "mps" and not torch.backends.mps.is_available():
        raise HumdexError(f"device {name!r}: MPS is not available here (use cpu)")
    elif device.type not in ("cpu", "cuda", "mps"):
        raise HumdexError(f"unsupported device {name!r}: expected auto, cpu, cuda or cuda:N")
    return name


def existing_file(text: str) -> str:
    """argparse type of an input file that must exist."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{text}: file not found")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; expected a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text} is not a regular file (a device or a pipe)")
    return text
