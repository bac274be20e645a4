"""Sensor codecs of the sim link (protocols.simlink_sensors): fields, units, round trips through pymavlink."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from protocols.errors import ProtocolError
from protocols.sensor_samples import DvlSample, DvlStatus, GpsFix, GpsSample, ImuSample, MagSample, PressureSample
from protocols.simlink import OdometryEncoder, SimState
from protocols.simlink_sensors import (
    DVL_COMPONENT_ID,
    DvlRange,
    SensorDecoder,
    SensorEncoder,
    dvl_from_messages,
    gps_from_hil_gps,
    samples_from_hil_sensor,
)

mavlink = mavutil.mavlink
RANGE = DvlRange(0.05, 50.0)
T = 12.3475
IMU = ImuSample(T, (0.12, -0.34, -9.79), (0.011, -0.022, 0.033))
MAG = MagSample(T, (24.1, 4.9, 40.2))
PRESSURE = PressureSample(T, 199_873.4, 15.0)
FIX = GpsSample(T, GpsFix.FIX_3D, 33.8460123, -118.3980456, -0.25, (0.31, -0.42, 0.05), 0.9, 1.4, 12)
LOCK = DvlSample(T, DvlStatus.LOCKED, (0.512, -0.031, 0.004), 0.125, 14.87)


def messages(data: bytes):
    return mavlink.MAVLink(None).parse_buffer(data)


def test_pymavlink_speaks_mavlink_2_here():
    assert mavlink.WIRE_PROTOCOL_VERSION == "2.0"


def test_hil_sensor_carries_imu_magnetometer_and_pressure_in_mavlink_units():
    (msg,) = messages(SensorEncoder(RANGE).hil_sensor(imu=IMU, mag=MAG, pressure=PRESSURE))
    assert msg.get_type() == "HIL_SENSOR" and msg.get_srcComponent() == mavlink.MAV_COMP_ID_IMU
    assert msg.time_usec == 12_347_500
    assert msg.fields_updated == 0x13FF  # xyz acc, gyro, mag; abs_pressure; temperature
    assert msg.xmag == pytest.approx(0.241, rel=1e-6)  # gauss
    assert msg.abs_pressure == pytest.approx(1998.734, rel=1e-7)  # hPa
    assert msg.zacc == pytest.approx(-9.79, rel=1e-7) and msg.temperature == 15.0


def test_hil_sensor_round_trips_its_samples():
    imu, mag, pressure = samples_from_hil_sensor(messages(SensorEncoder(RANGE).hil_sensor(
        imu=IMU, mag=MAG, pressure=PRESSURE))[0])
    assert imu.time_s == pytest.approx(T, abs=1e-9)
    assert np.allclose(imu.accel_ms2, IMU.accel_ms2, rtol=1e-7) and np.allclose(imu.gyro_rads, IMU.gyro_rads, rtol=1e-7)
    assert np.allclose(mag.field_ut, MAG.field_ut, rtol=1e-7)
    assert pressure.pressure_pa == pytest.approx(PRESSURE.pressure_pa, abs=0.02)  # float32 hPa
    assert pressure.temperature_c == 15.0


def test_hil_sensor_with_one_group_decodes_to_that_sample_only():
    (msg,) = messages(SensorEncoder(RANGE).hil_sensor(pressure=PRESSURE))
    assert msg.fields_updated == mavlink.HIL_SENSOR_UPDATED_ABS_PRESSURE | mavlink.HIL_SENSOR_UPDATED_TEMPERATURE
    imu, mag, pressure = samples_from_hil_sensor(msg)
    assert imu is None and mag is None and pressure.pressure_pa == pytest.approx(PRESSURE.pressure_pa, abs=0.02)


def test_hil_sensor_refuses_samples_of_different_times_and_none_at_all():
    with pytest.raises(ValueError, match="one time"):
        SensorEncoder(RANGE).hil_sensor(imu=IMU, mag=MagSample(T + 0.01, MAG.field_ut))
    with pytest.raises(ValueError, match="at least one"):
        SensorEncoder(RANGE).hil_sensor()


def _hil_sensor(bits, xacc=0.0):
    m = mavlink.MAVLink_hil_sensor_message(1_000_000, xacc, 0, 0, 0, 0, 0, 0, 0, 0, 1000.0, 0, 0, 10.0, bits, 0)
    return messages(m.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=200)))[0]


@pytest.mark.parametrize("bits, xacc, phrase", [
    (mavlink.HIL_SENSOR_UPDATED_XACC | mavlink.HIL_SENSOR_UPDATED_YACC, 0.0, "only some accelerometer axes"),
    (0x07, 0.0, "accelerometer or the gyro alone"),
    (0x3F, math.nan, "non-finite"),
])
def test_a_hil_sensor_that_breaks_the_contract_raises_protocol_error(bits, xacc, phrase):
    with pytest.raises(ProtocolError, match=phrase):
        samples_from_hil_sensor(_hil_sensor(bits, xacc))


def test_hil_gps_carries_a_fix_in_mavlink_units_and_round_trips():
    (msg,) = messages(SensorEncoder(RANGE).hil_gps(FIX))
    assert msg.get_type() == "HIL_GPS" and msg.fix_type == mavlink.GPS_FIX_TYPE_3D_FIX
    assert (msg.lat, msg.lon, msg.alt) == (338460123, -1183980456, -250)
    assert (msg.vn, msg.ve, msg.vd, msg.eph, msg.epv, msg.satellites_visible) == (31, -42, 5, 90, 140, 12)
    assert msg.vel == 52 and msg.cog == round((math.degrees(math.atan2(-0.42, 0.31)) % 360.0) * 100.0)
    back = gps_from_hil_gps(msg)
    assert back.fix is GpsFix.FIX_3D and back.lat_deg == pytest.approx(FIX.lat_deg, abs=1e-7)
    assert back.alt_m == pytest.approx(-0.25) and back.velocity_ned_ms == pytest.approx(FIX.velocity_ned_ms)
    assert (back.hdop, back.vdop, back.satellites) == (0.9, 1.4, 12)


def test_hil_gps_without_a_fix_says_so_and_decodes_to_no_position():
    nofix = GpsSample(T, GpsFix.NO_FIX, math.nan, math.nan, math.nan, (math.nan,) * 3, math.nan, math.nan, 0)
    (msg,) = messages(SensorEncoder(RANGE).hil_gps(nofix))
    assert msg.fix_type == mavlink.GPS_FIX_TYPE_NO_FIX and msg.eph == 65535
    back = gps_from_hil_gps(msg)
    assert back.fix is GpsFix.NO_FIX and math.isnan(back.lat_deg) and math.isnan(back.hdop)


def test_dvl_goes_as_distance_sensor_then_vision_position_delta_in_the_instrument_frame():
    distance, delta = messages(SensorEncoder(RANGE).dvl(LOCK))
    assert distance.get_type() == "DISTANCE_SENSOR" and delta.get_type() == "VISION_POSITION_DELTA"
    assert distance.get_srcComponent() == delta.get_srcComponent() == DVL_COMPONENT_ID
    assert distance.orientation == mavlink.MAV_SENSOR_ROTATION_PITCH_270
    assert (distance.min_distance, distance.max_distance, distance.current_distance) == (5, 5000, 1487)
    assert distance.signal_quality == 100 and distance.time_boot_ms == 12348
    assert delta.time_usec == 12_347_500 and delta.time_delta_usec == 125_000 and delta.confidence == 100.0
    assert np.allclose(delta.position_delta, np.array(LOCK.velocity_ms) * 0.125, rtol=1e-7)
    assert list(delta.angle_delta) == [0.0, 0.0, 0.0]


def test_dvl_round_trips_with_lock_and_without():
    back = dvl_from_messages(*messages(SensorEncoder(RANGE).dvl(LOCK)))
    assert back.status is DvlStatus.LOCKED and back.interval_s == 0.125
    assert np.allclose(back.velocity_ms, LOCK.velocity_ms, rtol=1e-6, atol=1e-9)
    assert back.altitude_m == pytest.approx(14.87, abs=0.005)
    lost = DvlSample(T, DvlStatus.NO_LOCK, (math.nan,) * 3, 0.125, math.nan)
    distance, delta = messages(SensorEncoder(RANGE).dvl(lost))
    assert distance.signal_quality == 1 and delta.confidence == 0.0 and all(math.isnan(x) for x in delta.position_delta)
    back = dvl_from_messages(distance, delta)
    assert back.status is DvlStatus.NO_LOCK and math.isnan(back.altitude_m) and back.interval_s == 0.125


def test_a_dvl_pair_of_different_times_raises_protocol_error():
    distance, _ = messages(SensorEncoder(RANGE).dvl(LOCK))
    _, delta = messages(SensorEncoder(RANGE).dvl(DvlSample(T + 0.125, DvlStatus.LOCKED, LOCK.velocity_ms, 0.125, 14.8)))
    with pytest.raises(ProtocolError, match="does not pair"):
        dvl_from_messages(distance, delta)


def test_the_decoder_turns_a_stream_back_into_samples_in_order_and_skips_others():
    enc = SensorEncoder(RANGE)
    stream = [enc.hil_sensor(imu=IMU, mag=MAG), enc.dvl(LOCK), OdometryEncoder().encode(
        SimState(1, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3)), enc.hil_gps(FIX),
        b"\x00\xfe garbage"]
    dec = SensorDecoder()
    out = [s for data in stream for s in dec.decode(data)]
    assert [type(s) for s in out] == [ImuSample, MagSample, DvlSample, GpsSample]
    assert dec.skipped >= 1


def test_a_vision_position_delta_without_its_distance_sensor_raises_protocol_error():
    _, delta = messages(SensorEncoder(RANGE).dvl(LOCK))
    with pytest.raises(ProtocolError, match="without its DISTANCE_SENSOR"):
        SensorDecoder().decode(delta.get_msgbuf())


def test_the_plants_sensor_readings_survive_the_wire():
    from sitl.sensors import SensorBank, TrueMotion
    from uuv_autopilot.vehicles import load_vehicle

    vehicle = load_vehicle("bluerov2_heavy")
    bank = SensorBank(vehicle, floor_depth_m=20.0, seed=5)
    enc = SensorEncoder(DvlRange(vehicle.sensors.dvl.min_altitude_m, vehicle.sensors.dvl.max_altitude_m))
    dec = SensorDecoder()
    sent, got = [], []
    for k in range(400):
        r = bank.update(TrueMotion(k / 400.0, (0.0, 0.0, 6.0, 1.0, 0.0, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.0, 0.1),
                                   (0.0,) * 6))
        if r.imu or r.magnetometer or r.pressure:
            got += dec.decode(enc.hil_sensor(imu=r.imu, mag=r.magnetometer, pressure=r.pressure))
            sent += [s for s in (r.imu, r.magnetometer, r.pressure) if s is not None]
        if r.dvl:
            got += dec.decode(enc.dvl(r.dvl))
            sent.append(r.dvl)
    assert [type(s) for s in got] == [type(s) for s in sent] and len(sent) == 400 + 50 + 20 + 8
    for a, b in zip(sent, got):
        assert b.time_s == pytest.approx(a.time_s, abs=1e-6)
    dvl = [(a, b) for a, b in zip(sent, got) if isinstance(a, DvlSample)]
    assert all(np.allclose(a.velocity_ms, b.velocity_ms, rtol=1e-6, atol=1e-8) for a, b in dvl)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=120))
def test_random_bytes_are_skipped_or_refused_never_crash(data):
    try:
        SensorDecoder().decode(data)
    except ProtocolError:
        pass


def test_the_sim_link_decoder_gives_states_and_readings_in_the_order_sent():
    from protocols.simlink import batch
    from protocols.simlink_sensors import SimLinkDecoder

    enc, odo = SensorEncoder(RANGE), OdometryEncoder()
    # values float32 carries exactly
    state = SimState(12_347_500, (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (0.0, 0.0, 0.25), 4)
    period = [enc.hil_sensor(imu=IMU, mag=MAG), enc.dvl(LOCK), enc.hil_gps(FIX), enc.hil_sensor(pressure=PRESSURE),
              odo.encode(state)]
    (datagram,) = batch(period)
    out = SimLinkDecoder().decode(datagram)
    assert [type(x) for x in out] == [ImuSample, MagSample, DvlSample, GpsSample, PressureSample, SimState]
    assert out[-1] == state and out[0].time_s == IMU.time_s and np.allclose(out[0].accel_ms2, IMU.accel_ms2)


def test_a_reading_that_breaks_the_contract_is_dropped_alone_and_the_odometry_beside_it_survives():
    from protocols.simlink_sensors import SimLinkDecoder

    enc = SensorEncoder(RANGE)
    bad = mavlink.MAVLink_hil_sensor_message(int(T * 1e6), math.nan, 0.0, -9.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                              0.0, 0.0, 0.0, 0b111111, 0).pack(mavlink.MAVLink(None))
    state = SimState(1, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3)
    dec = SimLinkDecoder()
    out = dec.decode(bad + enc.hil_sensor(mag=MAG) + OdometryEncoder().encode(state))
    assert [type(x) for x in out] == [MagSample, SimState] and out[1] == state
    assert dec.rejected == 1 and "non-finite" in dec.last_error


def test_the_sim_link_decoder_skips_messages_that_are_neither_and_refuses_nothing_else():
    from protocols.simlink_sensors import SimLinkDecoder

    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mavlink.MAVLink(None))
    dec = SimLinkDecoder()
    assert dec.decode(hb + b"\x00\xfe garbage") == []
    assert dec.skipped >= 2 and dec.rejected == 0
