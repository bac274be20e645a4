"""What the simulated sensors measure: one frozen sample per reading, in SI units, stamped in simulation seconds.

The plant's sensor models (``sitl.sensors``) produce these from the true state,
the sim-link codecs (``protocols.simlink_sensors``) carry them over MAVLink, and
the autopilot feeds them to its estimator. They live here, beside the wire
contracts, because both processes share them; this module imports nothing but
the standard library, so the pure plant code may use it.

Frames: body FRD for the IMU and the magnetometer (their axes are the body's);
the DVL's own instrument frame for its velocity (the vehicle file's mounting
rotation takes it to the body frame); NED and WGS-84 for GPS.

=================  =====================================================  ==========  ==========
field              meaning                                                unit        frame
=================  =====================================================  ==========  ==========
time_s             simulation time of the reading                         s           -
accel_ms2          specific force at the IMU (reads -g up when at rest)   m/s^2       body FRD
gyro_rads          angular rate                                           rad/s       body FRD
field_ut           magnetic flux density                                  uT          body FRD
pressure_pa        absolute pressure at the sensor                        Pa          -
temperature_c      temperature at the pressure sensor                     deg C       -
velocity_ms        DVL velocity over the ground (NaN without lock)        m/s         instrument
interval_s         time since the DVL's previous reading                  s           -
altitude_m         DVL altitude above the floor (NaN without lock)        m           -
lat/lon_deg        WGS-84 latitude, longitude (NaN without a fix)         deg         WGS-84
alt_m              antenna altitude above mean sea level                  m           -
velocity_ned_ms    GPS velocity (NaN without a fix)                       m/s         NED
hdop, vdop         dilution of precision (NaN without a fix)              -           -
=================  =====================================================  ==========  ==========
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

Vec3 = tuple[float, float, float]


class DvlStatus(Enum):
    """Bottom track: the DVL either has lock on the floor (all four beams) or not."""

    LOCKED = "locked"
    NO_LOCK = "no_lock"


class GpsFix(Enum):
    NO_FIX = "no_fix"
    FIX_3D = "fix_3d"


@dataclass(frozen=True, slots=True)
class ImuSample:
    time_s: float
    accel_ms2: Vec3
    gyro_rads: Vec3


@dataclass(frozen=True, slots=True)
class MagSample:
    time_s: float
    field_ut: Vec3


@dataclass(frozen=True, slots=True)
class PressureSample:
    time_s: float
    pressure_pa: float
    temperature_c: float


@dataclass(frozen=True, slots=True)
class DvlSample:
    time_s: float
    status: DvlStatus
    velocity_ms: Vec3
    interval_s: float
    altitude_m: float

    @property
    def locked(self) -> bool:
        return self.status is DvlStatus.LOCKED


@dataclass(frozen=True, slots=True)
class GpsSample:
    time_s: float
    fix: GpsFix
    lat_deg: float
    lon_deg: float
    alt_m: float
    velocity_ned_ms: Vec3
    hdop: float
    vdop: float
    satellites: int


SensorSample = ImuSample | MagSample | PressureSample | DvlSample | GpsSample
