"""humdex.geometry against SciPy's Rotation (scalar-first quaternions, extrinsic/intrinsic Euler)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from humdex import geometry as g


def _wxyz(rot: Rotation) -> np.ndarray:
    return rot.as_quat(scalar_first=True)


@pytest.fixture
def rots() -> Rotation:
    return Rotation.random(500, random_state=11)


def test_quat_to_matrix_normalises_and_broadcasts(rots):
    q = _wxyz(rots).reshape(5, 100, 4) * 3.0  # not unit length
    np.testing.assert_allclose(
        g.quat_to_matrix(q), rots.as_matrix().reshape(5, 100, 3, 3), atol=1e-12
    )
    assert g.quat_to_matrix(q[0, 0]).shape == (3, 3)


def test_matrix_to_quat_is_scipy_with_w_non_negative(rots):
    q = g.matrix_to_quat(rots.as_matrix())
    ref = _wxyz(rots)
    ref *= np.where(ref[:, :1] < 0, -1.0, 1.0)
    np.testing.assert_allclose(q, ref, atol=1e-12)
    assert (q[:, 0] >= 0).all()
    assert g.matrix_to_quat(rots.as_matrix()[0]).shape == (4,)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, -2, 0.5]])
def test_matrix_to_quat_near_half_turns(axis):
    """Half turns (w = 0) and almost half turns, where reading q from the trace alone fails."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    for angle in (math.pi, math.pi - 1e-7, math.pi - 1e-3):
        rot = Rotation.from_rotvec(angle * axis)
        q = g.matrix_to_quat(rot.as_matrix())
        np.testing.assert_allclose(g.quat_to_matrix(q), rot.as_matrix(), atol=1e-12)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12


def test_quat_mul_and_rotate_compose_like_scipy(rots):
    a, b = rots[:250], rots[250:]
    np.testing.assert_allclose(
        g.quat_to_matrix(g.quat_mul(_wxyz(a), _wxyz(b))), (a * b).as_matrix(), atol=1e-12
    )
    v = np.random.default_rng(0).normal(size=(250, 3))
    np.testing.assert_allclose(g.quat_rotate(_wxyz(a), v), a.apply(v), atol=1e-12)
    np.testing.assert_allclose(
        g.quat_to_matrix(g.quat_conjugate(_wxyz(a))), a.inv().as_matrix(), atol=1e-12
    )
    # one quaternion against many (broadcasting), and the scalar twins on plain floats
    np.testing.assert_allclose(
        g.quat_to_matrix(g.quat_mul(_wxyz(a[0]), _wxyz(b))), (a[0] * b).as_matrix(), atol=1e-12
    )
    qa, qb = _wxyz(a[3]).tolist(), _wxyz(b[3]).tolist()
    np.testing.assert_allclose(g.quat_mul_scalar(qa, qb), g.quat_mul(qa, qb), atol=1e-15)
    np.testing.assert_allclose(
        g.quat_rotate_scalar(qa, v[3].tolist()), a[3].apply(v[3]), atol=1e-12
    )
    np.testing.assert_allclose(g.quat_normalize_scalar([2.0 * c for c in qa]), qa, atol=1e-15)


def test_axis_angle_and_axis_rotations():
    q = g.quat_from_axis_angle([0, 0, 5.0], 0.7)
    np.testing.assert_allclose(q, _wxyz(Rotation.from_rotvec([0, 0, 0.7])), atol=1e-15)
    angles = np.linspace(-4, 4, 12).reshape(3, 4)
    for axis, name in enumerate("xyz"):
        ref = Rotation.from_euler(name, angles.reshape(-1, 1)).as_matrix().reshape(3, 4, 3, 3)
        np.testing.assert_allclose(g.axis_rotation(axis, angles), ref, atol=1e-12)
    np.testing.assert_allclose(
        g.yaw_matrix(angles),
        Rotation.from_euler("z", angles.reshape(-1, 1)).as_matrix().reshape(3, 4, 3, 3),
        atol=1e-12,
    )
    assert g.yaw_matrix(0.5).shape == (3, 3)


def test_rpy_matrix_is_urdf_fixed_axis_xyz():
    rpy = (0.3, -1.1, 2.5)
    np.testing.assert_allclose(
        g.rpy_matrix(rpy), Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-12
    )


def test_roll_pitch_yaw_is_intrinsic_zyx(rots):
    q = _wxyz(rots) * 1.7  # not unit length
    np.testing.assert_allclose(g.roll_pitch_yaw(q), rots.as_euler("ZYX")[:, ::-1], atol=1e-9)
    # the scalar form equals the vectorised one, at gimbal lock (pitch +90 deg) too
    q[:3] = [[1, 0, 0, 0], [0.5, 0.5, 0.5, 0.5], [math.sqrt(0.5), 0, math.sqrt(0.5), 0]]
    scalar = np.array([g.roll_pitch_yaw_scalar(*row) for row in q.tolist()])
    np.testing.assert_allclose(scalar, g.roll_pitch_yaw(q), atol=1e-12)


def test_roll_pitch_yaw_at_gimbal_lock_and_bad_input():
    """sin(pitch) rounding past +-1 is clipped, not a math domain error; NaN and zero give NaN."""
    half = math.pi / 4
    q = [math.cos(half), 0.0, math.sin(half) * (1 + 1e-15), 0.0]
    assert g.roll_pitch_yaw_scalar(*q)[1] == pytest.approx(math.pi / 2)
    assert g.roll_pitch_yaw(np.array(q))[1] == pytest.approx(math.pi / 2)
    assert all(math.isnan(v) for v in g.roll_pitch_yaw_scalar(math.nan, 0.0, 0.0, 1.0))
    assert all(math.isnan(v) for v in g.roll_pitch_yaw_scalar(0.0, 0.0, 0.0, 0.0))


def test_wrap_angle():
    a = np.linspace(-20, 20, 401)
    w = g.wrap_angle(a)
    assert (w > -math.pi).all() and (w <= math.pi).all()
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert g.wrap_angle(-math.pi) == pytest.approx(math.pi)
    np.testing.assert_allclose([g.wrap_angle_scalar(x) for x in a.tolist()], w, atol=1e-12)


def test_rotation_error_is_the_rotation_vector_from_current_to_target(rots):
    target, current = rots[:250], rots[250:]
    expected = (target * current.inv()).as_rotvec()
    np.testing.assert_allclose(
        g.rotation_error(target.as_matrix(), current.as_matrix()), expected, atol=1e-9
    )
    same = g.rotation_error(target.as_matrix(), target.as_matrix())
    np.testing.assert_allclose(same, 0.0, atol=1e-12)
