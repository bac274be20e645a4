"""Simulated sensors on the sim link: HIL_SENSOR, HIL_GPS, DISTANCE_SENSOR and VISION_POSITION_DELTA codecs.

The plant's sensor samples (``protocols.sensor_samples``) travel to the autopilot as the standard
MAVLink messages a real vehicle's sensors would produce (spec and the choice of the DVL message:
protocols/README.md, "Sensors on the sim link"). Encoders pack samples into MAVLink 2 bytes;
decoders turn pymavlink messages back into samples, return None for messages that are not ours
and raise ``ProtocolError`` for ours that break the contract.

=======================  ======  =========  ==================================================
message                  id      component  carries
=======================  ======  =========  ==================================================
HIL_SENSOR               107     IMU (200)  ImuSample, MagSample, PressureSample of one time,
                                            each present iff its fields_updated bits are set
HIL_GPS                  113     GPS (220)  GpsSample (fix_type 3: a fix; 1: none)
DISTANCE_SENSOR          132     158        DvlSample.altitude_m (signal_quality 1: no lock)
VISION_POSITION_DELTA    11011   158        DvlSample velocity x interval, instrument frame
                                            (confidence 0 and NaN deltas: no lock)
=======================  ======  =========  ==================================================

Units on the wire: HIL_SENSOR acceleration m/s^2, rates rad/s, field gauss (uT / 100), pressure
hPa (Pa / 100), temperature deg C, all float32; HIL_GPS lat/lon degE7, alt mm, velocities cm/s,
eph/epv DOP x 100; DISTANCE_SENSOR cm (uint16) and time_boot_ms = simulation ms; VISION_POSITION_DELTA
m and us. time_usec is simulation time everywhere (``protocols.simlink.time_usec_from_s``).
A DVL reading is one datagram: DISTANCE_SENSOR, then VISION_POSITION_DELTA of the same time.
``SensorDecoder`` decodes the readings alone; ``SimLinkDecoder``, the autopilot's, the whole sim
link (ODOMETRY and readings in the order sent, one bad message dropped alone).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols import mavlink_fast
from protocols.errors import ProtocolError
from protocols.sensor_samples import (
    DvlSample,
    DvlStatus,
    GpsFix,
    GpsSample,
    ImuSample,
    MagSample,
    PressureSample,
    SensorSample,
)
from protocols.simlink import PLANT_SYSTEM_ID, SimState, state_from_message, time_usec_from_s

IMU_COMPONENT_ID = mavlink.MAV_COMP_ID_IMU
GPS_COMPONENT_ID = mavlink.MAV_COMP_ID_GPS
DVL_COMPONENT_ID = mavlink.MAV_COMP_ID_PERIPHERAL

ACCEL_BITS = mavlink.HIL_SENSOR_UPDATED_XACC | mavlink.HIL_SENSOR_UPDATED_YACC | mavlink.HIL_SENSOR_UPDATED_ZACC
GYRO_BITS = mavlink.HIL_SENSOR_UPDATED_XGYRO | mavlink.HIL_SENSOR_UPDATED_YGYRO | mavlink.HIL_SENSOR_UPDATED_ZGYRO
MAG_BITS = mavlink.HIL_SENSOR_UPDATED_XMAG | mavlink.HIL_SENSOR_UPDATED_YMAG | mavlink.HIL_SENSOR_UPDATED_ZMAG
PRESSURE_BITS = mavlink.HIL_SENSOR_UPDATED_ABS_PRESSURE | mavlink.HIL_SENSOR_UPDATED_TEMPERATURE
IMU_BITS = ACCEL_BITS | GYRO_BITS

UINT16_MAX = 65535
UINT8_MAX = 255
DVL_SENSOR_ID = 0
DVL_ORIENTATION = mavlink.MAV_SENSOR_ROTATION_PITCH_270  # facing down
DVL_DISTANCE_TYPE = mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND  # acoustic
QUALITY_INVALID = 1  # DISTANCE_SENSOR.signal_quality: "1 = invalid signal"
QUALITY_PERFECT = 100

_NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True, slots=True)
class DvlRange:
    """The DVL's altitude window, sent in every DISTANCE_SENSOR (vehicle file [sensors.dvl])."""

    min_altitude_m: float
    max_altitude_m: float


def _finite(values: Sequence[float], what: str, time_s: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError(f"{what} at {time_s} s carries non-finite values {tuple(values)}; expected finite numbers")


def _cm(x_m: float) -> int:
    return min(max(int(round(x_m * 100.0)), 0), UINT16_MAX)


class SensorEncoder:
    """Packs samples into MAVLink 2 bytes, one sequence number per component (as separate devices count)."""

    def __init__(self, dvl_range: DvlRange, system_id: int = PLANT_SYSTEM_ID) -> None:
        if not 1 <= system_id <= 255:
            raise ValueError(f"MAVLink system id must be 1..255, got {system_id!r}")
        if not 0.0 <= dvl_range.min_altitude_m < dvl_range.max_altitude_m <= UINT16_MAX / 100.0:
            raise ValueError(f"DVL altitude window must be 0 <= min < max <= 655.35 m, got {dvl_range}")
        self.dvl_range = dvl_range
        self._imu, self._gps, self._dvl = (mavlink_fast.Packer(system_id, c)
                                           for c in (IMU_COMPONENT_ID, GPS_COMPONENT_ID, DVL_COMPONENT_ID))

    def hil_sensor(self, *, imu: ImuSample | None = None, mag: MagSample | None = None,
                   pressure: PressureSample | None = None) -> bytes:
        """One HIL_SENSOR with the samples given (of one time), fields_updated saying which."""
        given = [s for s in (imu, mag, pressure) if s is not None]
        if not given:
            raise ValueError("HIL_SENSOR needs at least one of imu, mag, pressure")
        time_s = given[0].time_s
        if any(s.time_s != time_s for s in given):
            raise ValueError(f"one HIL_SENSOR carries samples of one time, got {[s.time_s for s in given]}")
        bits = 0
        acc, gyr, fld, press, temp = (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, 0.0, 0.0
        if imu is not None:
            acc, gyr, bits = imu.accel_ms2, imu.gyro_rads, bits | IMU_BITS
        if mag is not None:
            ut = mag.field_ut
            fld, bits = (ut[0] / 100.0, ut[1] / 100.0, ut[2] / 100.0), bits | MAG_BITS
        if pressure is not None:
            press, temp, bits = pressure.pressure_pa / 100.0, pressure.temperature_c, bits | PRESSURE_BITS
        return self._imu.pack(mavlink.MAVLINK_MSG_ID_HIL_SENSOR, time_usec_from_s(time_s), *acc, *gyr, *fld, press,
                              0.0, 0.0, temp, bits, 0)

    def hil_gps(self, sample: GpsSample) -> bytes:
        t = time_usec_from_s(sample.time_s)
        if sample.fix is GpsFix.FIX_3D:
            vn, ve, vd = sample.velocity_ned_ms
            if max(abs(vn), abs(ve), abs(vd)) > 327.0:
                raise ValueError(f"GPS velocity {sample.velocity_ned_ms} m/s does not fit HIL_GPS (int16 cm/s)")
            speed = math.hypot(vn, ve)
            cog = int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000
            return self._gps.pack(
                mavlink.MAVLINK_MSG_ID_HIL_GPS, t, mavlink.GPS_FIX_TYPE_3D_FIX, int(round(sample.lat_deg * 1e7)),
                int(round(sample.lon_deg * 1e7)),
                int(round(sample.alt_m * 1000.0)), min(int(round(sample.hdop * 100.0)), UINT16_MAX - 1),
                min(int(round(sample.vdop * 100.0)), UINT16_MAX - 1), min(int(round(speed * 100.0)), UINT16_MAX - 1),
                int(round(vn * 100.0)), int(round(ve * 100.0)), int(round(vd * 100.0)), cog,
                min(sample.satellites, UINT8_MAX - 1), 0, 0)
        return self._gps.pack(
            mavlink.MAVLINK_MSG_ID_HIL_GPS, t, mavlink.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, UINT16_MAX, UINT16_MAX,
            UINT16_MAX, 0, 0, 0, UINT16_MAX, sample.satellites, 0, 0)

    def dvl(self, sample: DvlSample) -> bytes:
        """DISTANCE_SENSOR then VISION_POSITION_DELTA, in one datagram."""
        r = self.dvl_range
        time_ms = int(round(sample.time_s * 1000.0)) & 0xFFFFFFFF
        if sample.locked:
            distance, quality = _cm(sample.altitude_m), QUALITY_PERFECT
            delta, confidence = tuple(v * sample.interval_s for v in sample.velocity_ms), 100.0
        else:
            distance, quality = _cm(r.max_altitude_m) + 1, QUALITY_INVALID
            delta, confidence = _NAN3, 0.0
        distance_frame = self._dvl.pack(
            mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR, time_ms, _cm(r.min_altitude_m), _cm(r.max_altitude_m),
            min(distance, UINT16_MAX), DVL_DISTANCE_TYPE, DVL_SENSOR_ID, DVL_ORIENTATION, UINT8_MAX, 0.0, 0.0,
            [0.0, 0.0, 0.0, 0.0], quality)
        # the DVL measures no rotation: angle_delta is 0 (the autopilot takes its rates from the gyro)
        delta_frame = self._dvl.pack(
            mavlink.MAVLINK_MSG_ID_VISION_POSITION_DELTA, time_usec_from_s(sample.time_s),
            time_usec_from_s(sample.interval_s), [0.0, 0.0, 0.0], list(delta), confidence)
        return distance_frame + delta_frame


# ----------------------------------------------------------------------------- decoders


def samples_from_hil_sensor(msg) -> tuple[ImuSample | None, MagSample | None, PressureSample | None]:
    """The samples a HIL_SENSOR carries (None for a group its fields_updated leaves out)."""
    bits = int(msg.fields_updated)
    time_s = msg.time_usec * 1e-6
    for name, group in (("accelerometer", ACCEL_BITS), ("gyro", GYRO_BITS), ("magnetometer", MAG_BITS)):
        if (bits & group) not in (0, group):
            raise ProtocolError(f"HIL_SENSOR at {time_s} s updates only some {name} axes (fields_updated "
                                f"{bits:#x}); expected all three or none")
    if ((bits & ACCEL_BITS) == 0) != ((bits & GYRO_BITS) == 0):
        raise ProtocolError(f"HIL_SENSOR at {time_s} s updates the accelerometer or the gyro alone (fields_updated "
                            f"{bits:#x}); the sim link sends them together")
    imu = mag = pressure = None
    if bits & ACCEL_BITS:
        _finite((msg.xacc, msg.yacc, msg.zacc, msg.xgyro, msg.ygyro, msg.zgyro), "HIL_SENSOR IMU", time_s)
        imu = ImuSample(time_s, (float(msg.xacc), float(msg.yacc), float(msg.zacc)),
                        (float(msg.xgyro), float(msg.ygyro), float(msg.zgyro)))
    if bits & MAG_BITS:
        _finite((msg.xmag, msg.ymag, msg.zmag), "HIL_SENSOR magnetometer", time_s)
        mag = MagSample(time_s, (float(msg.xmag) * 100.0, float(msg.ymag) * 100.0, float(msg.zmag) * 100.0))
    if bits & mavlink.HIL_SENSOR_UPDATED_ABS_PRESSURE:
        _finite((msg.abs_pressure,), "HIL_SENSOR pressure", time_s)
        temp = float(msg.temperature) if bits & mavlink.HIL_SENSOR_UPDATED_TEMPERATURE else math.nan
        pressure = PressureSample(time_s, float(msg.abs_pressure) * 100.0, temp)
    return imu, mag, pressure


def gps_from_hil_gps(msg) -> GpsSample:
    time_s = msg.time_usec * 1e-6
    if msg.fix_type < mavlink.GPS_FIX_TYPE_3D_FIX:
        return GpsSample(time_s, GpsFix.NO_FIX, math.nan, math.nan, math.nan, _NAN3, math.nan, math.nan,
                         int(msg.satellites_visible))
    lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ProtocolError(f"HIL_GPS at {time_s} s has latitude {lat}, longitude {lon}; expected degrees in "
                            "[-90, 90] and [-180, 180]")
    return GpsSample(time_s, GpsFix.FIX_3D, lat, lon, msg.alt / 1000.0, (msg.vn / 100.0, msg.ve / 100.0,
                                                                        msg.vd / 100.0),
                     _dop(msg.eph), _dop(msg.epv), int(msg.satellites_visible))


def _dop(x: int) -> float:
    """A dilution of precision from its x100 wire value (UINT16_MAX: unknown)."""
    return math.nan if x == UINT16_MAX else x / 100.0


def dvl_from_messages(distance, delta) -> DvlSample:
    """The DvlSample of a DISTANCE_SENSOR and the VISION_POSITION_DELTA of the same time."""
    time_s = delta.time_usec * 1e-6
    if int(round(time_s * 1000.0)) & 0xFFFFFFFF != distance.time_boot_ms:
        raise ProtocolError(f"DVL DISTANCE_SENSOR at {distance.time_boot_ms} ms does not pair with "
                            f"VISION_POSITION_DELTA at {time_s} s; expected the same time")
    interval = delta.time_delta_usec * 1e-6
    if not interval > 0.0:
        raise ProtocolError(f"VISION_POSITION_DELTA at {time_s} s has time_delta_usec 0; expected the interval")
    d = tuple(float(x) for x in delta.position_delta)
    if delta.confidence <= 0.0 or not all(math.isfinite(x) for x in d):
        return DvlSample(time_s, DvlStatus.NO_LOCK, _NAN3, interval, math.nan)
    altitude = math.nan if distance.signal_quality == QUALITY_INVALID else distance.current_distance / 100.0
    return DvlSample(time_s, DvlStatus.LOCKED, tuple(x / interval for x in d), interval, altitude)


class SensorDecoder:
    """Datagrams to samples, in order; other messages and corrupt bytes are skipped (counted).

    A DVL reading is its DISTANCE_SENSOR followed by its VISION_POSITION_DELTA; a
    VISION_POSITION_DELTA without one of its time is a ``ProtocolError``.
    """

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self._distance = None
        self.skipped = 0

    def messages(self, data: bytes) -> list:
        """The parsed MAVLink messages of one datagram; corrupt bytes are skipped (counted).

        The sim link's own frames are taken whole (protocols.mavlink_fast); pymavlink's parser reads
        what follows the first frame that is not one, and every datagram while it holds a partial frame.
        """
        if self._mav.buf_len():
            return self._parse(data)
        fast, offset = mavlink_fast.split(data)
        if offset == len(data):
            return fast
        return fast + self._parse(data[offset:])

    def _parse(self, data: bytes) -> list:
        try:
            parsed = self._mav.parse_buffer(data) or []
        except mavlink.MAVError as ex:
            raise ProtocolError(f"sim-link datagram could not be parsed as MAVLink 2: {ex}") from ex
        good = [m for m in parsed if m.get_type() != "BAD_DATA"]
        self.skipped += len(parsed) - len(good)
        return good

    def samples(self, msg) -> list[SensorSample] | None:
        """The samples of one parsed message (none yet for a DVL's DISTANCE_SENSOR); None: not a sensor message."""
        kind = msg.get_type()
        if kind == "HIL_SENSOR":
            return [s for s in samples_from_hil_sensor(msg) if s is not None]
        if kind == "HIL_GPS":
            return [gps_from_hil_gps(msg)]
        if kind == "DISTANCE_SENSOR" and msg.get_srcComponent() == DVL_COMPONENT_ID:
            self._distance = msg
            return []
        if kind == "VISION_POSITION_DELTA":
            distance, self._distance = self._distance, None
            if distance is None:
                raise ProtocolError(f"VISION_POSITION_DELTA at {msg.time_usec * 1e-6} s came without its "
                                    "DISTANCE_SENSOR; expected the DVL's pair in one datagram")
            return [dvl_from_messages(distance, msg)]
        return None

    def decode(self, data: bytes) -> list[SensorSample]:
        out: list[SensorSample] = []
        for msg in self.messages(data):
            got = self.samples(msg)
            if got is None:
                self.skipped += 1
            else:
                out += got
        return out


class SimLinkDecoder:
    """The autopilot's view of the sim link: ODOMETRY states and sensor samples, in the order they were sent.

    One parser for the whole stream. A message of ours that breaks its contract is
    dropped alone, counted in ``rejected`` with its reason in ``last_error``: a bad
    reading never costs the ODOMETRY (or the other readings) of its datagram.
    """

    def __init__(self) -> None:
        self._sensors = SensorDecoder()
        self.rejected = 0
        self.last_error: str | None = None

    @property
    def skipped(self) -> int:
        """Messages that were neither ODOMETRY nor a sensor's, and corrupt bytes."""
        return self._sensors.skipped

    def decode(self, data: bytes) -> list[SimState | SensorSample]:
        """Everything in one datagram; ProtocolError only for a datagram that is not MAVLink 2 at all."""
        out: list[SimState | SensorSample] = []
        for msg in self._sensors.messages(data):
            try:
                state = state_from_message(msg)
                got: list | None = [state] if state is not None else self._sensors.samples(msg)
            except ProtocolError as ex:
                self.rejected += 1
                self.last_error = str(ex)
                continue
            if got is None:
                self._sensors.skipped += 1
            else:
                out += got
        return out
