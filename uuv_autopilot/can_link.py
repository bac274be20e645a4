"""Autopilot end of the DroneCAN thruster bus.

Owns the newtons -> wire conversion: ``send_thrust`` takes the thrust demand of each
thruster (vehicle-file order) through its curve to one int14 per ESC index, zero for
failed thrusters and unused ESC indices, and broadcasts one
uavcan.equipment.esc.RawCommand (every control period; ``send_zero`` while disarmed,
``resend`` when lockstep repeats a tick). Tracks every ESC from its esc.Status and
NodeStatus and declares an ESC lost when it goes silent. Its own node (NodeStatus at
1 Hz, GetNodeInfo, MODE_OFFLINE on close) is the shared core,
``protocols.dronecan_node``. Time is injected: every method that depends on it takes
``now_s`` (any monotonic clock, seconds), so lockstep tests can step it.

An ESC is ALIVE while its last esc.Status is at most ``status_timeout_s`` old and
its node's last NodeStatus (or, before the first one, its first Status) at most
``node_offline_timeout_s`` (3 s, the DroneCAN rule) old, and the node has not
announced MODE_OFFLINE. It is UNSEEN until its first Status, LOST afterwards.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import can

from protocols.dronecan import (
    AUTOPILOT_NODE_ID,
    ESC_STATUS_TIMEOUT_S,
    NODE_OFFLINE_TIMEOUT_S,
    PRIORITY_RAW_COMMAND,
    ThrustToCommand,
    int14_from_thrust,
    raw_command_frames,
)
from protocols.dronecan_messages import (
    RAW_COMMAND,
    RAW_COMMAND_MAX_VALUES,
    EscStatus,
    HardwareVersion,
    NodeHealth,
    NodeMode,
    NodeStatus,
    SoftwareVersion,
)
from protocols.dronecan_node import DroneCanNode, Inbound, NodeIdentity
from uuv_autopilot.escs import EscLinkState, EscSnapshot

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class CanLinkStats:
    frames_sent: int
    frames_received: int
    transfers_received: int
    protocol_errors: int
    foreign_esc_status: int
    last_protocol_error: str | None


class _Esc:
    __slots__ = ("status", "node_id", "last_status_s", "first_status_s", "state")

    def __init__(self) -> None:
        self.status: EscStatus | None = None
        self.node_id: int | None = None
        self.last_status_s: float | None = None
        self.first_status_s: float | None = None
        self.state = EscLinkState.UNSEEN


class CanLink:
    """The autopilot's DroneCAN node on one python-can bus (the caller owns the bus).

    ``outputs`` are the thrusters in vehicle-file order, each (esc_index, curve) with
    ``curve.command_from_thrust``; ``esc_count`` is the length of every RawCommand.
    """

    def __init__(
        self,
        bus: can.BusABC,
        *,
        outputs: Sequence[tuple[int, ThrustToCommand]],
        esc_count: int,
        node_id: int = AUTOPILOT_NODE_ID,
        status_timeout_s: float = ESC_STATUS_TIMEOUT_S,
        node_offline_timeout_s: float = NODE_OFFLINE_TIMEOUT_S,
        node_name: str = "org.uuv.autopilot",
        software_version: SoftwareVersion = SoftwareVersion(0, 1),
        hardware_version: HardwareVersion = HardwareVersion(0, 0),
        command_priority: int = PRIORITY_RAW_COMMAND,
        recorder: can.Listener | None = None,
        max_frames_per_poll: int = 2000,
    ) -> None:
        if not 1 <= esc_count <= RAW_COMMAND_MAX_VALUES:
            raise ValueError(
                f"esc_count must be 1..{RAW_COMMAND_MAX_VALUES} (RawCommand holds 20 values), got {esc_count!r}"
            )
        esc_of = tuple(esc_index for esc_index, _ in outputs)
        if len(set(esc_of)) != len(esc_of) or not all(0 <= e < esc_count for e in esc_of):
            raise ValueError(f"thruster ESC indices must be distinct and 0..{esc_count - 1}, got {esc_of}")
        if not 0.0 < status_timeout_s <= node_offline_timeout_s:
            raise ValueError(
                f"need 0 < status_timeout_s <= node_offline_timeout_s, got {status_timeout_s!r}, "
                f"{node_offline_timeout_s!r}"
            )
        self.node_id = node_id
        self.esc_count = esc_count
        self._esc_of = esc_of
        self._curves = tuple(curve for _, curve in outputs)
        self._status_timeout_s = status_timeout_s
        self._offline_timeout_s = node_offline_timeout_s
        self._priority = command_priority
        self._node = DroneCanNode(
            bus,
            (NodeIdentity(node_id, node_name, software_version, hardware_version),),
            health=lambda _node_id, _now_s: self.health,
            recorder=recorder,
            max_frames_per_poll=max_frames_per_poll,
        )
        self._escs = [_Esc() for _ in range(esc_count)]
        self._node_status: dict[int, tuple[NodeStatus, float]] = {}
        self.health = NodeHealth.OK
        self._last: tuple[int, ...] = (0,) * esc_count
        self._foreign = 0

    # sending

    @property
    def last_values(self) -> tuple[int, ...]:
        """The int14 values of the last RawCommand sent, per ESC index (zeros before the first)."""
        return self._last

    def send_command(self, values: Sequence[int], now_s: float) -> None:
        """Broadcast one RawCommand with one int14 per ESC index (-8191..8191)."""
        if len(values) != self.esc_count:
            raise ValueError(f"RawCommand needs {self.esc_count} values (one per ESC), got {len(values)}")
        node = self._node
        node.start(now_s)
        frames = raw_command_frames(
            values,
            source_node_id=self.node_id,
            transfer_id=node.transfer_id(self.node_id, RAW_COMMAND),
            priority=self._priority,
        )
        node.send(frames)
        self._last = tuple(values)

    def send_thrust(self, command_n: Sequence[float], failed: frozenset[int], now_s: float) -> None:
        """Broadcast the thrust demand of each thruster (N, vehicle-file order) through its curve as int14
        per ESC index; zero for the thrusters in ``failed`` (vehicle-file indices) and unused ESC indices."""
        if len(command_n) != len(self._curves):
            raise ValueError(
                f"send_thrust needs one thrust per thruster ({len(self._curves)}, vehicle-file order), "
                f"got {len(command_n)}"
            )
        values = [0] * self.esc_count
        for esc_index, value in zip(self._esc_of, int14_from_thrust(command_n, self._curves, failed)):
            values[esc_index] = value
        self.send_command(values, now_s)

    def send_zero(self, now_s: float) -> None:
        """Broadcast an all-zero RawCommand: what the link sends while disarmed."""
        self.send_command((0,) * self.esc_count, now_s)

    def resend(self, now_s: float) -> None:
        """Broadcast the last RawCommand again (a new transfer): lockstep repeats a tick."""
        self.send_command(self._last, now_s)

    # receiving

    def poll(self, now_s: float) -> int:
        """Process every pending frame, publish NodeStatus when due; return frames read.

        Never blocks. Malformed frames of ours are counted (``stats``), not raised.
        """
        node = self._node
        before = node.frames_received
        for inbound in node.poll(now_s):
            self._handle(inbound)
        node.publish_node_status(now_s)
        self._update_states(now_s)
        return node.frames_received - before

    def _handle(self, inbound: Inbound) -> None:
        message = inbound.message
        source = inbound.source_node_id
        if isinstance(message, EscStatus):
            index = message.esc_index
            if index >= self.esc_count:
                self._foreign += 1
                return
            esc = self._escs[index]
            if esc.node_id is not None and esc.node_id != source:
                log.warning("esc_index %d now reported by node %d (was node %d)", index, source, esc.node_id)
            esc.status = message
            esc.node_id = source
            esc.last_status_s = inbound.received_s
            if esc.first_status_s is None:
                esc.first_status_s = inbound.received_s
        elif isinstance(message, NodeStatus):
            self._node_status[source] = (message, inbound.received_s)

    # ESC tracking

    def _state(self, esc: _Esc, now_s: float) -> EscLinkState:
        if esc.last_status_s is None:
            return EscLinkState.UNSEEN
        if now_s - esc.last_status_s > self._status_timeout_s:
            return EscLinkState.LOST
        seen = self._node_status.get(esc.node_id)
        if seen is None:
            node_last_s = esc.first_status_s
        else:
            if seen[0].mode is NodeMode.OFFLINE:
                return EscLinkState.LOST
            node_last_s = seen[1]
        if now_s - node_last_s > self._offline_timeout_s:
            return EscLinkState.LOST
        return EscLinkState.ALIVE

    def _update_states(self, now_s: float) -> None:
        for index, esc in enumerate(self._escs):
            state = self._state(esc, now_s)
            if state is not esc.state:
                if state is EscLinkState.LOST:
                    log.warning("ESC %d (node %s) lost at t=%.3f s", index, esc.node_id, now_s)
                elif state is EscLinkState.ALIVE:
                    log.info("ESC %d (node %s) alive at t=%.3f s", index, esc.node_id, now_s)
                esc.state = state

    def esc(self, esc_index: int, now_s: float) -> EscSnapshot:
        """Snapshot of ESC ``esc_index`` as of ``now_s``."""
        if not 0 <= esc_index < self.esc_count:
            raise ValueError(f"esc_index must be 0..{self.esc_count - 1}, got {esc_index!r}")
        esc = self._escs[esc_index]
        state = self._state(esc, now_s)
        status = esc.status
        seen = self._node_status.get(esc.node_id) if esc.node_id is not None else None
        nan = float("nan")
        return EscSnapshot(
            esc_index=esc_index,
            state=state,
            node_id=esc.node_id,
            rpm=status.rpm if status else 0,
            voltage_v=status.voltage_v if status else nan,
            current_a=status.current_a if status else nan,
            temperature_k=status.temperature_k if status else nan,
            error_count=status.error_count if status else 0,
            power_rating_pct=status.power_rating_pct if status else 0,
            health=seen[0].health if seen else None,
            mode=seen[0].mode if seen else None,
            last_status_s=esc.last_status_s,
            last_node_status_s=seen[1] if seen else None,
        )

    def escs(self, now_s: float) -> tuple[EscSnapshot, ...]:
        return tuple(self.esc(i, now_s) for i in range(self.esc_count))

    def lost_escs(self, now_s: float) -> tuple[int, ...]:
        """Indices of ESCs that are not alive (never seen, or silent too long)."""
        return tuple(i for i, esc in enumerate(self._escs) if self._state(esc, now_s) is not EscLinkState.ALIVE)

    def all_alive(self, now_s: float) -> bool:
        return not self.lost_escs(now_s)

    @property
    def stats(self) -> CanLinkStats:
        core = self._node.stats
        return CanLinkStats(core.frames_sent, core.frames_received, core.transfers_received, core.protocol_errors,
                            self._foreign, core.last_protocol_error)

    def close(self, now_s: float | None = None) -> None:
        """Announce MODE_OFFLINE once (when ``now_s`` is given) and stop; idempotent.

        The bus stays open: it belongs to the caller.
        """
        self._node.close(now_s)
