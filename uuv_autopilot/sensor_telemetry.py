"""The sensor readings on the GCS link, as ArduSub reports its sensors, so a ground station shows its indicators.

The loop keeps the latest reading of each sensor (:class:`SensorReadings`, from
the navigation task's queue); the scheduler sends them in ArduPilot's stream
groups (``protocols.ardusub.MESSAGE_GROUPS``):

=================  =========  ======================================================================
message            group      from
=================  =========  ======================================================================
RAW_IMU            RAW_SENS   the IMU (mG, mrad/s) and the compass after its calibration (mGauss),
                              as ArduPilot's first IMU; there is no second IMU, so no SCALED_IMU2
SCALED_PRESSURE2   RAW_SENS   the pressure sensor, ArduSub's external depth sensor (its second
                              barometer): absolute hPa, temperature cdegC, press_diff 0 (no airspeed)
GPS_RAW_INT        EXT_STAT   the GPS: fix type 3 with a fix, 1 (NO_FIX: a receiver, no fix) under
                              water, 0 (NO_GPS) before its first reading; unknowns as MAVLink's
                              UINT16_MAX / 255
DISTANCE_SENSOR    EXTRA3     the DVL's altitude, facing down (PITCH_270), acoustic; without lock one
                              cm over max_distance with signal_quality 1 (invalid), as on the sim link
=================  =========  ======================================================================

A message whose sensor has not been read yet is not sent (DISTANCE_SENSOR,
RAW_IMU, SCALED_PRESSURE2); nothing is sent before the first reading of any
sensor (a plant run with ``--no-sensors``). Times are the loop's (time since
boot at sending), as ArduPilot stamps these with its clock, not the sensor's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from protocols.sensor_samples import DvlSample, GpsFix, GpsSample, ImuSample, MagSample, PressureSample
from uuv_autopilot.telemetry import UINT16_MAX, _boot_ms, _clamp_int

STANDARD_GRAVITY_MS2 = 9.80665  # mG of RAW_IMU
GPS_FIX_TYPE_NO_GPS, GPS_FIX_TYPE_NO_FIX, GPS_FIX_TYPE_3D_FIX = 0, 1, 3
MAV_DISTANCE_SENSOR_ULTRASOUND = 1  # acoustic
MAV_SENSOR_ROTATION_PITCH_270 = 25  # facing down
SIGNAL_INVALID = 1  # DISTANCE_SENSOR.signal_quality: "1 = invalid signal"
INT16 = (-32768, 32767)


@dataclass(frozen=True)
class SensorReadings:
    """The latest reading of each sensor (None: none yet); the compass field already calibrated."""

    imu: ImuSample | None
    magnetometer: MagSample | None
    pressure: PressureSample | None
    dvl: DvlSample | None
    gps: GpsSample | None
    dvl_min_altitude_m: float
    dvl_max_altitude_m: float


def encode_raw_imu(mav: Any, time_s: float, r: SensorReadings) -> Any | None:
    if r.imu is None:
        return None
    a = [_clamp_int(x * 1000.0 / STANDARD_GRAVITY_MS2, *INT16) for x in r.imu.accel_ms2]
    g = [_clamp_int(x * 1000.0, *INT16) for x in r.imu.gyro_rads]
    m = [0, 0, 0] if r.magnetometer is None else [_clamp_int(x * 10.0, *INT16) for x in r.magnetometer.field_ut]
    return mav.raw_imu_encode(int(time_s * 1e6), *a, *g, *m, 0, 0)  # id 0; temperature 0: none measured


def encode_scaled_pressure2(mav: Any, time_s: float, r: SensorReadings) -> Any | None:
    p = r.pressure
    if p is None:
        return None
    temperature = _clamp_int(p.temperature_c * 100.0, *INT16)
    return mav.scaled_pressure2_encode(_boot_ms(time_s), p.pressure_pa / 100.0, 0.0, temperature)


def encode_gps_raw_int(mav: Any, time_s: float, r: SensorReadings) -> Any:
    g = r.gps
    usec = int(time_s * 1e6)
    if g is None or g.fix is not GpsFix.FIX_3D:
        fix = GPS_FIX_TYPE_NO_GPS if g is None else GPS_FIX_TYPE_NO_FIX
        satellites = 255 if g is None else min(g.satellites, 254)
        return mav.gps_raw_int_encode(usec, fix, 0, 0, 0, UINT16_MAX, UINT16_MAX, UINT16_MAX, UINT16_MAX, satellites)
    vn, ve = g.velocity_ned_ms[0], g.velocity_ned_ms[1]
    speed, cog = UINT16_MAX, UINT16_MAX
    if math.isfinite(vn) and math.isfinite(ve):
        speed = _clamp_int(math.hypot(vn, ve) * 100.0, 0, UINT16_MAX - 1)
        cog = int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000
    dop = [UINT16_MAX if not math.isfinite(d) else _clamp_int(d * 100.0, 0, UINT16_MAX - 1) for d in (g.hdop, g.vdop)]
    return mav.gps_raw_int_encode(usec, GPS_FIX_TYPE_3D_FIX, int(round(g.lat_deg * 1e7)), int(round(g.lon_deg * 1e7)),
                                  _clamp_int(g.alt_m * 1000.0, -(2**31), 2**31 - 1), *dop, speed, cog,
                                  min(g.satellites, 254))


def encode_distance_sensor(mav: Any, time_s: float, r: SensorReadings) -> Any | None:
    d = r.dvl
    if d is None:
        return None
    lo, hi = _clamp_int(r.dvl_min_altitude_m * 100.0, 0, UINT16_MAX), _clamp_int(r.dvl_max_altitude_m * 100.0, 0,
                                                                                 UINT16_MAX - 1)
    if d.locked and math.isfinite(d.altitude_m):
        distance, quality = _clamp_int(d.altitude_m * 100.0, 0, UINT16_MAX - 1), 0  # 0: quality unknown
    else:
        distance, quality = hi + 1, SIGNAL_INVALID
    return mav.distance_sensor_encode(_boot_ms(time_s), lo, hi, distance, MAV_DISTANCE_SENSOR_ULTRASOUND, 0,
                                      MAV_SENSOR_ROTATION_PITCH_270, 255, signal_quality=quality)
