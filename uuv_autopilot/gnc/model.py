"""The 6-DOF vehicle model M nu_dot + C(nu) nu + D(nu) nu + g(q) = tau (eq. 9-11).

Symbols
=======
=========  ===============================================  =============  =====
symbol     meaning                                          unit           frame
=========  ===============================================  =============  =====
nu         [u v w p q r] = [v; omega]                       m/s, rad/s     body
tau        [X Y Z K M N] generalised force                  N, N m         body
M          inertia, rigid body + added mass, 6x6 (eq. 10)   kg, kg m^2     body
M_ij       3x3 blocks of M                                  -              body
C(nu)      Coriolis-centripetal matrix (eq. 11)             -              body
D(nu)      damping: diag(d_lin) + diag(d_quad |nu|)         N s/m, ...     body
g(q)       restoring forces and moments                     N, N m         body
W, B       weight m g and buoyancy rho g V                  N              -
r_g, r_b   centres of gravity and buoyancy                  m              body
k          R(q)^T e_3, the NED down axis in the body frame  -              body
=========  ===============================================  =============  =====

With k = R^T(q) [0 0 1]^T, weight f_g = W k and buoyancy f_b = -B k act at r_g
and r_b, so g(q) = -[(W - B) k ; (W r_g - B r_b) x k].

The math is on plain floats (see uuv_autopilot.gnc.vec); :meth:`Model.coriolis_matrix`
builds C explicitly for tests and analysis, the hot path uses
:meth:`Model.coriolis_times`, which never forms it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from uuv_autopilot.gnc.vec import Vec, Vec6, cross3, mat6_vec, skew


def _invert(m: Sequence[Sequence[float]]) -> tuple[tuple[float, ...], ...] | None:
    """Inverse of a symmetric positive-definite matrix by Cholesky, or None if it is not one."""
    n = len(m)
    low = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = m[i][j] - sum(low[i][k] * low[j][k] for k in range(j))
            if i == j:
                if not s > 0.0:
                    return None
                low[i][i] = math.sqrt(s)
            else:
                low[i][j] = s / low[j][j]
    cols = []
    for c in range(n):
        # forward then backward substitution on the unit vector e_c
        y = [0.0] * n
        for i in range(n):
            y[i] = ((1.0 if i == c else 0.0) - sum(low[i][k] * y[k] for k in range(i))) / low[i][i]
        x = [0.0] * n
        for i in reversed(range(n)):
            x[i] = (y[i] - sum(low[k][i] * x[k] for k in range(i + 1, n))) / low[i][i]
        cols.append(x)
    return tuple(tuple(cols[j][i] for j in range(n)) for i in range(n))


@dataclass(frozen=True)
class Model:
    """Parameters of eq. (9) and the terms built from them.

    M need not be invertible (the regressor builds partial models with some
    parameters zeroed); :meth:`acceleration` needs M symmetric positive definite.
    """

    M: tuple[tuple[float, ...], ...]
    d_lin: Vec6
    d_quad: Vec6
    W: float
    B: float
    r_g: tuple[float, float, float]
    r_b: tuple[float, float, float]

    def __post_init__(self) -> None:
        if len(self.M) != 6 or any(len(row) != 6 for row in self.M):
            raise ValueError("M must be 6x6")
        if len(self.d_lin) != 6 or len(self.d_quad) != 6:
            raise ValueError("d_lin and d_quad must have 6 elements each")
        object.__setattr__(self, "M", tuple(tuple(float(v) for v in row) for row in self.M))
        object.__setattr__(self, "d_lin", tuple(float(v) for v in self.d_lin))
        object.__setattr__(self, "d_quad", tuple(float(v) for v in self.d_quad))
        object.__setattr__(self, "_M_inv", _invert(self.M))
        object.__setattr__(self, "_mv", _bind_mass_times(self.M))
        object.__setattr__(self, "_minv_v", None if self._M_inv is None else _bind_mass_times(self._M_inv))
        object.__setattr__(self, "_inverse_dynamics", _bind_inverse_dynamics(self))

    @classmethod
    def from_vehicle(cls, vehicle) -> Model:
        """The model of a :class:`uuv_autopilot.vehicles.Vehicle`."""
        return cls(
            M=vehicle.mass_matrix,
            d_lin=vehicle.linear_damping,
            d_quad=vehicle.quadratic_damping,
            W=vehicle.weight_n,
            B=vehicle.buoyancy_n,
            r_g=vehicle.r_g_m,
            r_b=vehicle.r_b_m,
        )

    @property
    def M_inv(self) -> tuple[tuple[float, ...], ...]:
        if self._M_inv is None:
            raise ValueError("M is not symmetric positive definite, so it has no inverse here")
        return self._M_inv

    def mass_times(self, x: Vec) -> tuple[float, ...]:
        """M x, with M of eq. (10)."""
        return self._mv(x)

    def inverse_mass_times(self, x: Vec) -> tuple[float, ...]:
        """M^-1 x (eq. 9 solved for nu_dot)."""
        if self._minv_v is None:
            raise ValueError("M is not symmetric positive definite, so it has no inverse here")
        return self._minv_v(x)

    def coriolis_times(self, nu: Vec, x: Vec) -> Vec6:
        """C(nu) x with C as in eq. (11), without forming C.

        With [a; b] = M nu, C = [[0, -S(a)], [-S(a), -S(b)]], hence
        C x = [x2 x a ; x1 x a + x2 x b].
        """
        mn = mat6_vec(self.M, nu)
        a, b = mn[:3], mn[3:]
        x1, x2 = x[:3], x[3:]
        top = cross3(x2, a)
        t1 = cross3(x1, a)
        t2 = cross3(x2, b)
        return (top[0], top[1], top[2], t1[0] + t2[0], t1[1] + t2[1], t1[2] + t2[2])

    def coriolis_matrix(self, nu: Vec) -> tuple[tuple[float, ...], ...]:
        """C(nu) of eq. (11) as an explicit 6x6 matrix (skew-symmetric, eq. 13)."""
        mn = mat6_vec(self.M, nu)
        sa = skew(mn[:3])
        sb = skew(mn[3:])
        rows = []
        for i in range(3):
            rows.append((0.0, 0.0, 0.0) + tuple(-v for v in sa[i]))
        for i in range(3):
            rows.append(tuple(-v for v in sa[i]) + tuple(-v for v in sb[i]))
        return tuple(rows)

    def damping_times(self, nu: Vec, x: Vec) -> Vec6:
        """D(nu) x = (diag(d_lin) + diag(d_quad |nu|)) x: the damping of eq. (9), in section 4's form."""
        dl, dq = self.d_lin, self.d_quad
        return tuple((dl[i] + dq[i] * abs(nu[i])) * x[i] for i in range(6))

    def restoring(self, q: Sequence[float]) -> Vec6:
        """g(q) of eq. (9) from weight and buoyancy (NED, z down); see the module docstring."""
        e, x, y, z = q
        # k = R(q)^T e_3 = third row of R(q)
        k = (2.0 * (x * z - e * y), 2.0 * (y * z + e * x), 1.0 - 2.0 * (x * x + y * y))
        W, B = self.W, self.B
        net = W - B
        moment_arm = (
            W * self.r_g[0] - B * self.r_b[0],
            W * self.r_g[1] - B * self.r_b[1],
            W * self.r_g[2] - B * self.r_b[2],
        )
        mk = cross3(moment_arm, k)
        return (-net * k[0], -net * k[1], -net * k[2], -mk[0], -mk[1], -mk[2])

    def inverse_dynamics(self, q: Sequence[float], nu: Vec, nu_r: Vec, nu_r_dot: Vec) -> Vec6:
        """M nu_r_dot + C(nu) nu_r + D(nu) nu_r + g(q), the model part of eq. (24).

        The sum of :meth:`mass_times`, :meth:`coriolis_times`, :meth:`damping_times`
        and :meth:`restoring`, fused with the constants bound once (it runs every
        control period, and in the adaptive law's known term).
        """
        return self._inverse_dynamics(q, nu, nu_r, nu_r_dot)

    def acceleration(self, q: Sequence[float], nu: Vec, tau: Vec) -> tuple[float, ...]:
        """nu_dot = M^-1 (tau - C(nu) nu - D(nu) nu - g(q)) (eq. 9)."""
        c = self.coriolis_times(nu, nu)
        d = self.damping_times(nu, nu)
        g = self.restoring(q)
        rhs = tuple(tau[i] - c[i] - d[i] - g[i] for i in range(6))
        return self.inverse_mass_times(rhs)

    def kinetic_energy(self, nu: Vec) -> float:
        """1/2 nu^T M nu."""
        mn = self._mv(nu)
        return 0.5 * sum(nu[i] * mn[i] for i in range(6))


def _bind_mass_times(M: tuple[tuple[float, ...], ...]):
    """x -> M x; a diagonal M (the common case, and then also M^-1) skips its 30 zero products."""
    if all(M[i][j] == 0.0 for i in range(6) for j in range(6) if i != j):
        m0, m1, m2, m3, m4, m5 = (M[i][i] for i in range(6))
        return lambda x: (m0 * x[0], m1 * x[1], m2 * x[2], m3 * x[3], m4 * x[4], m5 * x[5])
    return lambda x: mat6_vec(M, x)


def _bind_inverse_dynamics(model: Model):
    """(q, nu, nu_r, nu_r_dot) -> M nu_r_dot + C(nu) nu_r + D(nu) nu_r + g(q) for one model."""
    dl, dq = model.d_lin, model.d_quad
    net = model.W - model.B
    mx = model.W * model.r_g[0] - model.B * model.r_b[0]
    my = model.W * model.r_g[1] - model.B * model.r_b[1]
    mz = model.W * model.r_g[2] - model.B * model.r_b[2]
    mv = model._mv

    def inverse_dynamics(q, nu, nu_r, nu_r_dot):
        e, ex, ey, ez = q
        u, v, w, p, qq, r = nu
        vr0, vr1, vr2, wr0, wr1, wr2 = nu_r
        f0, f1, f2, f3, f4, f5 = mv(nu_r_dot)
        # [a; b] = M nu; C(nu) nu_r = [w_r x a ; v_r x a + w_r x b]   (eq. 11)
        a0, a1, a2, b0, b1, b2 = mv(nu)
        # k = R(q)^T e_3; g(q) = -[(W - B) k ; (W r_g - B r_b) x k]
        k0 = 2.0 * (ex * ez - e * ey)
        k1 = 2.0 * (ey * ez + e * ex)
        k2 = 1.0 - 2.0 * (ex * ex + ey * ey)
        return (
            f0 + wr1 * a2 - wr2 * a1 + (dl[0] + dq[0] * abs(u)) * vr0 - net * k0,
            f1 + wr2 * a0 - wr0 * a2 + (dl[1] + dq[1] * abs(v)) * vr1 - net * k1,
            f2 + wr0 * a1 - wr1 * a0 + (dl[2] + dq[2] * abs(w)) * vr2 - net * k2,
            f3 + vr1 * a2 - vr2 * a1 + wr1 * b2 - wr2 * b1 + (dl[3] + dq[3] * abs(p)) * wr0 - (my * k2 - mz * k1),
            f4 + vr2 * a0 - vr0 * a2 + wr2 * b0 - wr0 * b2 + (dl[4] + dq[4] * abs(qq)) * wr1 - (mz * k0 - mx * k2),
            f5 + vr0 * a1 - vr1 * a0 + wr0 * b1 - wr1 * b0 + (dl[5] + dq[5] * abs(r)) * wr2 - (mx * k1 - my * k0),
        )

    return inverse_dynamics
