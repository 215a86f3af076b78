"""VDMocap suits / VDHand gloves.

Their live wire protocol is not public, so there are two ways in:

1. their file exports: BVH (read by `humdex.mocap.bvh`, replayed with `replay.BvhReplay`) and
   VDHand CSV (`load_vdhand_csv`: a header row, an optional time column, then 20 points x
   (x, y, z) per hand in the `vdhand20` order of humdex.retarget.hand.keypoints);
2. `VdSdkSource`: the vendor's SDK library, loaded with ctypes from a path the user gives.

What could not be tested here: the SDK adapter against the real library (not redistributable,
not installed here). Its entry points below (`VDMocap_Connect`, `VDMocap_GetFrame`,
`VDMocap_Disconnect`) and the frame layout (float32 positions of the 20 glove points per hand)
are assumptions to adapt once the SDK's header is at hand; without a library path the adapter
fails with one clear error instead of guessing.
"""

from __future__ import annotations

import csv
import ctypes
import threading
import time
from pathlib import Path

import numpy as np

from humdex.errors import AssetError, ParseError
from humdex.frames import HandKeypoints
from humdex.mocap.base import MocapSource

POINTS = 20
ENTRY_POINTS = ("VDMocap_Connect", "VDMocap_GetFrame", "VDMocap_Disconnect")


def load_vdhand_csv(path: str | Path, fps: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps (T,), points (T, hands, 20, 3)) of a VDHand CSV export."""
    path = Path(path)
    if not path.is_file():
        raise ParseError(f"VDHand CSV not found: {path}")
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        raise ParseError(f"{path}: needs a header and at least one row")
    header = [h.strip().lower() for h in rows[0]]
    has_time = header[0] in ("time", "t", "timestamp", "time_s")
    width = len(header) - has_time
    if width % (POINTS * 3) or width == 0:
        raise ParseError(f"{path}: expected 60 or 120 coordinate columns, got {width}")
    try:
        data = np.array([[float(v) for v in r] for r in rows[1:] if r], dtype=float)
    except ValueError as exc:
        raise ParseError(f"{path}: non-numeric value ({exc})") from exc
    if data.shape[1] != len(header):
        raise ParseError(f"{path}: rows do not match the header width")
    times = data[:, 0] if has_time else np.arange(len(data)) / float(fps or 60.0)
    points = data[:, int(has_time) :].reshape(len(data), width // (POINTS * 3), POINTS, 3)
    return times, points


class VdSdkSource(MocapSource):
    """VDHand frames from the vendor SDK loaded by ctypes (see the module docstring)."""

    kind = "hands"
    name = "vdmocap"

    def __init__(self, library: str | Path | None, rate_hz: float = 100.0) -> None:
        super().__init__()
        if not library:
            raise AssetError(
                "VDMocap needs the vendor SDK library: pass its path "
                "(e.g. --hands vdmocap:/path/to/libVDMocapSDK.so); without it use "
                "the suit's BVH/CSV exports"
            )
        path = Path(library)
        if not path.is_file():
            raise AssetError(f"VDMocap SDK library not found: {path}")
        try:
            self.lib = ctypes.CDLL(str(path))
        except OSError as exc:
            raise AssetError(f"cannot load the VDMocap SDK {path}: {exc}") from exc
        missing = [n for n in ENTRY_POINTS if not hasattr(self.lib, n)]
        if missing:
            raise AssetError(f"{path} lacks the expected SDK entry points: {', '.join(missing)}")
        self.rate_hz = rate_hz
        self._buf = (ctypes.c_float * (2 * POINTS * 3))()
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None

    def _start(self) -> None:
        if self.lib.VDMocap_Connect() != 0:
            raise AssetError("VDMocap SDK: connection to the device failed")
        self._thread = threading.Thread(target=self._run, name="vdmocap", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        while not self._halt.is_set():
            if self.lib.VDMocap_GetFrame(self._buf) == 0:
                now = time.monotonic()
                pts = np.ctypeslib.as_array(self._buf).reshape(2, POINTS, 3)
                self._deliver(
                    {
                        s: HandKeypoints(now, s, "vdhand20", pts[i].astype(float))
                        for i, s in enumerate(("left", "right"))
                    },
                    now,
                )
            self._halt.wait(period)

    def _stop(self) -> None:
        self._halt.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.lib.VDMocap_Disconnect()
