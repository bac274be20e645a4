"""Autopilot CAN link with stepped time on an in-process virtual bus."""

import itertools

import can
import pytest

from protocols.canbus import CanPort
from protocols.dronecan import Decoder, message_frames, service_frames
from protocols.dronecan_messages import (
    EscStatus,
    GetNodeInfoRequest,
    GetNodeInfoResponse,
    NodeHealth,
    NodeMode,
    NodeStatus,
)
from tests.protocols.dronecan_oracle import decode_frames
from uuv_autopilot.can_link import CanLink, EscLinkState

_channels = itertools.count()


@pytest.fixture
def pair():
    """(link bus, observer port) on a fresh virtual channel."""
    channel = f"link-test-{next(_channels)}"
    link_bus = can.Bus(interface="virtual", channel=channel)
    observer = can.Bus(interface="virtual", channel=channel)
    yield link_bus, CanPort(observer)
    link_bus.shutdown()
    observer.shutdown()


def drain(port: CanPort) -> list[tuple[int, bytes]]:
    frames = []
    while (frame := port.receive()) is not None:
        frames.append((frame.can_id, frame.data))
    return frames


def raw_link(bus, esc_count, **kwargs) -> CanLink:
    """A link without thruster outputs: it sends int14 values as given (send_command)."""
    return CanLink(bus, outputs=(), esc_count=esc_count, **kwargs)


def esc_status(index, rpm=1000, node=None, tid=0):
    status = EscStatus(2, 15.5, 3.25, 310.0, rpm, 40, index)
    return message_frames(status, source_node_id=node or 20 + index, transfer_id=tid, priority=16)


def node_status(node, mode=NodeMode.OPERATIONAL, health=NodeHealth.OK, tid=0):
    return message_frames(NodeStatus(5, health, mode), source_node_id=node, transfer_id=tid, priority=24)


def test_raw_commands_decode_with_dronecan_and_transfer_ids_wrap(pair):
    bus, observer = pair
    link = raw_link(bus, 8)
    values = (8191, -8191, 0, 1, -1, 4000, -4000, 17)
    for k in range(40):
        link.send_command(values, 0.01 * k)
    result = decode_frames(drain(observer))
    assert result.invalid == 0 and result.incomplete == 0
    commands = result.of_type("uavcan.equipment.esc.RawCommand")
    assert len(commands) == 40
    assert all(tuple(t.payload.cmd) == values and t.source_node_id == 10 and t.priority == 8 for t in commands)
    assert [t.transfer_id for t in commands] == [k % 32 for k in range(40)]
    assert all(t.frame_count == 3 for t in commands)
    assert link.last_values == values


def test_zero_command_while_disarmed(pair):
    bus, observer = pair
    raw_link(bus, 6).send_zero(0.0)
    (t,) = decode_frames(drain(observer)).transfers
    assert tuple(t.payload.cmd) == (0,) * 6


def test_send_command_needs_one_value_per_esc(pair):
    link = raw_link(pair[0], 8)
    with pytest.raises(ValueError, match="8 values"):
        link.send_command([0] * 7, 0.0)
    with pytest.raises(ValueError):
        link.send_command([9000] + [0] * 7, 0.0)


class _Curve:
    def __init__(self, max_thrust_n: float) -> None:
        self.max_thrust_n = max_thrust_n

    def command_from_thrust(self, thrust_n: float) -> float:
        return thrust_n / self.max_thrust_n


def thrust_link(bus) -> CanLink:
    """Three thrusters (vehicle-file order) on ESC indices 3, 0 and 1 of four; index 2 is unused."""
    return CanLink(bus, outputs=((3, _Curve(50.0)), (0, _Curve(50.0)), (1, _Curve(100.0))), esc_count=4)


def test_thrust_goes_through_each_curve_to_its_esc_index_and_unused_indices_stay_zero(pair):
    bus, observer = pair
    link = thrust_link(bus)
    link.send_thrust([25.0, -50.0, 25.0], frozenset(), 0.0)
    (t,) = decode_frames(drain(observer)).transfers
    assert tuple(t.payload.cmd) == (-8191, 2048, 0, 4096) == link.last_values


def test_failed_thrusters_get_zero_whatever_their_demand(pair):
    bus, observer = pair
    thrust_link(bus).send_thrust([25.0, float("nan"), 25.0], frozenset({1}), 0.0)
    (t,) = decode_frames(drain(observer)).transfers
    assert tuple(t.payload.cmd) == (0, 2048, 0, 4096)


def test_resend_repeats_the_last_values_as_a_new_transfer(pair):
    bus, observer = pair
    link = thrust_link(bus)
    link.send_thrust([10.0, 20.0, 30.0], frozenset(), 0.0)
    link.resend(0.01)
    first, again = decode_frames(drain(observer)).transfers
    assert tuple(first.payload.cmd) == tuple(again.payload.cmd) == link.last_values
    assert (first.transfer_id, again.transfer_id) == (0, 1)


def test_last_values_are_zero_before_anything_is_sent_and_after_send_zero(pair):
    link = thrust_link(pair[0])
    assert link.last_values == (0, 0, 0, 0)
    link.send_thrust([10.0, 20.0, 30.0], frozenset(), 0.0)
    link.send_zero(0.01)
    assert link.last_values == (0, 0, 0, 0)


def test_send_thrust_needs_one_thrust_per_thruster(pair):
    with pytest.raises(ValueError, match="one thrust per thruster \\(3"):
        thrust_link(pair[0]).send_thrust([1.0, 2.0], frozenset(), 0.0)


def test_node_status_is_published_at_1_hz_with_uptime(pair):
    bus, observer = pair
    link = raw_link(bus, 1)
    for k in range(51):
        link.poll(100.0 + 0.1 * k)
    statuses = decode_frames(drain(observer)).of_type("uavcan.protocol.NodeStatus")
    assert [t.payload.uptime_sec for t in statuses] == [0, 1, 2, 3, 4, 5]
    assert all(t.payload.mode == 0 and t.payload.health == 0 and t.source_node_id == 10 for t in statuses)


def test_node_status_does_not_burst_after_a_long_pause(pair):
    bus, observer = pair
    link = raw_link(bus, 1)
    link.poll(0.0)
    link.poll(10.0)
    link.poll(10.5)
    link.poll(11.0)
    assert len(decode_frames(drain(observer)).transfers) == 3


def test_answers_get_node_info(pair):
    bus, observer = pair
    link = raw_link(bus, 1, node_name="org.uuv.test")
    observer.send(service_frames(GetNodeInfoRequest(), source_node_id=100, destination_node_id=10, transfer_id=9,
                                 priority=30))
    link.poll(2.0)
    decoder = Decoder(local_node_ids=[100])
    got = [r for f in drain(observer) if (r := decoder.push(*f, 0.0)) is not None]
    (response,) = [r for r in got if isinstance(r.message, GetNodeInfoResponse)]
    assert response.message.name == "org.uuv.test" and response.transfer.transfer_id == 9
    assert response.transfer.priority == 30 and response.transfer.destination_node_id == 100


def test_get_node_info_for_another_node_is_not_answered(pair):
    bus, observer = pair
    link = raw_link(bus, 1)
    link.poll(0.0)
    drain(observer)
    observer.send(service_frames(GetNodeInfoRequest(), source_node_id=100, destination_node_id=20, transfer_id=1,
                                 priority=30))
    link.poll(0.1)
    assert drain(observer) == []


def test_esc_state_tracks_status_and_node_status(pair):
    bus, observer = pair
    link = raw_link(bus, 2)
    assert link.esc(0, 0.0).state is EscLinkState.UNSEEN
    observer.send(node_status(20, health=NodeHealth.WARNING))
    observer.send(esc_status(0, rpm=-1234))
    link.poll(0.0)
    s = link.esc(0, 0.1)
    assert (s.state, s.node_id, s.rpm, s.voltage_v, s.current_a, s.temperature_k) == (
        EscLinkState.ALIVE, 20, -1234, 15.5, 3.25, 310.0
    )
    assert (s.error_count, s.power_rating_pct, s.health, s.mode) == (2, 40, NodeHealth.WARNING, NodeMode.OPERATIONAL)
    assert s.alive and s.last_status_s == 0.0 and s.last_node_status_s == 0.0
    assert link.lost_escs(0.1) == (1,)  # never seen


def test_esc_lost_after_status_silence(pair):
    bus, observer = pair
    link = raw_link(bus, 1, status_timeout_s=0.5)
    observer.send(node_status(20))
    observer.send(esc_status(0))
    link.poll(0.0)
    link.poll(0.5)
    assert link.esc(0, 0.5).state is EscLinkState.ALIVE
    link.poll(0.51)
    assert link.esc(0, 0.51).state is EscLinkState.LOST and link.lost_escs(0.51) == (0,)
    observer.send(esc_status(0, tid=1))
    link.poll(0.6)
    assert link.esc(0, 0.6).state is EscLinkState.ALIVE


def test_esc_lost_after_3_s_without_node_status(pair):
    bus, observer = pair
    link = raw_link(bus, 1)
    observer.send(node_status(20))
    for k in range(40):
        observer.send(esc_status(0, tid=k % 32))
        if k in (10, 20):
            observer.send(node_status(20, tid=k // 10))
        link.poll(0.1 * k)
    # the last NodeStatus came at t = 2.0 s: online until 5.0 s
    assert link.esc(0, 3.9).state is EscLinkState.ALIVE
    observer.send(esc_status(0, tid=9))
    link.poll(5.0)
    assert link.esc(0, 5.0).state is EscLinkState.ALIVE
    observer.send(esc_status(0, tid=10))
    link.poll(5.01)
    assert link.esc(0, 5.01).state is EscLinkState.LOST


def test_esc_that_never_sends_node_status_goes_offline_after_3_s(pair):
    bus, observer = pair
    link = raw_link(bus, 1)
    for k in range(32):
        observer.send(esc_status(0, tid=k))
        link.poll(0.1 * k)
    assert link.esc(0, 3.0).state is EscLinkState.ALIVE
    assert link.esc(0, 3.1).state is EscLinkState.LOST


def test_esc_lost_at_once_when_its_node_announces_offline(pair):
    bus, observer = pair
    link = raw_link(bus, 1)
    observer.send(esc_status(0))
    observer.send(node_status(20, mode=NodeMode.OFFLINE))
    link.poll(0.0)
    assert link.esc(0, 0.0).state is EscLinkState.LOST


def test_status_for_an_esc_index_beyond_esc_count_is_counted_and_ignored(pair):
    bus, observer = pair
    link = raw_link(bus, 2)
    observer.send(esc_status(5))
    link.poll(0.0)
    assert link.stats.foreign_esc_status == 1 and link.lost_escs(0.0) == (0, 1)


def test_own_frames_echoed_back_are_ignored():
    bus = can.Bus(interface="virtual", channel="link-echo", receive_own_messages=True)
    try:
        link = raw_link(bus, 8)
        link.send_command([100] * 8, 0.0)
        link.poll(0.0)
        link.poll(0.1)
        stats = link.stats
        # 3 RawCommand + 1 NodeStatus, all echoed: read off the bus, dropped by their source node id
        assert stats.frames_received == stats.frames_sent == 4
        assert stats.transfers_received == 0 and stats.protocol_errors == 0
    finally:
        bus.shutdown()


def test_malformed_frames_are_counted_not_raised(pair):
    bus, observer = pair
    link = raw_link(bus, 1)
    frames = list(esc_status(0))
    bad = frames[1].data[:-2] + bytes((frames[1].data[-2] ^ 0xFF, frames[1].data[-1]))
    observer.bus.send(can.Message(arbitration_id=frames[0].can_id, data=frames[0].data, is_extended_id=True))
    observer.bus.send(can.Message(arbitration_id=frames[1].can_id, data=bad, is_extended_id=True))
    observer.bus.send(can.Message(arbitration_id=frames[2].can_id, data=frames[2].data, is_extended_id=True))
    observer.bus.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
    link.poll(0.0)
    stats = link.stats
    assert stats.protocol_errors == 1 and "CRC" in stats.last_protocol_error
    assert link.esc(0, 0.0).state is EscLinkState.UNSEEN


def test_poll_reads_at_most_max_frames_per_call(pair):
    bus, observer = pair
    link = raw_link(bus, 1, max_frames_per_poll=10)
    for k in range(25):
        observer.send(node_status(30, tid=k % 32))
    assert [link.poll(0.0), link.poll(0.0), link.poll(0.0), link.poll(0.0)] == [10, 10, 5, 0]


def test_close_announces_offline_once_and_is_idempotent(pair):
    bus, observer = pair
    link = raw_link(bus, 1)
    link.poll(0.0)
    link.close(1.5)
    link.close(2.0)
    statuses = decode_frames(drain(observer)).of_type("uavcan.protocol.NodeStatus")
    assert [t.payload.mode for t in statuses] == [0, 7]
    with pytest.raises(ValueError, match="closed"):
        link.send_zero(2.0)


@pytest.mark.parametrize("kwargs", [dict(esc_count=0), dict(esc_count=21), dict(esc_count=4, node_id=0),
                                    dict(esc_count=4, status_timeout_s=4.0),
                                    dict(esc_count=2, outputs=((0, _Curve(1.0)), (0, _Curve(1.0)))),
                                    dict(esc_count=2, outputs=((2, _Curve(1.0)),))])
def test_constructor_rejects_bad_settings(pair, kwargs):
    with pytest.raises(ValueError):
        CanLink(pair[0], **{"outputs": (), **kwargs})
