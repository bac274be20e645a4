"""GroundStation: several real UDP links, protocol answers, broadcast vs reply, telemetry streams."""

import time

import pytest

from protocols.ardusub import Mode, MsgId, Severity
from tests.uuv_autopilot.gcs_harness import Client
from uuv_autopilot.gnc.attitude import from_euler
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.mavlink_gcs import GroundStation
from uuv_autopilot.mavlink_messages import CommandLong, Heartbeat
from uuv_autopilot.params import ParamStore
from uuv_autopilot.telemetry import EscTelemetry, StatusSnapshot, TelemetryFrame, VehicleSnapshot, encode_command_ack

STATUS = StatusSnapshot(armed=False, mode=Mode.MANUAL, failsafe_active=False, state_healthy=True, escs_healthy=True)
VEHICLE = VehicleSnapshot(1.0, (1.0, 2.0, 3.0), from_euler(0.0, 0.0, 1.0), (0.5, 0.0, 0.0), (0.0, 0.0, 0.1))


@pytest.fixture
def gcs():
    """A GroundStation with a udpout link to client `out` and a udpin link that client `inn` talks to."""
    out, inn = Client(), Client(system_id=254)
    gs = GroundStation([f"udpout:127.0.0.1:{out.address[1]}", "udpin:127.0.0.1:0"], ParamStore(), 0.0)
    inn.send(inn.mav.heartbeat_encode(6, 8, 0, 0, 0), gs.links[1].local_address)
    first = poll(gs, lambda g: g)
    assert isinstance(first[0], Heartbeat) and first[0].source.link == 1
    try:
        yield gs, out, inn
    finally:
        gs.close()
        out.close()
        inn.close()


def poll(gs, predicate, timeout_s=2.0):
    got = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not predicate(got):
        got += gs.poll(time.monotonic())
        time.sleep(0.002)
    return got


def collect(gs, client, predicate, timeout_s=2.0):
    got = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not predicate(got):
        gs.poll(time.monotonic())
        got += client.receive(0.005)
    return got


def of_type(msgs, name):
    return [m for m in msgs if m.get_type() == name]


def test_param_set_is_echoed_on_every_link_and_refusal_explained(gcs):
    gs, out, inn = gcs
    inn.send(inn.mav.param_set_encode(1, 1, b"UUV_KD_Y", 7.0, 9), gs.links[1].local_address)
    a = collect(gs, inn, lambda g: of_type(g, "PARAM_VALUE"))
    b = out.receive(0.2)
    assert [(m.param_id, m.param_value) for m in of_type(a, "PARAM_VALUE")] == [("UUV_KD_Y", 7.0)]
    assert [(m.param_id, m.param_value) for m in of_type(b, "PARAM_VALUE")] == [("UUV_KD_Y", 7.0)]
    inn.send(inn.mav.param_set_encode(1, 1, b"FS_GCS_ENABLE", 8.0, 2), gs.links[1].local_address)
    got = collect(gs, inn, lambda g: of_type(g, "STATUSTEXT") and of_type(g, "PARAM_VALUE"))
    assert of_type(got, "PARAM_VALUE")[0].param_value == 2.0
    assert of_type(got, "STATUSTEXT")[0].text == "FS_GCS_ENABLE 8 outside 0..4"


def test_param_list_goes_to_the_requesting_link_only(gcs):
    gs, out, inn = gcs
    inn.send(inn.mav.param_request_list_encode(1, 1), gs.links[1].local_address)
    got = collect(gs, inn, lambda g: len(of_type(g, "PARAM_VALUE")) >= gs.store.count)
    assert sorted(m.param_index for m in of_type(got, "PARAM_VALUE")) == list(range(gs.store.count))
    assert of_type(out.receive(0.1), "PARAM_VALUE") == []


def test_timesync_is_answered_and_not_passed_on(gcs):
    gs, out, inn = gcs
    inn.send(inn.mav.timesync_encode(0, 777), gs.links[1].local_address)
    got = collect(gs, inn, lambda g: of_type(g, "TIMESYNC"))
    assert of_type(got, "TIMESYNC")[0].ts1 == 777 and of_type(got, "TIMESYNC")[0].tc1 > 0


def test_request_data_stream_changes_only_that_links_rates(gcs):
    gs, out, inn = gcs
    inn.send(inn.mav.request_data_stream_encode(1, 1, 10, 50, 1), gs.links[1].local_address)
    poll(gs, lambda g: gs.store.get("SR1_EXTRA1") == 50, 1.0)
    assert gs.store.get("SR1_EXTRA1") == 50 and gs.store.get("SR0_EXTRA1") == 10 and not gs.store.dirty
    assert gs.schedulers[1].interval_s(MsgId.ATTITUDE) == pytest.approx(0.02)


def test_commands_come_back_to_the_loop_and_replies_use_the_source_link(gcs):
    gs, out, inn = gcs
    inn.send(inn.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), gs.links[1].local_address)
    (cmd,) = poll(gs, lambda g: g)
    assert isinstance(cmd, CommandLong)
    gs.reply(cmd.source, lambda mav: encode_command_ack(mav, cmd.command, 0, cmd.source.system, cmd.source.component))
    assert [(m.command, m.target_system) for m in of_type(inn.receive(0.2), "COMMAND_ACK")] == [(400, 254)]
    assert of_type(out.receive(0.1), "COMMAND_ACK") == []


def test_sysid_change_applies_to_every_link(gcs):
    gs, out, inn = gcs
    gs.store.set("SYSID_THISMAV", 3)
    gs.statustext(Severity.INFO, "hello")
    assert {m.get_srcSystem() for m in out.receive(0.2) + inn.receive(0.2)} == {3}


def test_long_statustext_chunks_share_a_fresh_id(gcs):
    gs, out, _ = gcs
    gs.statustext(Severity.WARNING, "a" * 60)
    gs.statustext(Severity.WARNING, "b" * 60)
    texts = of_type(out.receive(0.2), "STATUSTEXT")
    assert [(m.id, m.chunk_seq) for m in texts] == [(1, 0), (1, 1), (2, 0), (2, 1)]


def test_telemetry_sends_what_is_due_and_skips_what_is_unknown(gcs):
    gs, out, _ = gcs
    bare = TelemetryFrame(0.0, 1.7e9, STATUS)
    gs.send_telemetry(0.0, bare)
    names = {m.get_type() for m in out.receive(0.2)}
    assert names == {"HEARTBEAT", "SYS_STATUS", "SYSTEM_TIME"}
    full = TelemetryFrame(0.5, 1.7e9, STATUS, vehicle=VEHICLE, outputs=(0.1,) * 6,
                          escs=tuple(EscTelemetry(100.0, 16.0, 1.0, 25.0) for _ in range(6)),
                          named_values=(("V", 0.5),), origin=GlobalOrigin(47.0, 8.0, 0.0))
    gs.send_telemetry(0.5, full)
    names = [m.get_type() for m in out.receive(0.2)]
    for name in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD",
                 "SERVO_OUTPUT_RAW", "ESC_TELEMETRY_1_TO_4", "ESC_TELEMETRY_5_TO_8", "NAMED_VALUE_FLOAT"):
        assert names.count(name) == 1, name
    assert "HEARTBEAT" not in names  # 1 Hz: not due again after 0.5 s
    gs.schedulers[0].request(MsgId.AUTOPILOT_VERSION)
    gs.send_telemetry(0.51, full)
    assert [m.get_type() for m in out.receive(0.2)] == ["AUTOPILOT_VERSION"]


def test_link_count_is_checked_and_stats_sum_over_links(gcs):
    with pytest.raises(ValueError, match="1..4 GCS links"):
        GroundStation([], ParamStore(), 0.0)
    gs, out, _ = gcs
    out.send(out.mav.heartbeat_encode(6, 8, 0, 0, 0), gs.links[0].local_address)
    poll(gs, lambda g: g)
    assert gs.stats.received == 2 and [lk.stats.received for lk in gs.links] == [1, 1]
