"""The independent DroneCAN decoder of the tests: the ``dronecan`` package.

Feeds raw frames (or a ``candump -L`` recording) through dronecan's own frame and
transfer machinery (dronecan.transport.Frame, TransferManager, Transfer.from_frames)
offline, without a dronecan node or any networking. Our code is not used here.

    result = decode_candump_log("bus.log")
    assert result.invalid == 0, result.errors
    [t.payload.cmd for t in result.transfers if t.type_name == "uavcan.equipment.esc.RawCommand"]
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

import dronecan
from dronecan.transport import Frame, Transfer, TransferManager

_LINE = re.compile(r"^\((?P<ts>[0-9.]+)\)\s+(?P<chan>\S+)\s+(?P<id>[0-9A-Fa-f]+)#(?P<data>\S*)")
_CAN_EFF_FLAG = 0x80000000
_CAN_ERR_FLAG = 0x20000000


@dataclass(frozen=True)
class LoggedFrame:
    timestamp_s: float
    channel: str
    can_id: int
    extended: bool
    data: bytes


@dataclass(frozen=True)
class OracleTransfer:
    """One transfer as dronecan decoded it; ``payload`` is dronecan's message object."""

    timestamp_s: float | None
    type_name: str
    data_type_id: int
    kind: str  # "message", "request" or "response"
    priority: int
    source_node_id: int
    destination_node_id: int | None
    transfer_id: int
    frame_count: int
    payload: object


@dataclass(frozen=True)
class OracleResult:
    """Everything dronecan made of a frame sequence.

    ``invalid`` counts transfers dronecan rejected (tail byte, toggle, transfer id,
    CRC, unknown type, undecodable payload); ``errors`` says why for each.
    ``incomplete`` counts transfers that started but never ended (a restart with a
    new start frame, or the recording stopped mid-transfer); ``orphans`` counts
    continuation frames with no start (the recording began mid-transfer);
    ``skipped`` counts frames that cannot be DroneCAN (11-bit, remote, error, FD).
    """

    transfers: tuple[OracleTransfer, ...]
    invalid: int
    errors: tuple[str, ...]
    incomplete: int
    orphans: int
    skipped: int
    frames: int

    def of_type(self, type_name: str) -> tuple[OracleTransfer, ...]:
        return tuple(t for t in self.transfers if t.type_name == type_name)


def parse_candump_log(path: str) -> list[LoggedFrame]:
    """Frames of a ``candump -L`` file (python-can's CanutilsLogWriter output included).

    Remote, error and CAN FD lines are returned with ``extended=False`` so the oracle skips them.
    """
    frames = []
    with open(path, encoding="ascii") as f:
        for number, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            m = _LINE.match(line)
            if m is None:
                raise ValueError(f"{path}:{number}: not a candump -L line: {line!r}")
            ident, data = m.group("id"), m.group("data")
            can_id = int(ident, 16)
            dronecan_frame = len(ident) == 8 and not can_id & _CAN_ERR_FLAG and not data.startswith(("R", "#"))
            payload = bytes.fromhex(data) if dronecan_frame else b""
            frames.append(
                LoggedFrame(float(m.group("ts")), m.group("chan"), can_id & 0x1FFFFFFF, dronecan_frame, payload)
            )
    return frames


def _kind(transfer: Transfer) -> str:
    if not transfer.service_not_message:
        return "message"
    return "request" if transfer.request_not_response else "response"


def _type_name(transfer: Transfer) -> str:
    compound = dronecan.dsdl.CompoundType
    kind = compound.KIND_SERVICE if transfer.service_not_message else compound.KIND_MESSAGE
    return dronecan.DATATYPES[(transfer.data_type_id, kind)].full_name


def decode_frames(frames: Iterable[tuple[int, bytes]] | Iterable[LoggedFrame] | Iterable[object]) -> OracleResult:
    """Decode frames with dronecan.

    Accepts ``LoggedFrame``s, objects with ``can_id`` and ``data`` (our CanFrame), or
    ``(can_id, data)`` pairs; all are taken as 29-bit frames unless a LoggedFrame says not.
    """
    manager = TransferManager()
    transfers = []
    errors = []
    incomplete = orphans = skipped = count = 0
    for item in frames:
        count += 1
        timestamp = None
        if isinstance(item, LoggedFrame):
            if not item.extended:
                skipped += 1
                continue
            can_id, data, timestamp = item.can_id, item.data, item.timestamp_s
        elif hasattr(item, "can_id"):
            can_id, data = item.can_id, item.data
        else:
            can_id, data = item
        if not data:
            errors.append(f"frame {can_id:08X} has no tail byte")
            continue
        frame = Frame(can_id, bytes(data), ts_monotonic=timestamp)
        key = frame.transfer_key
        if frame.start_of_transfer and key in manager.active_transfers:
            incomplete += 1
        elif not frame.start_of_transfer and key not in manager.active_transfers:
            orphans += 1
        complete = manager.receive_frame(frame)
        if complete is None:
            continue
        transfer = Transfer()
        try:
            transfer.from_frames(complete)
            name = _type_name(transfer)
        except Exception as ex:  # the oracle reports every way dronecan rejects a transfer
            errors.append(f"{can_id:08X} ({len(complete)} frames): {type(ex).__name__}: {ex}")
            continue
        transfers.append(
            OracleTransfer(
                timestamp_s=transfer.ts_monotonic,
                type_name=name,
                data_type_id=transfer.data_type_id,
                kind=_kind(transfer),
                priority=transfer.transfer_priority,
                source_node_id=transfer.source_node_id,
                destination_node_id=transfer.dest_node_id if transfer.service_not_message else None,
                transfer_id=transfer.transfer_id,
                frame_count=len(complete),
                payload=transfer.payload,
            )
        )
    incomplete += len(manager.active_transfers)
    return OracleResult(tuple(transfers), len(errors), tuple(errors), incomplete, orphans, skipped, count)


def decode_candump_log(path: str) -> OracleResult:
    """Decode a ``candump -L`` recording with dronecan."""
    return decode_frames(parse_candump_log(path))
