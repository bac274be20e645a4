"""The DroneCAN node core with stepped time on an in-process virtual bus: several node ids on one port."""

import itertools

import can
import pytest

from protocols.canbus import CanPort
from protocols.dronecan import Decoder, message_frames, raw_command_frames, service_frames
from protocols.dronecan_messages import (
    GetNodeInfoRequest,
    GetNodeInfoResponse,
    HardwareVersion,
    NodeHealth,
    NodeMode,
    NodeStatus,
    RawCommand,
    SoftwareVersion,
)
from protocols.dronecan_node import DroneCanNode, Inbound, NodeIdentity, Schedule
from tests.protocols.dronecan_oracle import decode_frames

_channels = itertools.count()
IDS = (30, 31, 32)


def identity(node_id):
    return NodeIdentity(node_id, f"org.uuv.test{node_id}", SoftwareVersion(1, 2), HardwareVersion(3, 4))


@pytest.fixture
def buses():
    channel = f"node-test-{next(_channels)}"
    mine = can.Bus(interface="virtual", channel=channel, receive_own_messages=True)
    other = can.Bus(interface="virtual", channel=channel)
    yield mine, CanPort(other)
    mine.shutdown()
    other.shutdown()


def make(bus, health=lambda node_id, now_s: NodeHealth.OK, **kw):
    return DroneCanNode(bus, [identity(n) for n in IDS], health=health, **kw)


def drain(port):
    out = []
    while (frame := port.receive()) is not None:
        out.append((frame.can_id, frame.data))
    return out


def test_schedule_keeps_a_fixed_grid_staggers_senders_and_never_bursts_after_a_pause():
    schedule = Schedule(1.0, 4)
    schedule.start(10.0)
    assert [k for k in range(4) if schedule.due(k, 10.0)] == [0]
    assert [k for k in range(4) if schedule.due(k, 10.5)] == [1, 2]
    assert not schedule.due(0, 10.99) and schedule.due(0, 11.02)
    assert schedule.due(0, 12.0)  # still on the grid: 12.0, not 12.02
    assert schedule.due(0, 20.3) and not schedule.due(0, 21.2) and schedule.due(0, 21.3)  # one, then from now


def test_poll_yields_transfers_with_their_source_and_the_poll_time_and_drops_own_echoes(buses):
    bus, other = buses
    node = make(bus)
    node.send(raw_command_frames([1, 2], source_node_id=IDS[0], transfer_id=0))  # echoed back to us
    other.send(raw_command_frames([3, 4], source_node_id=10, transfer_id=0))
    got = list(node.poll(5.0))
    assert got == [Inbound(RawCommand((3, 4)), 10, 5.0)]
    stats = node.stats
    assert (stats.frames_sent, stats.frames_received, stats.transfers_received) == (1, 2, 1)


def test_node_status_from_every_node_at_1_hz_staggered_with_uptime_and_owner_health(buses):
    bus, other = buses
    node = make(bus, health=lambda node_id, now_s: NodeHealth.WARNING if node_id == 31 else NodeHealth.OK)
    for k in range(300):
        node.publish_node_status(100.0 + 0.01 * k)
    statuses = decode_frames(drain(other)).of_type("uavcan.protocol.NodeStatus")
    assert [t.source_node_id for t in statuses] == [30, 31, 32] * 3
    assert [t.payload.uptime_sec for t in statuses if t.source_node_id == 32] == [0, 1, 2]
    assert {t.source_node_id for t in statuses if t.payload.health == NodeHealth.WARNING} == {31}
    assert [t.transfer_id for t in statuses if t.source_node_id == 30] == [0, 1, 2]


def test_get_node_info_is_answered_by_the_addressed_node_and_not_yielded(buses):
    bus, other = buses
    node = make(bus)
    other.send(service_frames(GetNodeInfoRequest(), source_node_id=100, destination_node_id=31, transfer_id=5,
                              priority=30))
    assert list(node.poll(2.0)) == []
    decoder = Decoder(local_node_ids=[100])
    (response,) = [r for f in drain(other) if (r := decoder.push(*f, 0.0)) is not None]
    assert isinstance(response.message, GetNodeInfoResponse)
    assert (response.message.name, response.transfer.source_node_id, response.transfer.transfer_id) == (
        "org.uuv.test31", 31, 5)
    assert (response.message.software_version, response.message.hardware_version) == (
        SoftwareVersion(1, 2), HardwareVersion(3, 4))


def test_a_silenced_node_neither_publishes_nor_answers(buses):
    bus, other = buses
    node = make(bus)
    node.silence(31)
    other.send(service_frames(GetNodeInfoRequest(), source_node_id=100, destination_node_id=31, transfer_id=1,
                              priority=30))
    list(node.poll(0.0))
    for k in range(200):
        node.publish_node_status(0.01 * k)
    assert {can_id & 0x7F for can_id, _ in drain(other)} == {30, 32}
    assert node.is_silent(31) and not node.is_silent(30)


def test_malformed_transfers_are_counted_and_dropped_not_raised(buses):
    bus, other = buses
    node = make(bus)
    status = message_frames(NodeStatus(1, NodeHealth.OK, NodeMode.OPERATIONAL), source_node_id=40, transfer_id=0,
                            priority=24)[0]
    other.bus.send(can.Message(arbitration_id=status.can_id, data=status.data[:-1] + b"\xe0", is_extended_id=True))
    assert list(node.poll(0.0)) == []
    stats = node.stats
    assert stats.protocol_errors == 1 and "toggle" in stats.last_protocol_error


def test_close_announces_offline_from_every_node_once_then_refuses_to_send(buses):
    bus, other = buses
    node = make(bus)
    node.publish_node_status(0.0)
    node.close(0.5)
    node.close(0.6)
    statuses = decode_frames(drain(other)).of_type("uavcan.protocol.NodeStatus")
    assert [(t.source_node_id, t.payload.mode) for t in statuses] == [(30, 0), (30, 7), (31, 7), (32, 7)]
    with pytest.raises(ValueError, match="closed"):
        node.send(())
    with pytest.raises(ValueError, match="closed"):
        list(node.poll(1.0))


def test_close_before_start_sends_nothing(buses):
    bus, other = buses
    make(bus).close(1.0)
    assert drain(other) == []


@pytest.mark.parametrize("ids", [(), (30, 30)])
def test_node_ids_must_be_given_and_distinct(buses, ids):
    with pytest.raises(ValueError, match="distinct node ids"):
        DroneCanNode(buses[0], [identity(n) for n in ids], health=lambda n, t: NodeHealth.OK)


def test_node_id_outside_1_to_127_is_refused():
    with pytest.raises(ValueError, match="1..127"):
        identity(128)


def test_receiving_says_a_multi_frame_transfer_has_begun_until_its_last_frame(buses):
    mine, other = buses
    node = make(mine)
    frames = raw_command_frames(list(range(8)), source_node_id=10, transfer_id=0)
    assert len(frames) > 1 and not node.receiving
    other.send(frames[:1])
    assert list(node.poll(0.0)) == [] and node.receiving
    other.send(frames[1:])
    got = list(node.poll(0.0))
    assert [tuple(i.message.values) for i in got] == [tuple(range(8))] and not node.receiving
