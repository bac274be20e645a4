"""Singularity-free 6-DOF tracking law (Fjellstad & Fossen, eq. 20-43).

Symbols
=======
==============  ==========================================================  ============  =========
symbol          meaning                                                     unit          frame
==============  ==========================================================  ============  =========
x, x_d          position, desired position                                  m             NED
x_d_dot/ddot    desired velocity and acceleration                           m/s, m/s^2    NED
x~              x - x_d (eq. 30)                                            m             NED
q, q_d          attitude, desired attitude                                  -             B/D->NED
q~              conj(q_d) q = [eta~, eps~] (R(q~) = R_d^T R, eq. 15)        -             B->D
nu = [v; w]     measured linear and angular velocity                        m/s, rad/s    body
omega_d^D       desired angular velocity and its derivative, D frame        rad/s(^2)     D
omega_d         R(q~)^T omega_d^D (eq. 18)                                  rad/s         body
omega~          omega - omega_d                                             rad/s         body
v_d             R^T(q) x_d_dot (section 4, with the ACTUAL attitude q)      m/s           body
K_P             lambda R^T(q_d) (eq. 35)                                    1/s           -
c               attitude gain of eq. (29)                                   1/s           -
W, W'           attitude Lyapunov function of Table 1 and dW/deta~          -             -
nu_r            virtual reference nu_d - Lambda e (eq. 27, 29, 40)          m/s, rad/s    body
s               nu - nu_r (eq. 20)                                          m/s, rad/s    body
K_d             velocity-error gain, diagonal or full 6x6 (eq. 24)          N s/m, ...    body
tau             M nu_r_dot + C(nu) nu_r + D(nu) nu_r + g - K_d s (eq. 24)   N, N m        body
V               1/2 s^T M s (eq. 21)                                        J             -
==============  ==========================================================  ============  =========

nu_r_dot is exact, not a finite difference: with the measured nu,
  x~_dot     = R v - x_d_dot,
  v_d_dot    = R^T x_d_ddot - omega x v_d                        (R^T_dot = -S(omega) R^T),
  d/dt(R_d^T x~) = -omega_d^D x (R_d^T x~) + R_d^T x~_dot         (R_d^T_dot = -S(omega_d^D) R_d^T),
  omega_d_dot = R(q~)^T omega_d_dot^D - omega~ x omega_d          (R(q~)^T_dot = -S(omega~) R(q~)^T),
  eta~_dot = -1/2 eps~^T omega~,  eps~_dot = 1/2 (eta~ I + S(eps~)) omega~   (eq. 19).
nu_r depends on (x, q, t) only, so these make nu_r_dot its true time derivative.

The law holds no state: :meth:`TrackingLaw.virtual_reference` and
:meth:`TrackingLaw.model_based_tau` are pure functions of their arguments and
the configuration given at construction.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field

from uuv_autopilot.gnc.lyapunov_w import WShape
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.vec import Quat, Vec6


def _as_gain_matrix(k_d) -> tuple[tuple[float, ...], ...]:
    """K_d as a 6x6 tuple from 6 diagonal entries or a 6x6 matrix; checks K_d = K_d^T >= 0."""
    rows = list(k_d)
    if len(rows) == 6 and all(isinstance(v, numbers.Real) for v in rows):
        if not all(math.isfinite(v) and v >= 0.0 for v in rows):
            raise ValueError(f"diagonal K_d entries must be finite and >= 0 (eq. 24), got {tuple(rows)}")
        return tuple(tuple(float(rows[i]) if i == j else 0.0 for j in range(6)) for i in range(6))
    if len(rows) != 6 or any(len(r) != 6 for r in rows):
        raise ValueError("K_d must be 6 diagonal entries or a 6x6 matrix")
    m = tuple(tuple(float(v) for v in r) for r in rows)
    if any(not math.isfinite(v) for r in m for v in r):
        raise ValueError("K_d entries must be finite")
    if any(abs(m[i][j] - m[j][i]) > 1e-9 * (1.0 + abs(m[i][j])) for i in range(6) for j in range(6)):
        raise ValueError("a full K_d must be symmetric (eq. 24 needs K_d = K_d^T >= 0)")
    import numpy as np  # setup only

    if np.linalg.eigvalsh(np.array(m)).min() < -1e-9:
        raise ValueError("K_d must be positive semi-definite (eq. 24)")
    return m


@dataclass(frozen=True)
class TrackingGains:
    """Gains of eq. (24), (29) and (35): K_P = lambda_ R^T(q_d), attitude gain c, K_d, and W."""

    lambda_: float = 1.0
    c: float = 1.0
    k_d: Sequence = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    w: WShape = field(default_factory=WShape)

    def __post_init__(self) -> None:
        for name in ("lambda_", "c"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a finite number > 0 (eq. 29, 35), got {v!r}")
        if not isinstance(self.w, WShape):
            raise ValueError(f"w must be a WShape, e.g. WShape(WKind.ONE_MINUS_ABS), not {self.w!r}")
        object.__setattr__(self, "k_d", _as_gain_matrix(self.k_d))

    @property
    def k_d_is_diagonal(self) -> bool:
        return all(self.k_d[i][j] == 0.0 for i in range(6) for j in range(6) if i != j)


@dataclass(frozen=True, slots=True)
class VirtualReference:
    """The kinematic part of the law: everything except the model feed-forward."""

    nu_r: Vec6  # eq. (27)
    nu_r_dot: Vec6
    s: Vec6  # eq. (20)
    kd_s: Vec6  # K_d s, subtracted in eq. (24) and (46)
    e: Vec6  # [x~; eps~] (eq. 30)
    q_err: Quat  # q~ = conj(q_d) q
    error_angle_rad: float  # rotation angle of q~ in [0, pi]
    W: float
    gain_clamped: bool  # W' was limited near a singular point of W


class TrackingLaw:
    """tau = M nu_r_dot + C(nu) nu_r + D(nu) nu_r + g(q) - K_d s (eq. 24) for one model and gains."""

    def __init__(self, model: Model, gains: TrackingGains | None = None) -> None:
        if not isinstance(model, Model):
            raise ValueError(f"model must be a uuv_autopilot.gnc.model.Model, not {type(model).__name__}")
        self._model = model
        self._gains = gains if gains is not None else TrackingGains()
        # derived from the gains once; read-only properties keep them from going stale
        self._w = self._gains.w.evaluator
        self._kd = self._gains.k_d
        self._kd_diag = tuple(self._kd[i][i] for i in range(6)) if self._gains.k_d_is_diagonal else None

    @property
    def model(self) -> Model:
        return self._model

    @property
    def gains(self) -> TrackingGains:
        """The gains of this law; for other gains build another TrackingLaw."""
        return self._gains

    def _core(self, x, q, nu, x_d, x_d_dot, x_d_ddot, q_d, w_dd, w_dd_dot):
        lam = self._gains.lambda_
        c2 = 2.0 * self._gains.c
        e0, e1, e2, e3 = q
        u, v, w, p, qq, r = nu
        # R(q), eq. (2)
        r00 = 1.0 - 2.0 * (e2 * e2 + e3 * e3)
        r01 = 2.0 * (e1 * e2 - e0 * e3)
        r02 = 2.0 * (e1 * e3 + e0 * e2)
        r10 = 2.0 * (e1 * e2 + e0 * e3)
        r11 = 1.0 - 2.0 * (e1 * e1 + e3 * e3)
        r12 = 2.0 * (e2 * e3 - e0 * e1)
        r20 = 2.0 * (e1 * e3 - e0 * e2)
        r21 = 2.0 * (e2 * e3 + e0 * e1)
        r22 = 1.0 - 2.0 * (e1 * e1 + e2 * e2)
        d0, d1, d2, d3 = q_d
        # R(q_d), eq. (2)
        a00 = 1.0 - 2.0 * (d2 * d2 + d3 * d3)
        a01 = 2.0 * (d1 * d2 - d0 * d3)
        a02 = 2.0 * (d1 * d3 + d0 * d2)
        a10 = 2.0 * (d1 * d2 + d0 * d3)
        a11 = 1.0 - 2.0 * (d1 * d1 + d3 * d3)
        a12 = 2.0 * (d2 * d3 - d0 * d1)
        a20 = 2.0 * (d1 * d3 - d0 * d2)
        a21 = 2.0 * (d2 * d3 + d0 * d1)
        a22 = 1.0 - 2.0 * (d1 * d1 + d2 * d2)
        # q~ = conj(q_d) q (eq. 15); R(q~) = R_d^T R
        te = d0 * e0 + d1 * e1 + d2 * e2 + d3 * e3
        t1 = d0 * e1 - d1 * e0 - d2 * e3 + d3 * e2
        t2 = d0 * e2 + d1 * e3 - d2 * e0 - d3 * e1
        t3 = d0 * e3 - d1 * e2 + d2 * e1 - d3 * e0
        # omega_d = R(q~)^T omega_d^D = R^T (R_d omega_d^D)   (eq. 18)
        wn0 = a00 * w_dd[0] + a01 * w_dd[1] + a02 * w_dd[2]
        wn1 = a10 * w_dd[0] + a11 * w_dd[1] + a12 * w_dd[2]
        wn2 = a20 * w_dd[0] + a21 * w_dd[1] + a22 * w_dd[2]
        wd0 = r00 * wn0 + r10 * wn1 + r20 * wn2
        wd1 = r01 * wn0 + r11 * wn1 + r21 * wn2
        wd2 = r02 * wn0 + r12 * wn1 + r22 * wn2
        an0 = a00 * w_dd_dot[0] + a01 * w_dd_dot[1] + a02 * w_dd_dot[2]
        an1 = a10 * w_dd_dot[0] + a11 * w_dd_dot[1] + a12 * w_dd_dot[2]
        an2 = a20 * w_dd_dot[0] + a21 * w_dd_dot[1] + a22 * w_dd_dot[2]
        ad0 = r00 * an0 + r10 * an1 + r20 * an2
        ad1 = r01 * an0 + r11 * an1 + r21 * an2
        ad2 = r02 * an0 + r12 * an1 + r22 * an2
        # omega~ = omega - omega_d
        o0, o1, o2 = p - wd0, qq - wd1, r - wd2
        # omega_d_dot = R(q~)^T omega_d_dot^D - omega~ x omega_d
        ad0 -= o1 * wd2 - o2 * wd1
        ad1 -= o2 * wd0 - o0 * wd2
        ad2 -= o0 * wd1 - o1 * wd0
        # x~ = x - x_d (eq. 30) and x~_dot = R v - x_d_dot (eq. 1)
        x0, x1, x2 = x[0] - x_d[0], x[1] - x_d[1], x[2] - x_d[2]
        n0, n1, n2 = x_d_dot
        xd0 = r00 * u + r01 * v + r02 * w - n0
        xd1 = r10 * u + r11 * v + r12 * w - n1
        xd2 = r20 * u + r21 * v + r22 * w - n2
        # y = R_d^T x~ and y_dot = -omega_d^D x y + R_d^T x~_dot   (K_P of eq. 35)
        y0 = a00 * x0 + a10 * x1 + a20 * x2
        y1 = a01 * x0 + a11 * x1 + a21 * x2
        y2 = a02 * x0 + a12 * x1 + a22 * x2
        g0, g1, g2 = w_dd
        yd0 = a00 * xd0 + a10 * xd1 + a20 * xd2 - (g1 * y2 - g2 * y1)
        yd1 = a01 * xd0 + a11 * xd1 + a21 * xd2 - (g2 * y0 - g0 * y2)
        yd2 = a02 * xd0 + a12 * xd1 + a22 * xd2 - (g0 * y1 - g1 * y0)
        # v_d = R^T x_d_dot, v_d_dot = R^T x_d_ddot - omega x v_d   (section 4)
        vd0 = r00 * n0 + r10 * n1 + r20 * n2
        vd1 = r01 * n0 + r11 * n1 + r21 * n2
        vd2 = r02 * n0 + r12 * n1 + r22 * n2
        m0, m1, m2 = x_d_ddot
        vdd0 = r00 * m0 + r10 * m1 + r20 * m2 - (qq * vd2 - r * vd1)
        vdd1 = r01 * m0 + r11 * m1 + r21 * m2 - (r * vd0 - p * vd2)
        vdd2 = r02 * m0 + r12 * m1 + r22 * m2 - (p * vd1 - qq * vd0)
        # W(eta~) of Table 1
        eta = te if -1.0 <= te <= 1.0 else (1.0 if te > 1.0 else -1.0)
        wv, dw, d2w, clamped = self._w(eta)
        # eq. (19) with the measured omega
        eta_dot = -0.5 * (t1 * o0 + t2 * o1 + t3 * o2)
        ed0 = 0.5 * (te * o0 + t2 * o2 - t3 * o1)
        ed1 = 0.5 * (te * o1 + t3 * o0 - t1 * o2)
        ed2 = 0.5 * (te * o2 + t1 * o1 - t2 * o0)
        k = c2 * dw
        kd = c2 * d2w * eta_dot
        nu_r = (
            vd0 - lam * y0,  # eq. (40), nu_r1 = v_d - lambda R^T(q_d) x~
            vd1 - lam * y1,
            vd2 - lam * y2,
            wd0 + k * t1,  # eq. (29), nu_r2 = omega_d + 2c W'(eta~) eps~
            wd1 + k * t2,
            wd2 + k * t3,
        )
        nu_r_dot = (
            vdd0 - lam * yd0,
            vdd1 - lam * yd1,
            vdd2 - lam * yd2,
            ad0 + kd * t1 + k * ed0,
            ad1 + kd * t2 + k * ed1,
            ad2 + kd * t3 + k * ed2,
        )
        s = (u - nu_r[0], v - nu_r[1], w - nu_r[2], p - nu_r[3], qq - nu_r[4], r - nu_r[5])  # eq. (20)
        kdg = self._kd_diag
        if kdg is not None:
            kd_s = (kdg[0] * s[0], kdg[1] * s[1], kdg[2] * s[2], kdg[3] * s[3], kdg[4] * s[4], kdg[5] * s[5])
        else:
            s0, s1, s2, s3, s4, s5 = s
            kd_s = tuple(
                row[0] * s0 + row[1] * s1 + row[2] * s2 + row[3] * s3 + row[4] * s4 + row[5] * s5
                for row in self._kd
            )
        e = (x0, x1, x2, t1, t2, t3)  # eq. (30)
        angle = 2.0 * math.atan2(math.sqrt(t1 * t1 + t2 * t2 + t3 * t3), abs(te))
        return nu_r, nu_r_dot, s, kd_s, e, (te, t1, t2, t3), angle, wv, clamped

    def virtual_reference(
        self,
        *,
        position_m: Sequence[float],
        q: Sequence[float],
        nu: Sequence[float],
        x_d_m: Sequence[float],
        x_d_dot_ms: Sequence[float],
        x_d_ddot_ms2: Sequence[float],
        q_d: Sequence[float],
        omega_d_rads: Sequence[float],
        omega_d_dot_rads2: Sequence[float],
    ) -> VirtualReference:
        """nu_r, nu_r_dot, s and errors without the model term (for the adaptive law, eq. 46).

        position_m, x_d_*: NED; q, q_d: body/desired -> NED; nu: body;
        omega_d_rads, omega_d_dot_rads2: desired rate and its derivative in the D frame.
        """
        return VirtualReference(
            *self._core(position_m, q, nu, x_d_m, x_d_dot_ms, x_d_ddot_ms2, q_d, omega_d_rads, omega_d_dot_rads2)
        )

    def model_based_tau(self, ref: VirtualReference, *, q: Sequence[float], nu: Sequence[float]) -> Vec6:
        """tau = M nu_r_dot + C(nu) nu_r + D(nu) nu_r + g(q) - K_d s, eq. (24), on a virtual reference of this law."""
        y = self._model.inverse_dynamics(q, nu, ref.nu_r, ref.nu_r_dot)
        k = ref.kd_s
        return (y[0] - k[0], y[1] - k[1], y[2] - k[2], y[3] - k[3], y[4] - k[4], y[5] - k[5])  # eq. (24)
