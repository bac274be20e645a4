"""Inbound mission messages from real pymavlink bytes, and the outbound encoders parsed back by pymavlink."""

import math

import pytest  # noqa: E402
from pymavlink.dialects.v10 import ardupilotmega as mavlink1  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from protocols.errors import ProtocolError  # noqa: E402
from protocols.mission import MissionResult, MissionState  # noqa: E402
from uuv_autopilot.mavlink_messages import Source, addressed_to  # noqa: E402
from uuv_autopilot.mission.encode import encode, encode_mission_item_reached  # noqa: E402
from uuv_autopilot.mission.items import MissionItem  # noqa: E402
from uuv_autopilot.mission.messages import (  # noqa: E402
    MissionAckIn,
    MissionClearAll,
    MissionCount,
    MissionItemIn,
    MissionRequest,
    MissionRequestList,
    MissionSetCurrent,
    MissionWritePartialList,
    translate,
)
from uuv_autopilot.mission.protocol import AckOut, CountOut, CurrentOut, ItemOut, RequestOut  # noqa: E402

SRC = Source(0, ("127.0.0.1", 14550), 255, 190, False)
GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
VEHICLE = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def over_the_wire(msg, sender=GCS):
    """msg packed by the sender and parsed back by a fresh pymavlink parser."""
    return mavlink.MAVLink(None).parse_buffer(msg.pack(sender))[0]


def inbound(msg):
    return translate(over_the_wire(msg), SRC, 3.5)


@pytest.mark.parametrize("msg,expected", [
    (GCS.mission_count_encode(1, 1, 7, 0), MissionCount(SRC, 3.5, 1, 1, 7, 0)),
    (GCS.mission_request_list_encode(1, 0, 0), MissionRequestList(SRC, 3.5, 1, 0, 0)),
    (GCS.mission_request_int_encode(1, 1, 4, 0), MissionRequest(SRC, 3.5, 1, 1, 4, 0, False)),
    (GCS.mission_request_encode(1, 1, 4, 0), MissionRequest(SRC, 3.5, 1, 1, 4, 0, True)),
    (GCS.mission_ack_encode(1, 1, 0, 0), MissionAckIn(SRC, 3.5, 1, 1, 0, 0)),
    (GCS.mission_clear_all_encode(1, 1, 255), MissionClearAll(SRC, 3.5, 1, 1, 255)),
    (GCS.mission_set_current_encode(1, 1, 3), MissionSetCurrent(SRC, 3.5, 1, 1, 3)),
    (GCS.mission_write_partial_list_encode(1, 1, 2, -1, 0), MissionWritePartialList(SRC, 3.5, 1, 1, 2, -1, 0)),
])
def test_each_mission_message_translates_to_its_typed_form(msg, expected):
    assert inbound(msg) == expected


def test_mission_item_int_translates_field_by_field():
    msg = GCS.mission_item_int_encode(1, 1, 2, 6, 16, 0, 1, 1.5, 2.0, 0.0, math.nan, 470001234, 80004321, -3.0, 0)
    typed = inbound(msg)
    assert isinstance(typed, MissionItemIn) and not typed.from_float and typed.invalid is None
    it = typed.item
    assert (it.seq, it.frame, it.command, it.param1, it.x, it.y, it.z) == (2, 6, 16, 1.5, 470001234, 80004321, -3.0)
    assert math.isnan(it.param4)


def test_a_float_local_ned_item_is_scaled_by_1e4():
    msg = GCS.mission_item_encode(1, 1, 1, 1, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 12.5, -3.25, 4.0, 0)
    assert (inbound(msg).item.x, inbound(msg).item.y) == (125000, -32500)


def test_a_mavlink1_message_without_mission_type_means_mission():
    v1 = mavlink1.MAVLink(None, srcSystem=255, srcComponent=190)
    packed = v1.mission_count_encode(1, 1, 3).pack(v1)
    parsed = mavlink.MAVLink(None).parse_buffer(packed)[0]
    assert translate(parsed, SRC, 0.0) == MissionCount(SRC, 0.0, 1, 1, 3, 0)


def test_other_messages_are_not_ours():
    assert inbound(GCS.heartbeat_encode(6, 8, 0, 0, 0, 3)) is None


def test_a_field_outside_its_wire_type_is_a_protocol_error():
    bad = mavlink.MAVLink_mission_item_int_message(1, 1, 70000, 6, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0, 0)
    with pytest.raises(ProtocolError, match="seq"):
        translate(bad, SRC, 0.0)


def test_the_messages_route_by_their_target_like_the_others():
    assert addressed_to(inbound(GCS.mission_count_encode(1, 1, 7, 0)), 1, 1)
    assert not addressed_to(inbound(GCS.mission_count_encode(2, 1, 7, 0)), 1, 1)


ITEM = MissionItem(3, 6, 16, current=1, param1=2.0, x=470001234, y=80004321, z=-3.0)


@pytest.mark.parametrize("out,name,fields", [
    (CountOut(SRC, 5, 0, 1234), "MISSION_COUNT", dict(target_system=255, target_component=190, count=5)),
    (ItemOut(SRC, ITEM), "MISSION_ITEM_INT", dict(seq=3, frame=6, command=16, current=1, x=470001234, z=-3.0)),
    (RequestOut(SRC, 4, 0), "MISSION_REQUEST_INT", dict(target_system=255, seq=4)),
    (RequestOut(SRC, 4, 0, legacy=True), "MISSION_REQUEST", dict(target_component=190, seq=4)),
    (AckOut(SRC, MissionResult.INVALID_SEQUENCE, 0, 99), "MISSION_ACK", dict(type=13, mission_type=0)),
    (CurrentOut(2, 4, MissionState.ACTIVE, True, 99), "MISSION_CURRENT",
     dict(seq=2, total=4, mission_state=3, mission_mode=1)),
])
def test_every_outbound_message_is_parsed_back_by_pymavlink(out, name, fields):
    parsed = over_the_wire(encode(VEHICLE, out), VEHICLE)
    assert parsed.get_type() == name
    assert {k: getattr(parsed, k) for k in fields} == fields


def test_mission_item_reached_carries_the_seq():
    parsed = over_the_wire(encode_mission_item_reached(VEHICLE, 6), VEHICLE)
    assert parsed.get_type() == "MISSION_ITEM_REACHED" and parsed.seq == 6


class OpaqueIdDialect:
    """The three encoders as a dialect with MAVLink 2's opaque_id / mission_id fields has them (pymavlink
    2.4.50 has none): they record what they are given."""

    def mission_count_encode(self, target_system, target_component, count, mission_type=0, opaque_id=0):
        return ("count", opaque_id)

    def mission_ack_encode(self, target_system, target_component, type, mission_type=0, opaque_id=0):
        return ("ack", opaque_id)

    def mission_current_encode(self, seq, total=0, mission_state=0, mission_mode=0, mission_id=0, fence_id=0,
                               rally_points_id=0):
        return ("current", mission_id)


def test_the_opaque_id_goes_out_where_the_dialect_has_the_field():
    d = OpaqueIdDialect()
    assert encode(d, CountOut(SRC, 5, 0, 77)) == ("count", 77)
    assert encode(d, AckOut(SRC, MissionResult.ACCEPTED, 0, 78)) == ("ack", 78)
    assert encode(d, CurrentOut(1, 4, MissionState.ACTIVE, True, 79)) == ("current", 79)
