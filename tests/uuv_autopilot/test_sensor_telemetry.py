"""The sensor readings on the GCS link (RAW_IMU, SCALED_PRESSURE2, GPS_RAW_INT, DISTANCE_SENSOR), packed and decoded
again by pymavlink as a ground station would, and their stream groups as ArduPilot's."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import MESSAGE_GROUPS, MsgId, StreamGroup
from protocols.sensor_samples import (
    DvlSample,
    DvlStatus,
    GpsFix,
    GpsSample,
    ImuSample,
    MagSample,
    PressureSample,
)
from uuv_autopilot.sensor_telemetry import (
    SensorReadings,
    encode_distance_sensor,
    encode_gps_raw_int,
    encode_raw_imu,
    encode_scaled_pressure2,
)

TX = mavlink.MAVLink(None, 1, 1)
NAN3 = (math.nan,) * 3
READINGS = SensorReadings(
    imu=ImuSample(4.0, (0.1, -0.2, -9.80665), (0.01, -0.02, 0.5)),
    magnetometer=MagSample(4.0, (20.0, -1.5, 43.0)),
    pressure=PressureSample(4.0, 121_400.0, 12.5),
    dvl=DvlSample(4.0, DvlStatus.LOCKED, (0.3, 0.0, 0.01), 0.2, 7.85),
    gps=GpsSample(4.0, GpsFix.NO_FIX, math.nan, math.nan, math.nan, NAN3, math.nan, math.nan, 0),
    dvl_min_altitude_m=0.05, dvl_max_altitude_m=50.0,
)


def wire(msg):
    rx = mavlink.MAVLink(None, 255, 190)
    return rx.decode(bytearray(msg.pack(TX)))


def test_raw_imu_carries_specific_force_in_mg_rates_in_mrad_s_and_the_calibrated_field_in_mgauss():
    m = wire(encode_raw_imu(TX, 12.5, READINGS))
    assert m.get_type() == "RAW_IMU" and m.time_usec == 12_500_000
    assert (m.xacc, m.yacc, m.zacc) == (10, -20, -1000)  # at rest the accelerometer reads 1 g up: -1000 mG
    assert (m.xgyro, m.ygyro, m.zgyro) == (10, -20, 500)
    assert (m.xmag, m.ymag, m.zmag) == (200, -15, 430)  # 1 uT = 10 mGauss


def test_scaled_pressure2_is_the_depth_sensor_in_hectopascal():
    m = wire(encode_scaled_pressure2(TX, 12.5, READINGS))
    assert m.get_type() == "SCALED_PRESSURE2" and m.time_boot_ms == 12_500
    assert m.press_abs == pytest.approx(1214.0) and m.press_diff == 0.0 and m.temperature == 1250


def test_gps_raw_int_under_water_says_a_receiver_without_a_fix_and_before_any_reading_no_gps():
    m = wire(encode_gps_raw_int(TX, 12.5, READINGS))
    assert (m.fix_type, m.lat, m.lon, m.eph, m.epv, m.vel, m.cog) == (1, 0, 0, 65535, 65535, 65535, 65535)
    none = wire(encode_gps_raw_int(TX, 12.5, SensorReadings(*(None,) * 5, 0.05, 50.0)))
    assert none.fix_type == mavlink.GPS_FIX_TYPE_NO_GPS and none.satellites_visible == 255


def test_gps_raw_int_at_the_surface_carries_the_fix():
    fix = GpsSample(4.0, GpsFix.FIX_3D, 47.3977419, 8.5455938, 9.9, (0.0, 1.0, 0.0), 0.9, 1.4, 9)
    r = SensorReadings(None, None, None, None, fix, 0.05, 50.0)
    m = wire(encode_gps_raw_int(TX, 12.5, r))
    assert (m.fix_type, m.lat, m.lon, m.alt) == (3, 473977419, 85455938, 9900)
    assert (m.eph, m.epv, m.vel, m.cog, m.satellites_visible) == (90, 140, 100, 9000, 9)


def test_distance_sensor_is_the_dvl_altitude_facing_down_and_out_of_range_without_lock():
    m = wire(encode_distance_sensor(TX, 12.5, READINGS))
    assert (m.min_distance, m.max_distance, m.current_distance) == (5, 5000, 785)
    assert m.orientation == mavlink.MAV_SENSOR_ROTATION_PITCH_270
    assert m.type == mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND and m.signal_quality == 0
    lost = SensorReadings(None, None, None, DvlSample(4.0, DvlStatus.NO_LOCK, NAN3, 0.2, math.nan), None, 0.05, 50.0)
    m = wire(encode_distance_sensor(TX, 12.5, lost))
    assert m.current_distance == 5001 and m.signal_quality == 1  # beyond max: invalid, as on the sim link


def test_a_sensor_not_read_yet_sends_nothing():
    empty = SensorReadings(*(None,) * 5, 0.05, 50.0)
    assert encode_raw_imu(TX, 1.0, empty) is None
    assert encode_scaled_pressure2(TX, 1.0, empty) is None
    assert encode_distance_sensor(TX, 1.0, empty) is None


def test_the_sensor_messages_stream_in_ardupilots_groups():
    assert MESSAGE_GROUPS[MsgId.RAW_IMU] is StreamGroup.RAW_SENS
    assert MESSAGE_GROUPS[MsgId.SCALED_PRESSURE2] is StreamGroup.RAW_SENS
    assert MESSAGE_GROUPS[MsgId.GPS_RAW_INT] is StreamGroup.EXT_STAT
    assert MESSAGE_GROUPS[MsgId.DISTANCE_SENSOR] is StreamGroup.EXTRA3
