"""uuv-autopilot as a process, seen by a pymavlink ground station over real UDP, with the real uuv-plant
(or a scripted one) on a udp_multicast CAN bus of the test's own. Closed-loop checks run in lockstep;
nothing here asserts wall-clock timing except generous liveness bounds."""

from __future__ import annotations

import math
import os
import random
import signal
import socket
import subprocess
import time

import pytest
from conftest import AutopilotProcess, ScriptedPlant, autopilot_command
from fake_autopilot import REPO, can_port

from protocols.mavlink_signing import signing_timestamp_now
from tools.stack import free_udp_port

pytestmark = pytest.mark.slow

ARM, DO_SET_MODE = 400, 176
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED, COMMAND_INT_ONLY = 0, 1, 2, 3, 4, 8
POS_ONLY = 0b110111111000  # position used, velocity/accel/yaw/yaw rate ignored
ATT_ONLY = 0b01000111  # attitude used, body rates and thrust ignored


def position_target(gcs, x, y, z, frame=1, mask=POS_ONLY, **kw):
    gcs.mav.set_position_target_local_ned_send(0, gcs.m.target_system, 1, frame, mask, x, y, z,
                                               kw.get("vx", 0), 0, 0, 0, 0, 0, kw.get("yaw", 0), 0)


def attitude_target(gcs, q, mask=ATT_ONLY):
    gcs.mav.set_attitude_target_send(0, gcs.m.target_system, 1, mask, list(q), 0, 0, 0, 0.5)


def fly_until(gcs, predicate, timeout_s=60.0, resend=None):
    """Pump telemetry (re-sending a target stream) until LOCAL_POSITION_NED/ATTITUDE satisfy predicate."""
    deadline = time.monotonic() + timeout_s
    last = {}
    next_send = 0.0
    while time.monotonic() < deadline:
        if resend is not None and time.monotonic() >= next_send:
            resend()
            next_send = time.monotonic() + 0.2
        msg = gcs._pump(0.1)
        if msg is not None and msg.get_type() in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"):
            last[msg.get_type()] = msg
            if predicate(last):
                return last
    raise AssertionError(f"never reached; last {last}; texts {gcs.texts[-10:]}")


def test_heartbeat_modes_arming_and_guided_targets_in_lockstep(stack_factory):
    s = stack_factory(plant_args=("--initial-depth", "2.0"), autopilot_args=("--sysid", "7"))
    gcs = s.gcs
    hb = gcs.connect()
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.get_srcSystem()) == (12, 3, 19, 7)
    assert hb.base_mode & 1 and hb.base_mode & 16 and hb.base_mode & 64 and not hb.base_mode & 128
    s.autopilot.wait_status(lambda st: st["healthy"] == "1")
    # every built mode by number, by both SET_MODE and DO_SET_MODE; HEARTBEAT follows
    for number in (0, 2, 16, 9, 4):
        assert gcs.set_mode(number) == ACCEPTED
        gcs.wait("HEARTBEAT", lambda m, n=number: m.custom_mode == n)
    gcs.mav.set_mode_send(7, 1, 19)
    assert gcs.wait("COMMAND_ACK", lambda a: a.command == 11).result == ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: m.custom_mode == 19)
    for number, name in ((1, "ACRO"), (7, "CIRCLE")):
        assert gcs.set_mode(number) == UNSUPPORTED
        gcs.wait_text(f"{name} not available")
    # AUTO is built, but without a mission it cannot be flown: FAILED, saying why
    assert gcs.set_mode(3) == FAILED
    gcs.wait_text("AUTO: no mission")
    assert gcs.set_mode(42) == DENIED
    gcs.wait_text("Mode 42 unknown")
    # arm in GUIDED: armed flag and GUIDED flag in HEARTBEAT, system status ACTIVE
    assert gcs.set_mode(4) == ACCEPTED
    assert gcs.command(ARM, 1) == ACCEPTED
    hb = gcs.wait("HEARTBEAT", lambda m: m.base_mode & 128)
    assert hb.custom_mode == 4 and hb.base_mode & 8 and hb.system_status == 4
    # a position step, then a 180 degree roll (upside down), each tracked through the whole stack
    fly_until(gcs, lambda m: "LOCAL_POSITION_NED" in m and math.dist(
        (m["LOCAL_POSITION_NED"].x, m["LOCAL_POSITION_NED"].y, m["LOCAL_POSITION_NED"].z), (1.0, -0.5, 3.0)) < 0.1,
        resend=lambda: position_target(gcs, 1.0, -0.5, 3.0))
    upside_down = (0.0, 1.0, 0.0, 0.0)

    def rolled(m):
        q = m.get("ATTITUDE_QUATERNION")
        return q is not None and abs(q.q2) > 0.98  # within about 23 degrees of upside down

    fly_until(gcs, rolled, resend=lambda: attitude_target(gcs, upside_down))
    # the reference the controller tracks is reported
    tgt = gcs.wait("ATTITUDE_TARGET")
    assert abs(tgt.q[1]) > 0.9
    pos_tgt = gcs.wait("POSITION_TARGET_LOCAL_NED")
    assert math.dist((pos_tgt.x, pos_tgt.y, pos_tgt.z), (1.0, -0.5, 3.0)) < 0.05
    assert gcs.named("LYAP_V") >= 0.0 and gcs.named("LOOP_HZ") > 0.0
    assert math.isfinite(gcs.named("m_u"))  # theta^ entries
    gcs.wait("ESC_TELEMETRY_1_TO_4", lambda m: max(m.rpm) > 0)
    gcs.wait("ESC_TELEMETRY_5_TO_8")
    servo = gcs.wait("SERVO_OUTPUT_RAW", lambda m: m.servo1_raw != 1500 or m.servo5_raw != 1500)
    assert 1100 <= servo.servo1_raw <= 1900
    assert gcs.command(ARM, 0) == ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: not m.base_mode & 128)


def test_bad_targets_are_rejected_with_a_reason_and_the_loop_keeps_running(stack_factory):
    s = stack_factory(plant_args=("--initial-depth", "2.0"))
    gcs = s.gcs
    gcs.connect()
    s.autopilot.wait_status(lambda st: st["healthy"] == "1")
    assert gcs.set_mode(4) == ACCEPTED and gcs.command(ARM, 1) == ACCEPTED
    position_target(gcs, 0.5, 0.0, 2.0)
    bad = [
        (lambda: position_target(gcs, math.nan, 0.0, 2.0), "x/y/z is not finite"),
        (lambda: position_target(gcs, 0.0, 0.0, 2.0, mask=0b110111000000, vx=math.inf), "vx/vy/vz is not finite"),
        (lambda: position_target(gcs, 0.0, 0.0, -3.0), "above surface"),
        (lambda: position_target(gcs, 0.0, 0.0, 500.0), "below max"),
        (lambda: position_target(gcs, 900.0, 0.0, 2.0), "limit"),
        (lambda: position_target(gcs, 0.0, 0.0, 2.0, frame=4), "unsupported"),
        (lambda: position_target(gcs, 0.0, 0.0, 2.0, mask=0b110111111001), "x,y,z together"),
        (lambda: attitude_target(gcs, (2.0, 0.0, 0.0, 0.0)), "norm"),
        (lambda: attitude_target(gcs, (math.nan, 0.0, 0.0, 1.0)), "quaternion is not finite"),
        (lambda: attitude_target(gcs, (1.0, 0.0, 0.0, 0.0), mask=0b10000000), "ignores attitude"),
    ]
    for send, fragment in bad:
        send()
        gcs.wait_text(fragment, timeout_s=5.0)
    # still armed, still at the good target, still answering commands
    fly_until(gcs, lambda m: "LOCAL_POSITION_NED" in m and abs(m["LOCAL_POSITION_NED"].x - 0.5) < 0.05)
    assert gcs.command(512, 1) == ACCEPTED  # REQUEST_MESSAGE SYS_STATUS
    gcs.wait("HEARTBEAT", lambda m: m.base_mode & 128)
    # a moving target (a velocity) whose stream stops is held (UUV_TGT_TIMEOUT); a position target needs no stream
    position_target(gcs, 0.0, 0.0, 0.0, mask=0b110111000111, vx=0.1)
    gcs.wait_text("target stream lost", timeout_s=15.0)


def test_every_command_is_acknowledged_with_the_right_result(stack_factory):
    s = stack_factory(plant_args=("--initial-depth", "2.0"))
    gcs = s.gcs
    gcs.connect()
    s.autopilot.wait_status(lambda st: st["healthy"] == "1")
    assert gcs.command(511, 30, 50000) == ACCEPTED  # SET_MESSAGE_INTERVAL ATTITUDE 20 Hz
    gcs.m.mav.command_long_send(gcs.m.target_system, 1, 510, 0, 30, 0, 0, 0, 0, 0, 0)
    assert gcs.wait("MESSAGE_INTERVAL", lambda m: m.message_id == 30).interval_us == 50000
    assert gcs.command(511, 30, -1) == ACCEPTED
    assert gcs.command(512, 148) == ACCEPTED  # REQUEST_MESSAGE AUTOPILOT_VERSION
    version = gcs.wait("AUTOPILOT_VERSION")
    assert version.capabilities & 8192 and version.flight_sw_version >> 24 == 4
    assert gcs.command(520, 1) == ACCEPTED
    gcs.wait("AUTOPILOT_VERSION")
    assert gcs.command(512, 242) == ACCEPTED  # HOME_POSITION: the default --home is the origin from boot
    home = gcs.wait("HOME_POSITION")
    assert (home.latitude, home.longitude) == (634540000, 103760000)
    gcs.mav.set_gps_global_origin_send(gcs.m.target_system, 473977420, 85455940, 400000, 0)
    origin = gcs.wait("GPS_GLOBAL_ORIGIN")
    assert (origin.latitude, origin.longitude) == (473977420, 85455940)
    gcs.wait("HOME_POSITION")
    glob = gcs.wait("GLOBAL_POSITION_INT")
    assert abs(glob.lat - 473977420) < 200 and glob.relative_alt < -1000  # 2 m below home
    assert gcs.command(512, 242) == ACCEPTED
    assert gcs.command(192) == COMMAND_INT_ONLY  # DO_REPOSITION as COMMAND_LONG
    # DO_REPOSITION: refused outside GUIDED without the mode-change flag, accepted with it
    assert gcs.command_int(192, 6, (-1, 0, 0, math.nan), 473977520, 85455940, -2.5) == DENIED
    assert gcs.command(ARM, 1) == ACCEPTED
    assert gcs.command_int(192, 6, (-1, 1, 0, math.nan), 473977520, 85455940, -2.5) == ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: m.custom_mode == 4)
    fly_until(gcs, lambda m: "LOCAL_POSITION_NED" in m and abs(m["LOCAL_POSITION_NED"].x - 1.11) < 0.1
              and abs(m["LOCAL_POSITION_NED"].z - 2.5) < 0.1)
    # SET_POSITION_TARGET_GLOBAL_INT through the same origin: 2e-5 deg of latitude south, 3 m deep
    gcs.mav.set_position_target_global_int_send(0, gcs.m.target_system, 1, 5, POS_ONLY, 473977220, 85455940, 397.0,
                                                0, 0, 0, 0, 0, 0, 0, 0)
    fly_until(gcs, lambda m: "LOCAL_POSITION_NED" in m and abs(m["LOCAL_POSITION_NED"].x + 2.22) < 0.1
              and abs(m["LOCAL_POSITION_NED"].z - 3.0) < 0.1)
    # COMMAND_INT carries the same commands as COMMAND_LONG
    assert gcs.command_int(176, 0, (1, 16, 0, 0)) == ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: m.custom_mode == 16)
    assert gcs.command(ARM, 2) == DENIED
    assert gcs.command(31000) == UNSUPPORTED
    assert gcs.command_int(31000, 0) == UNSUPPORTED
    assert gcs.command(ARM, 0) == ACCEPTED
    gcs.mav.timesync_send(0, 12345)
    assert gcs.wait("TIMESYNC", lambda m: m.ts1 == 12345).tc1 > 0
    assert gcs.wait("SYSTEM_TIME").time_unix_usec > 1_600_000_000_000_000


def test_arm_refused_without_plant_then_plant_killed_and_restarted(stack_factory):
    s = stack_factory(plant=False, plant_args=("--initial-depth", "2.0"))
    gcs = s.gcs
    gcs.connect()
    assert gcs.command(ARM, 1) == FAILED
    gcs.wait_text("PreArm: no sim-link state")
    sys_status = gcs.wait("SYS_STATUS")
    assert not sys_status.onboard_control_sensors_health & 2097152  # AHRS unhealthy: no state
    s.start_plant()
    s.autopilot.wait_status(lambda st: st["healthy"] == "1", timeout_s=30.0)
    gcs.wait("SYS_STATUS",
             lambda m: m.onboard_control_sensors_health & 2097152 and m.onboard_control_sensors_health & 32768)
    assert gcs.set_mode(4) == ACCEPTED and gcs.command(ARM, 1) == ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: m.base_mode & 128)
    s.kill_plant()
    gcs.wait_text("sim-link state stale")
    gcs.wait("HEARTBEAT", lambda m: not m.base_mode & 128, timeout_s=3.0)
    status = s.autopilot.wait_status(lambda st: st["escs_alive"] == "0/8", timeout_s=10.0)
    assert status["armed"] == "0" and "sim_state" in status["failsafes"]
    # the plant restarts: the autopilot recovers by itself (no restart of its own)
    pid = s.autopilot.proc.pid
    s.start_plant()
    s.autopilot.wait_status(lambda st: st["healthy"] == "1", timeout_s=30.0)
    assert gcs.command(ARM, 1) == ACCEPTED
    assert s.autopilot.proc.pid == pid and s.autopilot.proc.poll() is None


def test_parameters_list_set_persist_and_survive_a_kill_during_writes(stack_factory, tmp_path):
    s = stack_factory(plant=False)
    gcs = s.gcs
    gcs.connect()
    gcs.mav.param_request_list_send(gcs.m.target_system, 1)
    values = {}
    first = gcs.wait("PARAM_VALUE")
    count = first.param_count
    values[first.param_index] = first
    deadline = time.monotonic() + 30.0
    while len(values) < count and time.monotonic() < deadline:
        m = gcs._pump(0.2)
        if m is not None and m.get_type() == "PARAM_VALUE":
            assert m.param_count == count
            values[m.param_index] = m
    assert sorted(values) == list(range(count)) and count > 50
    names = [values[i].param_id for i in range(count)]
    assert len(set(names)) == count
    for name in ("SYSID_THISMAV", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "WPNAV_SPEED", "SR0_EXTRA1", "UUV_LAMBDA"):
        assert name in names
    # read by name and by index agree
    by_name = gcs.param_read("WPNAV_SPEED")
    gcs.mav.param_request_read_send(gcs.m.target_system, 1, b"", by_name.param_index)
    assert gcs.wait("PARAM_VALUE", lambda m: m.param_index == by_name.param_index).param_value == by_name.param_value
    # set and read back; a refused set is answered with the unchanged value and a reason
    assert gcs.param_set("UUV_LAMBDA", 2.5, 9).param_value == pytest.approx(2.5)
    assert gcs.param_set("FS_GCS_ENABLE", 9, 2).param_value == 2
    gcs.wait_text("FS_GCS_ENABLE")
    gcs.pump(1.5)  # the 1 Hz flush writes the file
    assert s.autopilot.stop() == 0
    # restart on the same file: the value persisted
    again = AutopilotProcess(tmp_path, "--sim-port", str(free_udp_port()), "--gcs", f"udpout:127.0.0.1:{s.gcs_port}",
                             "--clock", "lockstep", "--params", str(s.params_path), *s.bus_args(), name="again")
    try:
        gcs.reconnect()
        assert gcs.param_read("UUV_LAMBDA").param_value == pytest.approx(2.5)
        # hammer writes and kill -9 in the middle: the file is the old or the new one, never corrupt
        for k in range(60):
            gcs.mav.param_set_send(gcs.m.target_system, 1, b"WPNAV_SPEED", 50.0 + k, 9)
            gcs.pump(0.03)
        again.stop(signal.SIGKILL)
    finally:
        again.stop()
    third = AutopilotProcess(tmp_path, "--sim-port", str(free_udp_port()), "--gcs", f"udpout:127.0.0.1:{s.gcs_port}",
                             "--clock", "lockstep", "--params", str(s.params_path), *s.bus_args(), name="third")
    try:
        gcs.reconnect()
        speed = gcs.param_read("WPNAV_SPEED").param_value
        assert speed == 100.0 or 50.0 <= speed <= 109.0
    finally:
        assert third.stop() == 0


def test_signing_accepts_the_right_key_and_rejects_wrong_and_unsigned(stack_factory, tmp_path):
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    key = bytes(range(32))
    key_file = tmp_path / "key.hex"
    key_file.write_text(key.hex() + "\n")
    s = stack_factory(plant=False, autopilot_args=("--signing-key", str(key_file)))
    gcs = s.gcs
    gcs.m.setup_signing(key, sign_outgoing=False)  # verify what we receive, send unsigned
    hb = gcs.connect()
    assert hb.get_signed()

    def no_ack(packet: bytes) -> None:
        gcs.m.port.sendto(packet, gcs.autopilot_address)
        with pytest.raises(AssertionError):
            gcs.wait("COMMAND_ACK", lambda a: a.command == 520, timeout_s=1.5)

    command = gcs.mav.command_long_encode(gcs.m.target_system, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0)
    no_ack(command.pack(gcs.mav))  # unsigned
    forger = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    forger.signing.secret_key = bytes(32 * [7])
    forger.signing.sign_outgoing = True
    forger.signing.timestamp = signing_timestamp_now(time.time())
    no_ack(forger.command_long_encode(gcs.m.target_system, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0).pack(forger))
    gcs.m.setup_signing(key, sign_outgoing=True)
    assert gcs.command(520, 1) == ACCEPTED


def test_gcs_heartbeat_loss_disarms_after_fs_gcs_timeout(stack_factory):
    s = stack_factory(plant_args=("--initial-depth", "2.0"))
    gcs = s.gcs
    gcs.connect()
    s.autopilot.wait_status(lambda st: st["healthy"] == "1")
    gcs.param_set("FS_GCS_TIMEOUT", 1.0, 9)
    assert gcs.set_mode(4) == ACCEPTED and gcs.command(ARM, 1) == ACCEPTED
    gcs.heartbeats = False
    gcs.wait_text("MYGCS: 255, heartbeat lost", timeout_s=5.0)
    gcs.wait_text("Failsafe: GCS lost, disarming", timeout_s=3.0)
    gcs.wait("HEARTBEAT", lambda m: not m.base_mode & 128)


def test_alt_hold_sticks_drive_forward_holding_depth_then_pilot_loss_disarms(stack_factory):
    s = stack_factory(plant_args=("--initial-depth", "2.0"))
    gcs = s.gcs
    gcs.connect()
    s.autopilot.wait_status(lambda st: st["healthy"] == "1")
    gcs.param_set("FS_PILOT_TIMEOUT", 1.0, 9)
    start = gcs.wait("LOCAL_POSITION_NED")
    assert gcs.set_mode(2) == ACCEPTED and gcs.command(ARM, 1) == ACCEPTED
    sticks = lambda: gcs.mav.manual_control_send(gcs.m.target_system, 400, 0, 500, 0, 0)  # noqa: E731
    end = fly_until(gcs, lambda m: "LOCAL_POSITION_NED" in m and m["LOCAL_POSITION_NED"].x > start.x + 1.0,
                    resend=sticks)["LOCAL_POSITION_NED"]
    assert abs(end.z - start.z) < 0.15 and abs(end.y - start.y) < 0.3
    gcs.wait_text("lost manual control, disarming", timeout_s=5.0)
    gcs.wait("HEARTBEAT", lambda m: not m.base_mode & 128)


def test_lost_esc_is_announced_and_thrust_reallocated_over_the_rest(stack_factory):
    s = stack_factory(plant=False)
    plant = ScriptedPlant(s.sim_port, s.can)
    try:
        gcs = s.gcs
        for _ in range(30):
            assert plant.step() is not None  # one RawCommand per ODOMETRY
        gcs.connect()
        # the ESCs must keep publishing while the commands are answered (ESC silence is judged in wall time)
        for command, params in ((DO_SET_MODE, (1, 4)), (ARM, (1,))):
            p = list(params) + [0.0] * (7 - len(params))
            gcs.m.mav.command_long_send(gcs.m.target_system, gcs.m.target_component, command, 0, *p)
            deadline = time.monotonic() + 10.0
            ack = None
            while ack is None and time.monotonic() < deadline:
                plant.step()
                gcs.pump(0.01)
                ack = next((m for m in gcs.seen if m.get_type() == "COMMAND_ACK" and m.command == command), None)
            assert ack is not None and ack.result == ACCEPTED, (command, ack, gcs.texts[-5:])
            gcs.seen.clear()
        # a depth target 1 m down: the vertical thrusters (ESC 4..7) work against the error
        position_target(gcs, 0.0, 0.0, 3.0)
        gcs.pump(0.3)
        for _ in range(30):
            values = plant.step()
        assert any(values[4:8])
        plant.alive.discard(5)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and "ESC 5 lost" not in " ".join(gcs.texts):
            values = plant.step()
            gcs.pump(0.01)
        gcs.wait_text("ESC 5 lost")
        for _ in range(20):
            values = plant.step()
        assert values[5] == 0 and any(values[i] for i in (4, 6, 7))
        status = gcs.wait("SYS_STATUS", lambda m: not m.onboard_control_sensors_health & 32768)
        assert status.onboard_control_sensors_present & 32768
    finally:
        plant.close()


def test_fuzzed_gcs_port_leaves_process_alive_rate_held_and_commands_working(stack_factory):
    s = stack_factory(clock="realtime", plant_args=("--initial-depth", "2.0"), autopilot_args=("--rate", "100"))
    gcs = s.gcs
    gcs.connect()
    s.autopilot.wait_status(lambda st: st["healthy"] == "1")
    rate_before = gcs.wait("NAMED_VALUE_FLOAT", lambda m: m.name == "LOOP_HZ" and m.value > 0.0).value
    target = gcs.autopilot_address
    rng = random.Random(5)
    valid = [
        gcs.mav.command_long_encode(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs.mav),
        gcs.mav.set_position_target_local_ned_encode(
            0, 1, 1, 1, POS_ONLY, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0).pack(gcs.mav),
        gcs.mav.param_set_encode(1, 1, b"UUV_LAMBDA", 1.0, 9).pack(gcs.mav),
        gcs.mav.manual_control_encode(1, 0, 0, 500, 0, 0).pack(gcs.mav),
    ]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        end = time.monotonic() + 4.0
        sent = 0
        while time.monotonic() < end:
            if rng.random() < 0.5:
                data = bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 300)))
            else:
                data = bytearray(rng.choice(valid))
                for _ in range(rng.randrange(1, 4)):
                    data[rng.randrange(len(data))] = rng.getrandbits(8)
                data = bytes(data)
            sock.sendto(data, target)
            sent += 1
            if sent % 50 == 0:
                time.sleep(0.002)
    finally:
        sock.close()
    assert s.autopilot.proc.poll() is None
    assert gcs.command(520, 1) == ACCEPTED
    rate_after = gcs.named("LOOP_HZ")
    assert rate_after > 0.5 * 100.0 and rate_before > 0.5 * 100.0
    assert s.autopilot.status()["errors"] == "0"


def test_sigterm_stops_promptly_and_leaves_readable_tlog_and_controller_log(stack_factory, tmp_path):
    from pymavlink import mavutil

    from uuv_autopilot.controller_log import read_log

    tlog, ctl = tmp_path / "gcs.tlog", tmp_path / "controller.csv"
    s = stack_factory(plant_args=("--initial-depth", "2.0"), autopilot_args=("--tlog", str(tlog), "--log", str(ctl)))
    gcs = s.gcs
    gcs.connect()
    s.autopilot.wait_status(lambda st: st["healthy"] == "1")
    assert gcs.set_mode(4) == ACCEPTED and gcs.command(ARM, 1) == ACCEPTED
    position_target(gcs, 0.5, 0.0, 2.0)
    gcs.pump(1.0)
    t0 = time.monotonic()
    s.autopilot.proc.send_signal(signal.SIGTERM)
    s.autopilot.proc.wait(timeout=5)
    assert s.autopilot.proc.returncode == 0
    assert time.monotonic() - t0 < 3.0  # generous: this VM pauses; the loop checks the flag every pass
    assert "task table" in s.autopilot.stderr()
    log = mavutil.mavlink_connection(str(tlog))
    types = set()
    while (m := log.recv_match()) is not None:
        types.add(m.get_type())
    assert {"HEARTBEAT", "COMMAND_LONG", "COMMAND_ACK", "ATTITUDE"} <= types
    rows = read_log(ctl)
    assert len(rows["time_s"]) > 50 and rows["armed"].max() == 1.0 and rows["mode"][-1] == 4.0
    assert abs(rows["ref_n_m"][-1]) > 0.0  # the reference moved toward the target


def run_to_exit(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(autopilot_command(*args), cwd=REPO, capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": REPO})


def test_bad_vehicle_file_gives_one_clear_error_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nname = 'x'\n")
    done = run_to_exit("--vehicle", str(bad), "--params", str(tmp_path / "p.parm"), "--sim-port", str(free_udp_port()))
    assert done.returncode == 2
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("uuv-autopilot: error:") and "bad.toml" in lines[0]


def test_sim_port_in_use_gives_one_clear_error_line(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        done = run_to_exit("--sim-port", str(port), "--params", str(tmp_path / "p.parm"),
                           "--can-interface", "udp_multicast", "--can-port", str(can_port()))
    assert done.returncode == 1
    lines = [line for line in done.stderr.splitlines() if "error" in line]
    assert len(lines) == 1 and f"{port}" in lines[0] and "another process" in lines[0]
