"""Linear-in-the-parameters form of the model: Phi theta + y_known = M nu_r_dot + C nu_r + D nu_r + g (eq. 44, 46).

Symbols
=======
==========  =========================================================  ==============  =====
symbol      meaning                                                    unit            frame
==========  =========================================================  ==============  =====
nu          measured velocity [v; omega]                               m/s, rad/s      body
nu_r        virtual reference velocity [v_r; w_r] (eq. 27)             m/s, rad/s      body
nu_r_dot    its time derivative (written a below)                      m/s^2, rad/s^2  body
theta       unknown parameters of the selected groups                  mixed, SI       body
Phi         6 x n regressor, linear in nothing but theta               -               body
y_known     model terms of the parameters not in theta (nominal)       N, N m          body
k           R(q)^T e_3, the NED down axis in the body frame            -               body
s           nu - nu_r (eq. 20)                                         m/s, rad/s      body
==========  =========================================================  ==============  =====

Parameter groups (theta holds them in this order, each group's entries by axis u v w p q r):

- INERTIA: the diagonal m_i of M. C(nu) of eq. (11) is linear in M, so these
  columns carry the Coriolis part too: with [A; B] = diag(m) nu,
  C nu_r = [w_r x A ; v_r x A + w_r x B], column i = a_i e_i + (d C nu_r / d m_i).
  M's off-diagonal entries stay in y_known.
- LINEAR_DAMPING: d_lin_i, column i = nu_r_i e_i.
- QUADRATIC_DAMPING: d_quad_i, column i = |nu_i| nu_r_i e_i.
- RESTORING: W - B and the moment arm m = W r_g - B r_b (3), since
  g(q) = -[(W - B) k ; m x k]: columns [-k; 0] and [0; -(e_j x k)].
- DISTURBANCE: a constant external wrench w that acts on the vehicle beside
  tau (a water current's drag held at a station, a buoyancy error, a tether):
  a force f_w fixed in NED and a moment m_w fixed in the body, so
  M nu_dot + C nu + D nu + g = tau + [R^T f_w ; m_w] and the inverse dynamics
  gain -[R^T f_w ; m_w]: columns [-R^T e_j; 0] and [0; -e_j]. The model has
  no disturbance, so its nominal is zero. Adapting it is integral action
  within eq. (45): theta holds constants, and the update is the same
  theta^_dot = -Gamma^-1 Phi^T s.

Parameters not selected come from the nominal model (y_known is the nominal
model's inverse dynamics with the selected parameters set to zero), so
Phi theta + y_known equals the model exactly whatever the selection.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from enum import Enum

from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.vec import Vec6

_AXES = ("u", "v", "w", "p", "q", "r")
_ZERO6: Vec6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class ParameterGroup(Enum):
    """Selectable blocks of theta, in the order they appear in theta."""

    INERTIA = "inertia"
    LINEAR_DAMPING = "linear_damping"
    QUADRATIC_DAMPING = "quadratic_damping"
    RESTORING = "restoring"
    DISTURBANCE = "disturbance"

    @property
    def size(self) -> int:
        return 4 if self is ParameterGroup.RESTORING else 6

    @property
    def parameter_names(self) -> tuple[str, ...]:
        if self is ParameterGroup.INERTIA:
            return tuple(f"m_{a}" for a in _AXES)
        if self is ParameterGroup.LINEAR_DAMPING:
            return tuple(f"d_lin_{a}" for a in _AXES)
        if self is ParameterGroup.QUADRATIC_DAMPING:
            return tuple(f"d_quad_{a}" for a in _AXES)
        if self is ParameterGroup.DISTURBANCE:
            return ("f_dist_n", "f_dist_e", "f_dist_d", "m_dist_x", "m_dist_y", "m_dist_z")
        return ("w_minus_b_n", "moment_arm_x_nm", "moment_arm_y_nm", "moment_arm_z_nm")


ALL_GROUPS: tuple[ParameterGroup, ...] = tuple(ParameterGroup)


class Regressor:
    """Phi(q, nu, nu_r, nu_r_dot) for the chosen groups, and the known remainder from a nominal model."""

    def __init__(self, nominal: Model, groups: Sequence[ParameterGroup]) -> None:
        if not isinstance(nominal, Model):
            raise ValueError(f"nominal must be a uuv_autopilot.gnc.model.Model, not {type(nominal).__name__}")
        chosen = set(groups)
        bad = [g for g in chosen if not isinstance(g, ParameterGroup)]
        if bad:
            raise ValueError(f"groups must be ParameterGroup members (e.g. ParameterGroup.INERTIA), got {bad!r}")
        if not chosen:
            raise ValueError("choose at least one ParameterGroup to estimate")
        self.nominal = nominal
        self.groups: tuple[ParameterGroup, ...] = tuple(g for g in ALL_GROUPS if g in chosen)
        self.names: tuple[str, ...] = tuple(n for g in self.groups for n in g.parameter_names)
        self.n = len(self.names)
        self._inertia = ParameterGroup.INERTIA in chosen
        self._lin = ParameterGroup.LINEAR_DAMPING in chosen
        self._quad = ParameterGroup.QUADRATIC_DAMPING in chosen
        self._rest = ParameterGroup.RESTORING in chosen
        self._dist = ParameterGroup.DISTURBANCE in chosen
        changes = {}
        if self._inertia:
            changes["M"] = tuple(
                tuple(0.0 if i == j else nominal.M[i][j] for j in range(6)) for i in range(6)
            )
        if self._lin:
            changes["d_lin"] = _ZERO6
        if self._quad:
            changes["d_quad"] = _ZERO6
        if self._rest:
            changes["W"] = 0.0
            changes["B"] = 0.0
        self.known_model: Model = dataclasses.replace(nominal, **changes)
        km = self.known_model
        # which parts of y_known are non-zero, so the hot path skips the rest
        self._known_inertia = any(v != 0.0 for row in km.M for v in row)
        self._known_damping = any(v != 0.0 for v in km.d_lin + km.d_quad)
        self._known_restoring = km.W != 0.0 or km.B != 0.0

    def true_theta(self, model: Model) -> tuple[float, ...]:
        """theta of a model for this selection, in the order of :attr:`names`."""
        out: list[float] = []
        for g in self.groups:
            if g is ParameterGroup.INERTIA:
                out.extend(model.M[i][i] for i in range(6))
            elif g is ParameterGroup.LINEAR_DAMPING:
                out.extend(model.d_lin)
            elif g is ParameterGroup.QUADRATIC_DAMPING:
                out.extend(model.d_quad)
            elif g is ParameterGroup.DISTURBANCE:
                out.extend(_ZERO6)
            else:
                out.append(model.W - model.B)
                out.extend(model.W * model.r_g[i] - model.B * model.r_b[i] for i in range(3))
        return tuple(out)

    def known_term(self, q: Sequence[float], nu: Sequence[float], nu_r: Sequence[float],
                   nu_r_dot: Sequence[float]) -> Vec6:
        """y_known: the nominal model's terms of the parameters that are not estimated."""
        km = self.known_model
        if self._known_inertia:
            if self._known_damping or self._known_restoring:
                return km.inverse_dynamics(q, nu, nu_r, nu_r_dot)
            m = km.mass_times(nu_r_dot)
            c = km.coriolis_times(nu, nu_r)
            return (m[0] + c[0], m[1] + c[1], m[2] + c[2], m[3] + c[3], m[4] + c[4], m[5] + c[5])
        if self._known_damping:
            d = km.damping_times(nu, nu_r)
            if not self._known_restoring:
                return d
            g = km.restoring(q)
            return (d[0] + g[0], d[1] + g[1], d[2] + g[2], d[3] + g[3], d[4] + g[4], d[5] + g[5])
        if self._known_restoring:
            return km.restoring(q)
        return _ZERO6

    def columns(self, q: Sequence[float], nu: Sequence[float], nu_r: Sequence[float],
                nu_r_dot: Sequence[float]) -> tuple[Vec6, ...]:
        """Phi as n columns of 6 (eq. 44); for analysis and tests, the hot path uses :meth:`products`."""
        v0, v1, v2, o0, o1, o2 = nu
        vr0, vr1, vr2, wr0, wr1, wr2 = nu_r
        a = nu_r_dot
        cols: list[Vec6] = []
        if self._inertia:
            cols += [
                (a[0], v0 * wr2, -v0 * wr1, 0.0, v0 * vr2, -v0 * vr1),
                (-v1 * wr2, a[1], v1 * wr0, -v1 * vr2, 0.0, v1 * vr0),
                (v2 * wr1, -v2 * wr0, a[2], v2 * vr1, -v2 * vr0, 0.0),
                (0.0, 0.0, 0.0, a[3], o0 * wr2, -o0 * wr1),
                (0.0, 0.0, 0.0, -o1 * wr2, a[4], o1 * wr0),
                (0.0, 0.0, 0.0, o2 * wr1, -o2 * wr0, a[5]),
            ]
        if self._lin:
            cols += [tuple(nu_r[i] if j == i else 0.0 for j in range(6)) for i in range(6)]
        if self._quad:
            cols += [tuple(abs(nu[i]) * nu_r[i] if j == i else 0.0 for j in range(6)) for i in range(6)]
        if self._rest:
            k = _down_axis(q)
            cols += [
                (-k[0], -k[1], -k[2], 0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0, 0.0, k[2], -k[1]),
                (0.0, 0.0, 0.0, -k[2], 0.0, k[0]),
                (0.0, 0.0, 0.0, k[1], -k[0], 0.0),
            ]
        if self._dist:
            r = _rotation(q)
            # R^T e_j is row j of R read as a column
            cols += [(-r[j][0], -r[j][1], -r[j][2], 0.0, 0.0, 0.0) for j in range(3)]
            cols += [tuple(-1.0 if i == 3 + j else 0.0 for i in range(6)) for j in range(3)]
        return tuple(cols)

    def matrix(self, q: Sequence[float], nu: Sequence[float], nu_r: Sequence[float],
               nu_r_dot: Sequence[float]) -> tuple[tuple[float, ...], ...]:
        """Phi as 6 rows of n (eq. 44)."""
        cols = self.columns(q, nu, nu_r, nu_r_dot)
        return tuple(tuple(c[i] for c in cols) for i in range(6))

    def products(self, q: Sequence[float], nu: Sequence[float], nu_r: Sequence[float],
                 nu_r_dot: Sequence[float], theta: Sequence[float],
                 s: Sequence[float]) -> tuple[Vec6, tuple[float, ...]]:
        """(Phi theta, Phi^T s) in one pass without forming Phi (eq. 46 and the update law)."""
        v0, v1, v2, o0, o1, o2 = nu
        vr0, vr1, vr2, wr0, wr1, wr2 = nu_r
        s0, s1, s2, s3, s4, s5 = s
        y0 = y1 = y2 = y3 = y4 = y5 = 0.0
        g: list[float] = []
        i = 0
        if self._inertia:
            a0, a1, a2, a3, a4, a5 = nu_r_dot
            m0, m1, m2, m3, m4, m5 = theta[0:6]
            # [A; B] = diag(m) nu; C nu_r = [w_r x A ; v_r x A + w_r x B] (eq. 11)
            A0, A1, A2 = m0 * v0, m1 * v1, m2 * v2
            B0, B1, B2 = m3 * o0, m4 * o1, m5 * o2
            y0 = m0 * a0 + wr1 * A2 - wr2 * A1
            y1 = m1 * a1 + wr2 * A0 - wr0 * A2
            y2 = m2 * a2 + wr0 * A1 - wr1 * A0
            y3 = m3 * a3 + vr1 * A2 - vr2 * A1 + wr1 * B2 - wr2 * B1
            y4 = m4 * a4 + vr2 * A0 - vr0 * A2 + wr2 * B0 - wr0 * B2
            y5 = m5 * a5 + vr0 * A1 - vr1 * A0 + wr0 * B1 - wr1 * B0
            # column . s: v_i [(s_top x w_r)_i + (s_bot x v_r)_i] and omega_i (s_bot x w_r)_i
            g += [
                a0 * s0 + v0 * (s1 * wr2 - s2 * wr1 + s4 * vr2 - s5 * vr1),
                a1 * s1 + v1 * (s2 * wr0 - s0 * wr2 + s5 * vr0 - s3 * vr2),
                a2 * s2 + v2 * (s0 * wr1 - s1 * wr0 + s3 * vr1 - s4 * vr0),
                a3 * s3 + o0 * (s4 * wr2 - s5 * wr1),
                a4 * s4 + o1 * (s5 * wr0 - s3 * wr2),
                a5 * s5 + o2 * (s3 * wr1 - s4 * wr0),
            ]
            i = 6
        if self._lin:
            d0, d1, d2, d3, d4, d5 = theta[i:i + 6]
            y0 += d0 * vr0
            y1 += d1 * vr1
            y2 += d2 * vr2
            y3 += d3 * wr0
            y4 += d4 * wr1
            y5 += d5 * wr2
            g += [vr0 * s0, vr1 * s1, vr2 * s2, wr0 * s3, wr1 * s4, wr2 * s5]
            i += 6
        if self._quad:
            d0, d1, d2, d3, d4, d5 = theta[i:i + 6]
            c0, c1, c2 = abs(v0) * vr0, abs(v1) * vr1, abs(v2) * vr2
            c3, c4, c5 = abs(o0) * wr0, abs(o1) * wr1, abs(o2) * wr2
            y0 += d0 * c0
            y1 += d1 * c1
            y2 += d2 * c2
            y3 += d3 * c3
            y4 += d4 * c4
            y5 += d5 * c5
            g += [c0 * s0, c1 * s1, c2 * s2, c3 * s3, c4 * s4, c5 * s5]
            i += 6
        if self._rest:
            k0, k1, k2 = _down_axis(q)
            net, mx, my, mz = theta[i:i + 4]
            # g(q) = -[(W - B) k ; m x k]
            y0 -= net * k0
            y1 -= net * k1
            y2 -= net * k2
            y3 -= my * k2 - mz * k1
            y4 -= mz * k0 - mx * k2
            y5 -= mx * k1 - my * k0
            # -(m x k) . s_bot = m . (s_bot x k)
            g += [-(k0 * s0 + k1 * s1 + k2 * s2), s4 * k2 - s5 * k1, s5 * k0 - s3 * k2, s3 * k1 - s4 * k0]
            i += 4
        if self._dist:
            (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = _rotation(q)
            fn, fe, fd, mx, my, mz = theta[i:i + 6]
            # -[R^T f_w ; m_w]
            y0 -= r00 * fn + r10 * fe + r20 * fd
            y1 -= r01 * fn + r11 * fe + r21 * fd
            y2 -= r02 * fn + r12 * fe + r22 * fd
            y3 -= mx
            y4 -= my
            y5 -= mz
            # -(R^T e_j) . s_top = -(R s_top)_j
            g += [
                -(r00 * s0 + r01 * s1 + r02 * s2),
                -(r10 * s0 + r11 * s1 + r12 * s2),
                -(r20 * s0 + r21 * s1 + r22 * s2),
                -s3, -s4, -s5,
            ]
        return (y0, y1, y2, y3, y4, y5), tuple(g)

    def phi_theta(self, q, nu, nu_r, nu_r_dot, theta) -> Vec6:
        """Phi theta (eq. 44)."""
        return self.products(q, nu, nu_r, nu_r_dot, theta, _ZERO6)[0]

    def phi_t_s(self, q, nu, nu_r, nu_r_dot, s) -> tuple[float, ...]:
        """Phi^T s, the direction of the update law."""
        return self.products(q, nu, nu_r, nu_r_dot, (0.0,) * self.n, s)[1]


def _rotation(q: Sequence[float]) -> tuple[tuple[float, float, float], ...]:
    """R(q) (eq. 2), body to NED, as three rows."""
    e, x, y, z = q
    return (
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - e * z), 2.0 * (x * z + e * y)),
        (2.0 * (x * y + e * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - e * x)),
        (2.0 * (x * z - e * y), 2.0 * (y * z + e * x), 1.0 - 2.0 * (x * x + y * y)),
    )


def _down_axis(q: Sequence[float]) -> tuple[float, float, float]:
    """k = R(q)^T e_3, the third row of R(q) (eq. 2)."""
    e, x, y, z = q
    return (2.0 * (x * z - e * y), 2.0 * (y * z + e * x), 1.0 - 2.0 * (x * x + y * y))
