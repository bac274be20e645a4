"""Attitude reference generators: q_d, omega_d, omega_d_dot with q_d_dot = 1/2 U(q_d) omega_d.

Two generators, both returning :class:`AttitudeReferenceState` (q_d and the
D-frame omega_d, omega_d_dot the tracking law needs, eq. 18, 33):

:class:`AngleAxisReference`, the paper's section 4 generator. A fixed unit
axis n_d and an angle alpha_d from a third-order filter of a target angle:
q_d = [cos(alpha_d/2), sin(alpha_d/2) n_d] (eq. 37), omega_d = alpha_d' n_d,
omega_d_dot = alpha_d'' n_d. For a fixed axis these are exact:
q_d' = alpha_d'/2 [-sin(alpha_d/2), cos(alpha_d/2) n_d] = 1/2 U(q_d) n_d alpha_d'
(eq. 6, since S(n_d) n_d = 0), and the paper's omega_d = 2 U^T(q_d) q_d'
(eq. 7) reduces to alpha_d' n_d.

:class:`AttitudeReference`, a general generator for any target attitude q_t
(180 degree and upside-down targets, targets that jump), optionally with the
target's own body rate and its derivative as feed-forward. It is the
rotational counterpart of the limited cascade in
:mod:`uuv_autopilot.gnc.reference_position`, driven by a geometric error:

    q_e     = conj(q_d) q_t, sign chosen for the short way (double cover)
    phi     = 2 atan2(|eps_e|, eta_e) eps_e / |eps_e|     (log map, |phi| <= pi)
    omega_c = sat_w(R(q_e) omega_t + cap(k1 phi))
    alpha_c = sat_a(R(q_e) omega_t_dot - omega_d x R(q_e) omega_t + k2 (omega_c - omega_d))
    j       = k3 (alpha_c - omega_d_dot)

k1, k2, k3 as for position, so that for small errors about a fixed axis this
is Fossen's third-order filter with characteristic polynomial
(s + w)(s^2 + 2 zeta w s + w^2). cap() limits the correction to the rate
from which the acceleration limit can still stop (braking curve), and the
component of alpha_c along omega_d is capped at k3/4 (w_max - |omega_d|) so
that |omega_d| creeps up to w_max instead of overshooting it (as for
position). sat() are norm saturations, so the limits are on |omega_d| and
|omega_d_dot|, frame independent. When the target moves with constant body rate, q_d = q_t,
omega_d = omega_t is an exact equilibrium: zero steady-state lag.

Consistency. The angular jerk j is held over one step, so within a step
omega_d(tau) = omega_d + omega_d_dot tau + j tau^2/2 exactly and omega_d_dot
is its exact derivative (piecewise linear, continuous). q_d is defined as
the solution of q_d' = 1/2 U(q_d) omega_d(tau) (eq. 6); it is advanced with
the 4th-order Magnus step on the two Gauss points,
theta = dt/2 (w1 + w2) + sqrt(3) dt^2/12 (w1 x w2), q_d <- q_d exp(theta/2):
unit norm to rounding, local error O(dt^5) (about 2e-7 for dt = 0.1 s,
unit rates and accelerations and a jerk of 3 rad/s^3; exact when omega_d
keeps its direction over the step, as for any rest-to-rest move about one
axis). So q_d' = 1/2 U(q_d) omega_d holds exactly for the smooth q_d(t)
these samples approximate, and the samples themselves are 4th-order
accurate.

Limits hold between samples: j is clipped so that |omega_d_dot| <= a_max
over the step (it is linear in tau) and, with the invariant
|omega_d + omega_d_dot dt/2| <= w_max, |omega_d| <= w_max over the step
(omega_d(tau) is a quadratic Bezier curve whose three control points
omega_d, omega_d + omega_d_dot dt/2 and the end value stay in the ball).
Zeroing the acceleration in one step (j = -omega_d_dot/dt) always satisfies
both, so the clipped jerk always exists.

Trajectories followed as given: a target marked ``follow`` (a stream of
SET_ATTITUDE_TARGET with its body rates) within FOLLOW_CAPTURE_RAD of q_d
and FOLLOW_CAPTURE_RADS of omega_d is taken as the reference itself,
q_d, omega_d, omega_d_dot = q_t, omega_t, omega_t_dot (q_t's sign chosen
next to q_d); further off it is filtered as any target until caught up.

Double cover. q_t and -q_t give identical outputs. The short way is taken;
within HALF_TURN_TOL of exactly 180 degrees the direction the reference
already turns in is kept (no reversal when a noisy target sits on the
antipode); at exactly 180 degrees from rest the axis is eps_e with its
largest-magnitude component made positive: deterministic, never NaN.

Symbols
=======
=============  =============================================  ======  ==========
symbol         meaning                                        unit    frame
=============  =============================================  ======  ==========
q_t            target attitude                                -       T -> NED
omega_t        target body rate (feed-forward)                rad/s   T
omega_t_dot    target body angular acceleration               rad/s2  T
q_d            desired attitude                               -       D -> NED
omega_d        desired angular velocity                       rad/s   D
omega_d_dot    desired angular acceleration                   rad/s2  D
j              angular jerk held over one step                rad/s3  D
q_e            conj(q_d) q_t, target relative to desired      -       T -> D
phi            rotation vector of q_e (log map)               rad     D
alpha_d        paper's desired angle about n_d                rad     -
n_d            paper's fixed unit axis                        -       NED (= D)
w              bandwidth (bandwidth_rads)                     rad/s   -
zeta           relative damping                               -       -
k1, k2, k3     w/(2 zeta+1), w, (2 zeta+1) w                  1/s     -
w_max          rate limit on |omega_d| (max_rate_rads)        rad/s   D
a_max          limit on |omega_d_dot| (max_accel_rads2)       rad/s2  D
dt_s           step                                           s       -
=============  =============================================  ======  ==========
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from uuv_autopilot.gnc.attitude import IDENTITY, Quat, normalize
from uuv_autopilot.gnc.reference_position import (
    BRAKING_MARGIN,
    ZERO3,
    ThirdOrderFilter,
    Vec3,
    cascade_gains,
    check_held_jerk_step,
    check_limit,
    check_positive,
)

# Below this |eta_e| (about 0.11 degree from a half turn) the turning
# direction already under way wins over the nominal short way.
HALF_TURN_TOL = 1e-3

# Relative slack (on squared norms) for "the state is inside the limits"
_INSIDE_TOL = 1.0 + 1e-9

# A trajectory sample this close to the reference is taken as the reference (a jump the law absorbs)
FOLLOW_CAPTURE_RAD = math.radians(5.0)
FOLLOW_CAPTURE_RADS = 0.1

_SQRT3 = math.sqrt(3.0)
_GAUSS_LO = 0.5 - _SQRT3 / 6.0
_GAUSS_HI = 0.5 + _SQRT3 / 6.0


@dataclass(frozen=True)
class AttitudeReferenceState:
    """Desired attitude q_d (D -> NED) with D-frame omega_d (rad/s) and omega_d_dot (rad/s^2)."""

    q_d: Quat
    omega_d: Vec3
    omega_d_dot: Vec3


@dataclass(frozen=True)
class AttitudeTarget:
    """Target attitude q_t (T -> NED, any sign) and optionally its T-frame body rate and its derivative.

    follow: a sample of a planned trajectory, taken as the reference once close (module docstring).
    """

    q_t: Sequence[float]
    omega_t: Vec3 = ZERO3
    omega_t_dot: Vec3 = ZERO3
    follow: bool = False


@dataclass(frozen=True)
class AngleAxisReferenceState:
    """The paper's filtered angle alpha_d (rad) and its first two derivatives."""

    alpha_d: float
    alpha_d_dot: float
    alpha_d_ddot: float


@dataclass(frozen=True, kw_only=True)
class AngleAxisReference:
    """Section 4's generator: a third-order filtered angle about a fixed axis n_d."""

    axis: Vec3
    bandwidth_rads: float
    dt_s: float
    zeta: float = 1.0
    max_rate_rads: float | None = None
    max_accel_rads2: float | None = None
    _n: Vec3 = field(init=False, repr=False, compare=False)
    _filter: ThirdOrderFilter = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        ax = tuple(float(v) for v in self.axis)
        norm = math.sqrt(sum(v * v for v in ax)) if len(ax) == 3 else 0.0
        if not math.isfinite(norm) or norm < 1e-9:
            raise ValueError(f"axis must be 3 finite numbers with a non-zero norm, got {self.axis!r}")
        object.__setattr__(self, "_n", (ax[0] / norm, ax[1] / norm, ax[2] / norm))
        object.__setattr__(
            self,
            "_filter",
            ThirdOrderFilter(
                bandwidth_rads=self.bandwidth_rads, dt_s=self.dt_s, zeta=self.zeta,
                max_rate=self.max_rate_rads, max_accel=self.max_accel_rads2,
            ),
        )

    def initial_state(self, *, alpha0_rad: float = 0.0) -> AngleAxisReferenceState:
        if not math.isfinite(alpha0_rad):
            raise ValueError(f"alpha0_rad must be finite, got {alpha0_rad!r}")
        return AngleAxisReferenceState(float(alpha0_rad), 0.0, 0.0)

    def step(self, state: AngleAxisReferenceState, *, alpha_t_rad: float) -> AngleAxisReferenceState:
        """The filtered angle dt_s later, toward the target angle alpha_t_rad."""
        if not math.isfinite(alpha_t_rad):
            raise ValueError(f"alpha_t_rad must be finite, got {alpha_t_rad!r}")
        return AngleAxisReferenceState(
            *self._filter.step(state.alpha_d, state.alpha_d_dot, state.alpha_d_ddot, alpha_t_rad)
        )

    def attitude(self, state: AngleAxisReferenceState) -> AttitudeReferenceState:
        """q_d (eq. 37), omega_d = alpha_d' n_d, omega_d_dot = alpha_d'' n_d (D frame, exact: eq. 6, 7)."""
        n0, n1, n2 = self._n
        half = 0.5 * state.alpha_d
        s = math.sin(half)
        w, dw = state.alpha_d_dot, state.alpha_d_ddot
        return AttitudeReferenceState(
            (math.cos(half), s * n0, s * n1, s * n2),
            (w * n0, w * n1, w * n2),
            (dw * n0, dw * n1, dw * n2),
        )


def _ball_fraction(c0: float, c1: float, c2: float, d0: float, d1: float, d2: float, r: float) -> float:
    """Largest s in [0, 1] with |c + s d| <= r, for |c| <= r."""
    dd = d0 * d0 + d1 * d1 + d2 * d2
    if dd == 0.0:
        return 1.0
    cd = c0 * d0 + c1 * d1 + c2 * d2
    cc = c0 * c0 + c1 * c1 + c2 * c2
    disc = cd * cd - dd * (cc - r * r)
    s = (-cd + math.sqrt(disc if disc > 0.0 else 0.0)) / dd
    return 1.0 if s > 1.0 else (s if s > 0.0 else 0.0)


@dataclass(frozen=True, kw_only=True)
class AttitudeReference:
    """General attitude reference generator (module docstring), fixed step dt_s."""

    bandwidth_rads: float
    dt_s: float
    zeta: float = 1.0
    max_rate_rads: float | None = None
    max_accel_rads2: float | None = None
    _gains: tuple[float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_positive("dt_s", self.dt_s)
        check_limit("max_rate_rads", self.max_rate_rads)
        check_limit("max_accel_rads2", self.max_accel_rads2)
        gains = cascade_gains(bandwidth_rads=self.bandwidth_rads, zeta=self.zeta)
        check_held_jerk_step(bandwidth_rads=self.bandwidth_rads, zeta=self.zeta, dt_s=self.dt_s)
        object.__setattr__(self, "_gains", gains)

    def initial_state(
        self, *, q0: Sequence[float] = IDENTITY, omega0_rads: Vec3 = ZERO3, omega0_dot_rads2: Vec3 = ZERO3
    ) -> AttitudeReferenceState:
        """The state to start from, usually the vehicle's attitude at rest; q0 is normalised."""
        rates = tuple(omega0_rads) + tuple(omega0_dot_rads2)
        if len(rates) != 6 or not all(math.isfinite(v) for v in rates):
            raise ValueError(f"initial rates must be 3 + 3 finite numbers, got {rates}")
        return AttitudeReferenceState(normalize(q0), tuple(omega0_rads), tuple(omega0_dot_rads2))

    def step(self, state: AttitudeReferenceState, *, target: AttitudeTarget) -> AttitudeReferenceState:
        """The reference dt_s later, steering toward target (held over the step)."""
        dt = self.dt_s
        k1, k2, k3 = self._gains
        wm, am = self.max_rate_rads, self.max_accel_rads2
        qd0, qd1, qd2, qd3 = state.q_d
        w0, w1, w2 = state.omega_d
        b0, b1, b2 = state.omega_d_dot
        t0, t1, t2, t3 = target.q_t
        tn = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + t3 * t3)
        if tn != 1.0:
            t0, t1, t2, t3 = normalize(target.q_t)

        # q_e = conj(q_d) q_t, eq. (3), (5)
        ee = qd0 * t0 + qd1 * t1 + qd2 * t2 + qd3 * t3
        ex = qd0 * t1 - qd1 * t0 - qd2 * t3 + qd3 * t2
        ey = qd0 * t2 + qd1 * t3 - qd2 * t0 - qd3 * t1
        ez = qd0 * t3 - qd1 * t2 + qd2 * t1 - qd3 * t0
        if target.follow:
            half = math.sqrt(ex * ex + ey * ey + ez * ez)
            o0, o1, o2 = target.omega_t
            a0, a1, a2 = target.omega_t_dot
            if not math.isfinite(o0 + o1 + o2 + a0 + a1 + a2):
                raise ValueError(f"attitude target rate and acceleration must be finite, got {target}")
            if (2.0 * math.atan2(half, abs(ee)) <= FOLLOW_CAPTURE_RAD
                    and (w0 - o0) ** 2 + (w1 - o1) ** 2 + (w2 - o2) ** 2 <= FOLLOW_CAPTURE_RADS ** 2):
                q = (t0, t1, t2, t3) if ee >= 0.0 else (-t0, -t1, -t2, -t3)
                return AttitudeReferenceState(q, tuple(target.omega_t), tuple(target.omega_t_dot))
        if abs(ee) < HALF_TURN_TOL:
            turning = ex * w0 + ey * w1 + ez * w2
            if turning != 0.0:
                sign = turning > 0.0
            elif ee != 0.0:
                sign = ee > 0.0
            else:
                big = max((abs(ex), 0, ex), (abs(ey), -1, ey), (abs(ez), -2, ez))
                sign = big[2] > 0.0
        else:
            sign = ee > 0.0
        if not sign:
            ee, ex, ey, ez = -ee, -ex, -ey, -ez

        # phi = log map of q_e, the short (or kept) way
        s = math.sqrt(ex * ex + ey * ey + ez * ez)
        if s > 1e-12:
            k = 2.0 * math.atan2(s, ee) / s
        else:
            k = 2.0 / ee
        p0, p1, p2 = k * ex, k * ey, k * ez

        # correction k1 phi, capped to the braking curve of the acceleration limit
        c0, c1, c2 = k1 * p0, k1 * p1, k1 * p2
        if am is not None:
            cn = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            cap = math.sqrt(2.0 * BRAKING_MARGIN * am * k * s) if s > 1e-12 else cn
            if cn > cap:
                r = cap / cn
                c0, c1, c2 = r * c0, r * c1, r * c2

        # feed-forward: the target's rate and acceleration expressed in D
        ot, odt = target.omega_t, target.omega_t_dot
        if ot == ZERO3 and odt == ZERO3:
            f0 = f1 = f2 = g0 = g1 = g2 = 0.0
        else:
            # a NaN here would poison q_d and every later state, not just this step
            if not math.isfinite(ot[0] + ot[1] + ot[2] + odt[0] + odt[1] + odt[2]):
                raise ValueError(
                    f"attitude target rate and acceleration must be finite, got omega_t {ot}, omega_t_dot {odt}"
                )
            f0, f1, f2 = _rotate(ee, ex, ey, ez, ot)
            g0, g1, g2 = _rotate(ee, ex, ey, ez, odt)
            # d/dt of R(q_e) omega_t seen in D: minus omega_d x (R(q_e) omega_t)
            g0 -= w1 * f2 - w2 * f1
            g1 -= w2 * f0 - w0 * f2
            g2 -= w0 * f1 - w1 * f0

        v0, v1, v2 = f0 + c0, f1 + c1, f2 + c2
        if wm is not None:
            vn = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            if vn > wm:
                r = wm / vn
                v0, v1, v2 = r * v0, r * v1, r * v2
        a0, a1, a2 = g0 + k2 * (v0 - w0), g1 + k2 * (v1 - w1), g2 + k2 * (v2 - w2)
        if wm is not None:
            # approach the rate limit without overshoot: cap the part of alpha_c that speeds up |omega_d|
            wn = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            if wn > 0.0:
                along = (a0 * w0 + a1 * w1 + a2 * w2) / wn
                cap = 0.25 * k3 * (wm - wn)
                if along > cap:
                    r = (cap - along) / wn
                    a0, a1, a2 = a0 + r * w0, a1 + r * w1, a2 + r * w2
        if am is not None:
            an = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            if an > am:
                r = am / an
                a0, a1, a2 = r * a0, r * a1, r * a2
        j0, j1, j2 = k3 * (a0 - b0), k3 * (a1 - b1), k3 * (a2 - b2)
        if wm is not None or am is not None:
            j0, j1, j2 = self._admissible_jerk(j0, j1, j2, w0, w1, w2, b0, b1, b2)

        # omega_d at the two Gauss points of the step, then the Magnus step for q_d' = 1/2 U(q_d) omega_d, eq. (6)
        ta, tb = _GAUSS_LO * dt, _GAUSS_HI * dt
        ha, hb = 0.5 * ta * ta, 0.5 * tb * tb
        u0, u1, u2 = w0 + b0 * ta + j0 * ha, w1 + b1 * ta + j1 * ha, w2 + b2 * ta + j2 * ha
        z0, z1, z2 = w0 + b0 * tb + j0 * hb, w1 + b1 * tb + j1 * hb, w2 + b2 * tb + j2 * hb
        m = _SQRT3 * dt * dt / 12.0
        h = 0.5 * dt
        th0 = h * (u0 + z0) + m * (u1 * z2 - u2 * z1)
        th1 = h * (u1 + z1) + m * (u2 * z0 - u0 * z2)
        th2 = h * (u2 + z2) + m * (u0 * z1 - u1 * z0)
        ang = math.sqrt(th0 * th0 + th1 * th1 + th2 * th2)
        if ang == 0.0:
            q_next = state.q_d
        else:
            cs = math.cos(0.5 * ang)
            sn = math.sin(0.5 * ang) / ang
            x0, x1, x2 = th0 * sn, th1 * sn, th2 * sn
            # q_d exp(theta/2), renormalised against rounding drift
            n0 = qd0 * cs - qd1 * x0 - qd2 * x1 - qd3 * x2
            n1 = qd0 * x0 + qd1 * cs + qd2 * x2 - qd3 * x1
            n2 = qd0 * x1 - qd1 * x2 + qd2 * cs + qd3 * x0
            n3 = qd0 * x2 + qd1 * x1 - qd2 * x0 + qd3 * cs
            inv = 1.0 / math.sqrt(n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
            q_next = (n0 * inv, n1 * inv, n2 * inv, n3 * inv)

        dt2 = 0.5 * dt * dt
        return AttitudeReferenceState(
            q_next,
            (w0 + b0 * dt + j0 * dt2, w1 + b1 * dt + j1 * dt2, w2 + b2 * dt + j2 * dt2),
            (b0 + j0 * dt, b1 + j1 * dt, b2 + j2 * dt),
        )

    def _admissible_jerk(
        self, j0: float, j1: float, j2: float,
        w0: float, w1: float, w2: float, b0: float, b1: float, b2: float,
    ) -> tuple[float, float, float]:
        """Move j toward -omega_d_dot/dt until the rate and acceleration limits hold over the step."""
        dt = self.dt_s
        dt2 = dt * dt
        wm, am = self.max_rate_rads, self.max_accel_rads2
        fits = True
        if am is not None:
            e0, e1, e2 = b0 + j0 * dt, b1 + j1 * dt, b2 + j2 * dt
            fits = e0 * e0 + e1 * e1 + e2 * e2 <= am * am
        # p = omega_d + omega_d_dot dt/2: the middle Bezier point, in the ball by the invariant
        p0, p1, p2 = w0 + 0.5 * dt * b0, w1 + 0.5 * dt * b1, w2 + 0.5 * dt * b2
        # a state on the boundary must count as inside despite rounding
        wm2 = None if wm is None else wm * wm * _INSIDE_TOL
        rate_inside = wm2 is not None and (
            w0 * w0 + w1 * w1 + w2 * w2 <= wm2 and p0 * p0 + p1 * p1 + p2 * p2 <= wm2
        )
        if fits and rate_inside:
            e0, e1, e2 = w0 + 1.5 * dt * b0 + j0 * dt2, w1 + 1.5 * dt * b1 + j1 * dt2, w2 + 1.5 * dt * b2 + j2 * dt2
            fits = e0 * e0 + e1 * e1 + e2 * e2 <= wm * wm
        if fits:
            return j0, j1, j2
        # j = j_zero + s (j - j_zero), j_zero = -omega_d_dot/dt: zero acceleration at the end
        z0, z1, z2 = -b0 / dt, -b1 / dt, -b2 / dt
        d0, d1, d2 = j0 - z0, j1 - z1, j2 - z2
        frac = 1.0
        if am is not None:
            frac = _ball_fraction(0.0, 0.0, 0.0, d0 * dt, d1 * dt, d2 * dt, am)
        if rate_inside:
            frac = min(frac, _ball_fraction(p0, p1, p2, d0 * dt2, d1 * dt2, d2 * dt2, wm))
        return z0 + frac * d0, z1 + frac * d1, z2 + frac * d2


def _rotate(e: float, x: float, y: float, z: float, v: Vec3) -> Vec3:
    """R(q) v = v + 2 eta (eps x v) + 2 eps x (eps x v) (eq. 2)."""
    v0, v1, v2 = v
    c0, c1, c2 = y * v2 - z * v1, z * v0 - x * v2, x * v1 - y * v0
    return (
        v0 + 2.0 * (e * c0 + y * c2 - z * c1),
        v1 + 2.0 * (e * c1 + z * c0 - x * c2),
        v2 + 2.0 * (e * c2 + x * c1 - y * c0),
    )
