"""What the loop needs of its collaborators: the seams where a process, a test or an in-process run plugs in.

uuv_autopilot.main passes the real links (GCS links over UDP, the sim-link
receiver, the CAN link on python-can, a wall or lockstep clock, the
controller log); tests pass fakes with these methods. Only what the loop
calls is here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

from protocols.ardusub import Severity
from protocols.sensor_samples import SensorSample
from protocols.simlink import SimState
from uuv_autopilot.escs import EscSnapshot
from uuv_autopilot.estimation import StateEstimation
from uuv_autopilot.gnc.controller import ControllerOutput, ControllerState
from uuv_autopilot.mavlink_messages import Inbound, Source
from uuv_autopilot.telemetry import TelemetryFrame

Encoder = Callable[[object], object]


class IntervalScheduler(Protocol):
    """A GCS link's telemetry schedule (SET/GET_MESSAGE_INTERVAL, REQUEST_MESSAGE)."""

    def set_interval(self, message_id: int, interval_us: float) -> object: ...

    def interval_us(self, message_id: int) -> int: ...

    def request(self, message_id: int) -> object: ...


class GcsStats(Protocol):
    def dropped(self) -> int: ...


class GcsLinks(Protocol):
    """The ground-station links (uuv_autopilot.mavlink_gcs.GroundStation)."""

    @property
    def schedulers(self) -> Sequence[IntervalScheduler]: ...

    @property
    def stats(self) -> GcsStats: ...

    def poll(self, now_s: float) -> list[Inbound]: ...

    def reply(self, source: Source, encoder: Encoder) -> None: ...

    def broadcast(self, encoder: Encoder) -> None: ...

    def statustext(self, severity: Severity, text: str) -> None: ...

    def send_telemetry(self, now_s: float, frame: TelemetryFrame) -> int: ...

    def flush(self) -> None: ...


class SimLink(Protocol):
    """The sim link's receiving end (uuv_autopilot.sim_link.SimLinkReceiver): ODOMETRY and sensor samples."""

    def wait(self, timeout_s: float) -> bool: ...

    def receive(self) -> Sequence[SimState | SensorSample]: ...


class ThrusterBus(Protocol):
    """The CAN link to the thrusters' ESCs (uuv_autopilot.can_link.CanLink)."""

    @property
    def last_values(self) -> tuple[int, ...]: ...

    def send_thrust(self, command_n: Sequence[float], failed: frozenset[int], now_s: float) -> None: ...

    def send_zero(self, now_s: float) -> None: ...

    def resend(self, now_s: float) -> None: ...

    def poll(self, now_s: float) -> int: ...

    def escs(self, now_s: float) -> tuple[EscSnapshot, ...]: ...

    def lost_escs(self, now_s: float) -> tuple[int, ...]: ...

    def close(self, now_s: float | None = None) -> None: ...


class RateMeter(Protocol):
    work_mean_s: float
    work_max_s: float


class Clock(Protocol):
    """A wall clock with deadlines or the lockstep clock (uuv_autopilot.clock)."""

    lockstep: bool
    meter: RateMeter
    overruns: int

    @property
    def time_s(self) -> float: ...

    @property
    def rate_hz(self) -> float: ...

    def work_done(self, seconds: float) -> None: ...


class NavigationLog(Protocol):
    """One row per control tick (uuv_autopilot.nav_log.NavLogWriter)."""

    def write(self, truth: SimState, estimation: StateEstimation) -> None: ...

    def close(self) -> None: ...


class ControllerLog(Protocol):
    """One row per control period (uuv_autopilot.controller_log.ControllerLogWriter)."""

    def write(self, *, time_s: float, position_m: Sequence[float], q: Sequence[float], nu: Sequence[float],
              state: ControllerState, output: ControllerOutput, extra: Sequence[float] = ()) -> None: ...

    def close(self) -> None: ...
