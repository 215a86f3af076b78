"""Reading the .npy / .npz files users hand us: never unpickled, every failure one line.

NumPy reports a foreign or truncated file in several ways (ValueError suggesting
`allow_pickle`, BadZipFile, EOFError, a CRC error on read); these readers turn all of them
into a ParseError that says what the file should have been.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from humdex.errors import ParseError

_BAD_FILE = (OSError, ValueError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile)


def read_npz(path: str | Path, what: str, keys: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """All arrays of an .npz archive, read in full (a truncated member fails here, not later);
    `keys` must be present. `what` names the expected content for the messages."""
    path = Path(path)
    if not path.is_file():
        raise ParseError(f"{what} not found: {path}")
    bad = ParseError(
        f"{path}: not a readable .npz archive ({what}): truncated or not NumPy "
        "data; pickled arrays are never loaded"
    )
    try:
        archive = np.load(path, allow_pickle=False)
    except _BAD_FILE:
        raise bad from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ParseError(f"{path}: expected an .npz archive ({what}), got a single .npy array")
    try:
        with archive:
            data = {key: np.asarray(archive[key]) for key in archive.files}
    except _BAD_FILE:
        raise bad from None
    missing = [k for k in keys if k not in data]
    if missing:
        raise ParseError(f"{path}: not {what} (no {', '.join(map(repr, missing))})")
    return data


def read_npy(path: str | Path, what: str) -> np.ndarray:
    """One numeric .npy array, read in full; `what` names the expected content."""
    path = Path(path)
    if not path.is_file():
        raise ParseError(f"{what} not found: {path}")
    try:
        value = np.load(path, allow_pickle=False)
    except _BAD_FILE:
        raise ParseError(
            f"{path}: not a readable .npy array ({what}): truncated or not NumPy "
            "data; pickled arrays are never loaded"
        ) from None
    if not isinstance(value, np.ndarray):
        value.close()
        raise ParseError(f"{path}: expected one .npy array ({what}), got an .npz archive")
    if not np.issubdtype(value.dtype, np.number):
        raise ParseError(f"{path}: expected a numeric array ({what}), got dtype {value.dtype}")
    return value
