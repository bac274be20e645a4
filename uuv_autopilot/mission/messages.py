"""Typed inbound mission messages, from decoded pymavlink messages (attributes read, pymavlink not imported).

:func:`translate` turns MISSION_COUNT, MISSION_REQUEST_LIST, MISSION_REQUEST_INT,
MISSION_REQUEST, MISSION_ITEM_INT, MISSION_ITEM, MISSION_ACK,
MISSION_CLEAR_ALL, MISSION_SET_CURRENT and MISSION_WRITE_PARTIAL_LIST into
the frozen dataclasses below (each with its :class:`Source` and receive time,
as :mod:`uuv_autopilot.mavlink_messages`), None for any other message. Both
item messages become one :class:`MissionItemIn` carrying a
:class:`~uuv_autopilot.mission.items.MissionItem` as MISSION_ITEM_INT would:
the float MISSION_ITEM's x, y are scaled to integers here (degrees * 1e7, or
metres * 1e4 in LOCAL_NED). A float position that cannot be scaled (not
finite, outside int32) is not malformed framing but a bad item: it is kept as
``invalid`` so the protocol answers the MISSION_ACK ArduPilot would
(INVALID_PARAM5_X / 6_Y). Fields outside their wire types raise
:class:`ProtocolError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from protocols.ardusub import Frame
from protocols.errors import ProtocolError
from protocols.mission import DEG_E7, LOCAL_M_E4, MissionMsgId, MissionResult
from uuv_autopilot.mavlink_messages import Source
from uuv_autopilot.mission.items import INT32_MAX, INT32_MIN, MissionItem


@dataclass(frozen=True)
class MissionCount:
    source: Source
    time_s: float
    target_system: int
    target_component: int
    count: int
    mission_type: int


@dataclass(frozen=True)
class MissionRequestList:
    source: Source
    time_s: float
    target_system: int
    target_component: int
    mission_type: int


@dataclass(frozen=True)
class MissionRequest:
    """MISSION_REQUEST_INT, or the legacy MISSION_REQUEST (legacy True): both answered with MISSION_ITEM_INT."""

    source: Source
    time_s: float
    target_system: int
    target_component: int
    seq: int
    mission_type: int
    legacy: bool


@dataclass(frozen=True)
class MissionItemIn:
    """MISSION_ITEM_INT, or MISSION_ITEM (from_float True) scaled to it; invalid: why it cannot be stored."""

    source: Source
    time_s: float
    target_system: int
    target_component: int
    item: MissionItem
    from_float: bool
    invalid: MissionResult | None = None


@dataclass(frozen=True)
class MissionAckIn:
    source: Source
    time_s: float
    target_system: int
    target_component: int
    result: int
    mission_type: int


@dataclass(frozen=True)
class MissionClearAll:
    source: Source
    time_s: float
    target_system: int
    target_component: int
    mission_type: int


@dataclass(frozen=True)
class MissionSetCurrent:
    source: Source
    time_s: float
    target_system: int
    target_component: int
    seq: int


@dataclass(frozen=True)
class MissionWritePartialList:
    """Replace items start_index..end_index (end_index -1: to the end), ArduPilot's partial upload."""

    source: Source
    time_s: float
    target_system: int
    target_component: int
    start_index: int
    end_index: int
    mission_type: int


MissionInbound = (
    MissionCount | MissionRequestList | MissionRequest | MissionItemIn | MissionAckIn | MissionClearAll |
    MissionSetCurrent | MissionWritePartialList
)


def _mission_type(m: Any) -> int:
    # a MAVLink 1 message lacks the extension field: it means MISSION
    return int(getattr(m, "mission_type", 0) or 0)


def _scaled(value: float, scale: float) -> int | None:
    if not math.isfinite(value):
        return None
    v = round(value * scale)
    return v if INT32_MIN <= v <= INT32_MAX else None


def _item(m: Any, source: Source, time_s: float, from_float: bool) -> MissionItemIn:
    x, y, invalid = m.x, m.y, None
    if from_float:
        scale = LOCAL_M_E4 if m.frame == Frame.LOCAL_NED else DEG_E7
        x, y = _scaled(m.x, scale), _scaled(m.y, scale)
        if x is None or y is None:
            invalid = MissionResult.INVALID_PARAM5_X if x is None else MissionResult.INVALID_PARAM6_Y
            x, y = x or 0, y or 0
    try:
        item = MissionItem(
            seq=m.seq, frame=m.frame, command=m.command, current=m.current, autocontinue=m.autocontinue,
            param1=m.param1, param2=m.param2, param3=m.param3, param4=m.param4, x=x, y=y, z=m.z,
            mission_type=_mission_type(m),
        )
    except ValueError as ex:
        raise ProtocolError(f"{'MISSION_ITEM' if from_float else 'MISSION_ITEM_INT'}: {ex}") from ex
    return MissionItemIn(source, time_s, m.target_system, m.target_component, item, from_float, invalid)


_TRANSLATORS = {
    MissionMsgId.MISSION_COUNT: lambda m, s, t: MissionCount(
        s, t, m.target_system, m.target_component, m.count, _mission_type(m)),
    MissionMsgId.MISSION_REQUEST_LIST: lambda m, s, t: MissionRequestList(
        s, t, m.target_system, m.target_component, _mission_type(m)),
    MissionMsgId.MISSION_REQUEST_INT: lambda m, s, t: MissionRequest(
        s, t, m.target_system, m.target_component, m.seq, _mission_type(m), False),
    MissionMsgId.MISSION_REQUEST: lambda m, s, t: MissionRequest(
        s, t, m.target_system, m.target_component, m.seq, _mission_type(m), True),
    MissionMsgId.MISSION_ITEM_INT: lambda m, s, t: _item(m, s, t, False),
    MissionMsgId.MISSION_ITEM: lambda m, s, t: _item(m, s, t, True),
    MissionMsgId.MISSION_ACK: lambda m, s, t: MissionAckIn(
        s, t, m.target_system, m.target_component, m.type, _mission_type(m)),
    MissionMsgId.MISSION_CLEAR_ALL: lambda m, s, t: MissionClearAll(
        s, t, m.target_system, m.target_component, _mission_type(m)),
    MissionMsgId.MISSION_SET_CURRENT: lambda m, s, t: MissionSetCurrent(
        s, t, m.target_system, m.target_component, m.seq),
    MissionMsgId.MISSION_WRITE_PARTIAL_LIST: lambda m, s, t: MissionWritePartialList(
        s, t, m.target_system, m.target_component, m.start_index, m.end_index, _mission_type(m)),
}


def translate(msg: Any, source: Source, time_s: float) -> MissionInbound | None:
    """The typed form of a decoded mission message, None if it is not one."""
    fn = _TRANSLATORS.get(msg.get_msgId())
    if fn is None:
        return None
    return fn(msg, source, time_s)
