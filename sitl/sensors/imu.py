"""The IMU: gyro and accelerometer (specific force) at the mounting point r, axes along the body's.

Symbols
=======
==========  ====================================================  ==========  =====
symbol      meaning                                               unit        frame
==========  ====================================================  ==========  =====
v, omega    linear and angular velocity, nu = [v; omega]          m/s, rad/s  body
v_dot, ...  their derivatives, nu_dot                             SI          body
r           IMU mounting point (ImuConfig.position_m)             m           body
k           R(q)^T e_3: NED down in the body frame                -           body
g           gravity (vehicle file [hydrostatics] gravity_ms2)     m/s^2       -
f           specific force at r                                   m/s^2       body
b_g, b_a    gyro and accelerometer biases: turn-on + random walk  SI          body
s_g, s_a    per-axis scale errors, drawn once per run             -           body
==========  ====================================================  ==========  =====

With x_ddot = R (v_dot + omega x v) the acceleration of the body origin (from
x_dot = R v, eq. 1) and g_ned = g e_3,

    f = R^T (x_ddot - g_ned) + omega_dot x r + omega x (omega x r)
      = v_dot + omega x v - g k + omega_dot x r + omega x (omega x r),

so at rest f = -g k: an accelerometer reads "up". Each reading is
y = clamp((1 + s) * true + b + n), n white with sigma = density * sqrt(rate);
then b takes one random-walk step, sigma_w / sqrt(rate). Reading vector and
fault order: (f_x, f_y, f_z, omega_x, omega_y, omega_z).

Draw order (fixed, so a seed gives the same IMU): at reset the turn-on
biases (gyro xyz, accel xyz), then the scale errors (gyro xyz, accel xyz);
at each reading the gyro noise, accel noise, gyro walk, accel walk (xyz each).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from protocols.sensor_samples import ImuSample
from sitl.physics import Rng
from sitl.sensors.common import FaultGate, Schedule, SensorFault, SensorId, TrueMotion, gauss3
from uuv_autopilot.vehicles.sensors import ImuConfig


def _clamp(x: float, limit: float) -> float:
    return limit if x > limit else (-limit if x < -limit else x)


def ideal_reading(motion: TrueMotion, gravity_ms2: float,
                  position_m: Sequence[float] = (0.0, 0.0, 0.0)) -> tuple[float, ...]:
    """(f, omega) of an ideal IMU at position_m (body): the module docstring's f, and the body rates."""
    s, nd = motion.state, motion.nu_dot
    e, ex, ey, ez = s[3], s[4], s[5], s[6]
    u, v, w, p, q, r = s[7:13]
    k0 = 2.0 * (ex * ez - e * ey)
    k1 = 2.0 * (ey * ez + e * ex)
    k2 = 1.0 - 2.0 * (ex * ex + ey * ey)
    g = gravity_ms2
    # v_dot + omega x v - g k
    f0 = nd[0] + q * w - r * v - g * k0
    f1 = nd[1] + r * u - p * w - g * k1
    f2 = nd[2] + p * v - q * u - g * k2
    rx, ry, rz = position_m
    if rx or ry or rz:
        a0, a1, a2 = nd[3], nd[4], nd[5]
        # omega x r, then omega_dot x r + omega x (omega x r)
        c0, c1, c2 = q * rz - r * ry, r * rx - p * rz, p * ry - q * rx
        f0 += a1 * rz - a2 * ry + q * c2 - r * c1
        f1 += a2 * rx - a0 * rz + r * c0 - p * c2
        f2 += a0 * ry - a1 * rx + p * c1 - q * c0
    return (f0, f1, f2, p, q, r)


class Imu:
    def __init__(self, config: ImuConfig, *, gravity_ms2: float, rng: Rng, faults: Sequence[SensorFault] = ()):
        self.config = config
        self._g = float(gravity_ms2)
        self._rng = rng
        self._schedule = Schedule(config.rate_hz)
        self._gate = FaultGate(SensorId.IMU, 6, faults)
        c = config
        root_rate = math.sqrt(config.rate_hz)
        self._sigma_g = c.gyro_noise_density_rads_rthz * root_rate
        self._sigma_a = c.accel_noise_density_ms2_rthz * root_rate
        self._walk_g = c.gyro_bias_walk_rads_rts / root_rate
        self._walk_a = c.accel_bias_walk_ms2_rts / root_rate
        self.reset()

    def reset(self) -> None:
        """Back to the start of a run: new turn-on biases and scale errors from the generator."""
        c, rng = self.config, self._rng
        self.gyro_bias_rads = list(gauss3(rng, c.gyro_turn_on_bias_rads))
        self.accel_bias_ms2 = list(gauss3(rng, c.accel_turn_on_bias_ms2))
        self.gyro_scale = tuple(1.0 + s for s in gauss3(rng, c.gyro_scale_error))
        self.accel_scale = tuple(1.0 + s for s in gauss3(rng, c.accel_scale_error))
        self._schedule.reset()
        self._gate.reset()

    def true_reading(self, motion: TrueMotion) -> tuple[float, ...]:
        """(f, omega) an ideal IMU at r would read: the module docstring's f."""
        return ideal_reading(motion, self._g, self.config.position_m)

    def update(self, motion: TrueMotion) -> ImuSample | None:
        """A reading if one is due at motion.time_s, else None."""
        if not self._schedule.due(motion.time_s):
            return None
        c, rng = self.config, self._rng
        f0, f1, f2, p, q, r = self.true_reading(motion)
        ng = gauss3(rng, self._sigma_g)
        na = gauss3(rng, self._sigma_a)
        bg, ba, sg, sa = self.gyro_bias_rads, self.accel_bias_ms2, self.gyro_scale, self.accel_scale
        lg, la = c.gyro_saturation_rads, c.accel_saturation_ms2
        y = (
            _clamp(sa[0] * f0 + ba[0] + na[0], la),
            _clamp(sa[1] * f1 + ba[1] + na[1], la),
            _clamp(sa[2] * f2 + ba[2] + na[2], la),
            _clamp(sg[0] * p + bg[0] + ng[0], lg),
            _clamp(sg[1] * q + bg[1] + ng[1], lg),
            _clamp(sg[2] * r + bg[2] + ng[2], lg),
        )
        wg = gauss3(rng, self._walk_g)
        wa = gauss3(rng, self._walk_a)
        for i in range(3):
            bg[i] += wg[i]
            ba[i] += wa[i]
        y = self._gate.apply(motion.time_s, y)
        if y is None:
            return None
        return ImuSample(motion.time_s, (y[0], y[1], y[2]), (y[3], y[4], y[5]))
