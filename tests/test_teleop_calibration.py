"""The teleop T-pose calibration: captured from a live source, saved and reused, and bounded by
the session's length (a short run never waits the full 30 s for an operator who is not there)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from humdex.frames import JOINT_INDEX
from humdex.mocap.synthetic import SyntheticOperator
from humdex.teleop.calibration import CalibrationError, TPoseCalibration, capture_tpose
from humdex.teleop.run import SessionOptions, _calibrate, calibration_timeout
from humdex.teleop.session import ManualSource


def test_tpose_captured_from_a_live_source_saves_and_reloads(tmp_path):
    op = SyntheticOperator(rate_hz=100.0, height_m=1.8).start()
    try:
        cal = capture_tpose(op, seconds=0.3, timeout_s=5.0)
    finally:
        op.stop()
    assert cal.height_m == pytest.approx(1.8, rel=0.05)
    again = TPoseCalibration.load(cal.save(tmp_path / "cal.json"))
    assert again.height_m == pytest.approx(cal.height_m)
    assert again.bone_lengths == pytest.approx(cal.bone_lengths)
    assert np.allclose(again.skeleton().offsets, cal.skeleton().offsets)
    forearm = again.bone_lengths["left_wrist"]
    assert forearm == pytest.approx(0.15 * 1.8, rel=0.02)  # the operator's, from the T-pose


def _feed_non_tpose(src: ManualSource, stop: threading.Event) -> threading.Thread:
    frame = SyntheticOperator().frame_at(6.0)  # arms down: not a T-pose

    def run():
        while not stop.wait(0.01):
            src.push(frame, time.monotonic())

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_calibration_wait_follows_a_short_run_and_says_how_long():
    assert calibration_timeout(None) == 30.0
    assert calibration_timeout(5.0) == 5.0
    assert calibration_timeout(0.2) == 1.5  # the 1 s window + 0.5 s: a short run can calibrate
    assert calibration_timeout(600.0) == 30.0
    src, stop, said = ManualSource(), threading.Event(), []
    feeder = _feed_non_tpose(src, stop)

    class NeverCalibrated:
        def calibrate(self, rest):  # pragma: no cover - reached only if the T-pose passed
            raise AssertionError("calibrated on a pose that is not a T-pose")

    t0 = time.monotonic()
    try:
        with pytest.raises(CalibrationError, match=r"timed out after 2 s: not a T-pose"):
            _calibrate(SessionOptions(seconds=2.0), src, NeverCalibrated(), said.append)
    finally:
        stop.set()
        feeder.join(1)
    assert 1.9 < time.monotonic() - t0 < 4.0
    assert any("waiting up to 2 s" in line for line in said)


def test_capture_restarts_its_window_when_the_pose_breaks():
    op = SyntheticOperator()
    src = ManualSource()
    tpose, other = op.frame_at(1.0), op.frame_at(6.0)
    frames = [tpose] * 3 + [other] + [tpose] * 40
    stop = threading.Event()

    def run():
        for f in frames:
            if stop.wait(0.01):
                return
            src.push(f, time.monotonic())

    feeder = threading.Thread(target=run, daemon=True)
    feeder.start()
    try:
        cal = capture_tpose(src, seconds=0.2, timeout_s=3.0)
    finally:
        stop.set()
        feeder.join(1)
    wrist = cal.rest.positions[JOINT_INDEX["left_wrist"]]
    assert np.allclose(wrist, tpose.positions[JOINT_INDEX["left_wrist"]], atol=1e-9)
