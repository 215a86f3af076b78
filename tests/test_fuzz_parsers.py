"""Property-based fuzzing of the parsers that take outside input: BVH files, VMC/OSC datagrams,
hand keypoint arrays and Redis values. Whatever the bytes, each either gives well-formed data
(finite, within its bounds) or refuses it in its own way (ParseError, a counted malformed
value); nothing else escapes."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from humdex.errors import HumdexError, ParseError
from test_bvh import bvh_text, human_joints
from test_vmc import slimevr_bundle

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
_TMP = Path(tempfile.mkdtemp(prefix="humdex-fuzz-"))

# ---------------------------------------------------------------------------- BVH

_JOINTS, _ENDS = human_joints()
_GOOD_BVH = bvh_text(_JOINTS, np.zeros((4, sum(len(j[3]) for j in _JOINTS))), end_sites=_ENDS)
_TOKENS = [
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-300",
    "0",
    "-0",
    "1e7",
    "{",
    "}",
    "JOINT",
    "ROOT",
    "End",
    "Site",
    "OFFSET",
    "CHANNELS",
    "MOTION",
    "Frames:",
    "Frame Time:",
    "",
    "Xrotation",
    "Yposition",
    "3",
    "-1",
    "\x00",
    "é",
    "1e",
    "0x10",
    "999999999999",
]


@st.composite
def mutated_bvh(draw) -> str:
    """The valid file with a few tokens replaced, lines dropped or duplicated, or cut short."""
    lines = [line.split(" ") for line in _GOOD_BVH.splitlines()]
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(lines) - 1))
        action = draw(st.sampled_from(["token", "drop", "dup", "float"]))
        if action == "token" and lines[i]:
            lines[i][draw(st.integers(0, len(lines[i]) - 1))] = draw(st.sampled_from(_TOKENS))
        elif action == "float" and lines[i]:
            value = draw(st.floats(allow_nan=True, allow_infinity=True))
            lines[i][draw(st.integers(0, len(lines[i]) - 1))] = repr(value)
        elif action == "drop":
            del lines[i]
        elif action == "dup":
            lines.insert(i, list(lines[i]))
    text = "\n".join(" ".join(words) for words in lines)
    if draw(st.booleans()):
        text = text[: draw(st.integers(0, len(text)))]
    return text


@FUZZ
@given(st.one_of(mutated_bvh(), st.text(max_size=300)))
def test_bvh_parser_gives_sane_motion_or_one_parse_error(text):
    from humdex.mocap.bvh import MAX_ABS_VALUE, MAX_FRAME_TIME_S, MIN_FRAME_TIME_S, read_bvh

    path = _TMP / "fuzz.bvh"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        bvh = read_bvh(path)
    except ParseError as exc:
        assert "\n" not in str(exc)
        return
    assert np.isfinite(bvh.motion).all() and np.abs(bvh.motion).max(initial=0) <= MAX_ABS_VALUE
    assert MIN_FRAME_TIME_S <= bvh.frame_time <= MAX_FRAME_TIME_S
    assert np.isfinite(bvh.offsets).all()


# ---------------------------------------------------------------------------- VMC / OSC


def _vmc_source():
    from humdex.mocap.body_model import Skeleton
    from humdex.mocap.synthetic import body_locals
    from humdex.mocap.vmc import VmcSource

    sk = Skeleton.from_height(1.75)
    return VmcSource("127.0.0.1", 0, skeleton=sk), slimevr_bundle(*body_locals(3.0, sk), 0.0)


_SOURCE, _GOOD_BUNDLE = _vmc_source()


@st.composite
def datagram(draw) -> bytes:
    kind = draw(st.sampled_from(["random", "cut", "flip", "float"]))
    data = bytearray(_GOOD_BUNDLE)
    if kind == "random":
        return draw(st.binary(max_size=400))
    if kind == "cut":
        return bytes(data[: draw(st.integers(0, len(data)))])
    if kind == "flip":
        for _ in range(draw(st.integers(1, 8))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        return bytes(data)
    i = draw(st.integers(0, len(data) // 4 - 1)) * 4  # overwrite one aligned float/int
    data[i : i + 4] = np.float32(draw(st.floats(width=32))).tobytes()[::-1]
    return bytes(data)


@FUZZ
@given(datagram())
def test_vmc_datagrams_never_raise_and_only_finite_frames_come_out(data):
    delivered = _SOURCE.handle_datagram(data)
    assert isinstance(delivered, bool)
    if delivered:
        frame = _SOURCE.latest().value
        assert np.isfinite(frame.positions[frame.present]).all()
    assert _SOURCE.handle_datagram(_GOOD_BUNDLE) or _SOURCE.latest() is not None


# ---------------------------------------------------------------------------- keypoint arrays

_FORMATS = {"mediapipe21": 21, "openxr26": 26, "manus25": 25, "vdhand20": 20, "fingertips5": 5}


@FUZZ
@given(st.sampled_from(sorted(_FORMATS)), st.sampled_from(["left", "right"]), st.data())
def test_keypoint_arrays_give_tips_or_one_error(fmt, side, data):
    from humdex.retarget.hand.keypoints import check_metres, fingertips_in_wrist

    n = data.draw(st.sampled_from([_FORMATS[fmt], _FORMATS[fmt], 3, 0]))
    shape = (data.draw(st.integers(1, 4)), n, data.draw(st.sampled_from([3, 3, 2])))
    points = data.draw(hnp.arrays(np.float64, shape, elements=st.floats(width=64)))
    try:
        with np.errstate(all="ignore"):
            tips = fingertips_in_wrist(points, fmt, side)
            check_metres(tips, "fuzz")
    except HumdexError as exc:
        assert "\n" not in str(exc)
        return
    assert tips.shape == (shape[0], 5, 3)
    reach = np.linalg.norm(tips, axis=-1)
    if np.isfinite(reach).any():
        assert 0.04 <= np.median(reach[np.isfinite(reach)]) <= 0.35


@FUZZ
@given(
    st.one_of(
        st.binary(max_size=300),
        st.builds(
            lambda b, n: b[:n],
            st.just(
                b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', "
                b"'fortran_order': False, 'shape': (4, 5, 3), }" + b" " * 50 + b"\n" + b"\x00" * 480
            ),
            st.integers(0, 600),
        ),
    )
)
def test_npy_reader_refuses_anything_but_a_whole_numeric_array(raw):
    from humdex.npfiles import read_npy

    path = _TMP / "fuzz.npy"
    path.write_bytes(raw)
    try:
        value = read_npy(path, "hand keypoints")
    except ParseError:
        return
    assert isinstance(value, np.ndarray) and np.issubdtype(value.dtype, np.number)


# ---------------------------------------------------------------------------- Redis values


def _in_bounds(values, low, high) -> bool:
    return all(
        isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi
        for v, lo, hi in zip(values, low, high, strict=True)
    )


@st.composite
def raw_vector(draw, low: np.ndarray, high: np.ndarray) -> tuple[str, bool]:
    """(text as written to Redis, whether the bus must accept it)."""
    n = len(low)
    good = [float(v) for v in np.random.default_rng(draw(st.integers(0, 2**31))).uniform(low, high)]
    kind = draw(st.sampled_from(["good", "outside", "nonfinite", "length", "garbage", "nested"]))
    if kind == "good":
        return json.dumps(good), True
    if kind == "outside":
        i = draw(st.integers(0, n - 1))
        good[i] = draw(
            st.sampled_from([1e20, -1e20, 1e308, float(high[i]) + 1.0, float(low[i]) - 1.0])
        )
        return json.dumps(good), False
    if kind == "nonfinite":
        good[draw(st.integers(0, n - 1))] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        return json.dumps(good), False
    if kind == "length":
        return json.dumps(good[: draw(st.integers(0, n - 1))]), False
    if kind == "nested":
        good[0] = [good[0]]
        return json.dumps(good), False
    return draw(st.text(max_size=40).filter(lambda s: not s.strip().startswith("["))), False


def _limits():
    from humdex.robots.limits import BODY_HIGH, BODY_LOW, hand_bounds

    return (BODY_LOW, BODY_HIGH), hand_bounds("left")


_BODY, _HAND = _limits()


@FUZZ
@given(
    raw_vector(*_BODY),
    raw_vector(*_HAND),
    st.sampled_from(["1700000000000", "x", "1e400", "[]", "nan"]),
)
def test_redis_command_values_are_applied_only_when_finite_and_in_bounds(body, hand, stamp):
    from humdex.bus import keys
    from humdex.bus.inprocess import InProcessBus
    from humdex.robots.limits import body_command_problem, hand_target_problem

    bus = InProcessBus()
    bus.set_raw(keys.action_body(bus.robot), body[0])
    bus.set_raw(keys.T_ACTION, stamp)
    bus.set_raw(keys.hand_action("left", bus.robot), hand[0])
    sample = bus.read_command(["left"])
    stamp_ok = stamp == "1700000000000"
    assert (sample.body is not None) == (body[1] and stamp_ok)
    assert ("left" in sample.hands) == hand[1]
    if sample.body is not None:
        assert body_command_problem(sample.body) is None
    if "left" in sample.hands:
        assert hand_target_problem("left", sample.hands["left"]) is None
    assert bus.malformed[keys.action_body(bus.robot)] == (0 if body[1] else 1)
    assert bus.malformed[keys.hand_action("left", bus.robot)] == (0 if hand[1] else 1)
