"""DroneCAN v0 transport: ids, tail byte, CRC, segmentation, reassembly, bus load."""

import dronecan
import pytest
from dronecan.transport import Frame, get_dronecan_data_type
from dronecan.transport import Transfer as DronecanTransfer

from protocols.dronecan_frames import (
    CanFrame,
    DataType,
    Reassembler,
    TransferKind,
    crc16_ccitt_false,
    frame_bits_worst_case,
    frame_count,
    message_can_id,
    segment,
    service_can_id,
    signature_crc,
    tail_byte,
    transfer_bits_worst_case,
    transfer_crc,
)
from protocols.dronecan_messages import DATA_TYPES, ESC_STATUS, GET_NODE_INFO, RAW_COMMAND
from protocols.errors import ProtocolError


def crc16_bitwise(data: bytes, crc: int = 0xFFFF) -> int:
    """Reference CRC-16-CCITT-FALSE, one bit at a time from the definition."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def _dronecan_type(dt):
    mod = dronecan
    for part in dt.name.split("."):
        mod = getattr(mod, part)
    return get_dronecan_data_type(mod.Request() if dt.service else mod())


def test_crc_matches_the_standard_check_value():
    assert crc16_ccitt_false(b"123456789") == 0x29B1


@pytest.mark.parametrize("data", [b"", b"\x00", b"\xff" * 9, bytes(range(200))])
def test_crc_matches_the_bitwise_definition(data):
    assert crc16_ccitt_false(data) == crc16_bitwise(data)
    assert crc16_ccitt_false(data, 0x1234) == crc16_bitwise(data, 0x1234)


@pytest.mark.parametrize("dt", DATA_TYPES, ids=lambda dt: dt.name)
def test_hard_coded_signatures_and_ids_equal_dronecan(dt):
    theirs = _dronecan_type(dt)
    assert dt.signature == theirs.get_data_type_signature()
    assert dt.data_type_id == theirs.default_dtid
    assert dt.signature_crc == theirs.base_crc
    assert signature_crc(dt.signature) == crc16_bitwise(dt.signature.to_bytes(8, "little"))


def test_transfer_crc_is_signature_then_payload():
    payload = b"\x01\x02\x03"
    assert transfer_crc(RAW_COMMAND.signature, payload) == crc16_bitwise(
        RAW_COMMAND.signature.to_bytes(8, "little") + payload
    )


def test_message_can_id_layout():
    # priority 8 << 24 | type 1030 (0x406) << 8 | service bit 0 | node 10
    assert message_can_id(8, 1030, 10) == 0x0804060A
    t = DronecanTransfer(source_node_id=10, transfer_priority=8)
    t.data_type_id = 1030
    assert t.message_id == 0x0804060A


def test_service_can_id_layout():
    # priority 30 << 24 | type 1 << 16 | request << 15 | dest 20 << 8 | service 1 << 7 | source 10
    can_id = service_can_id(30, 1, True, 20, 10)
    assert can_id == (30 << 24) | (1 << 16) | 0x8000 | (20 << 8) | 0x80 | 10 == 0x1E01948A
    t = DronecanTransfer()
    t.message_id = can_id
    assert (t.service_not_message, t.request_not_response, t.dest_node_id, t.source_node_id) == (True, True, 20, 10)
    assert service_can_id(30, 1, False, 20, 10) & 0x8000 == 0


@pytest.mark.parametrize(
    "args",
    [(32, 1030, 10), (-1, 1030, 10), (8, 1 << 16, 10), (8, 1030, 0), (8, 1030, 128)],
)
def test_message_can_id_rejects_out_of_range_fields(args):
    with pytest.raises(ValueError):
        message_can_id(*args)


def test_tail_byte_bits():
    assert tail_byte(True, True, False, 5) == 0xC5
    assert tail_byte(False, False, True, 31) == 0x3F
    assert tail_byte(True, False, False, 33) == 0x81  # transfer id wraps modulo 32


def test_single_frame_transfer_has_start_end_and_no_toggle():
    (frame,) = segment(0x0804060A, 7, b"\x01\x03\xff\xf0", RAW_COMMAND.signature_crc)
    assert frame == CanFrame(0x0804060A, bytes.fromhex("0103fff0c7"))


def test_multi_frame_transfer_prepends_crc_and_alternates_toggle():
    payload = bytes(range(16))
    frames = segment(0x0804060A, 3, payload, RAW_COMMAND.signature_crc)
    crc = crc16_bitwise(RAW_COMMAND.signature.to_bytes(8, "little") + payload)
    stream = bytes((crc & 0xFF, crc >> 8)) + payload
    assert [f.data[:-1] for f in frames] == [stream[0:7], stream[7:14], stream[14:]]
    assert [f.data[-1] for f in frames] == [0x83, 0x23, 0x43]
    assert len(frames) == frame_count(16) == 3


def test_seven_byte_payload_is_one_frame_and_eight_bytes_are_two():
    assert len(segment(0x0804060A, 0, bytes(7), RAW_COMMAND.signature_crc)) == 1 == frame_count(7)
    assert len(segment(0x0804060A, 0, bytes(8), RAW_COMMAND.signature_crc)) == 2 == frame_count(8)
    assert frame_count(12) == 2 and frame_count(13) == 3


def test_dronecan_reassembles_our_segmentation():
    payload = bytes.fromhex("0103fffff785600001")  # 5 int14 values in 9 bytes: two frames
    frames = segment(0x0804060A, 9, payload, RAW_COMMAND.signature_crc)
    t = DronecanTransfer()
    t.from_frames([Frame(f.can_id, f.data) for f in frames])
    assert t.transfer_id == 9 and t.source_node_id == 10


def _reassembler(**kw):
    return Reassembler(DATA_TYPES, **kw)


def _status_frames(source, tid, fill):
    can_id = message_can_id(16, ESC_STATUS.data_type_id, source)
    return segment(can_id, tid, bytes([fill]) * 14, ESC_STATUS.signature_crc)


def test_reassembly_of_interleaved_transfers_from_several_nodes():
    r = _reassembler(local_node_ids={10})
    per_node = {node: _status_frames(node, node % 32, node) for node in (20, 21, 22, 23)}
    done = []
    for k in range(3):
        for node in (23, 21, 20, 22):
            t = r.push(per_node[node][k].can_id, per_node[node][k].data, 0.001 * k)
            if t is not None:
                done.append(t)
    assert sorted(t.source_node_id for t in done) == [20, 21, 22, 23]
    for t in done:
        assert t.payload == bytes([t.source_node_id]) * 14
        assert t.kind is TransferKind.MESSAGE and t.data_type_id == 1034 and t.transfer_id == t.source_node_id % 32
    assert r.pending_sessions == 0


def test_two_data_types_from_one_node_interleave():
    r = _reassembler()
    a = _status_frames(20, 1, 0xAA)
    b = segment(message_can_id(8, 1030, 20), 1, bytes(14), RAW_COMMAND.signature_crc)
    out = [r.push(f.can_id, f.data, 0.0) for pair in zip(a, b) for f in pair]
    assert [t.data_type_id for t in out if t is not None] == [1034, 1030]


def test_reassembly_timeout_drops_a_stalled_transfer():
    r = _reassembler(timeout_s=0.1)
    f = _status_frames(20, 4, 1)
    assert r.push(f[0].can_id, f[0].data, 0.0) is None
    assert r.push(f[1].can_id, f[1].data, 0.05) is None
    assert r.push(f[2].can_id, f[2].data, 0.2) is None
    assert r.orphan_frames == 1 and r.abandoned_transfers == 1 and r.pending_sessions == 0


def test_expire_removes_silent_sessions():
    r = _reassembler(timeout_s=0.1)
    f = _status_frames(20, 4, 1)
    r.push(f[0].can_id, f[0].data, 0.0)
    assert r.expire(0.05) == 0 and r.expire(0.2) == 1 and r.pending_sessions == 0


def test_toggle_error_raises_and_drops_the_session():
    r = _reassembler()
    f = _status_frames(20, 4, 1)
    r.push(f[0].can_id, f[0].data, 0.0)
    with pytest.raises(ProtocolError, match="toggle"):
        r.push(f[2].can_id, f[2].data, 0.0)  # frame 1 lost: toggle 0 arrives where 1 was due
    assert r.pending_sessions == 0


def test_crc_mismatch_raises_and_hands_nothing_up():
    r = _reassembler()
    f = list(_status_frames(20, 4, 1))
    bad = bytearray(f[1].data)
    bad[0] ^= 0x01
    f[1] = CanFrame(f[1].can_id, bytes(bad))
    r.push(f[0].can_id, f[0].data, 0.0)
    r.push(f[1].can_id, f[1].data, 0.0)
    with pytest.raises(ProtocolError, match="CRC"):
        r.push(f[2].can_id, f[2].data, 0.0)


def test_new_start_frame_abandons_the_unfinished_transfer():
    r = _reassembler()
    old = _status_frames(20, 4, 1)
    new = _status_frames(20, 5, 2)
    r.push(old[0].can_id, old[0].data, 0.0)
    out = [r.push(f.can_id, f.data, 0.0) for f in new]
    assert out[-1].payload == bytes([2]) * 14 and r.abandoned_transfers == 1
    assert r.push(old[1].can_id, old[1].data, 0.0) is None and r.orphan_frames == 1


def test_continuation_without_start_is_ignored():
    r = _reassembler()
    f = _status_frames(20, 4, 1)
    assert r.push(f[1].can_id, f[1].data, 0.0) is None
    assert r.push(f[2].can_id, f[2].data, 0.0) is None
    assert r.orphan_frames == 2


def test_single_frame_with_toggle_set_is_malformed():
    r = _reassembler()
    with pytest.raises(ProtocolError, match="toggle"):
        r.push(message_can_id(24, 341, 20), bytes(7) + b"\xe0", 0.0)


@pytest.mark.parametrize("data", [b"", bytes(9)])
def test_frames_without_tail_byte_or_too_long_are_malformed(data):
    with pytest.raises(ProtocolError, match="data bytes"):
        _reassembler().push(message_can_id(24, 341, 20), data, 0.0)


def test_multi_frame_start_without_room_for_the_crc_is_malformed():
    with pytest.raises(ProtocolError, match="transfer CRC"):
        _reassembler().push(message_can_id(16, 1034, 20), b"\x01\x80", 0.0)


def test_oversized_single_frame_of_ours_is_malformed():
    small = DataType("test.Small", 500, False, 0x1234, 4)
    with pytest.raises(ProtocolError, match="at most 4"):
        Reassembler([small]).push(message_can_id(24, 500, 20), bytes(5) + b"\xc0", 0.0)


def test_oversized_multi_frame_transfer_is_malformed():
    r = _reassembler()
    frames = segment(message_can_id(16, 1034, 20), 0, bytes(40), ESC_STATUS.signature_crc)
    with pytest.raises(ProtocolError, match="exceeds"):
        for f in frames:
            r.push(f.can_id, f.data, 0.0)


def test_frames_not_ours_are_none():
    r = _reassembler(local_node_ids={20})
    assert r.push(message_can_id(24, 1000, 30), b"\x00\xc0", 0.0) is None  # unknown type
    assert r.push(message_can_id(24, 341, 20), bytes(7) + b"\xc0", 0.0) is None  # own echo
    assert r.push(341 << 8, bytes(7) + b"\xc0", 0.0) is None  # anonymous (source 0)
    req_other = service_can_id(30, 1, True, 21, 10)
    assert r.push(req_other, b"\xc0", 0.0) is None  # service for another node
    assert r.push(service_can_id(30, 2, True, 20, 10), b"\xc0", 0.0) is None  # unknown service
    req = r.push(service_can_id(30, 1, True, 20, 10), b"\xc0", 0.0)
    assert req.kind is TransferKind.REQUEST and req.destination_node_id == 20 and req.payload == b""
    assert r.push(service_can_id(30, GET_NODE_INFO.data_type_id, False, 20, 10), b"\xc1", 0.0).kind is (
        TransferKind.RESPONSE
    )


def test_frame_bits_with_worst_case_stuffing():
    # 29-bit data frame: 54 stuffable header bits + 8n data + 15 CRC... per Davis et al. 2007:
    # 8n + 67 + floor((54 + 8n - 1) / 4)
    assert frame_bits_worst_case(8) == 64 + 67 + 29 == 160
    assert frame_bits_worst_case(1) == 8 + 67 + 15 == 90
    assert frame_bits_worst_case(0) == 67 + 13 == 80


def test_transfer_bits_count_every_frame():
    assert transfer_bits_worst_case(7) == frame_bits_worst_case(8)
    # 16 payload bytes + 2 CRC = 18 bytes -> frames of 7+1, 7+1, 4+1
    assert transfer_bits_worst_case(16) == 2 * 160 + frame_bits_worst_case(5)
    assert transfer_bits_worst_case(12) == 2 * 160  # 14 bytes -> exactly two full frames


def test_codec_modules_import_only_the_standard_library_and_each_other():
    import ast
    from pathlib import Path

    allowed = {"__future__", "binascii", "collections", "dataclasses", "enum", "math", "struct", "typing",
               "protocols"}
    root = Path(__file__).resolve().parents[2] / "protocols"
    for name in ("dronecan_frames.py", "dronecan_messages.py", "dronecan.py"):
        tree = ast.parse((root / name).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                modules = [node.module or ""]
            else:
                continue
            for module in modules:
                assert module.split(".")[0] in allowed, f"{name} imports {module}"
