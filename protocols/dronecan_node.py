"""The DroneCAN node core both ends of the thruster bus compose: one or several nodes on one python-can bus.

What every node of ours does, whatever it is for:

- one ``CanPort`` for all its node ids: their own frames echoed back are dropped by the
  source node id in the CAN id, before any decoding;
- reassembly and decoding (``Reassembler``, ``protocols.dronecan.decode_transfer``); a
  malformed transfer of ours is counted (``stats``) and dropped, never raised;
- transfer ids per (sending node, data type, destination);
- ``poll`` yields every received transfer as an ``Inbound`` (decoded message, source node
  id, the poll's time) and answers ``GetNodeInfo`` itself, from the addressed node;
- NodeStatus at 1 Hz from every node on a fixed grid (``Schedule``), node k of n offset
  by k/n of a period, with its uptime, the health its owner reports, MODE_OPERATIONAL;
- start-up: the first ``start``, ``poll`` or ``publish_node_status`` is uptime 0 and the
  first NodeStatus of node 0; ``close`` announces MODE_OFFLINE from every node that is
  not silent, and the core then refuses to send or poll. ``silence`` makes one node send
  and answer nothing from then on (an ESC that died with its thruster).

Time is injected (``now_s``, any monotonic clock, seconds).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import can

from protocols.canbus import CanPort
from protocols.dronecan import (
    DATA_TYPES,
    NODE_STATUS_PERIOD_S,
    PRIORITY_NODE_STATUS,
    Message,
    TransferIds,
    decode_transfer,
    message_frames,
    service_frames,
)
from protocols.dronecan_frames import MAX_NODE_ID, CanFrame, DataType, Reassembler
from protocols.dronecan_messages import (
    NODE_STATUS,
    GetNodeInfoRequest,
    GetNodeInfoResponse,
    HardwareVersion,
    NodeHealth,
    NodeMode,
    NodeStatus,
    SoftwareVersion,
)
from protocols.errors import LinkError, ProtocolError

log = logging.getLogger(__name__)

_UPTIME_MAX = 0xFFFFFFFF


@dataclass(frozen=True, slots=True)
class NodeIdentity:
    """Who one node is, as GetNodeInfo tells it."""

    node_id: int
    name: str
    software_version: SoftwareVersion
    hardware_version: HardwareVersion

    def __post_init__(self) -> None:
        if not 1 <= self.node_id <= MAX_NODE_ID:
            raise ValueError(f"node_id must be 1..{MAX_NODE_ID}, got {self.node_id!r}")


@dataclass(frozen=True, slots=True)
class Inbound:
    """One received transfer: its decoded message, the node that sent it, the time of the poll that got it."""

    message: Message
    source_node_id: int
    received_s: float


@dataclass(frozen=True, slots=True)
class NodeStats:
    frames_sent: int
    frames_received: int  # every frame read off the bus, own echoes and skipped frames included
    transfers_received: int
    protocol_errors: int
    last_protocol_error: str | None


class Schedule:
    """Deadlines on a fixed period grid for ``count`` senders, sender k starting k/count of a period late.

    After a pause longer than a period the next deadline is one period from now: no burst to catch up.
    ``next_s`` is the earliest deadline of all, so a caller can skip the senders until then.
    """

    def __init__(self, period_s: float, count: int) -> None:
        if not period_s > 0.0 or count < 1:
            raise ValueError(f"a schedule needs a period > 0 s and >= 1 sender, got {period_s!r} s, {count!r}")
        self._period_s = period_s
        self._due_s = [0.0] * count
        self.next_s = 0.0

    def start(self, now_s: float) -> None:
        n = len(self._due_s)
        self._due_s = [now_s + k * self._period_s / n for k in range(n)]
        self.next_s = now_s

    def due(self, k: int, now_s: float) -> bool:
        """True when sender k is due at ``now_s``; its next deadline is then set."""
        due_s = self._due_s[k]
        if now_s < due_s:
            return False
        following = due_s + self._period_s
        self._due_s[k] = following if following > now_s else now_s + self._period_s
        self.next_s = min(self._due_s)
        return True


class DroneCanNode:
    """The nodes ``identities`` on one python-can bus (module docstring); the caller owns the bus.

    ``health(node_id, now_s)`` is the health each node reports in NodeStatus and GetNodeInfo.
    ``admit`` goes to the port (``CanPort``): it may refuse frames of other nodes.
    """

    def __init__(
        self,
        bus: can.BusABC,
        identities: Sequence[NodeIdentity],
        *,
        health: Callable[[int, float], NodeHealth],
        recorder: can.Listener | None = None,
        admit: Callable[[CanFrame], bool] | None = None,
        max_frames_per_poll: int = 2000,
    ) -> None:
        ids = tuple(identity.node_id for identity in identities)
        if not ids or len(set(ids)) != len(ids):
            raise ValueError(f"a DroneCAN node core needs one or more distinct node ids, got {ids}")
        if max_frames_per_poll < 1:
            raise ValueError(f"max_frames_per_poll must be >= 1, got {max_frames_per_poll!r}")
        self.node_ids = ids
        self._identity = {identity.node_id: identity for identity in identities}
        self._health = health
        self._max_frames = max_frames_per_poll
        self._port = CanPort(bus, recorder=recorder, own_node_ids=ids, admit=admit)
        self._reassembler = Reassembler(DATA_TYPES, local_node_ids=ids)
        self._tids = {node_id: TransferIds() for node_id in ids}
        self._node_status = Schedule(NODE_STATUS_PERIOD_S, len(ids))
        self._silent: set[int] = set()
        self.started_s: float | None = None
        self._closed = False
        self._frames_sent = 0
        self._transfers = 0
        self._errors = 0
        self._last_error: str | None = None

    def start(self, now_s: float) -> bool:
        """Start the nodes' clock at ``now_s`` on the first call (uptime 0, first NodeStatus due); True then."""
        if self.started_s is not None:
            return False
        self.started_s = now_s
        self._node_status.start(now_s)
        return True

    def silence(self, node_id: int) -> None:
        """From now on node ``node_id`` sends nothing and answers nothing."""
        if node_id not in self._identity:
            raise ValueError(f"no node {node_id} here; have {self.node_ids}")
        self._silent.add(node_id)

    def is_silent(self, node_id: int) -> bool:
        return node_id in self._silent

    @property
    def receiving(self) -> bool:
        """A multi-frame transfer has begun and waits for its next frames."""
        return self._reassembler.pending_sessions > 0

    def transfer_id(self, node_id: int, data_type: DataType, destination_node_id: int = 0) -> int:
        """Transfer id of the next transfer of ``data_type`` from ``node_id`` (to ``destination_node_id``)."""
        return self._tids[node_id].next(data_type, destination_node_id)

    def send(self, frames: Iterable[CanFrame]) -> int:
        """Send frames in order (LinkError when the bus fails); return how many."""
        self._check_open()
        sent = self._port.send(frames)
        self._frames_sent += sent
        return sent

    def wait(self, timeout_s: float) -> None:
        """Block until a frame may be pending or ``timeout_s`` passed."""
        self._port.wait(timeout_s)

    def poll(self, now_s: float) -> Iterator[Inbound]:
        """Yield every transfer pending on the bus (reading at most ``max_frames_per_poll`` frames).

        GetNodeInfo requests are answered here, not yielded. Consume the iterator to its end:
        stale partial transfers are dropped then.
        """
        self._check_open()
        if self.started_s is None:
            self.start(now_s)
        port = self._port
        reassembler = self._reassembler
        limit = port.frames_read + self._max_frames
        while port.frames_read < limit:
            frame = port.receive()
            if frame is None:
                break
            try:
                transfer = reassembler.push(frame.can_id, frame.data, now_s)
                message = None if transfer is None else decode_transfer(transfer)
            except ProtocolError as ex:
                self._errors += 1
                self._last_error = str(ex)
                log.debug("dropped malformed DroneCAN frame: %s", ex)
                continue
            if transfer is None or message is None:
                continue
            self._transfers += 1
            if isinstance(message, GetNodeInfoRequest):
                self._answer_node_info(transfer.destination_node_id, transfer.source_node_id,
                                       transfer.transfer_id, transfer.priority, now_s)
                continue
            yield Inbound(message, transfer.source_node_id, now_s)
        reassembler.expire(now_s)

    def _answer_node_info(self, node_id: int, client_id: int, transfer_id: int, priority: int, now_s: float) -> None:
        if node_id in self._silent:
            return
        identity = self._identity[node_id]
        response = GetNodeInfoResponse(
            self._status(node_id, now_s, NodeMode.OPERATIONAL),
            identity.software_version,
            identity.hardware_version,
            identity.name,
        )
        self.send(service_frames(response, source_node_id=node_id, destination_node_id=client_id,
                                 transfer_id=transfer_id, priority=priority))

    def _status(self, node_id: int, now_s: float, mode: NodeMode) -> NodeStatus:
        uptime = int(max(0.0, now_s - self.started_s))
        return NodeStatus(min(uptime, _UPTIME_MAX), self._health(node_id, now_s), mode)

    def _node_status_frames(self, node_id: int, now_s: float, mode: NodeMode) -> tuple[CanFrame, ...]:
        return message_frames(self._status(node_id, now_s, mode), source_node_id=node_id,
                              transfer_id=self.transfer_id(node_id, NODE_STATUS), priority=PRIORITY_NODE_STATUS)

    def publish_node_status(self, now_s: float) -> int:
        """Send the NodeStatus of every node that is due and not silent; return frames sent."""
        if self.started_s is None:
            self.start(now_s)
        schedule = self._node_status
        if now_s < schedule.next_s:
            return 0
        frames: list[CanFrame] = []
        for k, node_id in enumerate(self.node_ids):
            if node_id not in self._silent and schedule.due(k, now_s):
                frames.extend(self._node_status_frames(node_id, now_s, NodeMode.OPERATIONAL))
        return self.send(frames) if frames else 0

    @property
    def frames_received(self) -> int:
        """Every frame read off the bus so far (``stats.frames_received``, without building the stats)."""
        return self._port.frames_read

    @property
    def stats(self) -> NodeStats:
        return NodeStats(self._frames_sent, self._port.frames_read, self._transfers, self._errors, self._last_error)

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"DroneCAN node(s) {', '.join(map(str, self.node_ids))} closed; make a new one to go on")

    def close(self, now_s: float | None = None) -> None:
        """Announce MODE_OFFLINE once from every node not silent (when ``now_s`` is given and the
        nodes have started), then refuse to send or poll; idempotent. The bus stays open: it is the caller's."""
        if self._closed:
            return
        if now_s is not None and self.started_s is not None:
            frames = [f for node_id in self.node_ids if node_id not in self._silent
                      for f in self._node_status_frames(node_id, now_s, NodeMode.OFFLINE)]
            try:
                self.send(frames)
            except LinkError as ex:
                log.warning("could not announce MODE_OFFLINE on close: %s", ex)
        self._closed = True
