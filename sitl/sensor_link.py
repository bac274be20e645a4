"""The sensors' side of the sim link: read after every physics step, encoded, held for the period's ODOMETRY.

``SensorStream.sample(plant)`` runs after each physics step: the vehicle's
``SensorBank`` reads the true motion after that step (``sitl.sensors.motion_of``:
the state and its acceleration under the wrench of the step), each sensor at its
own rate, and the readings due are encoded as the sim link's MAVLink messages
(``protocols.simlink_sensors``): one HIL_SENSOR for the IMU, magnetometer and
pressure readings of a step, a HIL_GPS, a DVL pair. ``take()`` hands over what
was encoded since the last call, in order, for the batch that the period's
ODOMETRY closes (``protocols.simlink``). Pure: no socket, no clock; the
readings are a function of the seed and the plant's motion alone.
"""

from __future__ import annotations

from collections.abc import Sequence

from protocols.sensor_samples import GpsFix
from protocols.simlink_sensors import DvlRange, SensorEncoder
from sitl.physics import Plant
from sitl.sensors import Readings, SensorBank, SensorFault, motion_of
from uuv_autopilot.gnc.dynamics import make_derivative


class SensorStream:
    """One vehicle's sensors on one plant, their readings encoded for the sim link."""

    def __init__(self, vehicle, plant: Plant, *, seed: int, faults: Sequence[SensorFault] = ()) -> None:
        self.bank = SensorBank(vehicle, floor_depth_m=plant.config.floor_depth_m, seed=seed, faults=faults)
        dvl = vehicle.sensors.dvl
        self._encoder = SensorEncoder(DvlRange(dvl.min_altitude_m, dvl.max_altitude_m))
        self._derivative = make_derivative(plant.params.model)
        self._pending: list[bytes] = []
        self.readings = {"imu": 0, "magnetometer": 0, "pressure": 0, "dvl": 0, "dvl_locked": 0, "gps": 0,
                         "gps_fix": 0}

    def sample(self, plant: Plant) -> Readings:
        """Read the sensors due at the plant's time (after its last step) and encode what they read."""
        r = self.bank.update(motion_of(plant, self._derivative))
        enc, n = self._encoder, self.readings
        if r.imu is not None or r.magnetometer is not None or r.pressure is not None:
            self._pending.append(enc.hil_sensor(imu=r.imu, mag=r.magnetometer, pressure=r.pressure))
            n["imu"] += r.imu is not None
            n["magnetometer"] += r.magnetometer is not None
            n["pressure"] += r.pressure is not None
        if r.dvl is not None:
            self._pending.append(enc.dvl(r.dvl))
            n["dvl"] += 1
            n["dvl_locked"] += r.dvl.locked
        if r.gps is not None:
            self._pending.append(enc.hil_gps(r.gps))
            n["gps"] += 1
            n["gps_fix"] += r.gps.fix is GpsFix.FIX_3D
        return r

    def take(self) -> list[bytes]:
        """The messages encoded since the last call, in the order read (a DVL pair is one element)."""
        out, self._pending = self._pending, []
        return out

    def describe(self) -> str:
        """The reading counts, for the plant's stop line."""
        n = self.readings
        return (f"sensor readings: IMU {n['imu']}, magnetometer {n['magnetometer']}, pressure {n['pressure']}, "
                f"DVL {n['dvl']} ({n['dvl_locked']} with bottom lock), GPS {n['gps']} ({n['gps_fix']} fixes)")
