"""What the vehicle tells the ground station, as frozen values: heartbeat, STATUSTEXT, COMMAND_ACK,
PARAM_VALUE, the telemetry snapshot, and how a motion went; the names of modes and commands."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import Mode, ModeFlag, Result, Severity, mode_from_number
from protocols.errors import LinkError
from uuv_autopilot.gnc.attitude import to_euler

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

PARAM_TYPE_REAL32 = 9


def _enum_name(kind: type[enum.IntEnum], value: int, unknown_prefix: str) -> str:
    """The member's name, or PREFIX_value for a number the enum does not know."""
    try:
        return kind(value).name
    except ValueError:
        return f"{unknown_prefix}_{value}"


class NoVehicleError(LinkError):
    """No vehicle answered: no heartbeat, no reply, or its telemetry stopped."""


@dataclass(frozen=True)
class VehicleHeartbeat:
    """The vehicle's last HEARTBEAT."""

    system_id: int
    component_id: int
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & ModeFlag.SAFETY_ARMED)

    @property
    def mode(self) -> Mode | None:
        return mode_from_number(self.custom_mode)

    @property
    def mode_name(self) -> str:
        mode = self.mode
        return mode.name if mode is not None else f"mode {self.custom_mode}"


@dataclass(frozen=True)
class StatusText:
    """One reassembled STATUSTEXT; time_s is the ground station's monotonic clock."""

    time_s: float
    severity: int
    text: str

    @property
    def severity_name(self) -> str:
        return _enum_name(Severity, self.severity, "SEVERITY")


@dataclass(frozen=True)
class CommandAck:
    """The answer to a COMMAND_LONG, with the STATUSTEXTs that arrived around it (the reason of a refusal)."""

    command: int
    result: int
    statustexts: tuple[StatusText, ...] = ()

    @property
    def accepted(self) -> bool:
        return self.result == Result.ACCEPTED

    @property
    def command_name(self) -> str:
        return command_name(self.command)

    @property
    def result_name(self) -> str:
        return _enum_name(Result, self.result, "RESULT")

    @property
    def reason(self) -> str:
        return "; ".join(s.text for s in self.statustexts)


@dataclass(frozen=True)
class ParamValue:
    """One PARAM_VALUE; integer parameters arrive as floats (C cast), ``display`` shows them as integers."""

    name: str
    value: float
    param_type: int
    index: int
    count: int

    @property
    def is_integer(self) -> bool:
        return self.param_type != PARAM_TYPE_REAL32

    @property
    def display(self) -> str:
        """The value as a person reads it: an integer, or a float32's seven significant digits
        (3.2, not 3.2000000476)."""
        if self.is_integer and math.isfinite(self.value):
            return str(int(self.value))
        return f"{self.value:.7g}"


@dataclass(frozen=True)
class ParamSetResult:
    """A PARAM_SET and its PARAM_VALUE echo: accepted when the echo carries the requested value."""

    name: str
    requested: float
    value: ParamValue
    accepted: bool
    reason: str = ""


@dataclass(frozen=True)
class Telemetry:
    """What the vehicle last reported. Times are the vehicle's (seconds since its boot); None = not heard yet."""

    heartbeat: VehicleHeartbeat | None
    vehicle_time_s: float | None
    position_time_s: float | None
    position_ned_m: Vec3 | None
    velocity_ned_ms: Vec3 | None
    attitude_time_s: float | None
    q: Quat | None
    rates_body_rads: Vec3 | None
    esc_rpm: tuple[int, ...]
    sensors_health: int | None
    named_values: tuple[tuple[str, float], ...]
    statustexts: tuple[StatusText, ...]

    @property
    def euler_deg(self) -> Vec3 | None:
        if self.q is None:
            return None
        return tuple(math.degrees(a) for a in to_euler(self.q))


@dataclass(frozen=True)
class MotionProgress:
    """One tick of goto or hold_attitude (:mod:`tools.gcs_client.motions`), in vehicle time."""

    elapsed_s: float
    position_ned_m: Vec3 | None
    distance_m: float | None
    attitude_error_deg: float | None
    reached: bool


@dataclass(frozen=True)
class MotionResult:
    """How a goto or attitude command ended; the errors and the position are the last ones measured.

    reached_after_s is when the vehicle first came within tolerance (an attitude hold goes on after it);
    failure is the vehicle's reason when the motion stopped early: its target refusal, or that it disarmed
    or left GUIDED (with the STATUSTEXT that said why, when one came).
    """

    reached: bool
    elapsed_s: float
    target_ned_m: Vec3 | None
    target_q: Quat | None
    distance_m: float | None
    attitude_error_deg: float | None
    statustexts: tuple[StatusText, ...] = ()
    position_ned_m: Vec3 | None = None
    reached_after_s: float | None = None
    failure: str | None = None


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD {command}"


def parse_mode(name: str) -> Mode:
    """An ArduSub mode by name (case-insensitive) or number."""
    text = name.strip().upper()
    if text.isdigit():
        mode = mode_from_number(int(text))
        if mode is not None:
            return mode
    elif text in Mode.__members__:
        return Mode[text]
    raise ValueError(f"unknown mode {name!r}; ArduSub modes: {', '.join(m.name for m in Mode)}")


@dataclass(frozen=True)
class WatchTick:
    """What one moment of :func:`~tools.gcs_client.motions.watch` brought: new STATUSTEXTs, telemetry when due."""

    statustexts: tuple[StatusText, ...]
    telemetry: Telemetry | None
