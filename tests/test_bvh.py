"""BVH reader: parsing, forward kinematics against independent implementations, units and axes."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import shared_path
from humdex.errors import ParseError, SkeletonError
from humdex.frames import JOINT_INDEX
from humdex.mocap.bvh import Bvh, load_bvh_motion, read_bvh

EULER_ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]
SOURCE_METRES_PER_UNIT = {"cmu_01_01": 0.0254 / 0.45, "sinusoidal": 1.0}  # the others are cm
SHARED_FILES = ["bandai1_bow_active_001", "cmu_01_01", "freebvh_mixamo", "mocapbank", "sinusoidal"]


# ------------------------------------------------------------------------------------------
# A small BVH writer for generated skeletons: joints are (name, parent index, offset, channels).


def bvh_text(joints, motion, frame_time=1 / 30, end_sites=None, newline="\n", indent="\t"):
    """BVH text for `joints` [(name, parent, offset, channels)] and a (T, C) motion array."""
    end_sites = end_sites or {}
    children = {i: [k for k, j in enumerate(joints) if j[1] == i] for i in range(len(joints))}
    lines: list[str] = ["HIERARCHY"]

    def emit(i, depth):
        name, parent, offset, channels = joints[i]
        pad = indent * depth
        lines.append(f"{pad}{'ROOT' if parent < 0 else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}{indent}OFFSET {offset[0]:.17g} {offset[1]:.17g} {offset[2]:.17g}")
        lines.append(f"{pad}{indent}CHANNELS {len(channels)} {' '.join(channels)}")
        for c in children[i]:
            emit(c, depth + 1)
        if i in end_sites:
            e = end_sites[i]
            lines.extend(
                [
                    f"{pad}{indent}End Site",
                    f"{pad}{indent}{{",
                    f"{pad}{indent * 2}OFFSET {e[0]:.17g} {e[1]:.17g} {e[2]:.17g}",
                    f"{pad}{indent}}}",
                ]
            )
        lines.append(f"{pad}}}")

    for root in [i for i, j in enumerate(joints) if j[1] < 0]:
        emit(root, 0)
    lines += ["MOTION", f"Frames: {len(motion)}", f"Frame Time: {frame_time:.17g}"]
    lines += [" ".join(f"{v:.17g}" for v in row) for row in motion]
    return newline.join(lines) + newline


def human_joints(
    names: dict[str, str] | None = None,
    drop: tuple[str, ...] = (),
    root_channels=("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
):
    """A Y-up, centimetre, T-pose human with LAFAN1-style names (renamed through `names`),
    listed depth-first as a BVH file holds them; joints in `drop` are left out (with no children)."""
    rot = ("Zrotation", "Xrotation", "Yrotation")
    table = [
        ("Hips", None, (0, 95, 0)),
        ("Spine", "Hips", (0, 10, 0)),
        ("Spine1", "Spine", (0, 12, 0)),
        ("Spine2", "Spine1", (0, 12, 0)),
        ("Neck", "Spine2", (0, 15, 0)),
        ("Head", "Neck", (0, 10, 0)),
    ]
    for side, sx in (("Left", 1), ("Right", -1)):
        table += [
            (f"{side}Shoulder", "Spine2", (sx * 5, 10, 0)),
            (f"{side}Arm", f"{side}Shoulder", (sx * 12, 0, 0)),
            (f"{side}ForeArm", f"{side}Arm", (sx * 28, 0, 0)),
            (f"{side}Hand", f"{side}ForeArm", (sx * 25, 0, 0)),
        ]
    for side, sx in (("Left", 1), ("Right", -1)):
        table += [
            (f"{side}UpLeg", "Hips", (sx * 9, -5, 0)),
            (f"{side}Leg", f"{side}UpLeg", (0, -42, 0)),
            (f"{side}Foot", f"{side}Leg", (0, -42, 0)),
            (f"{side}Toe", f"{side}Foot", (0, -6, 12)),
        ]
    table = [row for row in table if row[0] not in drop]
    names = names or {}
    order = [n for n, _, _ in table]
    joints = []
    for n, parent, offset in table:
        joints.append(
            (
                names.get(n, n),
                -1 if parent is None else order.index(parent),
                np.array(offset, dtype=float),
                root_channels if parent is None else rot,
            )
        )
    ends = {
        order.index("Head"): np.array([0, 15.0, 0]),
        order.index("LeftHand"): np.array([8.0, 0, 0]),
        order.index("RightHand"): np.array([-8.0, 0, 0]),
    }
    return joints, ends


def random_motion(joints, frames, rng, degrees=60.0, position_scale=10.0):
    cols = []
    for _, _, offset, channels in joints:
        for c in channels:
            if c.endswith("rotation"):
                cols.append(rng.uniform(-degrees, degrees, frames))
            else:
                cols.append(
                    offset["XYZ".index(c[0])] + rng.uniform(-position_scale, position_scale, frames)
                )
    return np.stack(cols, axis=1)


def reference_fk(joints, motion):
    """Global positions (T, J, 3) and scipy Rotations per joint, computed with scipy's Euler code."""
    T = len(motion)
    col = 0
    pos, rots = [], []
    for _name, parent, offset, channels in joints:
        values = motion[:, col : col + len(channels)]
        col += len(channels)
        t = np.tile(offset, (T, 1))
        order, angles = "", []
        for k, c in enumerate(channels):
            if c.endswith("position"):
                t[:, "XYZ".index(c[0])] = values[:, k]
            else:
                order += c[0]
                angles.append(values[:, k])
        local = (
            Rotation.from_euler(order, np.stack(angles, 1), degrees=True)
            if order
            else Rotation.identity(T)
        )
        if parent < 0:
            pos.append(t)
            rots.append(local)
        else:
            pos.append(pos[parent] + rots[parent].apply(t))
            rots.append(rots[parent] * local)
    return np.stack(pos, 1), rots


def assert_same_rotation(quat_wxyz, rotation: Rotation, atol=1e-9):
    ref = rotation.as_quat()[:, [3, 0, 1, 2]]
    dots = np.abs(np.sum(quat_wxyz * ref, axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=atol)


def write(tmp_path: Path, text: str, name="gen.bvh", newline="") -> Path:
    path = tmp_path / name
    with open(path, "w", newline=newline) as fh:
        fh.write(text)
    return path


# ------------------------------------------------------------------------------------------
# Forward kinematics on generated files


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_every_euler_order_matches_scipy(tmp_path, order):
    rng = np.random.default_rng(EULER_ORDERS.index(order))
    chans = tuple(f"{a}rotation" for a in order)
    pos6 = ("Xposition", "Yposition", "Zposition", *chans)
    joints = [  # 6 channels on the root and on a middle joint, positions after rotations on one
        ("root", -1, np.array([1.0, 2.0, 3.0]), pos6),
        ("a", 0, np.array([0.0, 4.0, 0.5]), chans),
        ("b", 1, np.array([3.0, 0.0, -1.0]), pos6),
        ("c", 2, np.array([0.0, 0.0, 2.0]), (*chans[:1], "Yposition", *chans[1:])),
        ("d", 0, np.array([-2.0, 1.0, 0.0]), chans),
    ]
    motion = random_motion(joints, 7, rng, degrees=170.0)
    bvh = read_bvh(write(tmp_path, bvh_text(joints, motion, end_sites={3: np.array([0, 1.0, 0])})))
    assert bvh.names == ["root", "a", "b", "c", "d"]
    assert list(bvh.parents) == [-1, 0, 1, 2, 0]
    positions, quats = bvh.forward_kinematics(units=1.0, up="z")
    ref_pos, ref_rot = reference_fk(joints, motion)
    np.testing.assert_allclose(positions, ref_pos, atol=1e-9)
    for j in range(len(joints)):
        assert_same_rotation(quats[:, j], ref_rot[j])


def test_mixed_orders_and_channel_counts_in_one_file(tmp_path):
    rng = np.random.default_rng(11)
    joints, ends = human_joints()
    mixed = []
    for k, (name, parent, offset, _) in enumerate(joints):
        rot = tuple(f"{a}rotation" for a in EULER_ORDERS[k % 6])
        pos = tuple(f"{a}position" for a in rng.permutation(list("XYZ")))
        channels = (
            {0: pos + rot, 1: rot + pos, 2: rot[:2] + pos[:1] + rot[2:]}[k % 3] if k % 4 else rot
        )
        mixed.append((name, parent, offset, channels))
    motion = random_motion(mixed, 5, rng, degrees=120.0)
    bvh = read_bvh(write(tmp_path, bvh_text(mixed, motion, end_sites=ends)))
    assert [len(c) for c in bvh.channels] == [len(j[3]) for j in mixed]
    positions, quats = bvh.forward_kinematics(units=1.0, up="z")
    ref_pos, ref_rot = reference_fk(mixed, motion)
    np.testing.assert_allclose(positions, ref_pos, atol=1e-9)
    for j in range(len(mixed)):
        assert_same_rotation(quats[:, j], ref_rot[j])


def test_channel_order_is_intrinsic_as_listed(tmp_path):
    # Zrotation 90 then Xrotation 90 (R = Rz Rx): the child offset (0, 0, 1) goes to (1, 0, 0).
    joints = [
        ("r", -1, np.zeros(3), ("Zrotation", "Xrotation")),
        ("c", 0, np.array([0, 0, 1.0]), ()),
    ]
    bvh = read_bvh(write(tmp_path, bvh_text(joints, np.array([[90.0, 90.0]]))))
    positions, _ = bvh.forward_kinematics(units=1, up="z")
    np.testing.assert_allclose(positions[0, 1], [1.0, 0.0, 0.0], atol=1e-12)


def test_position_channels_replace_the_offset(tmp_path):
    joints = [
        ("r", -1, np.array([5.0, 5.0, 5.0]), ("Xposition", "Zposition")),
        ("c", 0, np.array([1.0, 1.0, 1.0]), ("Yposition",)),
    ]
    bvh = read_bvh(write(tmp_path, bvh_text(joints, np.array([[0.5, -2.0, 7.0]]))))
    positions, quats = bvh.forward_kinematics(units=1, up="z")
    np.testing.assert_allclose(positions[0], [[0.5, 5.0, -2.0], [1.5, 12.0, -1.0]])
    np.testing.assert_allclose(quats[0], [[1, 0, 0, 0], [1, 0, 0, 0]])


def test_frame_subset_and_rest_pose(tmp_path):
    joints, ends = human_joints()
    motion = random_motion(joints, 6, np.random.default_rng(0))
    bvh = read_bvh(write(tmp_path, bvh_text(joints, motion, end_sites=ends)))
    full, _ = bvh.forward_kinematics()
    part, _ = bvh.forward_kinematics(np.array([4, 1]))
    np.testing.assert_allclose(part, full[[4, 1]])
    rest, rest_q = bvh.forward_kinematics(units=1, up="z", zero_rotation=True)
    offsets = np.array([j[2] for j in joints])
    chain = offsets.copy()
    for j, (_, parent, _, _) in enumerate(joints):
        if parent >= 0:
            chain[j] = chain[parent] + offsets[j]
    np.testing.assert_allclose(rest[0], chain)
    np.testing.assert_allclose(rest_q[0], np.tile([1.0, 0, 0, 0], (len(joints), 1)))
    assert len(bvh.end_sites) == 3


def test_default_forward_kinematics_is_zup_metres(tmp_path):
    joints, ends = human_joints()
    motion = random_motion(joints, 3, np.random.default_rng(9), degrees=20.0)
    path = write(tmp_path, bvh_text(joints, motion, end_sites=ends))
    bvh = read_bvh(path)
    positions, quats = bvh.forward_kinematics()
    m = load_bvh_motion(path)
    np.testing.assert_allclose(
        positions[:, bvh.index("LeftHand")], m.positions[:, JOINT_INDEX["left_wrist"]]
    )
    np.testing.assert_allclose(quats[:, bvh.index("Head")], m.quaternions[:, JOINT_INDEX["head"]])
    # A skeleton no profile knows is taken as Y-up, BVH's custom.
    chain = [("a", -1, np.zeros(3), ("Yrotation",)), ("b", 0, np.array([0, 2.0, 0]), ())]
    other = read_bvh(write(tmp_path, bvh_text(chain, np.zeros((1, 1))), "chain.bvh"))
    np.testing.assert_allclose(other.forward_kinematics(units="m")[0][0, 1], [0, 0, 2.0])


# ------------------------------------------------------------------------------------------
# Units and up axis


def _to_zup(joints, motion, ends):
    """The same skeleton and motion written Z-up: a relabelling of axes (x, y, z) -> (z, x, y)."""
    relabel = {"X": "Y", "Y": "Z", "Z": "X"}
    perm = lambda v: np.array([v[2], v[0], v[1]])  # noqa: E731
    new_joints = [
        (n, p, perm(o), tuple(relabel[c[0]] + c[1:] for c in ch)) for n, p, o, ch in joints
    ]
    return new_joints, motion, {k: perm(v) for k, v in ends.items()}


def _scaled(joints, motion, ends, factor):
    cols = []
    for _, _, _, channels in joints:
        cols += [factor if c.endswith("position") else 1.0 for c in channels]
    return (
        [(n, p, o * factor, ch) for n, p, o, ch in joints],
        motion * np.array(cols),
        {k: v * factor for k, v in ends.items()},
    )


def test_units_and_up_axis_are_detected(tmp_path):
    joints, ends = human_joints()
    motion = random_motion(joints, 5, np.random.default_rng(1), degrees=15.0)
    variants = {
        "ycm": (joints, motion, ends),
        "zm": _to_zup(*_scaled(joints, motion, ends, 0.01)),
        "yinch": _scaled(joints, motion, ends, 1 / 2.54),
        "zmm": _to_zup(*_scaled(joints, motion, ends, 10.0)),
    }
    results = {}
    for key, (j, m, e) in variants.items():
        results[key] = load_bvh_motion(write(tmp_path, bvh_text(j, m, end_sites=e), f"{key}.bvh"))
    base = results["ycm"]
    assert base.source.endswith(":lafan1")
    pelvis, head = JOINT_INDEX["pelvis"], JOINT_INDEX["head"]
    assert 0.8 < base.rest.positions[pelvis, 2] < 1.1  # 95 cm up, on the Z axis
    np.testing.assert_allclose(base.rest.positions[pelvis], [0, 0, 0.95], atol=1e-12)
    # Y-up facing +Z becomes Z-up facing +X: the left arm (+X in the file) points to +Y.
    assert base.rest.position("left_wrist")[1] > 0.5
    assert head != pelvis and (base.positions[:, head, 2] > base.positions[:, pelvis, 2]).all()
    for key, motion_k in results.items():
        np.testing.assert_allclose(motion_k.positions, base.positions, atol=1e-9, err_msg=key)
        np.testing.assert_allclose(
            np.abs(np.sum(motion_k.quaternions * base.quaternions, -1)), 1.0, atol=1e-9, err_msg=key
        )
        np.testing.assert_allclose(motion_k.rest.positions, base.rest.positions, atol=1e-9)
    # Forcing the units or the axis overrides detection.
    path = tmp_path / "ycm.bvh"
    forced = load_bvh_motion(path, units="m")
    np.testing.assert_allclose(forced.positions, base.positions * 100, atol=1e-7)
    np.testing.assert_allclose(load_bvh_motion(path, units=0.01).positions, base.positions)
    sideways = load_bvh_motion(path, up="z")
    np.testing.assert_allclose(sideways.rest.positions[pelvis], [0, 0.95, 0], atol=1e-12)
    with pytest.raises(ParseError, match="unknown units"):
        load_bvh_motion(path, units="furlong")
    with pytest.raises(ParseError, match="up axis"):
        load_bvh_motion(path, up="x")


def test_motion_timestamps_rest_and_missing_joints(tmp_path):
    joints, _ends = human_joints(drop=("LeftToe", "RightToe"))
    motion = random_motion(joints, 4, np.random.default_rng(2))
    m = load_bvh_motion(write(tmp_path, bvh_text(joints, motion, frame_time=0.025, end_sites={})))
    np.testing.assert_allclose(m.timestamps, [0, 0.025, 0.05, 0.075])
    toe = JOINT_INDEX["left_toe"]
    assert not m.present[toe] and np.isnan(m.positions[:, toe]).all()
    assert m.present.sum() == 17 and m.frame(2).is_finite()
    np.testing.assert_allclose(m.rest.quaternions[m.present], np.tile([1.0, 0, 0, 0], (17, 1)))


# ------------------------------------------------------------------------------------------
# Syntax: whitespace, line endings, names


def test_crlf_tabs_odd_spacing_and_names(tmp_path):
    joints, ends = human_joints({"Hips": "my rig:Hips", "Spine": "Spine Lower"})
    motion = random_motion(joints, 3, np.random.default_rng(5))
    plain = read_bvh(write(tmp_path, bvh_text(joints, motion, end_sites=ends), "plain.bvh"))
    odd_text = bvh_text(joints, motion, end_sites=ends, newline="\r\n", indent=" \t  ")
    odd_text = odd_text.replace("OFFSET ", "OFFSET\t  ").replace("MOTION\r\n", "MOTION \r\n\r\n")
    odd_text = odd_text.replace("Frame Time: ", "Frame Time:\t")
    odd = read_bvh(write(tmp_path, "\ufeff" + odd_text + "\r\n  \r\n", "odd.bvh"))
    assert odd.names == plain.names
    assert odd.names[0] == "my rig:Hips" and odd.names[1] == "Spine Lower"
    np.testing.assert_array_equal(odd.motion, plain.motion)
    np.testing.assert_array_equal(odd.offsets, plain.offsets)
    assert odd.frame_time == plain.frame_time


def test_brace_on_the_joint_line_and_no_end_site(tmp_path):
    text = (
        "HIERARCHY\nROOT a {\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n"
        " JOINT b {\n  OFFSET 0 1 0\n  CHANNELS 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n"
        "0 0 90\n"
    )
    bvh = read_bvh(write(tmp_path, text))
    assert bvh.names == ["a", "b"] and bvh.channels[1] == () and bvh.end_sites == []
    positions, _ = bvh.forward_kinematics(units=1, up="z")
    np.testing.assert_allclose(positions[0, 1], [-1, 0, 0], atol=1e-12)


def test_several_root_hierarchies(tmp_path):
    joints = [
        ("a", -1, np.array([1.0, 0, 0]), ("Xposition", "Zrotation")),
        ("a2", 0, np.array([0, 1.0, 0]), ()),
        ("b", -1, np.array([0, 0, 5.0]), ("Xrotation",)),
        ("b2", 2, np.array([0, 1.0, 0]), ()),
    ]
    bvh = read_bvh(write(tmp_path, bvh_text(joints, np.array([[2.0, 90.0, 90.0]]))))
    assert list(bvh.parents) == [-1, 0, -1, 2]
    positions, _ = bvh.forward_kinematics(units=1, up="z")
    np.testing.assert_allclose(
        positions[0], [[2, 0, 0], [1, 0, 0], [0, 0, 5], [0, 0, 6]], atol=1e-12
    )


# ------------------------------------------------------------------------------------------
# Malformed input: one clear error naming file, line and expectation

GOOD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333
0 90 0 1 2 3 4 5 6
0 91 0 1 2 3 4 5 6
"""


def _replace_line(n: int, new: str | None) -> str:
    lines = GOOD.splitlines()
    if new is None:
        del lines[n - 1]
    else:
        lines[n - 1] = new
    return "\n".join(lines) + "\n"


MALFORMED = [
    (_replace_line(7, None), 7, "expected '{' after JOINT name, got 'OFFSET'"),
    (_replace_line(1, "HIERARCH"), 1, "expected 'HIERARCHY'"),
    (_replace_line(2, "JOINT Hips"), 2, "expected 'ROOT'"),
    (_replace_line(8, "    OFFSET 0 ten 0"), 8, "expected 3 numbers after OFFSET"),
    (_replace_line(8, "    OFFSET 0 1"), 8, "expected 3 numbers after OFFSET, got 2"),
    (_replace_line(9, "    CHANNELS 3 Zrotation Xrotation"), 9, "expected 3 channel names"),
    (
        _replace_line(9, "    CHANNELS 3 Zrotation Xrotation Wrotation"),
        9,
        "expected a channel name",
    ),
    (_replace_line(10, "    Edn Site"), 10, "expected CHANNELS, JOINT, End Site or '}'"),
    (_replace_line(16, "MOTOIN"), 16, "expected 'MOTION'"),
    (_replace_line(17, "Frames: two"), 17, "expected an integer after 'Frames:'"),
    (_replace_line(18, "Frame Time: fast"), 18, "expected a number after 'Frame Time:'"),
    (_replace_line(18, "Frames Time: 0.1"), 18, "expected 'Frame Time:'"),
    (_replace_line(20, None), 19, "truncated MOTION data: expected 2 frames"),
    (_replace_line(20, "0 91 0 1 2 3 4 5"), 20, "expected 9 values on frame 2, got 8"),
    (_replace_line(19, "0 90 0 1 x 3 4 5 6"), 19, "expected a number, got 'x'"),
    (_replace_line(19, "0 90 0 1 nan 3 4 5 6"), 19, "expected finite numbers"),
    (GOOD + "0 92 0 1 2 3 4 5 6\n", 21, "expected 2 frames as 'Frames:' says, found 3"),
    ("\n".join(GOOD.splitlines()[:12]) + "\n", 12, "unexpected end of file"),
]


@pytest.mark.parametrize("text,line,expected", MALFORMED, ids=[m[2][:40] for m in MALFORMED])
def test_malformed_input_names_line_and_expectation(tmp_path, text, line, expected):
    path = write(tmp_path, text, "walk.bvh")
    with pytest.raises(ParseError) as info:
        read_bvh(path)
    message = str(info.value)
    assert message.startswith(f"walk.bvh:{line}: "), message
    assert expected in message
    assert "\n" not in message


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(ParseError, match="cannot read"):
        read_bvh(tmp_path / "absent.bvh")
    with pytest.raises(ParseError, match=r"empty\.bvh:1: expected 'HIERARCHY'"):
        read_bvh(write(tmp_path, " \n\n", "empty.bvh"))
    assert isinstance(read_bvh(write(tmp_path, GOOD)), Bvh)


# ------------------------------------------------------------------------------------------
# The shared, real files


@pytest.mark.parametrize("name", SHARED_FILES)
def test_shared_files_match_bvhio(tmp_path, name):
    bvhio = pytest.importorskip("bvhio")
    src = shared_path("data", "mocap", f"{name}.bvh")
    full = read_bvh(src)
    # bvhio is slow (Python objects per joint and frame): compare on frames spread over the clip.
    picks = np.linspace(0, full.num_frames - 1, 6).round().astype(int)
    sub = tmp_path / "sub.bvh"
    lines = src.read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if line.strip().startswith("Frames:"))
    sub.write_text(
        "\n".join(
            lines[:i] + [f"Frames: {len(picks)}", lines[i + 1]] + [lines[i + 2 + p] for p in picks]
        )
        + "\n"
    )
    root = bvhio.readAsHierarchy(str(sub))
    layout = [j for j, _, _ in root.layout()]
    assert [j.Name for j in layout] == full.names
    ref = []
    for f in range(len(picks)):
        root.loadPose(f, recursive=True)
        ref.append([list(j.PositionWorld) for j in layout])
    ours, _ = full.forward_kinematics(picks, units=1.0, up="z")  # source units and axes
    scale = SOURCE_METRES_PER_UNIT.get(name, 0.01)
    # 1e-6 m, plus the float32 rounding of bvhio's glm.vec3 arithmetic on large coordinates.
    tol = 1e-6 / scale + 4e-7 * np.abs(ref).max()
    np.testing.assert_allclose(ours, np.array(ref), atol=tol, rtol=0)


@pytest.mark.parametrize("name", SHARED_FILES)
def test_shared_files_load_as_human_motion(name):
    path = shared_path("data", "mocap", f"{name}.bvh")
    if name == "sinusoidal":
        with pytest.raises(SkeletonError, match=r"unknown skeleton.*left_shoulder.*YAML"):
            load_bvh_motion(path)
        return
    bvh = read_bvh(path)
    m = load_bvh_motion(path)
    assert len(m) == bvh.num_frames
    np.testing.assert_allclose(np.diff(m.timestamps), bvh.frame_time)
    p = m.present
    assert np.isfinite(m.positions[:, p]).all() and np.isfinite(m.quaternions[:, p]).all()
    np.testing.assert_allclose(np.linalg.norm(m.quaternions[:, p], axis=-1), 1.0, atol=1e-12)
    # A standing human in metres, Z up: pelvis about 1 m above the ankles, head above the pelvis.
    f0 = m.frame(0)
    ankles = 0.5 * (f0.position("left_ankle") + f0.position("right_ankle"))
    assert 0.6 < f0.position("pelvis")[2] - ankles[2] < 1.1
    assert f0.position("head")[2] > f0.position("pelvis")[2] + 0.3
    shoulder_width = np.linalg.norm(f0.position("left_shoulder") - f0.position("right_shoulder"))
    assert 0.2 < shoulder_width < 0.6
    np.testing.assert_allclose(m.rest.quaternions[p], np.tile([1.0, 0, 0, 0], (p.sum(), 1)))
