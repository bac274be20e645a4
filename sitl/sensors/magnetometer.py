"""The magnetometer: the site's constant earth field in the body frame, plus the vehicle's hard iron and noise.

Symbols
=======
=========  ==================================================  ======  =====
symbol     meaning                                             unit    frame
=========  ==================================================  ======  =====
m_n        earth field F [cos I cos D, cos I sin D, sin I]     uT      NED
b_hi       hard-iron offset (the vehicle's own field)          uT      body
m          reading R(q)^T m_n + b_hi + n, n white              uT      body
=========  ==================================================  ======  =====

Reading vector and fault order: (m_x, m_y, m_z). Draw order: the noise, xyz.
Soft iron and the thrusters' currents are not modelled.
"""

from __future__ import annotations

from collections.abc import Sequence

from protocols.sensor_samples import MagSample
from sitl.physics import Rng
from sitl.sensors.common import FaultGate, Schedule, SensorFault, SensorId, TrueMotion, gauss3
from uuv_autopilot.gnc.attitude import rotate_inverse
from uuv_autopilot.vehicles.sensors import MagnetometerConfig, SiteConfig


class Magnetometer:
    def __init__(self, config: MagnetometerConfig, *, site: SiteConfig, rng: Rng,
                 faults: Sequence[SensorFault] = ()) -> None:
        self.config = config
        self.field_ned_ut = site.field_ned_ut
        self._rng = rng
        self._schedule = Schedule(config.rate_hz)
        self._gate = FaultGate(SensorId.MAGNETOMETER, 3, faults)

    def reset(self) -> None:
        self._schedule.reset()
        self._gate.reset()

    def update(self, motion: TrueMotion) -> MagSample | None:
        """A reading if one is due at motion.time_s, else None."""
        if not self._schedule.due(motion.time_s):
            return None
        m = rotate_inverse(motion.state[3:7], self.field_ned_ut)
        h = self.config.hard_iron_ut
        n = gauss3(self._rng, self.config.noise_ut)
        y = self._gate.apply(motion.time_s, (m[0] + h[0] + n[0], m[1] + h[1] + n[1], m[2] + h[2] + n[2]))
        return None if y is None else MagSample(motion.time_s, (y[0], y[1], y[2]))
