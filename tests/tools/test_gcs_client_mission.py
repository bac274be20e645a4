"""The ground station's mission protocol (tools.gcs_client.mission) against the autopilot's own MissionProtocol on
real UDP sockets (fake_mission_vehicle), with requests, items and ACKs lost on purpose."""

from __future__ import annotations

import dataclasses
import math
import time

import pytest
from fake_mission_vehicle import FakeMissionVehicle

from protocols.mission import MissionResult
from tools.gcs_client import GcsClient, NoVehicleError
from tools.gcs_client import mission as gm
from tools.stack import free_udp_port as free_port
from uuv_autopilot.mission.items import Mission, MissionItem

HOME = MissionItem(0, 0, 16, x=634540000, y=103760000, z=0.0)


def waypoints(n: int) -> Mission:
    return Mission((HOME,) + tuple(MissionItem(i, 6, 16, param1=1.0, x=634540000 + 90 * i, y=103760000, z=-2.0)
                                   for i in range(1, n)))


@pytest.fixture
def port() -> int:
    return free_port()


def client(port: int, reply_timeout_s: float = 0.3, retries: int = 3) -> GcsClient:
    """A ground station; 1 s timeouts where the vehicle's own 0.25 s re-request must come first."""
    gcs = GcsClient(f"udpin:127.0.0.1:{port}", reply_timeout_s=reply_timeout_s, retries=retries)
    gcs.wait_heartbeat(3.0)
    return gcs


def test_an_upload_answers_every_request_and_the_vehicle_stores_the_items_as_sent(port):
    mission = waypoints(20)
    with FakeMissionVehicle(port) as fake, client(port, 1.0) as gcs:
        transfer = gm.upload(gcs, mission)
        assert fake.mission == mission
    assert (transfer.operation, transfer.items, transfer.answered, transfer.repeats) == ("upload", 20, 20, 0)
    assert [s.text for s in transfer.statustexts] == ["Flight plan received"]


def test_a_lost_first_request_is_asked_again_as_the_legacy_mission_request_and_answered_with_the_item(port):
    mission = waypoints(6)
    # the vehicle asks again after 0.25 s, switching kinds until the peer answers one: before our 1 s timeout
    with FakeMissionVehicle(port, drop_out=(("MISSION_REQUEST_INT", 0),)) as fake, client(port, 1.0) as gcs:
        gm.upload(gcs, mission)
        assert fake.mission == mission
    assert fake.sent[:2] == [("MISSION_REQUEST", 0), ("MISSION_REQUEST", 1)]  # the kind answered is kept
    assert fake.received.count(("MissionCount", None)) == 1


def test_a_lost_later_request_is_asked_again_and_answered_once(port):
    mission = waypoints(6)
    with FakeMissionVehicle(port, drop_out=(("MISSION_REQUEST_INT", 3),)) as fake, client(port, 1.0) as gcs:
        transfer = gm.upload(gcs, mission)
        assert fake.mission == mission
    assert fake.received.count(("MISSION_ITEM_INT", 3)) == 1 and transfer.repeats == 0


def test_a_lost_item_is_sent_again_when_the_vehicle_asks_again(port):
    mission = waypoints(6)
    with FakeMissionVehicle(port, drop_in=(("MISSION_ITEM_INT", 2),)) as fake, client(port, 1.0) as gcs:
        transfer = gm.upload(gcs, mission)
        assert fake.mission == mission
    assert transfer.repeats == 1 and transfer.answered == 7


def test_a_lost_ack_is_had_again_by_sending_the_last_item_again(port):
    mission = waypoints(4)
    with FakeMissionVehicle(port, drop_out=(("MISSION_ACK", None),)) as fake, client(port) as gcs:
        transfer = gm.upload(gcs, mission)
        assert fake.mission == mission
    assert fake.received.count(("MISSION_ITEM_INT", 3)) == 2 and transfer.repeats == 1


def test_a_refused_item_names_the_mav_mission_result_and_the_item_and_nothing_is_stored(port):
    bad = waypoints(5)
    bad = Mission(bad.items[:2] + (dataclasses.replace(bad.items[2], param1=math.inf),) + bad.items[3:])
    with FakeMissionVehicle(port) as fake, client(port) as gcs:
        with pytest.raises(gm.MissionRefused) as refused:
            gm.upload(gcs, bad)
        assert fake.mission == Mission()
    assert refused.value.result == MissionResult.INVALID_PARAM1
    assert str(refused.value) == ("mission upload refused: MAV_MISSION_INVALID_PARAM1 at item 2: MAV_CMD_NAV_WAYPOINT"
                                  " (the vehicle gave no STATUSTEXT reason)")


def test_too_many_items_is_refused_with_the_vehicles_statustext_reason(port):
    with FakeMissionVehicle(port, max_items=5), client(port) as gcs:
        with pytest.raises(gm.MissionRefused, match="MAV_MISSION_NO_SPACE at MISSION_COUNT: Only 5 items are"):
            gm.upload(gcs, waypoints(8))


def test_a_vehicle_that_never_answers_fails_after_the_retries_having_sent_the_count_each_time(port):
    with FakeMissionVehicle(port, silent=True) as fake, client(port, reply_timeout_s=0.2, retries=2) as gcs:
        with pytest.raises(NoVehicleError, match=r"no MISSION_REQUEST after 3 tries \(0.2 s each\)"):
            gm.upload(gcs, waypoints(3))
    assert fake.received.count(("MissionCount", None)) == 3


def test_download_gives_the_stored_items_after_the_vehicles_home_and_acknowledges(port):
    stored = waypoints(6)
    with FakeMissionVehicle(port, mission=stored, drop_out=(("MISSION_ITEM_INT", 4),)) as fake, client(port) as gcs:
        got, transfer = gm.download(gcs)
        deadline = time.monotonic() + 3.0
        while fake.received[-1] != ("MissionAckIn", None) and time.monotonic() < deadline:
            time.sleep(0.01)
    assert [dataclasses.replace(it, current=0) for it in got.items[1:]] == list(stored.items[1:])
    assert got.items[0].x == 0  # seq 0 is the vehicle's home: it has no global origin here
    assert (transfer.items, transfer.repeats) == (6, 1)
    assert fake.received[-1] == ("MissionAckIn", None)


def test_clear_empties_the_vehicles_mission(port):
    with FakeMissionVehicle(port, mission=waypoints(4)) as fake, client(port) as gcs:
        transfer = gm.clear(gcs)
        assert fake.mission == Mission()
        got, _ = gm.download(gcs)
    assert transfer.operation == "clear" and got.count == 0


def test_set_current_is_confirmed_by_mission_current_and_a_refusal_carries_the_vehicles_reason(port):
    with FakeMissionVehicle(port, mission=waypoints(4)), client(port) as gcs:
        assert gm.set_current(gcs, 2) == 2
        with pytest.raises(gm.MissionRefused, match=r"set current refused: item 9: Set current: item 9 not in 0\.\.3"):
            gm.set_current(gcs, 9)


def test_item_lines_show_the_command_frame_params_and_position_as_a_person_reads_them():
    assert gm.item_line(waypoints(2).items[1]) == (
        "   1 NAV_WAYPOINT           GLOBAL_RELATIVE_ALT_INT  p 1 0 0 0  lat 63.4540090 lon 10.3760000 alt -2.00 m")
    assert gm.item_line(MissionItem(3, 1, 19, param1=5.0, x=125000, y=-32500, z=8.0)).endswith(
        "p 5 0 0 0  N 12.50 E -3.25 D 8.00 m")
    assert gm.result_name(13) == "MAV_MISSION_INVALID_SEQUENCE" and gm.result_name(99) == "MAV_MISSION_RESULT 99"
