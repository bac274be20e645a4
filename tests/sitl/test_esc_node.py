"""Plant ESC nodes with stepped time on an in-process virtual bus."""

import itertools

import can
import pytest

from protocols.canbus import CanPort
from protocols.dronecan import Decoder, raw_command_frames, service_frames
from protocols.dronecan_messages import GetNodeInfoRequest, GetNodeInfoResponse, NodeHealth, float16_round
from sitl.esc_node import EscNodes, ThrusterState
from tests.protocols.dronecan_oracle import decode_frames

_channels = itertools.count()


class Thrusters:
    """A stand-in thruster model the test can set per ESC."""

    def __init__(self):
        self.states = {}

    def __call__(self, esc_index: int) -> ThrusterState:
        return self.states.get(esc_index, ThrusterState(0.0, 16.0, 0.0, 290.0))


@pytest.fixture
def bus_and_port():
    channel = f"esc-test-{next(_channels)}"
    bus = can.Bus(interface="virtual", channel=channel)
    other = can.Bus(interface="virtual", channel=channel)
    yield bus, CanPort(other)
    bus.shutdown()
    other.shutdown()


def drain(port):
    out = []
    while (frame := port.receive()) is not None:
        out.append((frame.can_id, frame.data))
    return out


def command(port, values, tid=0, source=10):
    port.send(raw_command_frames(values, source_node_id=source, transfer_id=tid))


def make(bus, indices=range(4), **kw):
    return EscNodes(bus, esc_indices=indices, state_provider=kw.pop("provider", Thrusters()), **kw)


def test_each_esc_takes_its_own_value_from_raw_command(bus_and_port):
    bus, port = bus_and_port
    nodes = make(bus, indices=(3, 0, 1, 2))
    command(port, [8191, -4096, 0, 100])
    assert nodes.poll(0.0) == 1
    assert nodes.commands(0.0) == (100 / 8191, 1.0, -4096 / 8191, 0.0)
    assert nodes.command(1, 0.0) == -4096 / 8191
    snap = nodes.snapshot(3, 0.0)
    assert (snap.node_id, snap.raw_value, snap.last_command_s, snap.timed_out) == (23, 100, 0.0, False)


def test_command_timeout_zeroes_thrust_and_reports_warning(bus_and_port):
    bus, port = bus_and_port
    nodes = make(bus, indices=(0,), command_timeout_s=0.5)
    command(port, [4000])
    nodes.poll(0.0)
    nodes.poll(0.5)
    assert nodes.command(0, 0.5) == 4000 / 8191
    nodes.poll(0.51)
    snap = nodes.snapshot(0, 0.51)
    assert (snap.command, snap.timed_out, snap.health, snap.error_count) == (0.0, True, NodeHealth.WARNING, 1)
    nodes.publish(0.51)
    nodes.publish(1.0)
    statuses = decode_frames(drain(port)).of_type("uavcan.protocol.NodeStatus")
    assert statuses[-1].payload.health == NodeHealth.WARNING
    command(port, [-100], tid=1)
    nodes.poll(0.7)
    snap = nodes.snapshot(0, 0.7)
    assert (snap.command, snap.timed_out, snap.health, snap.error_count) == (-100 / 8191, False, NodeHealth.OK, 1)


def test_no_command_since_start_is_a_timeout_too(bus_and_port):
    nodes = make(bus_and_port[0], indices=(0,))
    nodes.poll(10.0)
    assert not nodes.snapshot(0, 10.5).timed_out
    assert nodes.snapshot(0, 10.51).timed_out and nodes.command(0, 10.51) == 0.0


def test_a_short_raw_command_does_not_feed_escs_beyond_its_length(bus_and_port):
    bus, port = bus_and_port
    nodes = make(bus, indices=(0, 5))
    command(port, [1, 2, 3, 4, 5, 6])
    nodes.poll(0.0)
    command(port, [7], tid=1)
    nodes.poll(0.4)
    assert nodes.snapshot(5, 0.4).raw_value == 6
    assert nodes.snapshot(5, 0.6).timed_out and not nodes.snapshot(0, 0.6).timed_out


def test_raw_command_counter_and_callback_tell_lockstep_a_command_arrived(bus_and_port):
    bus, port = bus_and_port
    seen = []
    nodes = make(bus, on_raw_command=lambda msg, t: seen.append((msg.values, t)))
    assert nodes.raw_command_count == 0 and nodes.last_raw_command_s is None
    command(port, [1, 2, 3, 4])
    command(port, [5, 6, 7, 8], tid=1)
    assert nodes.poll(2.0) == 2
    assert nodes.raw_command_count == 2 and nodes.last_raw_command.values == (5, 6, 7, 8)
    assert seen == [((1, 2, 3, 4), 2.0), ((5, 6, 7, 8), 2.0)] and nodes.last_raw_command_s == 2.0


def test_commands_from_other_sources_are_ignored_when_a_source_is_set(bus_and_port):
    bus, port = bus_and_port
    nodes = make(bus, command_source_node_id=10)
    command(port, [1, 1, 1, 1], source=11)
    assert nodes.poll(0.0) == 0
    command(port, [2, 2, 2, 2], source=10)
    assert nodes.poll(0.0) == 1 and nodes.snapshot(0, 0.0).raw_value == 2


def test_status_is_published_per_esc_at_the_configured_rate_and_staggered(bus_and_port):
    bus, port = bus_and_port
    nodes = make(bus, status_rate_hz=20.0)
    for k in range(1000):
        nodes.publish(0.001 * k)
    statuses = decode_frames(drain(port)).of_type("uavcan.equipment.esc.Status")
    for node in (20, 21, 22, 23):
        mine = [t for t in statuses if t.source_node_id == node]
        assert len(mine) == 20
        assert [t.transfer_id for t in mine] == list(range(20))
    first = [next(t for t in statuses if t.source_node_id == n) for n in (20, 21, 22, 23)]
    assert [statuses.index(t) for t in first] == sorted(statuses.index(t) for t in first)
    assert len({statuses.index(t) for t in first}) == 4


def test_status_carries_the_thruster_model_state(bus_and_port):
    bus, port = bus_and_port
    thrusters = Thrusters()
    thrusters.states[1] = ThrusterState(-1500.4, 15.9, 7.3, 305.2)
    thrusters.states[2] = ThrusterState(1e9, 15.9, 7.3, 305.2)
    nodes = make(bus, provider=thrusters)
    command(port, [0, -4096, 8191, 0])
    nodes.poll(0.0)
    nodes.publish(0.1)
    result = decode_frames(drain(port))
    assert result.invalid == 0
    by_index = {t.payload.esc_index: t.payload for t in result.of_type("uavcan.equipment.esc.Status")}
    s = by_index[1]
    assert (s.rpm, s.voltage, s.current, s.temperature, s.power_rating_pct) == (
        -1500, float16_round(15.9), float16_round(7.3), float16_round(305.2), 50
    )
    assert by_index[2].rpm == 2**17 - 1 and by_index[2].power_rating_pct == 100  # rpm saturates at int18


def test_node_status_at_1_hz_from_every_node_with_its_own_transfer_ids(bus_and_port):
    bus, port = bus_and_port
    nodes = make(bus)
    for k in range(300):
        nodes.publish(0.01 * k)
    statuses = decode_frames(drain(port)).of_type("uavcan.protocol.NodeStatus")
    for node in (20, 21, 22, 23):
        mine = [t for t in statuses if t.source_node_id == node]
        assert [t.transfer_id for t in mine] == [0, 1, 2]
        assert [t.payload.uptime_sec for t in mine] == [0, 1, 2]


def test_every_node_answers_get_node_info(bus_and_port):
    bus, port = bus_and_port
    nodes = make(bus, indices=(0, 1))
    decoder = Decoder(local_node_ids=[100])
    for node in (20, 21):
        port.send(service_frames(GetNodeInfoRequest(), source_node_id=100, destination_node_id=node, transfer_id=node,
                                 priority=30))
    nodes.poll(1.0)
    frames = drain(port)
    assert decode_frames(frames).invalid == 0
    responses = [r for f in frames if (r := decoder.push(*f, 0.0)) is not None]
    names = {r.transfer.source_node_id: r.message.name for r in responses if isinstance(r.message, GetNodeInfoResponse)}
    assert names == {20: "org.uuv.sitl.esc0", 21: "org.uuv.sitl.esc1"}
    ids = {r.message.hardware_version.unique_id for r in responses}
    assert len(ids) == 2


def test_everything_the_nodes_send_decodes_with_dronecan(bus_and_port):
    bus, port = bus_and_port
    nodes = make(bus, indices=range(8))
    for k in range(200):
        if k % 2 == 0:
            command(port, [k * 10 - 1000] * 8, tid=k // 2)
        nodes.poll(0.01 * k)
        nodes.publish(0.01 * k)
    result = decode_frames(drain(port))
    assert result.invalid == 0 and result.incomplete == 0 and result.orphans == 0
    # 2 s at 20 Hz; staggered starts put the 40th Status of the later nodes just past 1.99 s
    for node in range(20, 28):
        assert len([t for t in result.of_type("uavcan.equipment.esc.Status") if t.source_node_id == node]) in (39, 40)
    assert nodes.stats.protocol_errors == 0


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(esc_indices=()),
        dict(esc_indices=(0, 0)),
        dict(esc_indices=(20,)),
        dict(esc_indices=(0, 1), node_ids=(30, 30)),
        dict(esc_indices=(0,), node_ids=(30, 31)),
        dict(esc_indices=(0,), command_source_node_id=20),
        dict(esc_indices=(0,), status_rate_hz=0.0),
        dict(esc_indices=(0,), command_timeout_s=0.0),
    ],
)
def test_constructor_rejects_bad_settings(bus_and_port, kwargs):
    with pytest.raises(ValueError):
        EscNodes(bus_and_port[0], state_provider=Thrusters(), **kwargs)


def test_unknown_esc_index_is_a_value_error(bus_and_port):
    nodes = make(bus_and_port[0], indices=(0,))
    with pytest.raises(ValueError, match="esc_index 3"):
        nodes.command(3, 0.0)


def test_an_esc_taken_offline_sends_and_answers_nothing_while_the_others_go_on(bus_and_port):
    bus, port = bus_and_port
    nodes = make(bus, indices=(0, 1))
    nodes.publish(0.0)
    drain(port)
    nodes.take_offline(1)
    for node in (20, 21):
        port.send(service_frames(GetNodeInfoRequest(), source_node_id=100, destination_node_id=node, transfer_id=1,
                                 priority=30))
    for k in range(1, 300):
        nodes.poll(0.01 * k)
        nodes.publish(0.01 * k)
    after = decode_frames(drain(port))
    # node 21's Status was due every 50 ms and its first NodeStatus at 0.5 s: it sent nothing at all
    assert {t.source_node_id for t in after.transfers} == {20}
    assert len(after.of_type("uavcan.protocol.GetNodeInfo")) == 1
