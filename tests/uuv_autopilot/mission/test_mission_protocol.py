"""The mission protocol state machine: every answer of the table in its docstring, then whole transfers on the wire."""

import dataclasses
import math

import pytest

from protocols.ardusub import Frame
from protocols.mission import MissionCmd, MissionResult, MissionState, MissionType
from tests.uuv_autopilot.mission.mission_wire import (
    Link,
    MavproxyDownload,
    MavproxyUpload,
    SpecDownload,
    SpecUpload,
    VehicleEnd,
    fly,
    mav,
)
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.mavlink_messages import Source
from uuv_autopilot.mission.items import Mission, MissionItem, home_item
from uuv_autopilot.mission.messages import (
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
from uuv_autopilot.mission.protocol import (
    AckOut,
    CountOut,
    CurrentOut,
    ItemOut,
    MissionContext,
    MissionProtocol,
    ProtocolSettings,
    RequestOut,
    TransferState,
    current_message,
)

ORIGIN = GlobalOrigin(47.0, 8.0, 400.0)
GCS = Source(0, ("127.0.0.1", 14550), 255, 190, False)
OTHER = Source(1, ("127.0.0.1", 14551), 254, 1, False)
CTX = MissionContext(home=home_item(ORIGIN, (0.0, 0.0, 0.0)), current_seq=1, state=MissionState.NOT_STARTED,
                     auto_running=False)
IN_AUTO = dataclasses.replace(CTX, state=MissionState.ACTIVE, auto_running=True)
REL = int(Frame.GLOBAL_RELATIVE_ALT_INT)


def wp(seq, lat=47.0001, lon=8.0001, alt=-3.0, command=MissionCmd.NAV_WAYPOINT, frame=REL, **params):
    return MissionItem(seq, frame, int(command), x=round(lat * 1e7), y=round(lon * 1e7), z=alt, **params)


HOME = MissionItem(0, int(Frame.GLOBAL), 16, x=470000000, y=80000000, z=400.0)
PLAN = (HOME, wp(1), wp(2, alt=-5.0, param1=4.0), MissionItem(3, 2, int(MissionCmd.DO_CHANGE_SPEED), param2=0.5),
        wp(4, command=MissionCmd.NAV_LAND, alt=0.0))


def count(n, source=GCS, mission_type=0):
    return MissionCount(source, 0.0, 1, 1, n, mission_type)


def item(it, source=GCS, invalid=None):
    return MissionItemIn(source, 0.0, 1, 1, it, False, invalid)


def request(seq, legacy=False, source=GCS, mission_type=0):
    return MissionRequest(source, 0.0, 1, 1, seq, mission_type, legacy)


def upload(protocol, items, source=GCS, now_s=0.0):
    """Answer every request of an upload; the outcomes, in order."""
    outcomes = [protocol.handle(count(len(items), source), now_s, CTX)]
    for it in items:
        outcomes.append(protocol.handle(item(it, source), now_s, CTX))
    return outcomes


def stored(items=PLAN):
    return MissionProtocol(Mission(tuple(items)))


def only(outcome):
    assert len(outcome.messages) == 1, outcome
    return outcome.messages[0]


# ---------------------------------------------------------------- upload


def test_upload_requests_each_item_in_order_then_stores_and_acks_with_the_opaque_id():
    p = MissionProtocol()
    outcomes = upload(p, PLAN)
    requests = [only(o) for o in outcomes[:-1]]
    assert [r.seq for r in requests] == [0, 1, 2, 3, 4] and all(isinstance(r, RequestOut) for r in requests)
    assert all(r.to == GCS and not r.legacy for r in requests)
    last = outcomes[-1]
    ack = only(last)
    assert ack == AckOut(GCS, MissionResult.ACCEPTED, 0, Mission(PLAN).opaque_id) and ack.opaque_id != 0
    assert last.mission == Mission(PLAN) and p.mission == Mission(PLAN)
    assert "Flight plan received" in [t for _, t in last.texts]
    assert p.state is TransferState.IDLE


def test_the_stored_mission_changes_only_when_the_last_item_is_in():
    p = stored()
    p.handle(count(3), 0.0, CTX)
    p.handle(item(HOME), 0.0, CTX)
    p.handle(item(wp(1, alt=-9.0)), 0.0, CTX)
    assert p.mission == Mission(PLAN) and p.state is TransferState.RECEIVING


def test_out_of_order_item_is_answered_with_a_new_request_not_an_error():
    p = MissionProtocol()
    p.handle(count(3), 0.0, CTX)
    out = p.handle(item(wp(2)), 0.1, CTX)
    assert only(out) == RequestOut(GCS, 0, 0) and out.mission is None
    assert p.state is TransferState.RECEIVING


def test_a_repeat_of_the_item_just_stored_is_dropped_without_asking_again():
    p = MissionProtocol()
    p.handle(count(3), 0.0, CTX)
    assert only(p.handle(item(HOME), 0.0, CTX)).seq == 1
    assert p.handle(item(HOME), 0.0, CTX).messages == ()
    assert only(p.handle(item(wp(1)), 0.0, CTX)).seq == 2


def test_an_item_from_another_peer_is_denied_and_the_upload_goes_on():
    p = MissionProtocol()
    p.handle(count(2), 0.0, CTX)
    assert only(p.handle(item(HOME, OTHER), 0.0, CTX)) == AckOut(OTHER, MissionResult.DENIED, 0, 0)
    assert only(p.handle(item(HOME), 0.0, CTX)).seq == 1


def test_another_uploader_is_denied_while_one_runs_but_the_same_peer_may_restart():
    p = MissionProtocol()
    p.handle(count(3), 0.0, CTX)
    assert only(p.handle(count(2, OTHER), 0.0, CTX)).result == MissionResult.DENIED
    restart = only(p.handle(count(2), 0.0, CTX))
    assert restart == RequestOut(GCS, 0, 0)
    assert upload(p, PLAN[:2])[-1].mission == Mission(PLAN[:2])


def test_no_download_while_an_upload_runs():
    p = stored()
    p.handle(count(3, OTHER), 0.0, CTX)
    assert only(p.handle(MissionRequestList(GCS, 0.0, 1, 1, 0), 0.0, CTX)).result == MissionResult.DENIED
    assert only(p.handle(request(1), 0.0, CTX)).result == MissionResult.DENIED


def test_a_count_beyond_the_storage_is_no_space_with_the_limit():
    p = MissionProtocol(settings=ProtocolSettings(max_items=10))
    out = p.handle(count(11), 0.0, CTX)
    assert only(out).result == MissionResult.NO_SPACE and "Only 10 items are supported" in out.texts[0][1]


def test_the_storage_holds_as_many_items_as_ardupilot_sitl():
    # AP_Mission::num_commands_max on a 32 KB storage (SITL): (19684 - 4) / 15; uploads of 1000 items fit
    p = MissionProtocol()
    assert isinstance(only(p.handle(count(1312), 0.0, CTX)), RequestOut)
    out = MissionProtocol().handle(count(1313), 0.0, CTX)
    assert only(out).result == MissionResult.NO_SPACE and "Only 1312 items are supported" in out.texts[0][1]


def test_an_empty_upload_clears_the_mission():
    p = stored()
    out = p.handle(count(0), 0.0, CTX)
    assert only(out) == AckOut(GCS, MissionResult.ACCEPTED, 0, 0) and out.mission == Mission()


@pytest.mark.parametrize("bad,result", [
    (MissionItem(2, int(Frame.GLOBAL_TERRAIN_ALT_INT), 16), MissionResult.UNSUPPORTED_FRAME),
    (MissionItem(2, REL, 31000), MissionResult.UNSUPPORTED),
    (MissionItem(2, REL, 16, param1=math.inf), MissionResult.INVALID_PARAM1),
    (MissionItem(2, 2, int(MissionCmd.DO_JUMP), param1=0.0, param2=1.0), MissionResult.ERROR),
    (MissionItem(2, 2, int(MissionCmd.DO_JUMP), param1=3.0, param2=1.0), MissionResult.ERROR),
])
def test_a_refused_item_ends_the_upload_with_its_result_and_keeps_the_old_mission(bad, result):
    p = stored()
    outcomes = upload(p, (HOME, wp(1), bad))
    assert only(outcomes[-1]).result == result and outcomes[-1].mission is None
    assert p.mission == Mission(PLAN) and p.state is TransferState.IDLE


def test_a_jump_back_into_the_mission_is_accepted():
    jump = MissionItem(2, 2, int(MissionCmd.DO_JUMP), param1=1.0, param2=3.0)
    assert only(upload(MissionProtocol(), (HOME, wp(1), jump))[-1]).result == MissionResult.ACCEPTED


def test_a_float_mission_item_is_scaled_to_the_int_form_and_stored():
    gcs = mav(255, 190)
    floats = gcs.mission_item_encode(1, 1, 1, REL, 16, 0, 1, 2.0, 0.0, 0.0, math.nan, 47.0001, 8.0001, -3.0, 0)
    typed = translate(mav(0, 0).parse_buffer(floats.pack(gcs))[0], GCS, 0.0)
    assert typed.from_float and typed.item.param1 == 2.0 and math.isnan(typed.item.param4)
    # degrees * 1e7, within the float32 resolution the float message carries (4e-6 deg at 47 deg)
    assert abs(typed.item.x - 470001000) <= 40 and abs(typed.item.y - 80001000) <= 10
    p = MissionProtocol()
    p.handle(count(2), 0.0, CTX)
    p.handle(item(HOME), 0.0, CTX)
    assert only(p.handle(typed, 0.0, CTX)).result == MissionResult.ACCEPTED
    assert p.mission.items[1] == typed.item


def test_a_float_position_that_cannot_be_scaled_is_invalid_param5():
    gcs = mav(255, 190)
    floats = gcs.mission_item_encode(1, 1, 1, REL, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, math.inf, 8.0, -3.0, 0)
    typed = translate(mav(0, 0).parse_buffer(floats.pack(gcs))[0], GCS, 0.0)
    p = MissionProtocol()
    p.handle(count(2), 0.0, CTX)
    p.handle(item(HOME), 0.0, CTX)
    assert only(p.handle(typed, 0.0, CTX)).result == MissionResult.INVALID_PARAM5_X


def test_the_request_is_sent_again_after_the_item_timeout_and_the_upload_cancelled_after_the_retries():
    p = MissionProtocol()
    p.handle(count(2), 0.0, CTX)
    assert p.update(0.2).messages == ()
    resent = [p.update(0.25 * k).messages for k in range(1, 6)]
    assert all(len(m) == 1 and m[0].seq == 0 for m in resent)
    gave_up = p.update(1.5)
    assert only(gave_up).result == MissionResult.OPERATION_CANCELLED
    assert "Mission upload timeout" in gave_up.texts[0][1] and p.state is TransferState.IDLE
    assert p.update(3.0) == p.update(4.0) and p.update(3.0).messages == ()


def test_each_item_resets_the_retries():
    p = MissionProtocol()
    p.handle(count(3), 0.0, CTX)
    for k in range(1, 5):
        p.update(0.25 * k)
    p.handle(item(HOME), 1.1, CTX)
    assert [len(p.update(1.1 + 0.25 * k).messages) for k in range(1, 6)] == [1] * 5


def test_the_request_kind_alternates_until_the_peer_answers_one_then_stays():
    p = MissionProtocol()
    assert not only(p.handle(count(3), 0.0, CTX)).legacy  # MISSION_REQUEST_INT first
    assert only(p.update(0.25)).legacy  # no answer: the legacy MISSION_REQUEST
    assert only(p.handle(item(HOME), 0.3, CTX)).legacy  # answered: kept
    assert only(p.update(0.55)).legacy


def test_a_lost_final_ack_is_sent_again_when_the_last_item_comes_again():
    p = MissionProtocol()
    final = only(upload(p, PLAN[:2])[-1])
    assert only(p.handle(item(PLAN[1]), 1.0, CTX)) == final
    assert p.handle(item(PLAN[1], OTHER), 1.0, CTX).messages == ()


def test_an_upload_is_allowed_while_in_auto_as_on_ardupilot():
    p = stored()
    p.handle(count(2), 0.0, IN_AUTO)
    p.handle(item(HOME), 0.0, IN_AUTO)
    out = p.handle(item(wp(1, alt=-7.0)), 0.0, IN_AUTO)
    assert only(out).result == MissionResult.ACCEPTED and out.mission.count == 2


# ---------------------------------------------------------------- partial upload


def test_a_partial_upload_replaces_its_range_and_keeps_the_rest():
    p = stored()
    out = p.handle(MissionWritePartialList(GCS, 0.0, 1, 1, 2, 3, 0), 0.0, CTX)
    assert only(out).seq == 2
    p.handle(item(wp(2, alt=-8.0)), 0.0, CTX)
    done = p.handle(item(MissionItem(3, 2, int(MissionCmd.DO_CHANGE_SPEED), param2=0.2)), 0.0, CTX)
    assert only(done).result == MissionResult.ACCEPTED
    items = done.mission.items
    assert items[:2] == PLAN[:2] and items[4] == PLAN[4]
    assert items[2].z == -8.0 and items[3].param2 == pytest.approx(0.2)


def test_a_partial_upload_may_append_one_item_and_end_minus_one_means_the_last():
    p = stored()
    p.handle(MissionWritePartialList(GCS, 0.0, 1, 1, 5, 5, 0), 0.0, CTX)
    out = p.handle(item(wp(5)), 0.0, CTX)
    assert out.mission.count == 6
    q = stored()
    assert only(q.handle(MissionWritePartialList(GCS, 0.0, 1, 1, 3, -1, 0), 0.0, CTX)).seq == 3
    q.handle(item(PLAN[3]), 0.0, CTX)
    assert only(q.handle(item(PLAN[4]), 0.0, CTX)).result == MissionResult.ACCEPTED


@pytest.mark.parametrize("start,end", [(3, 2), (6, 6), (2, 7), (-1, 2)])
def test_a_partial_range_outside_the_mission_is_an_error_saying_so(start, end):
    out = stored().handle(MissionWritePartialList(GCS, 0.0, 1, 1, start, end, 0), 0.0, CTX)
    assert only(out).result == MissionResult.ERROR and "rejected" in out.texts[0][1]


def test_a_partial_upload_is_denied_while_another_upload_runs():
    p = stored()
    p.handle(count(3, OTHER), 0.0, CTX)
    assert only(p.handle(MissionWritePartialList(GCS, 0.0, 1, 1, 1, 1, 0), 0.0, CTX)).result == MissionResult.DENIED


# ---------------------------------------------------------------- download


def test_request_list_answers_the_count_with_home_and_the_opaque_id():
    out = stored().handle(MissionRequestList(GCS, 0.0, 1, 1, 0), 0.0, CTX)
    assert only(out) == CountOut(GCS, 5, 0, Mission(PLAN).opaque_id)


def test_seq_0_is_the_current_home_and_the_current_item_is_flagged():
    p = stored()
    home = only(p.handle(request(0), 0.0, CTX)).item
    assert (home.x, home.y, home.z) == (CTX.home.x, CTX.home.y, CTX.home.z) and home.current == 0
    assert only(p.handle(request(1), 0.0, CTX)).item.current == 1
    two = only(p.handle(request(2), 0.0, CTX))
    assert two == ItemOut(GCS, PLAN[2]) and two.item.current == 0


def test_the_legacy_mission_request_is_answered_with_mission_item_int():
    assert isinstance(only(stored().handle(request(2, legacy=True), 0.0, CTX)), ItemOut)


def test_home_may_be_read_even_with_no_mission():
    assert only(MissionProtocol().handle(request(0), 0.0, CTX)).item.seq == 0


def test_a_request_past_the_end_gets_the_count_then_invalid_sequence():
    out = stored().handle(request(5), 0.0, CTX)
    assert [type(m) for m in out.messages] == [CountOut, AckOut]
    assert out.messages[0].count == 5 and out.messages[1].result == MissionResult.INVALID_SEQUENCE


def test_repeated_requests_are_answered_each_time():
    p = stored()
    assert [only(p.handle(request(3), t, CTX)).item for t in (0.0, 0.1, 0.2)] == [PLAN[3]] * 3


def test_the_gcs_ack_at_the_end_of_a_download_needs_no_answer():
    assert stored().handle(MissionAckIn(GCS, 0.0, 1, 1, 0, 0), 0.0, CTX).messages == ()


# ---------------------------------------------------------------- clear, set current, types


def test_clear_all_clears_and_acks():
    out = stored().handle(MissionClearAll(GCS, 0.0, 1, 1, 0), 0.0, CTX)
    assert only(out) == AckOut(GCS, MissionResult.ACCEPTED, 0, 0) and out.mission == Mission()


def test_clear_all_is_refused_while_auto_flies_the_mission():
    p = stored()
    out = p.handle(MissionClearAll(GCS, 0.0, 1, 1, 0), 0.0, IN_AUTO)
    assert only(out).result == MissionResult.ERROR and "AUTO" in out.texts[0][1] and out.mission is None
    assert p.mission == Mission(PLAN)


def test_clear_all_of_type_all_clears_the_mission():
    assert stored().handle(MissionClearAll(GCS, 0.0, 1, 1, 255), 0.0, CTX).mission == Mission()


@pytest.mark.parametrize("mission_type", [MissionType.FENCE, MissionType.RALLY, 7])
def test_fence_rally_and_unknown_types_are_answered_unsupported_of_their_type(mission_type):
    p = stored()
    for msg in (count(3, mission_type=mission_type), MissionRequestList(GCS, 0.0, 1, 1, mission_type),
                request(0, mission_type=mission_type), MissionClearAll(GCS, 0.0, 1, 1, mission_type)):
        assert only(p.handle(msg, 0.0, CTX)) == AckOut(GCS, MissionResult.UNSUPPORTED, int(mission_type), 0)
    assert p.mission == Mission(PLAN)


def test_set_current_is_answered_with_mission_current_and_zero_restarts_at_one():
    p = stored()
    out = p.handle(MissionSetCurrent(GCS, 0.0, 1, 1, 3), 0.0, CTX)
    assert only(out) == CurrentOut(3, 4, MissionState.NOT_STARTED, False, Mission(PLAN).opaque_id)
    assert out.set_current == 3
    zero = p.handle(MissionSetCurrent(GCS, 0.0, 1, 1, 0), 0.0, CTX)
    assert only(zero).seq == 0 and zero.set_current == 1


@pytest.mark.parametrize("items,seq,words", [(PLAN, 5, "not in 0..4"), ((HOME,), 1, "no mission")])
def test_set_current_out_of_range_says_why_in_a_statustext(items, seq, words):
    out = stored(items).handle(MissionSetCurrent(GCS, 0.0, 1, 1, seq), 0.0, CTX)
    assert out.messages == () and out.set_current is None and words in out.texts[0][1]


def test_mission_current_counts_the_items_after_home_and_says_when_there_is_no_mission():
    assert current_message(Mission(PLAN), 2, MissionState.ACTIVE, True) == CurrentOut(
        2, 4, MissionState.ACTIVE, True, Mission(PLAN).opaque_id)
    assert current_message(Mission(), 0, MissionState.NOT_STARTED, False).state is MissionState.NO_MISSION
    empty = current_message(Mission(), 1, MissionState.NOT_STARTED, False)
    assert (empty.seq, empty.total, empty.state) == (0, 0, MissionState.NO_MISSION)


def test_opaque_id_changes_with_the_mission():
    p = MissionProtocol()
    first = only(upload(p, PLAN)[-1]).opaque_id
    count_id = only(p.handle(MissionRequestList(GCS, 0.0, 1, 1, 0), 0.0, CTX)).opaque_id
    second = only(upload(p, PLAN[:3])[-1]).opaque_id
    assert first == count_id and second not in (0, first)
    assert only(p.handle(MissionClearAll(GCS, 0.0, 1, 1, 0), 0.0, CTX)).opaque_id == 0


# ---------------------------------------------------------------- whole transfers on the wire


def test_a_mavproxy_style_upload_completes_answering_only_the_legacy_request():
    vehicle = VehicleEnd(MissionProtocol(), CTX)
    client = MavproxyUpload(PLAN)
    took = fly(vehicle, client, Link(), 10.0)
    assert client.ack == MissionResult.ACCEPTED and vehicle.missions == [Mission(PLAN)]
    assert took < 0.25 + 0.5  # one item timeout to find the request MAVProxy answers


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_mavproxy_style_upload_survives_a_lossy_link_on_the_vehicles_re_requests(seed):
    vehicle = VehicleEnd(MissionProtocol(), CTX)
    client = MavproxyUpload(PLAN)
    link = Link(loss=0.2, seed=seed)
    fly(vehicle, client, link, 30.0)
    assert link.dropped > 0
    assert vehicle.missions[-1:] == [Mission(PLAN)]


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_a_spec_client_upload_with_its_own_retries_survives_a_lossy_link(seed):
    vehicle = VehicleEnd(MissionProtocol(), CTX)
    client = SpecUpload(PLAN)
    link = Link(loss=0.25, seed=seed)
    fly(vehicle, client, link, 60.0)
    assert link.dropped > 0 and vehicle.missions[-1:] == [Mission(PLAN)]
    assert not client.failed or client.ack is None  # a lost final ACK is the client's to give up on


@pytest.mark.parametrize("client_type", [SpecDownload, MavproxyDownload])
@pytest.mark.parametrize("seed", [7, 8])
def test_downloads_over_a_lossy_link_return_the_stored_mission(client_type, seed):
    vehicle = VehicleEnd(stored(), CTX)
    client = client_type()
    link = Link(loss=0.25, seed=seed)
    fly(vehicle, client, link, 60.0)
    assert client.done and not getattr(client, "failed", False)
    got = [client.items[s] for s in range(client.count)]
    assert [(m.seq, m.frame, m.command, m.x, m.y, m.z) for m in got[1:]] == [
        (i.seq, i.frame, i.command, i.x, i.y, i.z) for i in PLAN[1:]]
    assert (got[0].x, got[0].y) == (CTX.home.x, CTX.home.y)


def test_an_upload_then_a_download_gives_back_every_field():
    vehicle = VehicleEnd(MissionProtocol(), CTX)
    fly(vehicle, SpecUpload(PLAN), Link(), 5.0)
    client = SpecDownload()
    fly(vehicle, client, Link(), 5.0)
    fields = ("seq", "frame", "command", "autocontinue", "param1", "param2", "param3", "param4", "x", "y", "z")
    for seq in range(1, len(PLAN)):
        got = client.items[seq]
        assert [getattr(got, f) for f in fields] == [getattr(PLAN[seq], f) for f in fields]
