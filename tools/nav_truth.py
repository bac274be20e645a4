"""Kinematic truth for navigation studies: a smooth path whose state and acceleration are known exactly.

The vehicle follows a horizontal path at constant depth: speed U(t) along the heading psi(t), with a
small tilt that rocks it (a rotation vector tau(t) applied in the body frame), so

    q(t) = exp(psi e_3 / 2) x exp(tau / 2),    v_n = U [cos psi, sin psi, 0],
    a_n = U_dot [cos psi, sin psi, 0] + U psi_dot [-sin psi, cos psi, 0],

and nu = [R^T v_n; omega], nu_dot = [R^T a_n - omega x v; omega_dot], omega = 2 Im(conj(q) q_dot) and
omega_dot from central differences of q (step 1e-4 s: errors near 1e-8, far below any sensor's noise).
The position is v_n integrated by Simpson's rule between readings (exact to rounding for these
smooth profiles). Not a dynamics model: a test path for the estimator, with an exact specific force.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from sitl.sensors import TrueMotion
from uuv_autopilot.gnc.attitude import quat_conj, quat_mul, rotate_inverse

Profile = Callable[[float], tuple[float, float]]  # t -> (value, derivative)

_H = 1e-4


def _exp(v: Sequence[float]) -> tuple[float, float, float, float]:
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if a < 1e-15:
        return (1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2])
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), s * v[0], s * v[1], s * v[2])


def raised_cosine(t: float, t0: float, duration: float) -> tuple[float, float]:
    """A C^1 step 0 -> 1 over [t0, t0 + duration] and its derivative."""
    if t <= t0:
        return 0.0, 0.0
    if t >= t0 + duration:
        return 1.0, 0.0
    x = (t - t0) / duration
    return 0.5 - 0.5 * math.cos(math.pi * x), 0.5 * math.pi * math.sin(math.pi * x) / duration


@dataclass(frozen=True)
class KinematicPath:
    """speed(t), heading(t) -> (value, derivative); tilt(t) -> rotation vector (rad, body); depth in m."""

    speed: Profile
    heading: Profile
    tilt: Callable[[float], tuple[float, float, float]]
    depth_m: float
    start_ned_m: tuple[float, float] = (0.0, 0.0)

    def attitude(self, t: float) -> tuple[float, float, float, float]:
        psi = self.heading(t)[0]
        return quat_mul((math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi)), _exp(self.tilt(t)))

    def rate(self, t: float) -> tuple[float, float, float]:
        """omega = 2 Im(conj(q) q_dot), body frame."""
        qm, qp = self.attitude(t - _H), self.attitude(t + _H)
        q = self.attitude(t)
        dq = tuple((b - a) / (2.0 * _H) for a, b in zip(qm, qp))
        w = quat_mul(quat_conj(q), dq)
        return (2.0 * w[1], 2.0 * w[2], 2.0 * w[3])

    def velocity_ned(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        u, u_dot = self.speed(t)
        psi, psi_dot = self.heading(t)
        c, s = math.cos(psi), math.sin(psi)
        return (u * c, u * s, 0.0), (u_dot * c - u * psi_dot * s, u_dot * s + u * psi_dot * c, 0.0)

    def motion(self, t: float, position_ned: Sequence[float]) -> TrueMotion:
        q = self.attitude(t)
        w = self.rate(t)
        wm, wp = self.rate(t - _H), self.rate(t + _H)
        w_dot = tuple((b - a) / (2.0 * _H) for a, b in zip(wm, wp))
        vn, an = self.velocity_ned(t)
        v = rotate_inverse(q, vn)
        a = rotate_inverse(q, an)
        v_dot = (a[0] - (w[1] * v[2] - w[2] * v[1]), a[1] - (w[2] * v[0] - w[0] * v[2]),
                 a[2] - (w[0] * v[1] - w[1] * v[0]))
        state = (position_ned[0], position_ned[1], position_ned[2]) + q + v + w
        return TrueMotion(t, state, v_dot + w_dot)

    def run(self, *, rate_hz: float, duration_s: float) -> Iterator[TrueMotion]:
        """The motion at t = k / rate_hz for k = 0 .. duration * rate, the position integrated along."""
        n = int(round(duration_s * rate_hz))
        h = 1.0 / rate_hz
        x = [self.start_ned_m[0], self.start_ned_m[1], self.depth_m]
        for k in range(n + 1):
            t = k * h
            yield self.motion(t, x)
            v0, vm, v1 = self.velocity_ned(t)[0], self.velocity_ned(t + 0.5 * h)[0], self.velocity_ned(t + h)[0]
            for i in range(2):
                x[i] += h / 6.0 * (v0[i] + 4.0 * vm[i] + v1[i])


def lawnmower(*, speed_ms: float = 0.5, leg_s: float = 80.0, turn_s: float = 30.0, rest_s: float = 20.0,
              ramp_s: float = 10.0, depth_m: float = 10.0, roll_rad: float = 0.03, pitch_rad: float = 0.02,
              heading_rad: float = 0.0) -> KinematicPath:
    """Survey legs joined by 180 deg turns, alternating right and left, after rest_s at rest (alignment).

    Each turn is a raised-cosine bump of yaw rate (peak 2 pi / turn_s) of turn_s; speed ramps up over
    ramp_s after the rest; the tilt rocks at 11 s (roll) and 17 s (pitch) periods once moving.
    """
    cycle = leg_s + turn_s
    start = rest_s + ramp_s

    def speed(t: float) -> tuple[float, float]:
        s, ds = raised_cosine(t, rest_s, ramp_s)
        return speed_ms * s, speed_ms * ds

    def heading(t: float) -> tuple[float, float]:
        if t <= start:
            return heading_rad, 0.0
        n, tau = divmod(t - start, cycle)
        turns = int(n)
        psi = heading_rad + math.pi * sum(1.0 if i % 2 == 0 else -1.0 for i in range(turns))
        if tau <= leg_s:
            return psi, 0.0
        x = (tau - leg_s) / turn_s
        sign = 1.0 if turns % 2 == 0 else -1.0
        peak = 2.0 * math.pi / turn_s
        return (psi + sign * math.pi * (x - math.sin(2.0 * math.pi * x) / (2.0 * math.pi)),
                sign * 0.5 * peak * (1.0 - math.cos(2.0 * math.pi * x)))

    def tilt(t: float) -> tuple[float, float, float]:
        s = raised_cosine(t, rest_s, ramp_s)[0]
        return (s * roll_rad * math.sin(2.0 * math.pi * t / 11.0), s * pitch_rad * math.sin(2.0 * math.pi * t / 17.0),
                0.0)

    return KinematicPath(speed, heading, tilt, depth_m)
