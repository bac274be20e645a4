"""The moving target point (carrot) of AUTO: along a straight segment, a spline or a circle (pure).

A leg is a path p(s), s the arc length from 0 to L, and a speed profile along
it. Each control period AUTO reads the carrot (position, velocity and
acceleration, all fed forward to the position reference model, and the path
heading with its rate) and advances it by dt. So the reference model follows
a smooth moving target instead of a far step, as ArduPilot's waypoint
navigator moves its target along the track.

Speed profile (:class:`SpeedProfile`): from v0 to the cruise speed at the
acceleration limit, cruise, then down to the end speed v1 at the same limit,
so that the carrot stops at s = L (v1 = 0) or passes it at v1 (a spline joint);
a leg too short for the cruise peaks at sqrt(a L + (v0^2 + v1^2)/2). Exact in
time: s(t), v(t), a(t) are evaluated in closed form, not integrated.

Limits (:class:`PathLimits`, WPNAV_SPEED, _SPEED_UP, _SPEED_DN, WPNAV_ACCEL,
_ACCEL_Z). On a straight leg with unit direction u the path speed is limited
so that each axis stays within its limit: v <= v_h / |u_h| and v <= v_z / |u_z|
(v_z is the ascent or the descent speed), and the same for the acceleration.
On a curved leg (curvature kappa) the carrot keeps v^2 kappa <= a_h / 2 and
its tangential acceleration within a_h / 2, so the whole acceleration
sqrt(a_t^2 + a_c^2) stays within a_h.

Symbols
=======
=========  ==============================================  ======  =========
symbol     meaning                                         unit    frame
=========  ==============================================  ======  =========
s, L       arc length along the leg, its total             m       -
v, a       path speed ds/dt and its rate                   m/s(^2) -
t_hat      unit tangent dp/ds                              -       NED
kappa      curvature vector d t_hat / ds                   1/m     NED
psi        heading of the tangent atan2(t_e, t_n)          rad     NED
=========  ==============================================  ======  =========
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

from uuv_autopilot.gnc.vec import Vec3

ZERO3: Vec3 = (0.0, 0.0, 0.0)
SPLINE_SAMPLES = 64
# below this horizontal tangent the path is vertical and has no heading of its own
MIN_HORIZONTAL_TANGENT = 1e-6


@dataclass(frozen=True)
class PathLimits:
    """Speed and acceleration limits of the carrot (WPNAV_*), SI units."""

    speed_h_ms: float
    speed_up_ms: float
    speed_down_ms: float
    accel_h_mss: float
    accel_z_mss: float

    def __post_init__(self) -> None:
        for name in ("speed_h_ms", "speed_up_ms", "speed_down_ms", "accel_h_mss", "accel_z_mss"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")

    def along(self, direction: Vec3) -> tuple[float, float]:
        """(speed, acceleration) limits along a unit direction, each axis within its own limit."""
        h = math.hypot(direction[0], direction[1])
        z = abs(direction[2])
        v_z = self.speed_up_ms if direction[2] < 0.0 else self.speed_down_ms
        speed = min(self.speed_h_ms / h if h > 0.0 else math.inf, v_z / z if z > 0.0 else math.inf)
        accel = min(self.accel_h_mss / h if h > 0.0 else math.inf, self.accel_z_mss / z if z > 0.0 else math.inf)
        return speed, accel


@dataclass(frozen=True)
class Carrot:
    """The target point at one moment; heading_rad None where the path has no heading (vertical, at rest)."""

    position_m: Vec3
    velocity_ms: Vec3
    accel_mss: Vec3
    heading_rad: float | None
    heading_rate_rads: float


class SpeedProfile:
    """Accelerate, cruise, decelerate along length_m (module docstring), evaluated exactly at any time."""

    def __init__(self, length_m: float, *, v0_ms: float, v1_ms: float, v_max_ms: float, a_max_mss: float) -> None:
        if not (length_m >= 0.0 and v0_ms >= 0.0 and v1_ms >= 0.0 and v_max_ms > 0.0 and a_max_mss > 0.0):
            raise ValueError(
                f"speed profile needs length >= 0, speeds >= 0, limits > 0; got L={length_m}, v0={v0_ms}, "
                f"v1={v1_ms}, v_max={v_max_ms}, a_max={a_max_mss}"
            )
        self.length_m = length_m
        a, L, v0 = a_max_mss, length_m, v0_ms
        v1 = min(v1_ms, v_max_ms, math.sqrt(v0 * v0 + 2.0 * a * L))
        phases: list[tuple[float, float, float]] = []  # (duration, start speed, acceleration)
        if L == 0.0:
            pass
        elif v0 * v0 - v1 * v1 > 2.0 * a * L:
            # too fast to slow down within the leg at a_max: brake harder, once
            dec = (v0 * v0 - v1 * v1) / (2.0 * L)
            phases.append(((v0 - v1) / dec, v0, -dec))
        else:
            vc = min(v_max_ms, math.sqrt(a * L + 0.5 * (v0 * v0 + v1 * v1)))
            d1 = abs(vc * vc - v0 * v0) / (2.0 * a)
            d3 = (vc * vc - v1 * v1) / (2.0 * a)
            d2 = max(0.0, L - d1 - d3)
            phases.append((abs(vc - v0) / a, v0, a if vc >= v0 else -a))
            if d2 > 0.0:
                phases.append((d2 / vc, vc, 0.0))
            phases.append(((vc - v1) / a, vc, -a))
        self._phases = tuple(p for p in phases if p[0] > 0.0)
        self.duration_s = sum(p[0] for p in self._phases)
        self.end_speed_ms = v1 if self._phases else 0.0

    def at(self, t_s: float) -> tuple[float, float, float]:
        """(s, v, a) at time t_s since the start; after the end, s = L at the end speed."""
        s = 0.0
        for duration, v, acc in self._phases:
            if t_s < duration:
                return min(self.length_m, s + v * t_s + 0.5 * acc * t_s * t_s), v + acc * t_s, acc
            s += v * duration + 0.5 * acc * duration * duration
            t_s -= duration
        return self.length_m, self.end_speed_ms, 0.0


def _add(a: Vec3, b: Vec3, k: float = 1.0) -> Vec3:
    return (a[0] + k * b[0], a[1] + k * b[1], a[2] + k * b[2])


def _scale(a: Vec3, k: float) -> Vec3:
    return (a[0] * k, a[1] * k, a[2] * k)


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm(a: Vec3) -> float:
    return math.sqrt(_dot(a, a))


class Leg(abc.ABC):
    """A path with a speed profile; subclasses give the geometry p(s), t_hat(s), kappa(s)."""

    length_m: float
    end_m: Vec3

    def __init__(self, limits: PathLimits, v0_ms: float, v1_ms: float) -> None:
        self._t = 0.0
        self._v1 = v1_ms
        self.replan(limits, v0_ms)

    @abc.abstractmethod
    def geometry(self, s: float) -> tuple[Vec3, Vec3, Vec3]:
        """(p, t_hat, kappa) at arc length s."""

    @abc.abstractmethod
    def limits_along(self, limits: PathLimits) -> tuple[float, float]:
        """(speed, acceleration) limits of this path."""

    def replan(self, limits: PathLimits, v0_ms: float | None = None) -> None:
        """A new profile from where the carrot is now (a speed change mid-leg: DO_CHANGE_SPEED)."""
        s0, v_now = (0.0, v0_ms) if v0_ms is not None else self._sv()
        self._s0 = s0
        v_max, a_max = self.limits_along(limits)
        self._profile = SpeedProfile(self.length_m - s0, v0_ms=v_now, v1_ms=self._v1,
                                     v_max_ms=v_max, a_max_mss=a_max)
        self._t = 0.0

    def _sv(self) -> tuple[float, float]:
        s, v, _ = self._profile.at(self._t)
        return self._s0 + s, v

    @property
    def done(self) -> bool:
        """True once the carrot has reached the end of the leg."""
        return self._t >= self._profile.duration_s

    @property
    def speed_ms(self) -> float:
        return self._sv()[1]

    def carrot(self) -> Carrot:
        s, v, a = self._profile.at(self._t)
        p, t_hat, kappa = self.geometry(self._s0 + s)
        velocity = _scale(t_hat, v)
        accel = _add(_scale(t_hat, a), kappa, v * v)
        h2 = t_hat[0] * t_hat[0] + t_hat[1] * t_hat[1]
        if h2 <= MIN_HORIZONTAL_TANGENT ** 2:
            return Carrot(p, velocity, accel, None, 0.0)
        psi = math.atan2(t_hat[1], t_hat[0])
        rate = v * (t_hat[0] * kappa[1] - t_hat[1] * kappa[0]) / h2
        return Carrot(p, velocity, accel, psi, rate)

    def advance(self, dt_s: float) -> None:
        self._t += dt_s


class StraightLeg(Leg):
    """From start_m to end_m on the straight line, stopping at the end (ArduSub's waypoint track)."""

    def __init__(self, start_m: Vec3, end_m: Vec3, limits: PathLimits, v0_ms: float = 0.0) -> None:
        self.start_m = tuple(start_m)
        self.end_m = tuple(end_m)
        d = _add(self.end_m, self.start_m, -1.0)
        self.length_m = _norm(d)
        self._u = _scale(d, 1.0 / self.length_m) if self.length_m > 0.0 else ZERO3
        super().__init__(limits, v0_ms, 0.0)

    def geometry(self, s: float) -> tuple[Vec3, Vec3, Vec3]:
        return _add(self.start_m, self._u, s), self._u, ZERO3

    def limits_along(self, limits: PathLimits) -> tuple[float, float]:
        if self.length_m == 0.0:
            return limits.speed_h_ms, limits.accel_h_mss
        return limits.along(self._u)


def _curved_limits(limits: PathLimits, samples: list[tuple[Vec3, Vec3]]) -> tuple[float, float]:
    """Speed and tangential acceleration limits over (t_hat, kappa) samples of a curved path."""
    speed, accel = math.inf, math.inf
    for t_hat, kappa in samples:
        v, a = limits.along(t_hat)
        k = _norm(kappa)
        if k > 0.0:
            v = min(v, math.sqrt(0.5 * limits.accel_h_mss / k))
        speed, accel = min(speed, v), min(accel, 0.5 * a)
    return speed, accel


class ArcLeg(Leg):
    """Round a horizontal circle at constant depth: angle_rad of turn from start_angle_rad, clockwise if > 0.

    Angles are measured from north toward east, so clockwise (seen from above) increases them.
    """

    def __init__(self, center_m: Vec3, radius_m: float, start_angle_rad: float, angle_rad: float,
                 limits: PathLimits) -> None:
        if not radius_m > 0.0:
            raise ValueError(f"circle radius must be > 0 m, got {radius_m!r}")
        self.center_m = tuple(center_m)
        self.radius_m = radius_m
        self._theta0 = start_angle_rad
        self._dir = 1.0 if angle_rad >= 0.0 else -1.0
        self.length_m = abs(angle_rad) * radius_m
        self.end_m = self.geometry(self.length_m)[0]
        super().__init__(limits, 0.0, 0.0)

    def angle_at(self, s: float) -> float:
        return self._theta0 + self._dir * s / self.radius_m

    @property
    def turned_rad(self) -> float:
        """Angle turned so far (>= 0)."""
        return self._sv()[0] / self.radius_m

    def geometry(self, s: float) -> tuple[Vec3, Vec3, Vec3]:
        th = self.angle_at(s)
        c, sn = math.cos(th), math.sin(th)
        r, d = self.radius_m, self._dir
        p = (self.center_m[0] + r * c, self.center_m[1] + r * sn, self.center_m[2])
        return p, (-d * sn, d * c, 0.0), (-c / r, -sn / r, 0.0)

    def limits_along(self, limits: PathLimits) -> tuple[float, float]:
        return _curved_limits(limits, [((1.0, 0.0, 0.0), (1.0 / self.radius_m, 0.0, 0.0))])


class SplineLeg(Leg):
    """A cubic Hermite segment from start_m to end_m with the given end tangents (per unit of the parameter).

    Catmull-Rom tangents (next - previous) / 2 at the joints give a path through
    the points with a continuous direction; a zero tangent is a stop there.
    The curve is parametrised by arc length through a table of SPLINE_SAMPLES.
    """

    def __init__(self, start_m: Vec3, end_m: Vec3, start_tangent: Vec3, end_tangent: Vec3, limits: PathLimits,
                 v0_ms: float = 0.0, v1_ms: float = 0.0) -> None:
        self.start_m, self.end_m = tuple(start_m), tuple(end_m)
        self._m0, self._m1 = tuple(start_tangent), tuple(end_tangent)
        us = [i / SPLINE_SAMPLES for i in range(SPLINE_SAMPLES + 1)]
        pts = [self._hermite(u)[0] for u in us]
        lengths = [0.0]
        for a, b in zip(pts, pts[1:]):
            lengths.append(lengths[-1] + _norm(_add(b, a, -1.0)))
        self._u_table, self._s_table = us, lengths
        self.length_m = lengths[-1]
        super().__init__(limits, v0_ms, v1_ms)

    def _hermite(self, u: float) -> tuple[Vec3, Vec3, Vec3]:
        """(p, dp/du, d2p/du2) of the cubic Hermite curve."""
        u2, u3 = u * u, u * u * u
        h = (2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2)
        dh = (6 * u2 - 6 * u, 3 * u2 - 4 * u + 1, -6 * u2 + 6 * u, 3 * u2 - 2 * u)
        ddh = (12 * u - 6, 6 * u - 4, -12 * u + 6, 6 * u - 2)
        p0, m0, p1, m1 = self.start_m, self._m0, self.end_m, self._m1

        def mix(w):
            return tuple(w[0] * p0[i] + w[1] * m0[i] + w[2] * p1[i] + w[3] * m1[i] for i in range(3))

        return mix(h), mix(dh), mix(ddh)

    def _u_of(self, s: float) -> float:
        table = self._s_table
        if s <= 0.0:
            return 0.0
        if s >= table[-1]:
            return 1.0
        lo, hi = 0, len(table) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if table[mid] <= s:
                lo = mid
            else:
                hi = mid
        f = (s - table[lo]) / (table[hi] - table[lo])
        return self._u_table[lo] + f * (self._u_table[hi] - self._u_table[lo])

    def _frame(self, u: float) -> tuple[Vec3, Vec3, Vec3]:
        p, d1, d2 = self._hermite(u)
        n = _norm(d1)
        if n == 0.0:
            # a stop with a zero tangent: the direction is that of the chord
            chord = _add(self.end_m, self.start_m, -1.0)
            c = _norm(chord)
            return p, (_scale(chord, 1.0 / c) if c > 0.0 else ZERO3), ZERO3
        t_hat = _scale(d1, 1.0 / n)
        normal = _add(d2, t_hat, -_dot(d2, t_hat))
        return p, t_hat, _scale(normal, 1.0 / (n * n))

    def geometry(self, s: float) -> tuple[Vec3, Vec3, Vec3]:
        return self._frame(self._u_of(s))

    def limits_along(self, limits: PathLimits) -> tuple[float, float]:
        if self.length_m == 0.0:
            return limits.speed_h_ms, limits.accel_h_mss
        samples = [self._frame(u)[1:] for u in self._u_table]
        return _curved_limits(limits, [(t, k) for t, k in samples if _norm(t) > 0.0])


class HoldLeg(Leg):
    """The carrot at rest at one point (loiter, hold, delay)."""

    def __init__(self, point_m: Vec3, limits: PathLimits) -> None:
        self.end_m = tuple(point_m)
        self.length_m = 0.0
        super().__init__(limits, 0.0, 0.0)

    def geometry(self, s: float) -> tuple[Vec3, Vec3, Vec3]:
        return self.end_m, ZERO3, ZERO3

    def limits_along(self, limits: PathLimits) -> tuple[float, float]:
        return limits.speed_h_ms, limits.accel_h_mss
