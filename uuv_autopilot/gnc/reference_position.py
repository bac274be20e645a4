"""Third-order reference model for position (and any scalar set point).

Fossen's reference model, a first-order low pass cascaded with a
mass-spring-damper, per NED axis:

    x_d''' + (2 zeta + 1) w x_d'' + (2 zeta + 1) w^2 x_d' + w^3 x_d = w^3 x_t

so that (s + w)(s^2 + 2 zeta w s + w^2) is the characteristic polynomial
(zeta = 1: a triple pole at -w, no overshoot). The paper's section 4 smooths
its square waves with "3rd-order filtering" and gives neither the filter nor
its bandwidth; this is the standard choice, and w is a setting.

Moving targets. A ground station may send x_t with its velocity v_t and
acceleration a_t. The filter then runs on the error e = x_d - x_t (the
target is taken to move with constant acceleration during one step):

    e''' + (2 zeta + 1) w e'' + (2 zeta + 1) w^2 e' + w^3 e = 0

which is the equation above when v_t = a_t = 0, and which tracks a target
moving at constant velocity or acceleration with zero steady-state lag.

Trajectories followed as given. A target marked ``follow`` is a sample of a
trajectory the ground station planned (x_t, v_t, a_t consistent with each
other, as a stream of SET_POSITION_TARGET_LOCAL_NED with all three carries):
filtering it again would only add lag. While the reference is within
FOLLOW_CAPTURE_M and FOLLOW_CAPTURE_MS of it, the reference is the target
itself (x_d, v_d, a_d = x_t, v_t, a_t); a sample further off (the first of a
stream far from the vehicle, or a jump) is filtered as any target until the
reference has caught up.

Two discretisations, both giving x_d, v_d, a_d that are samples of one
smooth trajectory (v_d is the derivative of x_d, a_d of v_d):

- no limits: exact. The error state is advanced with Phi = expm(A dt_s),
  computed once with scipy at construction; a step is 9 multiply-adds per axis.
- rate and/or acceleration limits: the same polynomial is written as a
  cascade that can be saturated at each level,
      v_c = sat_v(v_t + k1 (x_t - x_d)),  a_c = sat_a(a_t + k2 (v_c - v_d)),
      j   = k3 (a_c - a_d),
  with k3 = (2 zeta + 1) w, k2 = w, k1 = w / (2 zeta + 1), so that
  k3 = a2, k3 k2 = a1, k3 k2 k1 = a0 of the polynomial: unsaturated, this is
  exactly Fossen's filter. The jerk j is held over the step and the chain
  x_d' = v_d, v_d' = a_d, a_d' = j is integrated exactly (x_d is a piecewise
  cubic). The correction k1 (x_t - x_d) is also capped at
  sqrt(2 BRAKING_MARGIN a_max |x_t - x_d|), the speed from which the
  acceleration limit can still stop in time, so that saturated moves arrive
  without overshoot, and a_c to k3/4 (v_max -+ v_d) toward the speed limit:
  with a_d' = k3 (a_c - a_d) the set a_d <= k3/2 (v_max - v_d) is then
  invariant, so v_d creeps up to v_max instead of overshooting it (this
  changes the linear behaviour only once |v_c| exceeds about
  (2 zeta + 1)/4 v_max). Finally j is clipped to the interval that keeps
  |a_d| <= a_max and |v_d| <= v_max for the whole step and leaves a state
  from which zero acceleration is reachable in one step without passing
  v_max (the invariant |v_d| <= v_max and |v_d + a_d dt/2| <= v_max); the
  limits therefore hold between samples too, not just at them.
  This held-jerk discretisation needs k3 dt_s <= 1. It is a zero-order hold
  of the jerk, not the exact solution: with the limits inactive it differs
  from the exact filter by O(dt_s) (a step overshoots by at most 3e-5 of its
  size for zeta = 1), and the fixed points (a constant target, or one moving
  with the fed-forward velocity) are the same.

Symbols
=======
=========  ==============================================  ======  =====
symbol     meaning                                         unit    frame
=========  ==============================================  ======  =====
x_t        target position                                 m       NED
v_t        target velocity (feed-forward)                  m/s     NED
a_t        target acceleration (feed-forward)              m/s2    NED
x_d        desired position (filter output)                m       NED
v_d        desired velocity x_d'                           m/s     NED
a_d        desired acceleration x_d''                      m/s2    NED
j          jerk x_d''' held over one step                  m/s3    NED
e          x_d - x_t, filter error state                   m       NED
w          bandwidth (bandwidth_rads)                      rad/s   -
zeta       relative damping of the mass-spring-damper      -       -
k1,k2,k3   cascade gains w/(2 zeta+1), w, (2 zeta+1) w     1/s     -
v_max      speed limit per axis (max_speed_ms)             m/s     NED
a_max      acceleration limit per axis (max_accel_ms2)     m/s2    NED
dt_s       step of the discretisation                      s       -
=========  ==============================================  ======  =====

The scalar core, :class:`ThirdOrderFilter`, works in any unit (metres,
radians); :class:`PositionReference` runs one per NED axis.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from uuv_autopilot.gnc.vec import Vec3

ZERO3: Vec3 = (0.0, 0.0, 0.0)

# Fraction of the acceleration limit the braking cap plans with; the rest
# absorbs the lag of the acceleration loop.
BRAKING_MARGIN = 0.5

# Relative slack for "the state is inside the limits"
_INSIDE_TOL = 1.0 + 1e-9

# A trajectory sample this close to the reference is taken as the reference: a jump of
# this size is what the tracking law absorbs in a fraction of a second without saturating.
FOLLOW_CAPTURE_M = 0.25
FOLLOW_CAPTURE_MS = 0.25


def check_positive(name: str, value: float) -> float:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def cascade_gains(*, bandwidth_rads: float, zeta: float) -> tuple[float, float, float]:
    """(k1, k2, k3) = (w/(2 zeta+1), w, (2 zeta+1) w): the cascade equals the polynomial (module docstring)."""
    w = check_positive("bandwidth_rads", bandwidth_rads)
    z = check_positive("zeta", zeta)
    return (w / (2.0 * z + 1.0), w, (2.0 * z + 1.0) * w)


def check_held_jerk_step(*, bandwidth_rads: float, zeta: float, dt_s: float) -> None:
    """Raise ValueError unless k3 dt_s <= 1, the condition of the held-jerk discretisation."""
    k3 = cascade_gains(bandwidth_rads=bandwidth_rads, zeta=zeta)[2]
    if k3 * dt_s > 1.0:
        raise ValueError(
            f"with a held jerk per step the filter needs (2 zeta + 1) bandwidth_rads dt_s <= 1, "
            f"got {k3 * dt_s:.3g}: lower bandwidth_rads below {1.0 / ((2.0 * zeta + 1.0) * dt_s):.4g} rad/s "
            f"or use a shorter dt_s"
        )


def check_limit(name: str, value: float | None) -> float | None:
    if value is None:
        return None
    return check_positive(name, value)


@dataclass(frozen=True, kw_only=True)
class ThirdOrderFilter:
    """Scalar third-order reference filter (module docstring), fixed step dt_s.

    A frozen settings object; :meth:`step` is pure and returns the new
    (x_d, v_d, a_d). Units are those of the filtered quantity.
    """

    bandwidth_rads: float
    dt_s: float
    zeta: float = 1.0
    max_rate: float | None = None
    max_accel: float | None = None
    _phi: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _gains: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _step: Callable[..., tuple[float, float, float]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        w = check_positive("bandwidth_rads", self.bandwidth_rads)
        dt = check_positive("dt_s", self.dt_s)
        z = check_positive("zeta", self.zeta)
        check_limit("max_rate", self.max_rate)
        check_limit("max_accel", self.max_accel)
        a2 = (2.0 * z + 1.0) * w
        a1 = (2.0 * z + 1.0) * w * w
        a0 = w ** 3
        if self.limited:
            check_held_jerk_step(bandwidth_rads=w, zeta=z, dt_s=dt)
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-a0, -a1, -a2]])
        object.__setattr__(self, "_phi", tuple(float(v) for v in expm(A * dt).ravel()))
        object.__setattr__(self, "_gains", cascade_gains(bandwidth_rads=w, zeta=z))
        if self.limited:
            fn = _held_jerk_step(self._gains, dt, self.max_rate, self.max_accel)
        else:
            fn = _exact_step(self._phi, dt)
        object.__setattr__(self, "_step", fn)

    @property
    def limited(self) -> bool:
        return self.max_rate is not None or self.max_accel is not None

    def step(
        self, x: float, v: float, a: float, x_t: float, v_t: float = 0.0, a_t: float = 0.0
    ) -> tuple[float, float, float]:
        """(x_d, v_d, a_d) one step dt_s later, for the target (x_t, v_t, a_t) now."""
        return self._step(x, v, a, x_t, v_t, a_t)


def _exact_step(phi: Sequence[float], dt: float) -> Callable[..., tuple[float, float, float]]:
    """The exact step of the error state e = x_d - x_t, constants bound once for speed."""
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = phi
    h = 0.5 * dt

    def step(x: float, v: float, a: float, x_t: float, v_t: float, a_t: float) -> tuple[float, float, float]:
        e, ev, ea = x - x_t, v - v_t, a - a_t
        # the target moves with constant acceleration over the step
        return (
            x_t + dt * (v_t + h * a_t) + p0 * e + p1 * ev + p2 * ea,
            v_t + dt * a_t + p3 * e + p4 * ev + p5 * ea,
            a_t + p6 * e + p7 * ev + p8 * ea,
        )

    return step


def _held_jerk_step(
    gains: tuple[float, float, float], dt: float, vm: float | None, am: float | None
) -> Callable[..., tuple[float, float, float]]:
    """The saturated cascade with the jerk held over the step (module docstring)."""
    k1, k2, k3 = gains
    k3q = 0.25 * k3
    brake = None if am is None else 2.0 * BRAKING_MARGIN * am
    dt2 = dt * dt
    # a state on the boundary must count as inside despite rounding
    vm_in = None if vm is None else vm * _INSIDE_TOL

    def step(x: float, v: float, a: float, x_t: float, v_t: float, a_t: float) -> tuple[float, float, float]:
        g = x_t - x
        c = k1 * g
        if brake is not None:
            # no faster than the acceleration limit can still stop from
            cap = math.sqrt(brake * abs(g))
            if abs(c) > cap:
                c = math.copysign(cap, g)
        vc = v_t + c
        # (conditional expressions: about 3x cheaper than min()/max() calls)
        if vm is not None:
            vc = vm if vc > vm else (-vm if vc < -vm else vc)
            ac = a_t + k2 * (vc - v)
            # creep up to the speed limit instead of overshooting it
            top, bottom = k3q * (vm - v), -k3q * (vm + v)
            ac = top if ac > top else (bottom if ac < bottom else ac)
        else:
            ac = a_t + k2 * (vc - v)
        if am is not None:
            ac = am if ac > am else (-am if ac < -am else ac)
        j = k3 * (ac - a)

        # clip j so that the limits hold over this step and stay reachable after it
        if am is not None:
            lo, hi = (-am - a) / dt, (am - a) / dt
        else:
            lo, hi = -math.inf, math.inf
        # only from inside the invariant: a state outside it (set by the caller)
        # is brought back by the saturated cascade instead
        if vm is not None and -vm_in <= v <= vm_in and -vm_in <= v + 0.5 * dt * a <= vm_in:
            base = v + 1.5 * dt * a
            vlo, vhi = (-vm - base) / dt2, (vm - base) / dt2
            if vlo > lo:
                lo = vlo
            if vhi < hi:
                hi = vhi
        if lo > hi:
            j = -a / dt  # only by rounding: both intervals contain -a/dt
        elif j > hi:
            j = hi
        elif j < lo:
            j = lo
        return (
            x + dt * (v + dt * (0.5 * a + dt * j / 6.0)),
            v + dt * (a + 0.5 * dt * j),
            a + dt * j,
        )

    return step


@dataclass(frozen=True)
class PositionTarget:
    """Where the vehicle should be: x_t, and optionally how the target moves.

    follow: a sample of a planned trajectory, taken as the reference once it is
    within the capture distance (module docstring).
    """

    x_t: Vec3
    v_t: Vec3 = ZERO3
    a_t: Vec3 = ZERO3
    follow: bool = False


@dataclass(frozen=True)
class PositionReferenceState:
    """Desired position, velocity and acceleration, all NED (m, m/s, m/s^2)."""

    x_d: Vec3
    v_d: Vec3
    a_d: Vec3


def _per_axis(name: str, value: None | float | Sequence[float]) -> tuple[float | None, ...]:
    if value is None or isinstance(value, (int, float)):
        return (value, value, value)
    if len(value) != 3:
        raise ValueError(f"{name} must be a number or 3 numbers (north, east, down), got {value!r}")
    return tuple(value)


@dataclass(frozen=True, kw_only=True)
class PositionReference:
    """Third-order position reference, one :class:`ThirdOrderFilter` per NED axis.

    max_speed_ms and max_accel_ms2 are None (no limit), one number for all
    axes, or (north, east, down).
    """

    bandwidth_rads: float
    dt_s: float
    zeta: float = 1.0
    max_speed_ms: None | float | tuple[float, float, float] = None
    max_accel_ms2: None | float | tuple[float, float, float] = None
    _axes: tuple[ThirdOrderFilter, ...] = field(init=False, repr=False, compare=False)
    _exact3: Callable[..., tuple[Vec3, Vec3, Vec3]] | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        speeds = _per_axis("max_speed_ms", self.max_speed_ms)
        accels = _per_axis("max_accel_ms2", self.max_accel_ms2)
        axes = []
        for axis, vm, am in zip(("north", "east", "down"), speeds, accels):
            try:
                axes.append(
                    ThirdOrderFilter(
                        bandwidth_rads=self.bandwidth_rads, dt_s=self.dt_s, zeta=self.zeta,
                        max_rate=vm, max_accel=am,
                    )
                )
            except ValueError as ex:
                raise ValueError(f"position reference ({axis} axis): {ex}") from None
        object.__setattr__(self, "_axes", tuple(axes))
        exact = None if any(f.limited for f in axes) else _exact_step3(axes[0]._phi, self.dt_s)
        object.__setattr__(self, "_exact3", exact)

    def initial_state(
        self, *, x0_m: Sequence[float], v0_ms: Sequence[float] = ZERO3, a0_ms2: Sequence[float] = ZERO3
    ) -> PositionReferenceState:
        """The state to start from, usually the vehicle's position at rest."""
        values = tuple(x0_m) + tuple(v0_ms) + tuple(a0_ms2)
        if len(values) != 9 or not all(math.isfinite(v) for v in values):
            raise ValueError(f"initial position, velocity and acceleration must be 3 finite numbers each, got {values}")
        return PositionReferenceState(tuple(x0_m), tuple(v0_ms), tuple(a0_ms2))

    def step(self, state: PositionReferenceState, *, target: PositionTarget) -> PositionReferenceState:
        """The state dt_s later, filtering toward target (taken as constant-acceleration motion)."""
        xt, vt, at = target.x_t, target.v_t, target.a_t
        if not math.isfinite(xt[0] + xt[1] + xt[2] + vt[0] + vt[1] + vt[2] + at[0] + at[1] + at[2]):
            raise ValueError(f"position target must be finite, got {target}")
        x, v, a = state.x_d, state.v_d, state.a_d
        if target.follow:
            dx = (x[0] - xt[0]) ** 2 + (x[1] - xt[1]) ** 2 + (x[2] - xt[2]) ** 2
            dv = (v[0] - vt[0]) ** 2 + (v[1] - vt[1]) ** 2 + (v[2] - vt[2]) ** 2
            if dx <= FOLLOW_CAPTURE_M ** 2 and dv <= FOLLOW_CAPTURE_MS ** 2:
                return PositionReferenceState(tuple(xt), tuple(vt), tuple(at))
        if self._exact3 is not None:
            return PositionReferenceState(*self._exact3(x, v, a, xt, vt, at))
        fn, fe, fd = self._axes
        n = fn._step(x[0], v[0], a[0], xt[0], vt[0], at[0])
        e = fe._step(x[1], v[1], a[1], xt[1], vt[1], at[1])
        d = fd._step(x[2], v[2], a[2], xt[2], vt[2], at[2])
        return PositionReferenceState((n[0], e[0], d[0]), (n[1], e[1], d[1]), (n[2], e[2], d[2]))


def _exact_step3(phi: Sequence[float], dt: float) -> Callable[..., tuple[Vec3, Vec3, Vec3]]:
    """:func:`_exact_step` for all three axes at once (they share Phi)."""
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = phi
    h = 0.5 * dt

    def step(x: Vec3, v: Vec3, a: Vec3, xt: Vec3, vt: Vec3, at: Vec3) -> tuple[Vec3, Vec3, Vec3]:
        e0, e1, e2 = x[0] - xt[0], x[1] - xt[1], x[2] - xt[2]
        f0, f1, f2 = v[0] - vt[0], v[1] - vt[1], v[2] - vt[2]
        g0, g1, g2 = a[0] - at[0], a[1] - at[1], a[2] - at[2]
        return (
            (
                xt[0] + dt * (vt[0] + h * at[0]) + p0 * e0 + p1 * f0 + p2 * g0,
                xt[1] + dt * (vt[1] + h * at[1]) + p0 * e1 + p1 * f1 + p2 * g1,
                xt[2] + dt * (vt[2] + h * at[2]) + p0 * e2 + p1 * f2 + p2 * g2,
            ),
            (
                vt[0] + dt * at[0] + p3 * e0 + p4 * f0 + p5 * g0,
                vt[1] + dt * at[1] + p3 * e1 + p4 * f1 + p5 * g1,
                vt[2] + dt * at[2] + p3 * e2 + p4 * f2 + p5 * g2,
            ),
            (
                at[0] + p6 * e0 + p7 * f0 + p8 * g0,
                at[1] + p6 * e1 + p7 * f1 + p8 * g1,
                at[2] + p6 * e2 + p7 * f2 + p8 * g2,
            ),
        )

    return step
