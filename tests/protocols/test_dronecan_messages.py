"""DSDL payloads: hand-derived golden vectors, round trips, and dronecan as the
independent decoder of every frame we send (and encoder of frames we decode)."""

import math

import dronecan
import pytest
from dronecan.transport import Transfer as DronecanTransfer
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols import dronecan as dc
from protocols.dronecan_frames import frame_count
from protocols.dronecan_messages import (
    EscStatus,
    GetNodeInfoRequest,
    GetNodeInfoResponse,
    HardwareVersion,
    NodeHealth,
    NodeMode,
    NodeStatus,
    RawCommand,
    SoftwareVersion,
    decode_esc_status,
    decode_get_node_info_request,
    decode_get_node_info_response,
    decode_node_status,
    decode_raw_command,
    encode_esc_status,
    encode_get_node_info_response,
    encode_node_status,
    encode_raw_command,
    float16_round,
)
from protocols.errors import ProtocolError
from tests.protocols.dronecan_oracle import decode_frames

uavcan = dronecan.uavcan

# RawCommand [1, -1]: int14 codes are the low byte then the top 6 bits, MSB first:
#   1 -> 00000001 000000, -1 (0x3FFF) -> 11111111 111111, then 4 zero pad bits:
#   0000_0001 0000_0011 1111_1111 1111_0000
RAW_2 = bytes.fromhex("0103fff0")
# RawCommand [1, -1, 8191, -8191, 0, 100, -100, 4000], 112 bits, no pad:
#   8191 = 0x1FFF -> 11111111 011111; -8191 = 0x2001 -> 00000001 100000;
#   100 = 0x064 -> 01100100 000000; -100 = 0x3F9C -> 10011100 111111; 4000 = 0xFA0 -> 10100000 001111
RAW_8_VALUES = (1, -1, 8191, -8191, 0, 100, -100, 4000)
RAW_8 = bytes.fromhex("0103fffff7c06000019009cfe80f")
# The 3 frames from node 10, priority 8, transfer id 5: CRC 0x1143 (little-endian) then 7-byte
# pieces; tails 0x85 (start, tid 5), 0x25 (toggle), 0x45 (end).
RAW_8_FRAMES = ("43110103fffff785", "c06000019009cf25", "e80f45")
# esc.Status: error_count 3 | f16 15.5 = 0x4BC0 | -2.25 = 0xC080 | 300.0 = 0x5CB0 (little-endian) |
#   rpm -12345 = int18 0x3CFC7 -> 11000111 11001111 11 | pct 55 -> 0110111 | index 7 -> 00111 | 00
STATUS = EscStatus(3, 15.5, -2.25, 300.0, -12345, 55, 7)
STATUS_BYTES = bytes.fromhex("03000000c04b80c0b05c" "c7cfdb9c")
# NodeStatus: uptime 12345 = 0x3039 LE | health 1 (01) mode 0 (000) sub_mode 5 (101) = 0x45 | 0xBEEF LE
NODE = NodeStatus(12345, NodeHealth.WARNING, NodeMode.OPERATIONAL, 5, 0xBEEF)
NODE_BYTES = bytes.fromhex("3930000045efbe")
INFO = GetNodeInfoResponse(
    NodeStatus(1, NodeHealth.OK, NodeMode.OPERATIONAL),
    SoftwareVersion(1, 2, vcs_commit=0xDEADBEEF),
    HardwareVersion(3, 4, bytes(range(16))),
    "esc",
)
# NodeStatus | sw major minor flags(vcs) vcs LE, image_crc 0 | hw major minor uid[16] | cert len 0 | name (TAO)
INFO_BYTES = bytes.fromhex(
    "01000000000000" "010201efbeadde0000000000000000" "0304" "000102030405060708090a0b0c0d0e0f" "00" "657363"
)


def dronecan_payload_bytes(obj) -> bytes:
    return bytes(DronecanTransfer(payload=obj).payload)


def test_raw_command_golden_short():
    assert encode_raw_command(RawCommand((1, -1))) == RAW_2
    assert dronecan_payload_bytes(uavcan.equipment.esc.RawCommand(cmd=[1, -1])) == RAW_2
    assert decode_raw_command(RAW_2) == RawCommand((1, -1))


def test_raw_command_golden_eight_thrusters_is_three_frames():
    assert encode_raw_command(RawCommand(RAW_8_VALUES)) == RAW_8
    frames = dc.raw_command_frames(RAW_8_VALUES, source_node_id=10, transfer_id=5)
    assert [f.data.hex() for f in frames] == list(RAW_8_FRAMES)
    assert {f.can_id for f in frames} == {0x0804060A}
    theirs = DronecanTransfer(
        transfer_id=5, source_node_id=10, transfer_priority=8, payload=uavcan.equipment.esc.RawCommand(cmd=RAW_8_VALUES)
    )
    assert [bytes(f.bytes).hex() for f in theirs.to_frames()] == list(RAW_8_FRAMES)


def test_esc_status_golden():
    assert encode_esc_status(STATUS) == STATUS_BYTES
    theirs = uavcan.equipment.esc.Status(
        error_count=3, voltage=15.5, current=-2.25, temperature=300.0, rpm=-12345, power_rating_pct=55, esc_index=7
    )
    assert dronecan_payload_bytes(theirs) == STATUS_BYTES
    assert decode_esc_status(STATUS_BYTES) == STATUS


def test_node_status_golden():
    assert encode_node_status(NODE) == NODE_BYTES
    theirs = uavcan.protocol.NodeStatus(
        uptime_sec=12345, health=1, mode=0, sub_mode=5, vendor_specific_status_code=0xBEEF
    )
    assert dronecan_payload_bytes(theirs) == NODE_BYTES
    assert decode_node_status(NODE_BYTES) == NODE


def test_get_node_info_response_golden():
    assert encode_get_node_info_response(INFO) == INFO_BYTES
    assert decode_get_node_info_response(INFO_BYTES) == INFO
    frames = dc.service_frames(INFO, source_node_id=20, destination_node_id=10, transfer_id=7, priority=30)
    (t,) = decode_frames(frames).transfers
    assert (t.kind, t.source_node_id, t.destination_node_id, t.transfer_id) == ("response", 20, 10, 7)
    assert bytes(t.payload.name) == b"esc" and t.payload.software_version.vcs_commit == 0xDEADBEEF
    assert t.payload.software_version.optional_field_flags == 1
    assert list(t.payload.hardware_version.unique_id) == list(range(16))


def test_get_node_info_request_is_empty_and_decodes_with_dronecan():
    frames = dc.service_frames(GetNodeInfoRequest(), source_node_id=10, destination_node_id=20, transfer_id=3,
                               priority=30)
    assert [f.data for f in frames] == [b"\xc3"]
    (t,) = decode_frames(frames).transfers
    assert (t.type_name, t.kind, t.destination_node_id) == ("uavcan.protocol.GetNodeInfo", "request", 20)
    assert decode_get_node_info_request(b"") == GetNodeInfoRequest()


def test_nan_travels_as_float16_nan():
    status = EscStatus(0, math.nan, 1.0, math.nan, 0, 0, 0)
    decoded = decode_esc_status(encode_esc_status(status))
    assert math.isnan(decoded.voltage_v) and math.isnan(decoded.temperature_k) and decoded.current_a == 1.0
    (t,) = decode_frames(dc.message_frames(status, source_node_id=20, transfer_id=0, priority=16)).transfers
    assert math.isnan(t.payload.voltage)


def test_float16_saturates_instead_of_overflowing():
    decoded = decode_esc_status(encode_esc_status(EscStatus(0, 1e6, -1e6, 0.0, 0, 0, 0)))
    assert (decoded.voltage_v, decoded.current_a) == (65504.0, -65504.0)


int14 = st.integers(-8191, 8191)
f16 = st.floats(-1000.0, 1000.0, allow_nan=False).map(float16_round)
statuses = st.builds(
    EscStatus,
    st.integers(0, 2**32 - 1),
    f16,
    f16,
    f16.map(abs),
    st.integers(-(2**17), 2**17 - 1),
    st.integers(0, 127),
    st.integers(0, 31),
)
node_statuses = st.builds(
    NodeStatus,
    st.integers(0, 2**32 - 1),
    st.sampled_from(NodeHealth),
    st.sampled_from(NodeMode),
    st.integers(0, 7),
    st.integers(0, 0xFFFF),
)
infos = st.builds(
    GetNodeInfoResponse,
    node_statuses,
    st.builds(
        SoftwareVersion,
        st.integers(0, 255),
        st.integers(0, 255),
        st.none() | st.integers(0, 2**32 - 1),
        st.none() | st.integers(0, 2**64 - 1),
    ),
    st.builds(
        HardwareVersion,
        st.integers(0, 255),
        st.integers(0, 255),
        st.binary(min_size=16, max_size=16),
        st.binary(max_size=255),
    ),
    st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=80),
)


@given(st.lists(int14, max_size=20).map(tuple))
def test_raw_command_round_trips_and_dronecan_agrees(values):
    frames = dc.raw_command_frames(values, source_node_id=10, transfer_id=len(values))
    assert decode_raw_command(encode_raw_command(RawCommand(values))) == RawCommand(values)
    result = decode_frames(frames)
    assert result.invalid == 0, result.errors
    (t,) = result.transfers
    assert tuple(t.payload.cmd) == values and t.source_node_id == 10 and t.transfer_id == len(values)
    assert t.frame_count == frame_count(len(encode_raw_command(RawCommand(values))))


@given(statuses, st.integers(1, 127), st.integers(0, 31))
def test_esc_status_round_trips_and_dronecan_agrees(status, node, tid):
    assert decode_esc_status(encode_esc_status(status)) == status
    (t,) = decode_frames(dc.message_frames(status, source_node_id=node, transfer_id=tid, priority=16)).transfers
    p = t.payload
    assert (p.error_count, p.rpm, p.power_rating_pct, p.esc_index) == (
        status.error_count, status.rpm, status.power_rating_pct, status.esc_index
    )
    assert (p.voltage, p.current, p.temperature) == (status.voltage_v, status.current_a, status.temperature_k)
    assert (t.source_node_id, t.transfer_id, t.priority) == (node, tid, 16)


@given(node_statuses)
def test_node_status_round_trips_and_dronecan_agrees(status):
    assert decode_node_status(encode_node_status(status)) == status
    (t,) = decode_frames(dc.message_frames(status, source_node_id=20, transfer_id=1, priority=24)).transfers
    p = t.payload
    assert (p.uptime_sec, p.health, p.mode, p.sub_mode, p.vendor_specific_status_code) == (
        status.uptime_sec, status.health, status.mode, status.sub_mode, status.vendor_specific_status_code
    )


@settings(max_examples=60)
@given(infos)
def test_get_node_info_round_trips_and_dronecan_agrees(info):
    assert decode_get_node_info_response(encode_get_node_info_response(info)) == info
    frames = dc.service_frames(info, source_node_id=20, destination_node_id=10, transfer_id=2, priority=30)
    result = decode_frames(frames)
    assert result.invalid == 0, result.errors
    p = result.transfers[0].payload
    assert bytes(p.name).decode() == info.name
    assert bytes(p.hardware_version.certificate_of_authenticity) == info.hardware_version.certificate_of_authenticity
    assert p.status.uptime_sec == info.status.uptime_sec


@given(st.lists(int14, max_size=20))
def test_we_decode_what_dronecan_encodes(values):
    theirs = DronecanTransfer(
        transfer_id=9, source_node_id=33, transfer_priority=8, payload=uavcan.equipment.esc.RawCommand(cmd=values)
    )
    decoder = dc.Decoder(local_node_ids=[10])
    out = [decoder.push(f.message_id, bytes(f.bytes), 0.0) for f in theirs.to_frames()]
    assert out[-1].message == RawCommand(tuple(values)) and out[-1].transfer.source_node_id == 33


@pytest.mark.parametrize(
    "message",
    [
        RawCommand((8192,)),
        RawCommand((-8192,)),
        RawCommand((0,) * 21),
        EscStatus(-1, 0.0, 0.0, 0.0, 0, 0, 0),
        EscStatus(0, 0.0, 0.0, 0.0, 1 << 17, 0, 0),
        EscStatus(0, 0.0, 0.0, 0.0, 0, 128, 0),
        EscStatus(0, 0.0, 0.0, 0.0, 0, 0, 32),
        NodeStatus(2**32, NodeHealth.OK, NodeMode.OPERATIONAL),
        NodeStatus(0, NodeHealth.OK, NodeMode.OPERATIONAL, 8),
    ],
)
def test_encoders_reject_out_of_range_fields(message):
    with pytest.raises(ValueError):
        dc.message_frames(message, source_node_id=10, transfer_id=0, priority=8)


def test_node_info_encoder_rejects_long_name_and_bad_unique_id():
    with pytest.raises(ValueError, match="80 bytes"):
        encode_get_node_info_response(GetNodeInfoResponse(NODE, SoftwareVersion(0, 0), HardwareVersion(0, 0), "x" * 81))
    with pytest.raises(ValueError, match="unique_id"):
        encode_get_node_info_response(GetNodeInfoResponse(NODE, SoftwareVersion(0, 0), HardwareVersion(0, 0, b"1"), ""))


@pytest.mark.parametrize(
    ("decode", "payload", "match"),
    [
        (decode_raw_command, bytes(3), "ceil"),  # 24 bits: one int14 and a whole spare byte
        (decode_raw_command, bytes(36), "ceil"),  # more than 20 values
        (decode_raw_command, bytes.fromhex("0080"), "-8192"),  # code of 0x2000
        (decode_esc_status, bytes(13), "14 bytes"),
        (decode_node_status, bytes(8), "7 bytes"),
        (decode_node_status, bytes.fromhex("00000000200000"), "reserved"),  # mode 4
        (decode_get_node_info_request, b"\x00", "empty"),
        (decode_get_node_info_response, bytes(20), "at least"),
        (decode_get_node_info_response, INFO_BYTES[:-4] + b"\x09" + b"esc", "certificate"),
        (decode_get_node_info_response, INFO_BYTES + b"x" * 78, "name"),
        (decode_get_node_info_response, INFO_BYTES[:-3] + b"\xff\xfe", "UTF-8"),
    ],
)
def test_decoders_reject_malformed_payloads(decode, payload, match):
    with pytest.raises(ProtocolError, match=match):
        decode(payload)


@pytest.mark.parametrize(("cmd", "value"), [(0.0, 0), (1.0, 8191), (-1.0, -8191), (0.5, 4096), (-0.25, -2048),
                                            (2.0, 8191), (-3.0, -8191)])
def test_int14_scaling_is_round_cmd_times_8191_clamped(cmd, value):
    assert dc.int14_from_command(cmd) == value


def test_int14_scaling_round_trips_and_rejects_nan():
    for v in (-8191, -1, 0, 1, 4000, 8191):
        assert dc.int14_from_command(dc.command_from_int14(v)) == v
    assert dc.command_from_int14(-8192) == -1.0
    with pytest.raises(ValueError, match="NaN"):
        dc.int14_from_command(math.nan)


class _Linear:
    def __init__(self, max_thrust_n):
        self.max_thrust_n = max_thrust_n

    def command_from_thrust(self, thrust_n: float) -> float:
        return thrust_n / self.max_thrust_n


def test_thrust_goes_through_each_thrusters_curve():
    assert dc.int14_from_thrust([10.0, -10.0], [_Linear(20.0), _Linear(40.0)]) == (4096, -2048)
    with pytest.raises(ValueError, match="curves"):
        dc.int14_from_thrust([1.0], [])


def test_default_esc_node_ids_are_distinct():
    assert [dc.esc_node_id(i) for i in range(8)] == list(range(20, 28))
    assert dc.AUTOPILOT_NODE_ID not in {dc.esc_node_id(i) for i in range(20)}
