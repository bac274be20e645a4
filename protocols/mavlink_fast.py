"""MAVLink 2 frames of the sim link's own messages, split and decoded without pymavlink's byte parser.

A sim-link datagram carries one control period: four to ten messages (HIL_SENSOR at
the IMU rate, the other sensors at theirs, then ODOMETRY). pymavlink parses them byte
by byte and builds a message object per message, about 12 us each on this kind of
machine, which a lockstep tick waits for; this module takes whole frames instead.
pymavlink stays the reference: the definitions (field order, types, lengths, CRC
extra) are read from its dialect's classes and its CRC is the check, and a test holds
every message decoded here equal to pymavlink's decoding of the same bytes.

:func:`split` decodes the leading run of well-formed MAVLink 2 frames of the message
ids in :data:`FAST_IDS` and stops at the first thing it does not take (another
message, a v1 frame, a bad CRC, a signature, garbage, a cut frame), returning the
offset of that byte: the caller hands the rest to pymavlink's robust parser, so what
is skipped or rejected there stays exactly as before.

Frame (MAVLink 2): 0xFD, len, incompat_flags, compat_flags, seq, sysid, compid,
msgid (u24 little endian), payload (len bytes, trailing zeros cut), CRC-16/MCRF4XX
(u16) over everything after 0xFD plus the message's CRC extra.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

STX_V2 = 0xFD
HEADER = struct.Struct("<BBBBBBBHB")  # stx, len, incompat, compat, seq, sysid, compid, msgid low 16, msgid high 8
CRC = struct.Struct("<H")


class FastMessage:
    """One decoded message: its fields as attributes (arrays as lists) and pymavlink's accessors."""

    __slots__ = ("__dict__", "_type", "_msg_id", "_src_system", "_src_component")

    def __init__(self, msg_type: str, msg_id: int, src_system: int, src_component: int) -> None:
        self._type = msg_type
        self._msg_id = msg_id
        self._src_system = src_system
        self._src_component = src_component

    def get_type(self) -> str:
        return self._type

    def get_msgId(self) -> int:  # noqa: N802 (pymavlink's name)
        return self._msg_id

    def get_srcSystem(self) -> int:  # noqa: N802
        return self._src_system

    def get_srcComponent(self) -> int:  # noqa: N802
        return self._src_component


@dataclass(frozen=True)
class _Definition:
    name: str
    unpacker: struct.Struct
    crc_extra: int
    fields: tuple[tuple[str, int, int], ...]  # (name, first value, count) in wire order; count 0: a scalar


def _definition(cls) -> _Definition:
    if any(t == "char" for t in cls.fieldtypes):
        raise ValueError(f"{cls.msgname} has a char field, which this decoder does not take")
    fields, k = [], 0
    for name, length in zip(cls.ordered_fieldnames, cls.lengths):
        fields.append((name, k, 0 if length == 1 else length))
        k += length
    return _Definition(cls.msgname, cls.unpacker, cls.crc_extra, tuple(fields))


FAST_IDS = (mavlink.MAVLINK_MSG_ID_HIL_SENSOR, mavlink.MAVLINK_MSG_ID_HIL_GPS, mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR,
            mavlink.MAVLINK_MSG_ID_VISION_POSITION_DELTA, mavlink.MAVLINK_MSG_ID_ODOMETRY)
_DEFINITIONS = {i: _definition(mavlink.mavlink_map[i]) for i in FAST_IDS}


def split(data: bytes) -> tuple[list[FastMessage], int]:
    """The messages of the leading well-formed frames of ``data`` and the offset where they end (module docstring)."""
    out: list[FastMessage] = []
    offset, end = 0, len(data)
    while offset + HEADER.size <= end:
        stx, length, incompat, _, _, sysid, compid, low, high = HEADER.unpack_from(data, offset)
        msg_id = low | high << 16
        d = _DEFINITIONS.get(msg_id)
        frame_end = offset + HEADER.size + length + CRC.size
        if stx != STX_V2 or incompat or d is None or frame_end > end or length > d.unpacker.size:
            break
        crc = mavlink.x25crc(data[offset + 1:frame_end - CRC.size])
        crc.accumulate(bytes((d.crc_extra,)))
        if crc.crc != CRC.unpack_from(data, frame_end - CRC.size)[0]:
            break
        payload = data[offset + HEADER.size:frame_end - CRC.size]
        values = d.unpacker.unpack(payload + bytes(d.unpacker.size - length))
        msg = FastMessage(d.name, msg_id, sysid, compid)
        fields = msg.__dict__
        for name, first, count in d.fields:
            fields[name] = values[first] if not count else list(values[first:first + count])
        out.append(msg)
        offset = frame_end
    return out, offset
