"""The GPS receiver: fixes only with its antenna out of the water, after a time to (re)acquire.

Symbols
=======
==========  ==================================================  ======  =======
symbol      meaning                                             unit    frame
==========  ==================================================  ======  =======
r_a         antenna mounting point (GpsConfig.position_m)       m       body
x_a         antenna position x + R(q) r_a                       m       NED
v_a         antenna velocity R(q) (v + omega x r_a)             m/s     NED
z_max       deepest antenna depth with reception                m       NED
T_fix       time from surfacing to the first fix                s       -
==========  ==================================================  ======  =======

At each reading the antenna is "up" if its depth is at most z_max (0: at or
above the waterline; water stops L-band signals within centimetres). The
receiver has a fix once the antenna has been up for T_fix without going under
(counted from the first reading that saw it up); under water it reports no
fix, never a position. The fix is x_a and v_a plus white noise (horizontal,
vertical, velocity sigmas), converted to WGS-84 around the site
(``uuv_autopilot.gnc.geo``, the local NED origin at the site's latitude,
longitude and altitude). Reading vector and fault order: (x_a north, east,
down, v_a north, east, down) in m and m/s, NaN without a fix. Draw order per
reading: the three position noises, then the three velocity noises (drawn
with or without a fix).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from protocols.sensor_samples import GpsFix, GpsSample
from sitl.physics import Rng
from sitl.sensors.common import FaultGate, Schedule, SensorFault, SensorId, TrueMotion, gauss3
from uuv_autopilot.gnc.attitude import rotate
from uuv_autopilot.gnc.geo import GlobalOrigin, local_to_global
from uuv_autopilot.vehicles.sensors import GpsConfig, SiteConfig

NAN3 = (math.nan, math.nan, math.nan)


class Gps:
    def __init__(self, config: GpsConfig, *, site: SiteConfig, rng: Rng, faults: Sequence[SensorFault] = ()):
        self.config = config
        self.origin = GlobalOrigin(site.latitude_deg, site.longitude_deg, site.altitude_m)
        self._rng = rng
        self._schedule = Schedule(config.rate_hz)
        self._gate = FaultGate(SensorId.GPS, 6, faults)
        self.reset()

    def reset(self) -> None:
        self.up_since_s: float | None = None
        self._schedule.reset()
        self._gate.reset()

    def antenna(self, state: Sequence[float]) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(x_a, v_a) of the module docstring."""
        q = state[3:7]
        u, v, w, p, qq, r = state[7:13]
        rx, ry, rz = self.config.position_m
        offset = rotate(q, (rx, ry, rz))
        vel = rotate(q, (u + qq * rz - r * ry, v + r * rx - p * rz, w + p * ry - qq * rx))
        return (state[0] + offset[0], state[1] + offset[1], state[2] + offset[2]), vel

    def update(self, motion: TrueMotion) -> GpsSample | None:
        """A reading (with or without a fix) if one is due at motion.time_s, else None."""
        t = motion.time_s
        if not self._schedule.due(t):
            return None
        c = self.config
        xa, va = self.antenna(motion.state)
        if xa[2] <= c.max_antenna_depth_m:
            if self.up_since_s is None:
                self.up_since_s = t
        else:
            self.up_since_s = None
        nh = gauss3(self._rng, 1.0)
        nv = gauss3(self._rng, c.velocity_noise_ms)
        fixed = self.up_since_s is not None and t - self.up_since_s >= c.time_to_fix_s
        if fixed:
            sh, sv = c.horizontal_noise_m, c.vertical_noise_m
            y = (xa[0] + sh * nh[0], xa[1] + sh * nh[1], xa[2] + sv * nh[2], va[0] + nv[0], va[1] + nv[1],
                 va[2] + nv[2])
        else:
            y = NAN3 + NAN3
        y = self._gate.apply(t, y)
        if y is None:
            return None
        if not all(math.isfinite(x) for x in y):
            return GpsSample(t, GpsFix.NO_FIX, math.nan, math.nan, math.nan, NAN3, math.nan, math.nan, 0)
        lat, lon, alt = local_to_global(self.origin, y[0], y[1], y[2])
        return GpsSample(t, GpsFix.FIX_3D, lat, lon, alt, (y[3], y[4], y[5]), c.hdop, c.vdop, c.satellites)
