"""Telemetry encoders (decoded back by pymavlink) and the stream scheduler."""

import dataclasses
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from scipy.spatial.transform import Rotation

from protocols.ardusub import Mode, MsgId, Result, Sensor, Severity, StreamGroup
from uuv_autopilot.gnc.attitude import from_euler
from uuv_autopilot.gnc.geo import GlobalOrigin, global_to_local
from uuv_autopilot.mavlink_messages import CommandLong, RequestDataStream, Source, Timesync
from uuv_autopilot.params import ParamStore
from uuv_autopilot.telemetry import (
    EscTelemetry,
    ReferenceSnapshot,
    StatusSnapshot,
    TelemetryScheduler,
    VehicleSnapshot,
    apply_request_data_stream,
    encode_attitude,
    encode_attitude_quaternion,
    encode_attitude_target,
    encode_autopilot_version,
    encode_command_ack,
    encode_esc_telemetry,
    encode_global_position_int,
    encode_gps_global_origin,
    encode_heartbeat,
    encode_home_position,
    encode_local_position_ned,
    encode_message_interval,
    encode_named_values,
    encode_position_target_local_ned,
    encode_servo_output_raw,
    encode_statustext,
    encode_sys_status,
    encode_system_time,
    encode_timesync_reply,
    encode_vfr_hud,
    sys_status_bits,
    thrust_to_pwm_us,
)

TX = mavlink.MAVLink(None, 1, 1)
ORIGIN = GlobalOrigin(47.3977419, 8.5455938, 10.0)
Q = from_euler(0.3, -0.2, 2.5)
VEHICLE = VehicleSnapshot(12.345, (30.0, -40.0, 5.0), Q, (1.0, 0.2, -0.1), (0.01, 0.02, 0.03))
STATUS = StatusSnapshot(armed=True, mode=Mode.POSHOLD, failsafe_active=False, state_healthy=True, escs_healthy=True,
                        load_permille=250, throttle_pct=40)


def wire(msg):
    """Pack with pymavlink and decode again, as a ground station would."""
    rx = mavlink.MAVLink(None, 255, 190)
    return rx.decode(bytearray(msg.pack(TX)))


def test_heartbeat_carries_sub_identity_mode_and_state():
    hb = wire(encode_heartbeat(TX, STATUS))
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.system_status, hb.mavlink_version) == (12, 3, 16, 4, 3)
    assert hb.base_mode == 1 | 8 | 16 | 64 | 128
    fs = wire(encode_heartbeat(TX, StatusSnapshot(False, Mode.MANUAL, True, True, True)))
    assert (fs.system_status, fs.base_mode & 128) == (mavlink.MAV_STATE_CRITICAL, 0)


def test_sys_status_shows_health_and_mode_controls():
    present, enabled, health = sys_status_bits(STATUS)
    assert enabled & Sensor.XY_POSITION_CONTROL and enabled & Sensor.MOTOR_OUTPUTS and health & present == present
    _, en_manual, _ = sys_status_bits(StatusSnapshot(False, Mode.MANUAL, False, True, True))
    assert not en_manual & (Sensor.ATTITUDE_STABILIZATION | Sensor.MOTOR_OUTPUTS)
    stale = StatusSnapshot(True, Mode.GUIDED, True, state_healthy=False, escs_healthy=False,
                           pilot_input_expected=True, pilot_input_healthy=False)
    _, en, h = sys_status_bits(stale)
    for bit in (Sensor.AHRS, Sensor.GYRO_3D, Sensor.ATTITUDE_STABILIZATION, Sensor.MOTOR_OUTPUTS, Sensor.RC_RECEIVER):
        assert not h & bit
    assert en & Sensor.RC_RECEIVER
    m = wire(encode_sys_status(TX, STATUS))
    assert (m.load, m.voltage_battery, m.current_battery, m.battery_remaining) == (250, 65535, -1, -1)


def test_no_fence_is_reported_as_a_healthy_absent_fence_as_ardupilot_does():
    # GCS_MAVLINK sets the GEOFENCE health bit unless the fence failed; a ground station that sees the bit
    # clear (MAVProxy's fence module) announces "fence breach"
    for status in (STATUS, StatusSnapshot(False, Mode.MANUAL, True, False, False)):
        present, enabled, health = sys_status_bits(status)
        assert health & Sensor.GEOFENCE and not (present | enabled) & Sensor.GEOFENCE


def test_attitude_matches_scipy_euler_and_quaternion():
    roll, pitch, yaw = Rotation.from_quat(Q, scalar_first=True).as_euler("ZYX")[::-1]
    a = wire(encode_attitude(TX, VEHICLE))
    assert (a.roll, a.pitch, a.yaw) == pytest.approx((roll, pitch, yaw), abs=1e-6)
    assert (a.rollspeed, a.time_boot_ms) == (pytest.approx(0.01), 12345)
    aq = wire(encode_attitude_quaternion(TX, VEHICLE))
    assert (aq.q1, aq.q2, aq.q3, aq.q4) == pytest.approx(Q, abs=1e-6)


def test_local_position_velocity_is_rotated_to_ned():
    m = wire(encode_local_position_ned(TX, VEHICLE))
    v_ned = Rotation.from_quat(Q, scalar_first=True).apply(VEHICLE.velocity_body_ms)
    assert (m.x, m.y, m.z) == pytest.approx(VEHICLE.position_ned_m)
    assert (m.vx, m.vy, m.vz) == pytest.approx(tuple(v_ned), abs=1e-6)


def test_global_position_round_trips_through_the_origin():
    m = wire(encode_global_position_int(TX, VEHICLE, ORIGIN, home_alt_m=ORIGIN.alt_m - 1.0))
    x, y, z = global_to_local(ORIGIN, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3)
    assert (x, y, z) == pytest.approx(VEHICLE.position_ned_m, abs=0.01)
    assert m.relative_alt == -4000 and m.alt == 5000
    assert m.hdg == round(math.degrees(2.5) * 100)


def test_vfr_hud_speed_heading_alt_climb():
    m = wire(encode_vfr_hud(TX, VEHICLE, STATUS, ORIGIN))
    v_ned = Rotation.from_quat(Q, scalar_first=True).apply(VEHICLE.velocity_body_ms)
    assert m.groundspeed == pytest.approx(math.hypot(v_ned[0], v_ned[1]), abs=1e-6)
    assert (m.heading, m.throttle, m.alt) == (143, 40, pytest.approx(5.0))
    assert m.climb == pytest.approx(-v_ned[2], abs=1e-6)


@pytest.mark.parametrize("throttle, wire_value", [(-40, 0), (0, 0), (50, 50), (100, 100), (250, 100)])
def test_vfr_hud_throttle_stays_in_its_unsigned_0_to_100_field(throttle, wire_value):
    m = wire(encode_vfr_hud(TX, VEHICLE, dataclasses.replace(STATUS, throttle_pct=throttle), ORIGIN))
    assert m.throttle == wire_value


@pytest.mark.parametrize("u, us", [(0.0, 1500), (1.0, 1900), (-1.0, 1100), (0.5, 1700), (3.0, 1900), (math.nan, 1500)])
def test_thrust_maps_to_ardusub_pwm(u, us):
    assert thrust_to_pwm_us(u) == us


def test_servo_output_raw_fills_used_channels_only():
    m = wire(encode_servo_output_raw(TX, 1.5, [0.0, 1.0, -1.0, 0.25, 0, 0, 0, 0]))
    assert [m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw, m.servo9_raw] == [1500, 1900, 1100, 1600, 0]
    with pytest.raises(ValueError):
        encode_servo_output_raw(TX, 0.0, [0.0] * 17)


def test_esc_telemetry_splits_into_groups_of_four():
    escs = [EscTelemetry(1000.0 + i, 16.0, -2.5, 30.0, 12.0, i) for i in range(6)] + [None]
    msgs = [wire(m) for m in encode_esc_telemetry(TX, escs)]
    assert [m.get_type() for m in msgs] == ["ESC_TELEMETRY_1_TO_4", "ESC_TELEMETRY_5_TO_8"]
    assert msgs[0].rpm == [1000, 1001, 1002, 1003] and msgs[1].rpm == [1004, 1005, 0, 0]
    assert (msgs[0].voltage[0], msgs[0].current[0], msgs[0].temperature[0]) == (1600, 250, 30)
    assert len(encode_esc_telemetry(TX, escs[:4])) == 1


def test_reference_messages_report_the_tracked_reference():
    ref = ReferenceSnapshot(2.0, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), (0.0, 0.0, 0.01),
                            from_euler(math.pi, 0.0, 0.5), (0.0, 0.0, -0.2))
    p = wire(encode_position_target_local_ned(TX, ref))
    assert (p.coordinate_frame, p.type_mask, p.x, p.vz) == (1, 0, 1.0, pytest.approx(0.3))
    assert p.yaw == pytest.approx(0.5) and p.yaw_rate == pytest.approx(0.2)  # upside down: body z is up
    a = wire(encode_attitude_target(TX, ref))
    assert a.q == pytest.approx(list(ref.q_d), abs=1e-6) and a.body_yaw_rate == pytest.approx(-0.2)


def test_named_values_take_short_names():
    msgs = [wire(m) for m in encode_named_values(TX, 1.0, [("theta0", 1.5), ("V", 0.25)])]
    assert [(m.name, m.value) for m in msgs] == [("theta0", 1.5), ("V", 0.25)]
    with pytest.raises(ValueError):
        encode_named_values(TX, 1.0, [("much_too_long", 1.0)])


def test_statustext_chunks_long_texts_that_reassemble():
    assert [(m.id, m.chunk_seq, m.text) for m in map(wire, encode_statustext(TX, Severity.INFO, "short", 9))] == \
        [(0, 0, "short")]
    text = "".join(chr(65 + i % 26) for i in range(120))
    chunks = [wire(m) for m in encode_statustext(TX, Severity.WARNING, text, 7)]
    assert [(m.id, m.chunk_seq, m.severity) for m in chunks] == [(7, 0, 4), (7, 1, 4), (7, 2, 4)]
    assert "".join(m.text for m in chunks) == text
    exact = [wire(m) for m in encode_statustext(TX, Severity.INFO, "x" * 100, 8)]
    assert [len(m.text) for m in exact] == [50, 50, 0]


def test_system_time_timesync_ack_version_origin_home_interval():
    st = wire(encode_system_time(TX, 3.0, 1.7e9))
    assert (st.time_unix_usec, st.time_boot_ms) == (1_700_000_000_000_000, 3000)
    req = Timesync(Source(0, ("127.0.0.1", 1), 255, 190, False), 0.0, 0, 123456)
    ts = wire(encode_timesync_reply(TX, req, 987654321))
    assert (ts.tc1, ts.ts1) == (987654321, 123456)
    assert encode_timesync_reply(TX, Timesync(req.source, 0.0, 5, 6), 1) is None
    ack = wire(encode_command_ack(TX, 400, Result.DENIED, 255, 190))
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (400, 2, 255, 190)
    av = wire(encode_autopilot_version(TX, uid=42))
    for cap in ("MAVLINK2", "PARAM_ENCODE_C_CAST", "SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET",
                "COMMAND_INT", "SET_POSITION_TARGET_GLOBAL_INT", "MISSION_INT", "MISSION_FLOAT"):
        assert av.capabilities & getattr(mavlink, "MAV_PROTOCOL_CAPABILITY_" + cap)
    for cap in ("FTP", "PARAM_ENCODE_BYTEWISE", "TERRAIN"):
        assert not av.capabilities & getattr(mavlink, "MAV_PROTOCOL_CAPABILITY_" + cap)
    assert av.flight_sw_version >> 24 == 4 and av.flight_sw_version & 0xFF == 255 and av.uid == 42
    o = wire(encode_gps_global_origin(TX, ORIGIN, 1.0))
    assert (o.latitude, o.longitude, o.altitude) == (473977419, 85455938, 10000)
    h = wire(encode_home_position(TX, ORIGIN, (0.0, 0.0, 0.0), 1.0))
    assert (h.latitude, h.altitude, h.q) == (473977419, 10000, [1.0, 0.0, 0.0, 0.0])
    mi = wire(encode_message_interval(TX, 30, 100000))
    assert (mi.message_id, mi.interval_us) == (30, 100000)


def count_due(sched, t0, t1, dt=0.001):
    counts = {}
    for t in np.arange(t0, t1, dt):
        for m in sched.due(float(t)):
            counts[m] = counts.get(m, 0) + 1
    return counts


def test_default_rates_follow_the_sr_groups():
    sched = TelemetryScheduler(0, ParamStore(), 0.0)
    counts = count_due(sched, 0.0, 10.0)
    assert counts[MsgId.HEARTBEAT] == 10
    assert counts[MsgId.ATTITUDE] == counts[MsgId.ATTITUDE_QUATERNION] == 100   # EXTRA1 10 Hz
    assert counts[MsgId.VFR_HUD] == 100                                       # EXTRA2 10 Hz
    assert counts[MsgId.GLOBAL_POSITION_INT] == counts[MsgId.LOCAL_POSITION_NED] == 30  # POSITION 3 Hz
    assert counts[MsgId.SYS_STATUS] == counts[MsgId.SERVO_OUTPUT_RAW] == 20  # EXT_STAT, RC_CHAN 2 Hz
    assert counts[MsgId.SYSTEM_TIME] == 30                                    # EXTRA3 3 Hz
    assert MsgId.AUTOPILOT_VERSION not in counts and MsgId.HOME_POSITION not in counts


def test_set_message_interval_overrides_disables_and_restores():
    sched = TelemetryScheduler(0, ParamStore(), 0.0)
    assert sched.set_interval(MsgId.ATTITUDE, 20000) == Result.ACCEPTED
    assert sched.interval_us(MsgId.ATTITUDE) == 20000
    assert count_due(sched, 0.0, 1.0)[MsgId.ATTITUDE] == 50
    assert sched.set_interval(MsgId.ATTITUDE, -1) == Result.ACCEPTED
    assert sched.interval_us(MsgId.ATTITUDE) == -1 and MsgId.ATTITUDE not in count_due(sched, 1.0, 2.0)
    assert sched.set_interval(MsgId.ATTITUDE, 0) == Result.ACCEPTED
    assert sched.interval_us(MsgId.ATTITUDE) == 100000
    assert sched.set_interval(MsgId.ATTITUDE, -5) == Result.DENIED
    assert sched.set_interval(9999, 1000) == Result.UNSUPPORTED and sched.interval_us(9999) == 0
    assert sched.set_interval(MsgId.HOME_POSITION, 1e6) == Result.ACCEPTED
    assert count_due(sched, 2.0, 4.5)[MsgId.HOME_POSITION] == 3


def test_request_message_sends_once():
    sched = TelemetryScheduler(0, ParamStore(), 0.0)
    sched.due(0.0)
    assert sched.request(MsgId.AUTOPILOT_VERSION) == Result.ACCEPTED
    assert sched.request(12345) == Result.UNSUPPORTED
    assert sched.due(0.0005) == [MsgId.AUTOPILOT_VERSION]
    assert sched.due(0.0006) == []


def test_sr_parameters_of_this_link_change_its_rates_only():
    store = ParamStore()
    s0, s1 = TelemetryScheduler(0, store, 0.0), TelemetryScheduler(1, store, 0.0)
    store.set(StreamGroup.EXTRA1.param_name(1), 50)
    store.set(StreamGroup.POSITION.param_name(0), 0)
    assert s1.interval_s(MsgId.ATTITUDE) == pytest.approx(0.02) and s0.interval_s(MsgId.ATTITUDE) == pytest.approx(0.1)
    assert s0.interval_us(MsgId.LOCAL_POSITION_NED) == -1 and s1.interval_us(MsgId.LOCAL_POSITION_NED) == 333333
    s0.set_interval(MsgId.LOCAL_POSITION_NED, 50000)
    store.set(StreamGroup.POSITION.param_name(0), 5)
    assert s0.interval_us(MsgId.LOCAL_POSITION_NED) == 50000  # the per-message override wins over the group


def test_a_late_caller_does_not_get_a_burst_of_catch_up_messages():
    sched = TelemetryScheduler(0, ParamStore(), 0.0)
    sched.due(0.0)
    assert sched.due(5.0).count(MsgId.ATTITUDE) == 1
    assert MsgId.ATTITUDE not in sched.due(5.05)


SRC = Source(0, ("127.0.0.1", 1), 255, 190, False)


def cmd(command, p1=0.0, p2=0.0):
    return CommandLong(SRC, 0.0, 1, 1, command, 0, (p1, p2, 0.0, 0.0, 0.0, 0.0, 0.0))


def test_request_data_stream_sets_live_sr_rates_of_the_link():
    store = ParamStore()
    sched = TelemetryScheduler(1, store, 0.0)
    assert apply_request_data_stream(store, 1, RequestDataStream(SRC, 0.0, 1, 1, 10, 25, True))
    assert sched.interval_s(MsgId.ATTITUDE) == pytest.approx(0.04) and not store.dirty
    assert apply_request_data_stream(store, 1, RequestDataStream(SRC, 0.0, 1, 1, 0, 4, False))
    assert all(store.get(g.param_name(1)) == 0 for g in StreamGroup if g.data_stream_id is not None)
    assert store.get("SR0_EXTRA1") == 10
    assert not apply_request_data_stream(store, 1, RequestDataStream(SRC, 0.0, 1, 1, 99, 4, True))


