"""MAVLink 2 frames of the sim link's own messages, encoded and decoded without pymavlink's message objects.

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

:class:`Packer` encodes them (one sequence number per sender, as pymavlink's
``MAVLink`` object counts it), byte for byte as pymavlink's ``pack()`` does
(tested): MAVLink 2, unsigned, trailing zero bytes of the payload cut.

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
    wire: tuple[tuple[int, int], ...]  # (argument index in declared order, count) in wire order


def _definition(cls) -> _Definition:
    if any(t == "char" for t in cls.fieldtypes):
        raise ValueError(f"{cls.msgname} has a char field, which this decoder does not take")
    fields, k = [], 0
    for name, length in zip(cls.ordered_fieldnames, cls.lengths):
        fields.append((name, k, 0 if length == 1 else length))
        k += length
    declared = {wire_index: i for i, wire_index in enumerate(cls.orders)}
    wire = tuple((declared[j], 0 if length == 1 else length) for j, length in enumerate(cls.lengths))
    return _Definition(cls.msgname, cls.unpacker, cls.crc_extra, tuple(fields), wire)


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


class Packer:
    """MAVLink 2 frames of one sender (system, component) for the messages of FAST_IDS."""

    def __init__(self, system_id: int, component_id: int) -> None:
        if not 1 <= system_id <= 255 or not 0 <= component_id <= 255:
            raise ValueError(f"MAVLink system id must be 1..255 and component id 0..255, got {system_id!r}, "
                             f"{component_id!r}")
        self.system_id = system_id
        self.component_id = component_id
        self.seq = 0

    def pack(self, msg_id: int, *fields) -> bytes:
        """One frame of message ``msg_id`` with its fields in declared order (arrays as sequences)."""
        d = _DEFINITIONS[msg_id]
        flat: list = []
        for i, count in d.wire:
            if count:
                flat.extend(fields[i])
            else:
                flat.append(fields[i])
        payload = d.unpacker.pack(*flat).rstrip(b"\x00") or b"\x00"
        frame = HEADER.pack(STX_V2, len(payload), 0, 0, self.seq, self.system_id, self.component_id,
                            msg_id & 0xFFFF, msg_id >> 16) + payload
        crc = mavlink.x25crc(frame[1:])
        crc.accumulate(bytes((d.crc_extra,)))
        self.seq = (self.seq + 1) & 0xFF
        return frame + CRC.pack(crc.crc)
