"""Rigid-body state and its RK4 integration (eq. 1 and eq. 9).

Symbols
=======
=========  ============================================  ==========  =====
symbol     meaning                                       unit        frame
=========  ============================================  ==========  =====
x          position [north, east, down]                  m           NED
q          attitude quaternion [eta, eps]                -           body->NED
nu         [u v w p q r]                                 m/s, rad/s  body
nu_c       water current velocity [v_c; 0]               m/s         body
nu_rel     nu - nu_c, velocity relative to the water     m/s, rad/s  body
tau        applied generalised force (thrusters)         N, N m      body
h          integration step                              s           -
=========  ============================================  ==========  =====

The state vector is a flat 13-tuple (x, q, nu) for speed. With a constant,
irrotational current v_c (NED) the hydrodynamic terms act on the relative
velocity (Fossen 2011, ch. 10): M nu_rel_dot + C(nu_rel) nu_rel +
D(nu_rel) nu_rel + g(q) = tau, and since nu_c = R^T v_c, its body-frame
derivative is -omega x nu_c, so nu_dot = nu_rel_dot - [omega x v_c_body; 0].
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from uuv_autopilot.gnc.model import Model

State13 = tuple[float, ...]


@dataclass(frozen=True)
class RigidBodyState:
    """Position (NED, m), attitude q (body->NED) and nu (body) at a time."""

    time_s: float
    position_m: tuple[float, float, float]
    q: tuple[float, float, float, float]
    nu: tuple[float, float, float, float, float, float]

    def as_vector(self) -> State13:
        return tuple(self.position_m) + tuple(self.q) + tuple(self.nu)

    @classmethod
    def from_vector(cls, time_s: float, x: Sequence[float]) -> RigidBodyState:
        return cls(time_s, tuple(x[0:3]), tuple(x[3:7]), tuple(x[7:13]))


def make_derivative(model: Model) -> Callable[[State13, Sequence[float], Sequence[float]], State13]:
    """f(state, tau, current_ned) = d state / dt, specialised to one model.

    The model's constants are bound to locals once, so that one evaluation
    is a few microseconds of float arithmetic (it runs four times per RK4 step).
    """
    mass = model.mass_times
    inverse_mass = model.inverse_mass_times
    dl = model.d_lin
    dq = model.d_quad
    W, B = model.W, model.B
    net = W - B
    ax = W * model.r_g[0] - B * model.r_b[0]
    ay = W * model.r_g[1] - B * model.r_b[1]
    az = W * model.r_g[2] - B * model.r_b[2]

    def derivative(s: State13, tau: Sequence[float], current_ned: Sequence[float]) -> State13:
        _, _, _, e, ex, ey, ez, u, v, w, p, qq, r = s
        # R(q), eq. (2)
        xx, yy, zz = ex * ex, ey * ey, ez * ez
        xy, xz, yz = ex * ey, ex * ez, ey * ez
        wx, wy, wz = e * ex, e * ey, e * ez
        r00, r01, r02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
        r10, r11, r12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
        r20, r21, r22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
        cn, ce, cd = current_ned
        # nu_c = R^T v_c
        uc = r00 * cn + r10 * ce + r20 * cd
        vc = r01 * cn + r11 * ce + r21 * cd
        wc = r02 * cn + r12 * ce + r22 * cd
        ur, vr, wr = u - uc, v - vc, w - wc
        # [a; b] = M nu_rel; C(nu_rel) nu_rel = [w x a ; v x a + w x b] (eq. 11)
        a0, a1, a2, b0, b1, b2 = mass((ur, vr, wr, p, qq, r))
        c0 = qq * a2 - r * a1
        c1 = r * a0 - p * a2
        c2 = p * a1 - qq * a0
        c3 = vr * a2 - wr * a1 + qq * b2 - r * b1
        c4 = wr * a0 - ur * a2 + r * b0 - p * b2
        c5 = ur * a1 - vr * a0 + p * b1 - qq * b0
        # g(q) with k = R^T e_3 (third row of R)
        k0, k1, k2 = r20, r21, r22
        g3 = -(ay * k2 - az * k1)
        g4 = -(az * k0 - ax * k2)
        g5 = -(ax * k1 - ay * k0)
        rhs0 = tau[0] - c0 - (dl[0] + dq[0] * abs(ur)) * ur + net * k0
        rhs1 = tau[1] - c1 - (dl[1] + dq[1] * abs(vr)) * vr + net * k1
        rhs2 = tau[2] - c2 - (dl[2] + dq[2] * abs(wr)) * wr + net * k2
        rhs3 = tau[3] - c3 - (dl[3] + dq[3] * abs(p)) * p - g3
        rhs4 = tau[4] - c4 - (dl[4] + dq[4] * abs(qq)) * qq - g4
        rhs5 = tau[5] - c5 - (dl[5] + dq[5] * abs(r)) * r - g5
        n0, n1, n2, n3, n4, n5 = inverse_mass((rhs0, rhs1, rhs2, rhs3, rhs4, rhs5))  # eq. (9)
        # d/dt nu_c = -omega x nu_c
        n0 -= qq * wc - r * vc
        n1 -= r * uc - p * wc
        n2 -= p * vc - qq * uc
        return (
            r00 * u + r01 * v + r02 * w,  # x_dot = R(q) v, eq. (1)
            r10 * u + r11 * v + r12 * w,
            r20 * u + r21 * v + r22 * w,
            0.5 * (-ex * p - ey * qq - ez * r),  # q_dot = U(q) omega / 2, eq. (1)
            0.5 * (e * p - ez * qq + ey * r),
            0.5 * (ez * p + e * qq - ex * r),
            0.5 * (-ey * p + ex * qq + e * r),
            n0, n1, n2, n3, n4, n5,
        )

    return derivative


_NO_CURRENT = (0.0, 0.0, 0.0)


def make_rk4(model: Model) -> Callable[..., State13]:
    """step(state, tau, h, current_ned=(0,0,0)) -> state after h, classic RK4.

    tau is held over the step (zero-order hold of the actuators); the
    quaternion is renormalised after the step so its norm stays 1.
    """
    f = make_derivative(model)

    def step(s: State13, tau: Sequence[float], h: float, current_ned: Sequence[float] = _NO_CURRENT) -> State13:
        k1 = f(s, tau, current_ned)
        hh = 0.5 * h
        k2 = f([s[i] + hh * k1[i] for i in range(13)], tau, current_ned)
        k3 = f([s[i] + hh * k2[i] for i in range(13)], tau, current_ned)
        k4 = f([s[i] + h * k3[i] for i in range(13)], tau, current_ned)
        h6 = h / 6.0
        out = [s[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(13)]
        n = math.sqrt(out[3] * out[3] + out[4] * out[4] + out[5] * out[5] + out[6] * out[6])
        out[3] /= n
        out[4] /= n
        out[5] /= n
        out[6] /= n
        return tuple(out)

    return step
