"""The sim link's whole-frame decoder agrees with pymavlink's parser on every message and every datagram."""

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.mavlink_fast import FAST_IDS, split
from protocols.simlink_sensors import SensorDecoder

_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
           "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1)}


def _value(kind: str):
    if kind == "float":
        # zeros often, so the MAVLink 2 truncation of trailing zero bytes is exercised
        return st.one_of(st.just(0.0), st.floats(width=32, allow_nan=True, allow_infinity=True))
    lo, hi = _RANGES[kind]
    return st.one_of(st.just(0), st.integers(lo, hi))


def _message(msg_id: int):
    cls = mavlink.mavlink_map[msg_id]
    fields = []
    for kind, length in zip(cls.fieldtypes, [cls.lengths[i] for i in cls.orders]):
        fields.append(_value(kind) if length == 1 else st.lists(_value(kind), min_size=length, max_size=length))
    return st.tuples(*fields).map(lambda args: cls(*args))


messages = st.one_of(*(_message(i) for i in FAST_IDS))


def _pack(msg, seq=0, component=200) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=component)
    mav.seq = seq
    return msg.pack(mav)


def _same(a, b) -> bool:
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b and type(a) is type(b)


def _equal(ours, theirs) -> bool:
    return (ours.get_type() == theirs.get_type() and ours.get_msgId() == theirs.get_msgId()
            and ours.get_srcSystem() == theirs.get_srcSystem()
            and ours.get_srcComponent() == theirs.get_srcComponent()
            and all(_same(getattr(ours, f), getattr(theirs, f)) for f in theirs.fieldnames))


@settings(max_examples=300, deadline=None)
@given(st.lists(messages, min_size=1, max_size=8), st.integers(1, 250))
def test_every_message_decodes_as_pymavlink_decodes_it(batch, component):
    data = b"".join(_pack(m, seq=k, component=component) for k, m in enumerate(batch))
    ours, offset = split(data)
    theirs = mavlink.MAVLink(None).parse_buffer(data)
    assert offset == len(data) and len(ours) == len(theirs) == len(batch)
    assert all(_equal(a, b) for a, b in zip(ours, theirs))


def _datagram_cases():
    good = _pack(mavlink.MAVLink_hil_sensor_message(2500, 0.1, 0.2, 9.8, 0.0, 0.0, 0.01, 0.2, 0.0, 0.4, 1013.0,
                                                    0.0, 0.0, 15.0, 0x1FFF, 0))
    heartbeat = _pack(mavlink.MAVLink_heartbeat_message(12, 3, 0, 0, 4, 3))
    bad_crc = good[:-1] + bytes(((good[-1] + 1) & 0xFF,))
    v1 = mavlink.MAVLink_heartbeat_message(12, 3, 0, 0, 4, 3).pack(mavlink.MAVLink(None))
    v1 = bytes((0xFE,)) + v1[1:2] + v1[4:]  # a v1-shaped frame: pymavlink decides
    signed = bytearray(good)
    signed[2] = 1
    return {"other message": good + heartbeat + good, "bad crc": good + bad_crc + good, "garbage": good + b"junk",
            "cut frame": good + good[:20], "v1": good + v1 + good, "signature flag": good + bytes(signed) + good,
            "short": b"\xfd\x01"}


def test_what_the_fast_path_does_not_take_goes_to_pymavlink_with_the_same_result():
    for name, data in _datagram_cases().items():
        ours, reference = SensorDecoder(), mavlink.MAVLink(None)
        reference.robust_parsing = True
        expected = reference.parse_buffer(data) or []
        kept = [m for m in expected if m.get_type() != "BAD_DATA"]
        got = ours.messages(data)
        assert [m.get_type() for m in got] == [m.get_type() for m in kept], name
        assert all(_equal(a, b) for a, b in zip(got, kept)), name
        assert ours.skipped == len(expected) - len(kept), name


def test_a_frame_cut_across_datagrams_is_joined_by_pymavlinks_buffer():
    frame = _pack(mavlink.MAVLink_odometry_message(10000, 1, 8, 1.0, 2.0, 3.0, [1.0, 0.0, 0.0, 0.0], 0.1, 0.0,
                                                   0.0, 0.0, 0.0, 0.01, [math.nan] * 21, [math.nan] * 21, 0, 0, 0))
    decoder = SensorDecoder()
    assert decoder.messages(frame[:30]) == []
    got = decoder.messages(frame[30:] + frame)
    assert [m.get_type() for m in got] == ["ODOMETRY", "ODOMETRY"]
    assert struct.pack("<f", got[1].z) == struct.pack("<f", 3.0)


@settings(max_examples=300, deadline=None)
@given(st.lists(messages, min_size=1, max_size=6), st.integers(1, 255), st.integers(0, 255), st.integers(0, 255))
def test_frames_are_packed_byte_for_byte_as_pymavlink_packs_them(batch, system, component, first_seq):
    from protocols.mavlink_fast import Packer

    packer = Packer(system, component)
    packer.seq = first_seq
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    mav.seq = first_seq
    for msg in batch:
        expected = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        assert packer.pack(msg.get_msgId(), *(getattr(msg, f) for f in msg.fieldnames)) == expected
    assert packer.seq == mav.seq
