"""Properties of the quaternion attitude math, with scipy's Rotation as the oracle."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from uuv_autopilot.gnc import attitude as att

settings.register_profile("attitude", deadline=None, max_examples=150)
settings.load_profile("attitude")

component = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def unit_quaternions(draw):
    raw = [draw(component) for _ in range(4)]
    n = math.sqrt(sum(v * v for v in raw))
    if n < 0.1:
        raw, n = [1.0, 0.0, 0.0, 0.0], 1.0
    return tuple(v / n for v in raw)


vectors3 = st.tuples(*[st.floats(-3.0, 3.0, allow_nan=False)] * 3)


def scipy_rot(q):
    return Rotation.from_quat(q, scalar_first=True)


@given(unit_quaternions())
def test_rotation_matrix_matches_scipy(q):
    np.testing.assert_allclose(att.rotation_matrix(q), scipy_rot(q).as_matrix(), atol=1e-12)


@given(unit_quaternions(), vectors3)
def test_rotate_and_rotate_inverse_are_inverses_and_match_scipy(q, v):
    np.testing.assert_allclose(att.rotate(q, v), scipy_rot(q).apply(v), atol=1e-12)
    np.testing.assert_allclose(att.rotate_inverse(q, att.rotate(q, v)), v, atol=1e-12)


@given(unit_quaternions(), unit_quaternions())
def test_rotation_of_product_is_product_of_rotations(q1, q2):
    lhs = np.array(att.rotation_matrix(q1)) @ np.array(att.rotation_matrix(q2))
    np.testing.assert_allclose(lhs, att.rotation_matrix(att.quat_mul(q1, q2)), atol=1e-12)


@given(unit_quaternions(), unit_quaternions())
def test_quat_mul_matches_scipy_composition(q1, q2):
    ref = (scipy_rot(q1) * scipy_rot(q2)).as_quat(scalar_first=True)
    got = att.quat_mul(q1, q2)
    sign = 1.0 if np.dot(ref, got) >= 0.0 else -1.0
    np.testing.assert_allclose(got, sign * ref, atol=1e-12)


@given(unit_quaternions())
def test_q_and_minus_q_give_the_same_rotation(q):
    minus = tuple(-v for v in q)
    np.testing.assert_allclose(att.rotation_matrix(q), att.rotation_matrix(minus), atol=1e-15)


@given(unit_quaternions())
def test_u_transpose_u_is_identity(q):
    u = np.array(att.u_matrix(q))
    np.testing.assert_allclose(u.T @ u, np.eye(3), atol=1e-12)


@given(unit_quaternions())
def test_conjugate_is_inverse_rotation(q):
    np.testing.assert_allclose(
        att.rotation_matrix(att.quat_conj(q)), np.array(att.rotation_matrix(q)).T, atol=1e-12
    )
    np.testing.assert_allclose(att.quat_mul(q, att.quat_conj(q)), att.IDENTITY, atol=1e-12)


@given(unit_quaternions(), unit_quaternions())
def test_error_quaternion_rotates_desired_frame_into_body_frame(q_d, q):
    # R(q~) = R_d^T R (eq. 15, R~1)
    r_err = np.array(att.rotation_matrix(q_d)).T @ np.array(att.rotation_matrix(q))
    np.testing.assert_allclose(att.rotation_matrix(att.error_quaternion(q_d, q)), r_err, atol=1e-12)


@given(unit_quaternions(), vectors3)
def test_omega_from_quat_derivative_inverts_quat_derivative(q, omega):
    q_dot = att.quat_derivative(q, omega)
    np.testing.assert_allclose(att.omega_from_quat_derivative(q, q_dot), omega, atol=1e-12)
    # q_dot is tangent to the unit sphere and equals U(q) omega / 2 (eq. 1, 6)
    assert abs(np.dot(q, q_dot)) < 1e-12
    np.testing.assert_allclose(q_dot, 0.5 * np.array(att.u_matrix(q)) @ omega, atol=1e-12)


@given(unit_quaternions(), st.tuples(*[component] * 4))
def test_quat_derivative_recovers_any_tangent_q_dot(q, raw):
    qv = np.array(q)
    tangent = np.array(raw) - np.dot(raw, qv) * qv
    omega = att.omega_from_quat_derivative(q, tangent)
    np.testing.assert_allclose(att.quat_derivative(q, omega), tangent, atol=1e-12)


@given(vectors3, st.floats(-2 * math.pi, 2 * math.pi, allow_nan=False))
def test_from_axis_angle_matches_scipy_rotvec(axis, angle):
    n = np.linalg.norm(axis)
    if n < 1e-3:
        return
    q = att.from_axis_angle(axis, angle)
    ref = Rotation.from_rotvec(np.array(axis) / n * angle)
    np.testing.assert_allclose(att.rotation_matrix(q), ref.as_matrix(), atol=1e-12)


@given(unit_quaternions())
def test_to_axis_angle_matches_scipy_rotvec(q):
    axis, angle = att.to_axis_angle(q)
    rotvec = scipy_rot(q).as_rotvec()
    assert 0.0 <= angle <= math.pi + 1e-12
    assert angle == pytest.approx(np.linalg.norm(rotvec), abs=1e-9)
    if 1e-6 < angle < math.pi - 1e-6:
        np.testing.assert_allclose(np.array(axis) * angle, rotvec, atol=1e-9)


@given(unit_quaternions())
def test_error_angle_is_rotation_magnitude_for_either_sign(q):
    mag = scipy_rot(q).magnitude()
    assert att.error_angle(q) == pytest.approx(mag, abs=1e-9)
    assert att.error_angle(tuple(-v for v in q)) == pytest.approx(mag, abs=1e-9)


def test_to_axis_angle_of_identity_is_zero_angle():
    assert att.to_axis_angle(att.IDENTITY) == ((1.0, 0.0, 0.0), 0.0)


angles = st.floats(-math.pi, math.pi, allow_nan=False)


@given(angles, st.floats(-1.5, 1.5, allow_nan=False), angles)
def test_from_euler_matches_scipy_intrinsic_zyx(roll, pitch, yaw):
    q = att.from_euler(roll, pitch, yaw)
    ref = Rotation.from_euler("ZYX", [yaw, pitch, roll])
    np.testing.assert_allclose(att.rotation_matrix(q), ref.as_matrix(), atol=1e-12)


@given(unit_quaternions())
def test_to_euler_matches_scipy_away_from_gimbal_lock(q):
    # R[2, 0] = -sin(pitch): decide before scipy, which warns at gimbal lock
    assume(abs(scipy_rot(q).as_matrix()[2, 0]) < math.cos(1e-3))
    yaw, pitch, roll = scipy_rot(q).as_euler("ZYX")
    got = att.to_euler(q)
    wrapped = np.angle(np.exp(1j * (np.array(got) - (roll, pitch, yaw))))
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-9)
    np.testing.assert_allclose(att.rotation_matrix(att.from_euler(*got)), att.rotation_matrix(q), atol=1e-9)


@given(unit_quaternions())
def test_from_rotation_matrix_recovers_quaternion_up_to_sign(q):
    got = att.from_rotation_matrix(att.rotation_matrix(q))
    assert got[0] >= 0.0
    sign = 1.0 if np.dot(got, q) >= 0.0 else -1.0
    np.testing.assert_allclose(got, sign * np.array(q), atol=1e-9)
    ref = Rotation.from_matrix(att.rotation_matrix(q)).as_quat(scalar_first=True)
    sign = 1.0 if np.dot(got, ref) >= 0.0 else -1.0
    np.testing.assert_allclose(got, sign * ref, atol=1e-9)


@pytest.mark.parametrize(
    "q",
    [
        (0.0, 1.0, 0.0, 0.0),  # upside down (roll pi): trace -1, first-axis pivot
        (0.0, 0.0, 1.0, 0.0),
        (0.0, 0.0, 0.0, 1.0),
        (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0),
    ],
)
def test_from_rotation_matrix_handles_half_turns(q):
    got = att.from_rotation_matrix(att.rotation_matrix(q))
    np.testing.assert_allclose(att.rotation_matrix(got), att.rotation_matrix(q), atol=1e-12)


@given(unit_quaternions())
def test_canonical_has_non_negative_eta_and_same_rotation(q):
    c = att.canonical(q)
    assert c[0] >= 0.0
    np.testing.assert_allclose(att.rotation_matrix(c), att.rotation_matrix(q), atol=1e-15)


@given(unit_quaternions(), vectors3, st.floats(0.0, 0.5))
def test_integrate_matches_constant_rate_rotation_and_keeps_unit_norm(q, omega, dt):
    got = att.integrate(q, omega, dt)
    assert att.quat_norm(got) == pytest.approx(1.0, abs=1e-12)
    ref = scipy_rot(q) * Rotation.from_rotvec(np.array(omega) * dt)
    np.testing.assert_allclose(att.rotation_matrix(got), ref.as_matrix(), atol=1e-10)


def test_normalize_rejects_zero_and_non_finite_quaternions():
    with pytest.raises(ValueError, match="norm"):
        att.normalize((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="norm"):
        att.normalize((math.nan, 0.0, 0.0, 0.0))


def test_from_axis_angle_rejects_zero_axis():
    with pytest.raises(ValueError, match="axis"):
        att.from_axis_angle((0.0, 0.0, 0.0), 1.0)
