"""Plant end of the DroneCAN thruster bus: one ESC node per thruster.

All ESC nodes of the plant share one python-can bus, but each has its own node id,
transfer ids and timing (the shared node core, ``protocols.dronecan_node``, which also
publishes their NodeStatus at 1 Hz and answers GetNodeInfo). Each takes its command
from uavcan.equipment.esc.RawCommand (``values[esc_index]``), drops it to zero with
health WARNING after ``command_timeout_s`` without a valid RawCommand, and publishes
esc.Status at ``status_rate_hz`` from the thruster model's state (asked of
``state_provider`` per ESC when a Status is due), staggered over the period.

Time is injected (``now_s`` on every call); uptime counts from the first call.
The plant's lockstep logic watches ``raw_command_count`` (or ``on_raw_command``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import can

from protocols.dronecan import (
    ESC_COMMAND_TIMEOUT_S,
    ESC_STATUS_RATE_HZ,
    PRIORITY_ESC_STATUS,
    command_from_int14,
    esc_node_id,
    message_frames,
)
from protocols.dronecan_frames import CanFrame
from protocols.dronecan_messages import (
    ESC_STATUS,
    EscStatus,
    HardwareVersion,
    NodeHealth,
    RawCommand,
    SoftwareVersion,
)
from protocols.dronecan_node import DroneCanNode, NodeIdentity, NodeStats, Schedule

log = logging.getLogger(__name__)

_RPM_MAX = (1 << 17) - 1


@dataclass(frozen=True, slots=True)
class ThrusterState:
    """What an ESC reports about its thruster, from the plant's thruster model."""

    rpm: float
    voltage_v: float
    current_a: float
    temperature_k: float


@dataclass(frozen=True, slots=True)
class EscNodeSnapshot:
    """One ESC node as of ``now_s``: the command it applies and why."""

    esc_index: int
    node_id: int
    command: float  # applied, -1..1; 0 while timed out
    raw_value: int | None  # last valid RawCommand value for this ESC
    last_command_s: float | None
    timed_out: bool
    health: NodeHealth
    error_count: int


class _Esc:
    __slots__ = ("esc_index", "node_id", "raw_value", "last_command_s", "timed_out", "error_count")

    def __init__(self, esc_index: int, node_id: int) -> None:
        self.esc_index = esc_index
        self.node_id = node_id
        self.raw_value: int | None = None
        self.last_command_s: float | None = None
        self.timed_out = False
        self.error_count = 0


class EscNodes:
    """The plant's ESC nodes on one python-can bus (the caller owns the bus).

    ``admit`` sees every frame of another node before the ESCs do and may refuse it
    (``protocols.canbus.CanPort``): the plant's simulated frame loss.
    """

    def __init__(
        self,
        bus: can.BusABC,
        *,
        esc_indices: Sequence[int],
        state_provider: Callable[[int], ThrusterState],
        node_ids: Sequence[int] | None = None,
        status_rate_hz: float = ESC_STATUS_RATE_HZ,
        command_timeout_s: float = ESC_COMMAND_TIMEOUT_S,
        command_source_node_id: int | None = None,
        node_name: str = "org.uuv.sitl.esc",
        software_version: SoftwareVersion = SoftwareVersion(0, 1),
        recorder: can.Listener | None = None,
        admit: Callable[[CanFrame], bool] | None = None,
        on_raw_command: Callable[[RawCommand, float], None] | None = None,
        max_frames_per_poll: int = 2000,
    ) -> None:
        indices = tuple(esc_indices)
        if not indices:
            raise ValueError("EscNodes needs at least one esc index")
        if len(set(indices)) != len(indices) or not all(0 <= i <= 19 for i in indices):
            raise ValueError(f"esc indices must be distinct and 0..19 (RawCommand has 20 slots), got {indices}")
        ids = tuple(esc_node_id(i) for i in indices) if node_ids is None else tuple(node_ids)
        if len(ids) != len(indices):
            raise ValueError(f"need one node id per ESC, got {ids} for esc indices {indices}")
        if command_source_node_id is not None and command_source_node_id in ids:
            raise ValueError(f"command source node {command_source_node_id} is one of the ESC node ids {ids}")
        if not status_rate_hz > 0.0:
            raise ValueError(f"status_rate_hz must be > 0, got {status_rate_hz!r}")
        if not command_timeout_s > 0.0:
            raise ValueError(f"command_timeout_s must be > 0, got {command_timeout_s!r}")
        self._escs = tuple(_Esc(i, n) for i, n in zip(indices, ids))
        self._by_index = {esc.esc_index: esc for esc in self._escs}
        self._by_id = {esc.node_id: esc for esc in self._escs}
        self._node = DroneCanNode(
            bus,
            tuple(
                NodeIdentity(esc.node_id, f"{node_name}{esc.esc_index}", software_version,
                             HardwareVersion(0, 0, _unique_id(esc.node_id)))
                for esc in self._escs
            ),
            health=lambda node_id, now_s: self._health(self._by_id[node_id], now_s),
            recorder=recorder,
            admit=admit,
            max_frames_per_poll=max_frames_per_poll,
        )
        self._provider = state_provider
        self._status = Schedule(1.0 / status_rate_hz, len(self._escs))
        self._timeout_s = command_timeout_s
        self._source = command_source_node_id
        self._on_raw_command = on_raw_command
        self.raw_command_count = 0
        self.last_raw_command: RawCommand | None = None
        self.last_raw_command_s: float | None = None

    @property
    def esc_indices(self) -> tuple[int, ...]:
        return tuple(esc.esc_index for esc in self._escs)

    @property
    def node_ids(self) -> tuple[int, ...]:
        return self._node.node_ids

    @property
    def stats(self) -> NodeStats:
        """Frames sent and received, transfers, malformed transfers of ours (counted and dropped)."""
        return self._node.stats

    def take_offline(self, esc_index: int) -> None:
        """The ESC died with its thruster: from now on it sends nothing and answers nothing."""
        self._node.silence(self._by_index[esc_index].node_id)

    def wait(self, timeout_s: float) -> None:
        """Block until a frame may be pending on the bus or ``timeout_s`` passed."""
        self._node.wait(timeout_s)

    @property
    def receiving(self) -> bool:
        """A multi-frame transfer (a RawCommand of more than four ESCs) has begun and waits for its next frames."""
        return self._node.receiving

    def _started(self, now_s: float) -> None:
        if self._node.start(now_s):
            self._status.start(now_s)

    def poll(self, now_s: float) -> int:
        """Process every pending frame without blocking; return how many valid RawCommands arrived."""
        self._started(now_s)
        commands = 0
        for inbound in self._node.poll(now_s):
            message = inbound.message
            if isinstance(message, RawCommand):
                if self._source is not None and inbound.source_node_id != self._source:
                    continue
                self._apply(message, now_s)
                commands += 1
        self._update_timeouts(now_s)
        return commands

    def _apply(self, message: RawCommand, now_s: float) -> None:
        values = message.values
        for esc in self._escs:
            if esc.esc_index < len(values):
                esc.raw_value = values[esc.esc_index]
                esc.last_command_s = now_s
        self.raw_command_count += 1
        self.last_raw_command = message
        self.last_raw_command_s = now_s
        if self._on_raw_command is not None:
            self._on_raw_command(message, now_s)

    def _is_timed_out(self, esc: _Esc, now_s: float) -> bool:
        since = esc.last_command_s if esc.last_command_s is not None else self._node.started_s
        return now_s - since > self._timeout_s

    def _health(self, esc: _Esc, now_s: float) -> NodeHealth:
        return NodeHealth.WARNING if self._is_timed_out(esc, now_s) else NodeHealth.OK

    def _update_timeouts(self, now_s: float) -> None:
        for esc in self._escs:
            timed_out = self._is_timed_out(esc, now_s)
            if timed_out and not esc.timed_out:
                esc.error_count += 1
                log.warning("ESC %d (node %d): no RawCommand for %.2f s, thrust zero", esc.esc_index, esc.node_id,
                            self._timeout_s)
            esc.timed_out = timed_out

    def _command(self, esc: _Esc, now_s: float) -> float:
        if esc.raw_value is None or self._is_timed_out(esc, now_s):
            return 0.0
        return command_from_int14(esc.raw_value)

    def _esc(self, esc_index: int) -> _Esc:
        esc = self._by_index.get(esc_index)
        if esc is None:
            raise ValueError(f"no ESC node with esc_index {esc_index}; have {self.esc_indices}")
        return esc

    def command(self, esc_index: int, now_s: float) -> float:
        """The command ESC ``esc_index`` applies at ``now_s``, -1..1 (0 after the timeout)."""
        self._started(now_s)
        return self._command(self._esc(esc_index), now_s)

    def commands(self, now_s: float) -> tuple[float, ...]:
        """Applied commands of all ESCs, in ``esc_indices`` order."""
        self._started(now_s)
        return tuple(self._command(esc, now_s) for esc in self._escs)

    def snapshot(self, esc_index: int, now_s: float) -> EscNodeSnapshot:
        self._started(now_s)
        esc = self._esc(esc_index)
        return EscNodeSnapshot(
            esc_index=esc.esc_index,
            node_id=esc.node_id,
            command=self._command(esc, now_s),
            raw_value=esc.raw_value,
            last_command_s=esc.last_command_s,
            timed_out=self._is_timed_out(esc, now_s),
            health=self._health(esc, now_s),
            error_count=esc.error_count,
        )

    def publish(self, now_s: float) -> int:
        """Send every esc.Status and NodeStatus that is due; return frames sent."""
        self._started(now_s)
        self._update_timeouts(now_s)
        node = self._node
        frames: list[CanFrame] = []
        for k, esc in enumerate(self._escs if now_s >= self._status.next_s else ()):
            if node.is_silent(esc.node_id) or not self._status.due(k, now_s):
                continue
            state = self._provider(esc.esc_index)
            command = self._command(esc, now_s)
            rpm = max(-_RPM_MAX, min(_RPM_MAX, round(state.rpm)))
            status = EscStatus(
                error_count=min(esc.error_count, 0xFFFFFFFF),
                voltage_v=state.voltage_v,
                current_a=state.current_a,
                temperature_k=state.temperature_k,
                rpm=rpm,
                power_rating_pct=min(127, round(abs(command) * 100.0)),
                esc_index=esc.esc_index,
            )
            frames.extend(
                message_frames(
                    status,
                    source_node_id=esc.node_id,
                    transfer_id=node.transfer_id(esc.node_id, ESC_STATUS),
                    priority=PRIORITY_ESC_STATUS,
                )
            )
        sent = node.send(frames) if frames else 0
        return sent + node.publish_node_status(now_s)


def _unique_id(node_id: int) -> bytes:
    """A stable 16-byte unique id per simulated ESC node."""
    return b"uuv-sitl-esc\x00\x00\x00" + bytes((node_id,))
