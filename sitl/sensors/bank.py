"""All sensors of one vehicle, each with its own seeded generator, read together from the plant's motion.

Each sensor draws from its own ``random.Random``, seeded from (seed, sensor
name) through the string seeding of the standard library (SHA-512, the same
in every process and on every platform), so a seed repeats a run bit for bit
and adding a sensor or a fault changes no other sensor's noise.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass

from protocols.sensor_samples import DvlSample, GpsSample, ImuSample, MagSample, PressureSample
from sitl.sensors.common import SensorFault, SensorId, TrueMotion
from sitl.sensors.dvl import Dvl
from sitl.sensors.gps import Gps
from sitl.sensors.imu import Imu
from sitl.sensors.magnetometer import Magnetometer
from sitl.sensors.pressure import PressureSensor


@dataclass(frozen=True, slots=True)
class Readings:
    """What the sensors read at one time; None for each that has no reading due."""

    imu: ImuSample | None = None
    magnetometer: MagSample | None = None
    pressure: PressureSample | None = None
    dvl: DvlSample | None = None
    gps: GpsSample | None = None


def sensor_rng(seed: int, sensor: SensorId) -> random.Random:
    """The generator of one sensor for a run seed."""
    return random.Random(f"uuv-sensors:{seed}:{sensor.value}")


class SensorBank:
    """The five sensors of a vehicle (``vehicle.sensors``) on a plant with an optional sea floor."""

    def __init__(self, vehicle, *, floor_depth_m: float | None, seed: int,
                 faults: Sequence[SensorFault] = ()) -> None:
        s = vehicle.sensors
        self.imu = Imu(s.imu, gravity_ms2=vehicle.gravity_ms2, rng=sensor_rng(seed, SensorId.IMU), faults=faults)
        self.magnetometer = Magnetometer(s.magnetometer, site=s.site, rng=sensor_rng(seed, SensorId.MAGNETOMETER),
                                         faults=faults)
        self.pressure = PressureSensor(s.pressure, site=s.site, water_density_kgm3=vehicle.water_density_kgm3,
                                       gravity_ms2=vehicle.gravity_ms2, rng=sensor_rng(seed, SensorId.PRESSURE),
                                       faults=faults)
        self.dvl = Dvl(s.dvl, floor_depth_m=floor_depth_m, rng=sensor_rng(seed, SensorId.DVL), faults=faults)
        self.gps = Gps(s.gps, site=s.site, rng=sensor_rng(seed, SensorId.GPS), faults=faults)

    def reset(self) -> None:
        """Back to the start of the run (the generators carry on: reseed by building a new bank)."""
        for sensor in (self.imu, self.magnetometer, self.pressure, self.dvl, self.gps):
            sensor.reset()

    def update(self, motion: TrueMotion) -> Readings:
        return Readings(self.imu.update(motion), self.magnetometer.update(motion), self.pressure.update(motion),
                        self.dvl.update(motion), self.gps.update(motion))
