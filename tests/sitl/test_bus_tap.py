"""The plant's bus tap, on the ESC nodes' port: lockstep sees every RawCommand, the ESCs lose frames of other
nodes only, and every frame heard is recorded once."""

from __future__ import annotations

import random

import can
import pytest

from protocols.canbus import CanPort
from protocols.dronecan import AUTOPILOT_NODE_ID, message_frames, raw_command_frames
from protocols.dronecan_messages import NodeHealth, NodeMode, NodeStatus
from sitl.bus_tap import BusTap, FrameDropFilter

ESC_IDS = (20, 21)


class Recorder(can.Listener):
    def __init__(self):
        self.messages = []

    def on_message_received(self, msg):
        self.messages.append(msg)


@pytest.fixture
def buses():
    channel = f"tap-{random.random()}"
    a = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    b = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    yield a, b
    a.shutdown()
    b.shutdown()


def send(bus, frames):
    for f in frames:
        bus.send(can.Message(arbitration_id=f.can_id, data=f.data, is_extended_id=True))


def drain(port):
    out = []
    while (frame := port.receive()) is not None:
        out.append(frame)
    return out


def test_every_raw_command_is_seen_even_when_its_frames_are_lost(buses):
    autopilot, plant_side = buses
    seen = []
    recorder = Recorder()
    tap = BusTap(seen.append, FrameDropFilter(0.5, random.Random(1)))
    port = CanPort(plant_side, recorder=recorder, own_node_ids=ESC_IDS, admit=tap)
    for tid in range(20):
        send(autopilot, raw_command_frames([100 * tid] * 8, source_node_id=AUTOPILOT_NODE_ID, transfer_id=tid))
    kept = drain(port)
    assert tap.raw_commands == 20 and len(seen) == 20
    assert 10 < len(kept) < 50  # about half of the 60 frames reach the ESCs
    assert len(recorder.messages) == 60  # the lost ones are recorded too, each frame once


def test_own_frames_echoed_back_never_reach_the_tap_and_draw_no_loss_sample(buses):
    other, plant_side = buses
    drop = FrameDropFilter(0.9, random.Random(2))
    tap = BusTap(lambda now: None, drop)
    port = CanPort(plant_side, own_node_ids=ESC_IDS, admit=tap)
    status = NodeStatus(1, NodeHealth.OK, NodeMode.OPERATIONAL)
    for tid in range(10):
        send(other, message_frames(status, source_node_id=ESC_IDS[0], transfer_id=tid, priority=24))
    assert drain(port) == [] and port.frames_read == 10
    assert drop.kept + drop.dropped == 0 and tap.raw_commands == 0


def test_without_loss_every_frame_is_delivered_in_order(buses):
    autopilot, plant_side = buses
    tap = BusTap(lambda now: None)
    port = CanPort(plant_side, own_node_ids=ESC_IDS, admit=tap)
    frames = raw_command_frames([1, -2, 3], source_node_id=AUTOPILOT_NODE_ID, transfer_id=7)
    send(autopilot, frames)
    assert drain(port) == list(frames)
    assert tap.raw_commands == 1


def test_a_malformed_raw_command_is_counted_and_its_frames_still_reach_the_escs(buses):
    autopilot, plant_side = buses
    tap = BusTap(lambda now: None)
    port = CanPort(plant_side, own_node_ids=ESC_IDS, admit=tap)
    first, second, third = raw_command_frames([1, -2, 3, 4, 5, 6, 7, 8], source_node_id=AUTOPILOT_NODE_ID,
                                              transfer_id=3)
    corrupt = second.data[:-2] + bytes((second.data[-2] ^ 0xFF, second.data[-1]))
    send(autopilot, [first, type(second)(second.can_id, corrupt), third])
    assert len(drain(port)) == 3
    assert (tap.raw_commands, tap.protocol_errors) == (0, 1) and "CRC" in tap.last_protocol_error


def test_frame_drop_filter_drops_the_given_fraction_reproducibly():
    f1, f2 = FrameDropFilter(0.2, random.Random(5)), FrameDropFilter(0.2, random.Random(5))
    k1 = [f1.keep() for _ in range(10000)]
    assert k1 == [f2.keep() for _ in range(10000)]
    assert f1.dropped / 10000 == pytest.approx(0.2, abs=0.02)
    assert all(FrameDropFilter(0.0, random.Random(5)).keep() for _ in range(100))
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        FrameDropFilter(1.0, random.Random(5))
