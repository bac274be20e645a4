"""DroneCAN v0 thruster-bus contract: node ids, priorities, rates, timeouts, the
int14 scaling, and the encode/decode entry points both processes use.

The transport (ids, tail byte, CRC, segmentation, reassembly) is in
``protocols.dronecan_frames``; the DSDL payloads in ``protocols.dronecan_messages``.
The spec in prose is ``protocols/README.md``.

    symbol                    meaning                                       unit
    cmd                       normalised thruster command, + = thrust along  1 (-1..1)
                              the thruster's direction
    int14                     RawCommand value = round(cmd * 8191)           1 (-8191..8191)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from protocols.dronecan_frames import (
    CanFrame,
    DataType,
    Reassembler,
    Transfer,
    TransferKind,
    message_can_id,
    segment,
    service_can_id,
    transfer_bits_worst_case,
)
from protocols.dronecan_messages import (
    DATA_TYPES,
    ESC_STATUS,
    GET_NODE_INFO,
    INT14_MAX,
    NODE_STATUS,
    RAW_COMMAND,
    EscStatus,
    GetNodeInfoRequest,
    GetNodeInfoResponse,
    NodeStatus,
    RawCommand,
    decode_esc_status,
    decode_get_node_info_request,
    decode_get_node_info_response,
    decode_node_status,
    decode_raw_command,
    encode_esc_status,
    encode_get_node_info_request,
    encode_get_node_info_response,
    encode_node_status,
    encode_raw_command,
)

AUTOPILOT_NODE_ID = 10
ESC_NODE_ID_BASE = 20  # ESC node id = ESC_NODE_ID_BASE + esc_index

PRIORITY_RAW_COMMAND = 8  # libcanard "high": the control loop's output
PRIORITY_ESC_STATUS = 16  # "medium"
PRIORITY_NODE_STATUS = 24  # "low"
PRIORITY_GET_NODE_INFO = 30  # tools' request; the response reuses the request's priority

NODE_STATUS_PERIOD_S = 1.0
NODE_OFFLINE_TIMEOUT_S = 3.0  # uavcan.protocol.NodeStatus.OFFLINE_TIMEOUT_MS
ESC_STATUS_RATE_HZ = 20.0
ESC_STATUS_TIMEOUT_S = 0.5
ESC_COMMAND_TIMEOUT_S = 0.5

BITRATE_BPS = 1_000_000

Message = RawCommand | EscStatus | NodeStatus | GetNodeInfoRequest | GetNodeInfoResponse


def esc_node_id(esc_index: int) -> int:
    """Default node id of the ESC driving ``esc_index``."""
    if not 0 <= esc_index <= 31:
        raise ValueError(f"esc_index must be 0..31, got {esc_index!r}")
    return ESC_NODE_ID_BASE + esc_index


def int14_from_command(cmd: float) -> int:
    """RawCommand value of a normalised command in [-1, 1] (clamped): round(cmd * 8191)."""
    if math.isnan(cmd):
        raise ValueError("thruster command is NaN; expected a float in [-1, 1]")
    if cmd >= 1.0:
        return INT14_MAX
    if cmd <= -1.0:
        return -INT14_MAX
    return round(cmd * INT14_MAX)


def command_from_int14(value: int) -> float:
    """Normalised command in [-1, 1] of a RawCommand value (clamped to +-8191)."""
    if value >= INT14_MAX:
        return 1.0
    if value <= -INT14_MAX:
        return -1.0
    return value / INT14_MAX


class ThrustToCommand(Protocol):
    """The thruster curve of the vehicle file (uuv_autopilot.gnc.thruster_curve.ThrustCurve)."""

    def command_from_thrust(self, thrust_n: float) -> float: ...


def int14_from_thrust(
    thrust_n: Sequence[float], curves: Sequence[ThrustToCommand], failed: frozenset[int] = frozenset()
) -> tuple[int, ...]:
    """RawCommand values of per-thruster forces through each thruster's curve; 0 for the
    thrusters whose index is in ``failed`` (their force is not even looked at)."""
    if len(thrust_n) != len(curves):
        raise ValueError(f"got {len(thrust_n)} thrusts for {len(curves)} thruster curves")
    return tuple([
        0 if i in failed else int14_from_command(c.command_from_thrust(t))
        for i, (t, c) in enumerate(zip(thrust_n, curves))
    ])


_MESSAGE_ENCODERS = {
    RawCommand: (RAW_COMMAND, encode_raw_command),
    EscStatus: (ESC_STATUS, encode_esc_status),
    NodeStatus: (NODE_STATUS, encode_node_status),
}
_SEEDS = {dt.data_type_id: dt.signature_crc for dt in DATA_TYPES if not dt.service}
_SERVICE_SEED = GET_NODE_INFO.signature_crc


def message_frames(
    message: RawCommand | EscStatus | NodeStatus, *, source_node_id: int, transfer_id: int, priority: int
) -> tuple[CanFrame, ...]:
    """Frames of one broadcast message transfer."""
    entry = _MESSAGE_ENCODERS.get(type(message))
    if entry is None:
        raise ValueError(f"not a broadcast message type of ours: {type(message).__name__}")
    data_type, encode = entry
    can_id = message_can_id(priority, data_type.data_type_id, source_node_id)
    return segment(can_id, transfer_id, encode(message), _SEEDS[data_type.data_type_id])


def raw_command_frames(
    values: Sequence[int], *, source_node_id: int, transfer_id: int, priority: int = PRIORITY_RAW_COMMAND
) -> tuple[CanFrame, ...]:
    """Frames of a RawCommand carrying ``values`` (the hot path of the autopilot)."""
    payload = encode_raw_command(RawCommand(tuple(values)))
    can_id = message_can_id(priority, RAW_COMMAND.data_type_id, source_node_id)
    return segment(can_id, transfer_id, payload, _SEEDS[RAW_COMMAND.data_type_id])


def service_frames(
    message: GetNodeInfoRequest | GetNodeInfoResponse,
    *,
    source_node_id: int,
    destination_node_id: int,
    transfer_id: int,
    priority: int,
) -> tuple[CanFrame, ...]:
    """Frames of a GetNodeInfo request or response (a response reuses the request's transfer id)."""
    if isinstance(message, GetNodeInfoRequest):
        request, payload = True, encode_get_node_info_request(message)
    elif isinstance(message, GetNodeInfoResponse):
        request, payload = False, encode_get_node_info_response(message)
    else:
        raise ValueError(f"not a service type of ours: {type(message).__name__}")
    can_id = service_can_id(priority, GET_NODE_INFO.data_type_id, request, destination_node_id, source_node_id)
    return segment(can_id, transfer_id, payload, _SERVICE_SEED)


class TransferIds:
    """Per-session 5-bit transfer id counters of one sending node."""

    def __init__(self) -> None:
        self._next: dict[tuple[int, int, int], int] = {}

    def next(self, data_type: DataType, destination_node_id: int = 0) -> int:
        """Transfer id for the next transfer of ``data_type`` (to ``destination_node_id``)."""
        key = (data_type.data_type_id, int(data_type.service), destination_node_id)
        tid = self._next.get(key, 0)
        self._next[key] = (tid + 1) & 0x1F
        return tid


@dataclass(frozen=True, slots=True)
class Received:
    """A decoded message with the transfer it came in."""

    message: Message
    transfer: Transfer


_MESSAGE_DECODERS: dict[int, Callable[[bytes], Message]] = {
    RAW_COMMAND.data_type_id: decode_raw_command,
    ESC_STATUS.data_type_id: decode_esc_status,
    NODE_STATUS.data_type_id: decode_node_status,
}


def decode_transfer(transfer: Transfer) -> Message | None:
    """The message a transfer carries; None for a data type we do not decode."""
    if transfer.kind is TransferKind.MESSAGE:
        decode = _MESSAGE_DECODERS.get(transfer.data_type_id)
        return None if decode is None else decode(transfer.payload)
    if transfer.data_type_id != GET_NODE_INFO.data_type_id:
        return None
    if transfer.kind is TransferKind.REQUEST:
        return decode_get_node_info_request(transfer.payload)
    return decode_get_node_info_response(transfer.payload)


class Decoder:
    """Frames in, typed messages out: reassembly plus payload decoding.

    ``local_node_ids`` are the node ids on this side of the bus: their own frames
    echoed back are ignored, and only services addressed to them are decoded.
    ``push`` returns None or a Received, or raises ProtocolError for a malformed
    frame or transfer of ours.
    """

    def __init__(
        self,
        *,
        local_node_ids: Sequence[int] | frozenset[int] = (),
        data_types: Sequence[DataType] = DATA_TYPES,
        transfer_timeout_s: float = 1.0,
    ) -> None:
        self.reassembler = Reassembler(
            tuple(data_types), local_node_ids=frozenset(local_node_ids), timeout_s=transfer_timeout_s
        )

    def push(self, can_id: int, data: bytes, now_s: float) -> Received | None:
        transfer = self.reassembler.push(can_id, data, now_s)
        if transfer is None:
            return None
        message = decode_transfer(transfer)
        if message is None:
            return None
        return Received(message, transfer)

    def expire(self, now_s: float) -> int:
        """Drop partial transfers older than the timeout; return how many."""
        return self.reassembler.expire(now_s)


def raw_command_payload_bytes(thrusters: int) -> int:
    if not 0 <= thrusters <= 20:
        raise ValueError(f"RawCommand carries 0..20 thrusters, got {thrusters!r}")
    return (14 * thrusters + 7) // 8


def bus_load_percent(
    thrusters: int,
    command_rate_hz: float,
    *,
    status_rate_hz: float = ESC_STATUS_RATE_HZ,
    node_status_rate_hz: float = 1.0 / NODE_STATUS_PERIOD_S,
    bitrate_bps: float = BITRATE_BPS,
) -> float:
    """Bus load in percent of ``bitrate_bps`` with worst-case bit stuffing.

    Counts RawCommand at ``command_rate_hz``, one esc.Status per thruster at
    ``status_rate_hz``, and NodeStatus from the autopilot and every ESC node.
    """
    if command_rate_hz < 0 or status_rate_hz < 0 or node_status_rate_hz < 0 or bitrate_bps <= 0:
        raise ValueError("rates must be >= 0 and the bitrate > 0")
    bits_per_s = (
        command_rate_hz * transfer_bits_worst_case(raw_command_payload_bytes(thrusters))
        + thrusters * status_rate_hz * transfer_bits_worst_case(ESC_STATUS.max_payload_bytes)
        + (thrusters + 1) * node_status_rate_hz * transfer_bits_worst_case(NODE_STATUS.max_payload_bytes)
    )
    return 100.0 * bits_per_s / bitrate_bps
