"""Unit-quaternion attitude math (Fjellstad & Fossen, section 2).

Symbols
=======
=========  ==============================================  ======  ===========
symbol     meaning                                         unit    frame
=========  ==============================================  ======  ===========
q          unit quaternion [eta, eps1, eps2, eps3]         -       body -> NED
eta        scalar part of q                                -       -
eps        vector part of q                                -       -
R(q)       rotation matrix, x_dot = R(q) v  (eq. 2)        -       body -> NED
U(q)       4x3 angular velocity map, q_dot = U omega / 2   -       -
omega      angular velocity [p, q, r]                      rad/s   body
q_d        desired attitude                                -       D -> NED
q~         error quaternion conj(q_d) q  (R(q~) = R_d^T R) -       body -> D
alpha, n   rotation angle and unit axis (eq. 37)           rad, -  -
=========  ==============================================  ======  ===========

Quaternions are 4-tuples [w, x, y, z] (MAVLink's order), Hamilton product.
q and -q are the same attitude (double cover, eq. 16); :func:`canonical`
picks the one with eta >= 0, as the paper does for q_d.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from uuv_autopilot.gnc.vec import Quat, Vec, mat3_t_vec, mat3_vec

IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)


def quat_mul(a: Sequence[float], b: Sequence[float]) -> Quat:
    """Hamilton product a b, so that R(a b) = R(a) R(b) (eq. 5)."""
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


def quat_conj(q: Sequence[float]) -> Quat:
    """Conjugate (eq. 3); for a unit quaternion also the inverse (eq. 4)."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_norm(q: Sequence[float]) -> float:
    return math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


def normalize(q: Sequence[float]) -> Quat:
    """q / |q|; raises ValueError for a zero or non-finite quaternion."""
    n = quat_norm(q)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"cannot normalise quaternion {tuple(q)}: norm {n} must be finite and non-zero")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def canonical(q: Sequence[float]) -> Quat:
    """The representative of the double cover with eta >= 0 (section 2)."""
    if q[0] < 0.0:
        return (-q[0], -q[1], -q[2], -q[3])
    return (q[0], q[1], q[2], q[3])


def error_quaternion(q_d: Sequence[float], q: Sequence[float]) -> Quat:
    """q~ = conj(q_d) q, so that R(q~) = R_d^T R (eq. 15, R~1)."""
    return quat_mul(quat_conj(q_d), q)


def rotation_matrix(q: Sequence[float]) -> tuple[tuple[float, ...], ...]:
    """R(q) = I + 2 eta S(eps) + 2 S(eps)^2 (eq. 2), body -> NED."""
    e, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    ex, ey, ez = e * x, e * y, e * z
    return (
        (1.0 - 2.0 * (yy + zz), 2.0 * (xy - ez), 2.0 * (xz + ey)),
        (2.0 * (xy + ez), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - ex)),
        (2.0 * (xz - ey), 2.0 * (yz + ex), 1.0 - 2.0 * (xx + yy)),
    )


def rotate(q: Sequence[float], v: Vec) -> tuple[float, float, float]:
    """R(q) v: a body-frame vector expressed in NED (eq. 1)."""
    return mat3_vec(rotation_matrix(q), v)


def rotate_inverse(q: Sequence[float], v: Vec) -> tuple[float, float, float]:
    """R(q)^T v: a NED vector expressed in the body frame (eq. 4)."""
    return mat3_t_vec(rotation_matrix(q), v)


def u_matrix(q: Sequence[float]) -> tuple[tuple[float, ...], ...]:
    """U(q) = [-eps^T ; eta I + S(eps)] (eq. 6), 4x3, with U^T U = I."""
    e, x, y, z = q
    return (
        (-x, -y, -z),
        (e, -z, y),
        (z, e, -x),
        (-y, x, e),
    )


def quat_derivative(q: Sequence[float], omega: Vec) -> Quat:
    """q_dot = 1/2 U(q) omega (eq. 1, 6)."""
    e, x, y, z = q
    p, r, s = omega
    return (
        0.5 * (-x * p - y * r - z * s),
        0.5 * (e * p - z * r + y * s),
        0.5 * (z * p + e * r - x * s),
        0.5 * (-y * p + x * r + e * s),
    )


def omega_from_quat_derivative(q: Sequence[float], q_dot: Sequence[float]) -> tuple[float, float, float]:
    """omega = 2 U(q)^T q_dot (eq. 7)."""
    e, x, y, z = q
    a, b, c, d = q_dot
    return (
        2.0 * (-x * a + e * b + z * c - y * d),
        2.0 * (-y * a - z * b + e * c + x * d),
        2.0 * (-z * a + y * b - x * c + e * d),
    )


def from_axis_angle(axis: Vec, angle_rad: float) -> Quat:
    """eta = cos(alpha/2), eps = n sin(alpha/2) (eq. 37); the axis is normalised."""
    n = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"rotation axis {tuple(axis)} must be a finite non-zero vector")
    s = math.sin(0.5 * angle_rad) / n
    return (math.cos(0.5 * angle_rad), axis[0] * s, axis[1] * s, axis[2] * s)


def to_axis_angle(q: Sequence[float]) -> tuple[tuple[float, float, float], float]:
    """Unit axis n and angle alpha in [0, pi] of the shorter rotation (eq. 37).

    Uses atan2 so that small angles keep full precision; for the identity the
    axis is undefined and [1, 0, 0] is returned.
    """
    e, x, y, z = canonical(q)
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-15:
        return (1.0, 0.0, 0.0), 0.0
    return (x / s, y / s, z / s), 2.0 * math.atan2(s, e)


def error_angle(q: Sequence[float]) -> float:
    """Rotation angle in [0, pi] of an (error) quaternion, blind to its sign."""
    s = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return 2.0 * math.atan2(s, abs(q[0]))


def from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """Quaternion of the zyx (yaw, pitch, roll) Euler angles, body -> NED."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def to_euler(q: Sequence[float]) -> tuple[float, float, float]:
    """zyx Euler angles (roll, pitch, yaw) in rad; pitch is clamped at +-pi/2.

    Only for display and MAVLink ATTITUDE: the controller never uses Euler angles.
    """
    e, x, y, z = q
    roll = math.atan2(2.0 * (e * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = max(-1.0, min(1.0, 2.0 * (e * y - z * x)))
    pitch = math.asin(sin_pitch)
    yaw = math.atan2(2.0 * (e * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def from_rotation_matrix(m: Sequence[Sequence[float]]) -> Quat:
    """Quaternion of a rotation matrix (largest-pivot method), with eta >= 0."""
    trace = m[0][0] + m[1][1] + m[2][2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s)
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2])
        q = ((m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s)
    elif m[1][1] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2])
        q = ((m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1])
        q = ((m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s)
    return canonical(normalize(q))


def integrate(q: Sequence[float], omega: Vec, dt_s: float) -> Quat:
    """Attitude after dt_s at constant body rate omega: q exp(omega dt / 2), exactly unit."""
    p, r, s = omega
    w = math.sqrt(p * p + r * r + s * s)
    half = 0.5 * w * dt_s
    if w < 1e-12:
        k = 0.5 * dt_s
        dq = (1.0, p * k, r * k, s * k)
    else:
        k = math.sin(half) / w
        dq = (math.cos(half), p * k, r * k, s * k)
    return normalize(quat_mul(q, dq))
