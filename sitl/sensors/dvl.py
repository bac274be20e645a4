"""The DVL: bottom-track velocity from four Janus beams, and the altitude their ranges give.

Symbols
=======
==========  ==================================================  ======  ===========
symbol      meaning                                             unit    frame
==========  ==================================================  ======  ===========
r_d         transducer mounting point (DvlConfig.position_m)    m       body
R_bd        mounting rotation, instrument -> body               -       -
b_i         beam i: azimuth 45 + 90 i deg, alpha off +z         -       instrument
v_d         R_bd^T (v + omega x r_d): transducer velocity       m/s     instrument
u_i         b_i . v_d + n_i, n_i ~ N(0, (k |v_d| + c)^2)        m/s     beam
B           4x3 matrix of the beams b_i^T                       -       instrument
v^          (B^T B)^-1 B^T u: the least-squares velocity        m/s     instrument
z_f         sea-floor depth (PlantConfig.floor_depth_m)         m       NED
l_i         slant range of beam i to the flat floor             m       -
h           altitude: mean(l_i + range noise) cos(alpha)        m       -
==========  ==================================================  ======  ===========

Beam i, in NED, is d_i = R(q) R_bd b_i; it meets the floor at slant range
l_i = (z_f - z_d) / d_i,z, z_d the transducer depth. The DVL has bottom lock
when the transducer is under water and every beam's range lies within
[min_altitude, max_altitude] / cos(alpha) (the altitude window at nominal
geometry), and no dropout is on. Without a floor (floor_depth_m None) it never
locks. The altitude is what a DVL reports, the mean beam range times
cos(alpha), not corrected for tilt.

Dropouts (lost lock on a good floor: fish, weed, aeration) come in bursts:
each reading starts one with probability dropout_rate_hz * T and ends one with
probability T / dropout_duration_s, T the reading interval. Reading vector and
fault order: (v_x, v_y, v_z, h) in the instrument frame, NaN without lock (a
STUCK or BIAS fault on a NaN reading keeps it NaN; STUCK with finite values
reads as lock). Draw order per reading: the dropout's uniform, the four beam
velocity noises, the four range noises (drawn with or without lock).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from protocols.sensor_samples import DvlSample, DvlStatus
from sitl.physics import Rng
from sitl.sensors.common import FaultGate, Schedule, SensorFault, SensorId, TrueMotion
from sitl.sensors.pressure import port_depth_m
from uuv_autopilot.gnc.attitude import quat_mul, rotate, rotate_inverse
from uuv_autopilot.vehicles.sensors import DvlConfig

NAN3 = (math.nan, math.nan, math.nan)


def _pseudo_inverse(beams: Sequence[Sequence[float]]) -> tuple[tuple[float, ...], ...]:
    """(B^T B)^-1 B^T, 3x4, for beams that span 3-space (any Janus set does)."""
    import numpy as np  # setup only

    b = np.array(beams, dtype=float)
    return tuple(tuple(float(x) for x in row) for row in np.linalg.inv(b.T @ b) @ b.T)


class Dvl:
    def __init__(self, config: DvlConfig, *, floor_depth_m: float | None, rng: Rng,
                 faults: Sequence[SensorFault] = ()) -> None:
        self.config = config
        self.floor_depth_m = floor_depth_m
        self._rng = rng
        self._schedule = Schedule(config.rate_hz)
        self._gate = FaultGate(SensorId.DVL, 4, faults)
        self._beams = config.beams
        self._pinv = _pseudo_inverse(self._beams)
        self._cos = math.cos(math.radians(config.beam_angle_deg))
        self._range_window = (config.min_altitude_m / self._cos, config.max_altitude_m / self._cos)
        self.reset()

    def reset(self) -> None:
        self.in_dropout = False
        self._last_time_s: float | None = None
        self._schedule.reset()
        self._gate.reset()

    def beam_ranges_m(self, state: Sequence[float]) -> tuple[float, ...]:
        """Slant range of each beam to the floor (inf where a beam does not meet it)."""
        if self.floor_depth_m is None:
            return (math.inf,) * 4
        height = self.floor_depth_m - port_depth_m(state, self.config.position_m)
        q_nd = quat_mul(state[3:7], self.config.rotation)  # instrument -> NED
        out = []
        for b in self._beams:
            dz = rotate(q_nd, b)[2]
            out.append(height / dz if dz > 1e-9 and height > 0.0 else math.inf)
        return tuple(out)

    def true_velocity_ms(self, state: Sequence[float]) -> tuple[float, float, float]:
        """v_d = R_bd^T (v + omega x r_d), the transducer's velocity over the ground in the instrument frame."""
        u, v, w, p, q, r = state[7:13]
        rx, ry, rz = self.config.position_m
        body = (u + q * rz - r * ry, v + r * rx - p * rz, w + p * ry - q * rx)
        return rotate_inverse(self.config.rotation, body)

    def update(self, motion: TrueMotion) -> DvlSample | None:
        """A reading if one is due at motion.time_s, else None."""
        t = motion.time_s
        if not self._schedule.due(t):
            return None
        c, g = self.config, self._rng.gauss
        interval = self._schedule.period_s if self._last_time_s is None else t - self._last_time_s
        self._last_time_s = t
        chance = self._rng.random()
        if self.in_dropout:
            self.in_dropout = chance >= interval / c.dropout_duration_s
        else:
            self.in_dropout = chance < c.dropout_rate_hz * interval
        vd = self.true_velocity_ms(motion.state)
        speed = math.sqrt(vd[0] * vd[0] + vd[1] * vd[1] + vd[2] * vd[2])
        sigma = c.velocity_noise_fraction * speed + c.velocity_noise_ms
        radial = [b[0] * vd[0] + b[1] * vd[1] + b[2] * vd[2] + sigma * g(0.0, 1.0) for b in self._beams]
        range_noise = [c.range_noise_m * g(0.0, 1.0) for _ in range(4)]
        ranges = self.beam_ranges_m(motion.state)
        lo, hi = self._range_window
        wet = port_depth_m(motion.state, c.position_m) > 0.0
        locked = wet and not self.in_dropout and all(lo <= x <= hi for x in ranges)
        if locked:
            pinv = self._pinv
            vel = tuple(sum(pinv[i][j] * radial[j] for j in range(4)) for i in range(3))
            altitude = 0.25 * sum(x + n for x, n in zip(ranges, range_noise)) * self._cos
            y = (vel[0], vel[1], vel[2], altitude)
        else:
            y = NAN3 + (math.nan,)
        y = self._gate.apply(t, y)
        if y is None:
            return None
        status = DvlStatus.LOCKED if all(math.isfinite(x) for x in y) else DvlStatus.NO_LOCK
        if status is DvlStatus.NO_LOCK:
            return DvlSample(t, status, NAN3, interval, math.nan)
        return DvlSample(t, status, (y[0], y[1], y[2]), interval, y[3])
