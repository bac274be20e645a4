"""The pressure (depth) sensor: absolute pressure of the water column above its port.

Symbols
=======
==========  ===================================================  ======  =====
symbol      meaning                                              unit    frame
==========  ===================================================  ======  =====
r_p         the port's mounting point (PressureConfig.position)  m       body
z_p         depth of the port, z + (R(q) r_p)_z                  m       NED
p_atm       atmospheric pressure at the site                     Pa      -
rho, g      water density and gravity ([hydrostatics])           SI      -
d           drift: a random walk, drift_pa_rts / sqrt(rate)      Pa      -
p           p_atm + rho g max(z_p, 0) + d + n, quantised         Pa      -
==========  ===================================================  ======  =====

Above the surface (z_p <= 0) the port is in air and reads p_atm, so the
depth (p - p_atm) / (rho g) is never shallower than 0 m: a vehicle held at
SURFACE_DEPTH (-10 cm by default, the body origin above z = 0) reads 0 m once
its port is out of the water, not -0.1 m. A reading of the surface is
therefore one-sided (the port is at or above it), and the estimator does not
fuse it as a depth. Quantisation rounds to resolution_pa (the
sensor's output step). Reading vector and fault order: (p,). Draw order: the
noise, then the drift step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from protocols.sensor_samples import PressureSample
from sitl.physics import Rng
from sitl.sensors.common import FaultGate, Schedule, SensorFault, SensorId, TrueMotion
from uuv_autopilot.vehicles.sensors import PressureConfig, SiteConfig


def port_depth_m(state: Sequence[float], position_m: Sequence[float]) -> float:
    """z + (R(q) r)_z: the depth of a point r of the body (third row of R(q), eq. 2)."""
    e, x, y, z = state[3], state[4], state[5], state[6]
    rx, ry, rz = position_m
    return state[2] + 2.0 * (x * z - e * y) * rx + 2.0 * (y * z + e * x) * ry + (1.0 - 2.0 * (x * x + y * y)) * rz


class PressureSensor:
    def __init__(self, config: PressureConfig, *, site: SiteConfig, water_density_kgm3: float, gravity_ms2: float,
                 rng: Rng, faults: Sequence[SensorFault] = ()) -> None:
        self.config = config
        self.site = site
        self._rho_g = float(water_density_kgm3) * float(gravity_ms2)
        self._rng = rng
        self._schedule = Schedule(config.rate_hz)
        self._gate = FaultGate(SensorId.PRESSURE, 1, faults)
        self._walk = config.drift_pa_rts / math.sqrt(config.rate_hz)
        self.reset()

    def reset(self) -> None:
        self.drift_pa = 0.0
        self._schedule.reset()
        self._gate.reset()

    def true_pressure_pa(self, state: Sequence[float]) -> float:
        return self.site.atmospheric_pressure_pa + self._rho_g * max(port_depth_m(state, self.config.position_m), 0.0)

    def update(self, motion: TrueMotion) -> PressureSample | None:
        """A reading if one is due at motion.time_s, else None."""
        if not self._schedule.due(motion.time_s):
            return None
        c, g = self.config, self._rng.gauss
        p = self.true_pressure_pa(motion.state) + self.drift_pa + c.noise_pa * g(0.0, 1.0)
        self.drift_pa += self._walk * g(0.0, 1.0)
        if c.resolution_pa > 0.0:
            p = c.resolution_pa * round(p / c.resolution_pa)
        y = self._gate.apply(motion.time_s, (p,))
        return None if y is None else PressureSample(motion.time_s, y[0], self.site.water_temperature_c)
