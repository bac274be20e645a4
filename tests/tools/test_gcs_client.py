"""The ground-station client library against a fake vehicle on real UDP sockets (the autopilot's GcsLink,
parameter protocol and telemetry encoders around toy kinematics), and its telemetry tracking message by message."""

from __future__ import annotations

import time

import pytest
from fake_vehicle import FakeVehicle
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import Cmd, Frame, Mode, Severity
from tools.gcs_client import GcsClient, NoVehicleError, goto, parse_mode, watch
from tools.gcs_client.tracking import TelemetryTracker
from tools.stack import free_udp_port as free_port
from uuv_autopilot.params import ParamStore


@pytest.fixture
def port() -> int:
    return free_port()


def test_parse_mode_accepts_ardusub_names_and_numbers():
    assert parse_mode("guided") is Mode.GUIDED
    assert parse_mode("19") is Mode.MANUAL
    with pytest.raises(ValueError, match="ArduSub modes: STABILIZE"):
        parse_mode("RTL")


def test_unsupported_command_ack_is_reported_by_name(port):
    with FakeVehicle(port), GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        ack = gcs.command_long(Cmd.REQUEST_AUTOPILOT_CAPABILITIES, (1.0,))
    assert not ack.accepted
    assert ack.result_name == "UNSUPPORTED"
    assert ack.command_name == "MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES"


def test_command_without_ack_raises_no_vehicle_after_the_retries(port):
    with GcsClient(f"udpin:127.0.0.1:{port}") as gcs, FakeVehicle(port) as fake:
        gcs.wait_heartbeat(3.0)
        fake._stop.set()  # the vehicle goes silent
        fake._thread.join(2.0)
        start = time.monotonic()
        with pytest.raises(NoVehicleError, match="no COMMAND_ACK for MAV_CMD_COMPONENT_ARM_DISARM after 3 tries"):
            gcs.command_long(Cmd.COMPONENT_ARM_DISARM, (1.0,), timeout_s=0.2, retries=2)
        assert time.monotonic() - start < 2.0


def test_param_set_sends_the_type_the_vehicle_reported(port):
    with FakeVehicle(port), GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        before = gcs.param_get("SYSID_MYGCS")
        result = gcs.param_set("SYSID_MYGCS", 254)
    assert before.is_integer and before.display == "255"
    assert result.accepted and result.value.display == "254" and result.value.param_type == before.param_type


def test_param_list_is_complete_and_in_index_order_even_when_values_are_dropped(port):
    store = ParamStore()
    names = [store.by_index(i)[0].name for i in range(store.count)]
    with FakeVehicle(port, drop_param_indices=(3, 40, store.count - 1)), GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        values = gcs.param_list(quiet_s=0.3)
    assert [v.name for v in values] == names
    assert [v.index for v in values] == list(range(store.count))


def test_vehicle_time_follows_its_time_boot_ms_not_the_wall_clock(port):
    with FakeVehicle(port, speed=5.0) as fake, GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        tel = gcs.wait_telemetry(3.0)
        t0, wall0 = tel.vehicle_time_s, time.monotonic()
        gcs.wait_vehicle_time(t0 + 2.0)
        wall = time.monotonic() - wall0
        assert abs(gcs.vehicle_time_s - fake.now()) < 0.5
        assert fake.state.gcs_heartbeats >= 1
    assert wall < 1.5  # 2 s of a 5x clock


def test_goto_offset_frame_is_sent_once_and_resolved_against_the_start(port):
    with FakeVehicle(port, speed=4.0, start_position=(1.0, 1.0, 2.0)) as fake, \
            GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        assert gcs.arm().accepted and gcs.set_mode(Mode.GUIDED).accepted
        result = goto(gcs, (0.0, 2.0, 1.0), frame=Frame.LOCAL_OFFSET_NED, tolerance_m=0.2, timeout_s=20.0)
        sent = list(fake.state.position_targets)
    assert result.reached and result.target_ned_m == (1.0, 3.0, 3.0)
    assert len(sent) == 1 and sent[0][1].frame == Frame.LOCAL_OFFSET_NED


def test_long_statustext_chunks_are_reassembled(port):
    text = "x" * 60 + " chunked " + "y" * 40
    with FakeVehicle(port) as fake, GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        gcs.take_statustexts()
        fake._text(Severity.INFO, text)
        deadline = time.monotonic() + 2.0
        texts = ()
        while not texts and time.monotonic() < deadline:
            gcs.poll(0.05)
            texts = gcs.take_statustexts()
    assert [t.text for t in texts] == [text] and texts[0].severity_name == "INFO"


def test_goto_refuses_a_frame_it_does_not_resolve_before_waiting_for_the_vehicle(port):
    with GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        start = time.monotonic()
        with pytest.raises(ValueError, match="use LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED or BODY_OFFSET_NED"):
            goto(gcs, (1.0, 0.0, 0.0), frame=Frame.BODY_FRD)
        assert time.monotonic() - start < 0.5


def test_watch_hands_on_statustexts_and_the_requested_number_of_snapshots(port):
    with FakeVehicle(port) as fake, GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        gcs.take_statustexts()
        fake._text(Severity.WARNING, "hello from the fake")
        ticks = list(watch(gcs, interval_s=0.2, count=3))
    snapshots = [t.telemetry for t in ticks if t.telemetry is not None]
    assert len(snapshots) == 3 and all(s.heartbeat.mode is Mode.MANUAL for s in snapshots)
    assert "hello from the fake" in [s.text for t in ticks for s in t.statustexts]


# -- telemetry tracking, message by message ------------------------------------------------------------------

VEHICLE = (1, 1)


def attitude(t_ms: int, roll_rad: float = 0.0):
    return mavlink.MAVLink_attitude_message(t_ms, roll_rad, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_vehicle_time_is_the_latest_time_boot_ms_and_starts_again_after_a_reboot():
    tracker = TelemetryTracker()
    for t_ms, expected_s in ((10_000, 10.0), (9_000, 10.0), (10_500, 10.5), (4_000, 4.0)):
        tracker.update(attitude(t_ms), now_s=0.0, vehicle=VEHICLE)
        assert tracker.vehicle_time_s == expected_s
    assert tracker.timed_at_s == 0.0


def test_euler_attitude_counts_only_while_no_quaternion_is_fresh():
    tracker = TelemetryTracker()
    tracker.update(mavlink.MAVLink_attitude_quaternion_message(1_000, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0] * 4),
                   now_s=0.0, vehicle=VEHICLE)
    tracker.update(attitude(1_200), now_s=0.0, vehicle=VEHICLE)
    assert tracker.snapshot().q == (0.0, 1.0, 0.0, 0.0)
    tracker.update(attitude(1_600), now_s=0.0, vehicle=VEHICLE)
    assert tracker.snapshot().q == pytest.approx((1.0, 0.0, 0.0, 0.0))
