"""Typed inbound MAVLink messages of the GCS link, and their validation.

:func:`translate` turns a decoded pymavlink message (anything with
``get_msgId()`` and the message's field attributes) into one of the frozen
dataclasses below, or None for a message the autopilot does not handle. A
message of ours with malformed content raises :class:`ProtocolError`; the link
counts and drops it. Numeric sanity of targets (NaN, limits, frames) is judged
later by :mod:`uuv_autopilot.targets`, where the vehicle state is known.

Every message carries its :class:`Source` (link index, peer address, sender
ids, whether it was signed) and the receive time ``time_s`` of the injected
clock. This module imports no pymavlink: it only reads attributes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from protocols.ardusub import MsgId
from protocols.errors import ProtocolError
from uuv_autopilot.gnc.vec import Vec3

INT16_MAX = 32767
PARAM_ID_LEN = 16



@dataclass(frozen=True)
class Source:
    """Where an inbound message came from."""

    link: int
    address: tuple[str, int]
    system: int
    component: int
    signed: bool


@dataclass(frozen=True)
class Heartbeat:
    source: Source
    time_s: float
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int


@dataclass(frozen=True)
class ManualControl:
    """MANUAL_CONTROL in ArduSub's convention, axes scaled to -1..1 (None = axis invalid).

    forward = x/1000, lateral = y/1000 (right), yaw = r/1000 (clockwise);
    throttle = (z - 500)/500 with z in 0..1000 and 500 neutral, +1 = up.
    """

    source: Source
    time_s: float
    target_system: int
    forward: float | None
    lateral: float | None
    throttle: float | None
    yaw: float | None
    buttons: int


@dataclass(frozen=True)
class SetPositionTargetLocalNed:
    source: Source
    time_s: float
    time_boot_ms: int  # the sender's clock: spaces a stream's samples without the network's jitter
    target_system: int
    target_component: int
    frame: int
    type_mask: int
    position: Vec3
    velocity: Vec3
    accel: Vec3
    yaw: float
    yaw_rate: float


@dataclass(frozen=True)
class SetPositionTargetGlobalInt:
    source: Source
    time_s: float
    time_boot_ms: int
    target_system: int
    target_component: int
    frame: int
    type_mask: int
    lat_int: int
    lon_int: int
    alt_m: float
    velocity: Vec3
    accel: Vec3
    yaw: float
    yaw_rate: float


@dataclass(frozen=True)
class SetAttitudeTarget:
    source: Source
    time_s: float
    time_boot_ms: int
    target_system: int
    target_component: int
    type_mask: int
    q: tuple[float, float, float, float]
    body_rates: Vec3
    thrust: float


@dataclass(frozen=True)
class CommandLong:
    source: Source
    time_s: float
    target_system: int
    target_component: int
    command: int
    confirmation: int
    params: tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True)
class CommandInt:
    source: Source
    time_s: float
    target_system: int
    target_component: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


@dataclass(frozen=True)
class ParamRequestList:
    source: Source
    time_s: float
    target_system: int
    target_component: int


@dataclass(frozen=True)
class ParamRequestRead:
    """param_index -1 means: look up by param_id."""

    source: Source
    time_s: float
    target_system: int
    target_component: int
    param_id: str
    param_index: int


@dataclass(frozen=True)
class ParamSet:
    source: Source
    time_s: float
    target_system: int
    target_component: int
    param_id: str
    value: float
    param_type: int


@dataclass(frozen=True)
class SetMode:
    source: Source
    time_s: float
    target_system: int
    base_mode: int
    custom_mode: int


@dataclass(frozen=True)
class Timesync:
    source: Source
    time_s: float
    tc1: int
    ts1: int


@dataclass(frozen=True)
class SetGpsGlobalOrigin:
    source: Source
    time_s: float
    target_system: int
    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class RequestDataStream:
    """Legacy stream-rate request (MAVProxy still sends it); stream_id 0 = all."""

    source: Source
    time_s: float
    target_system: int
    target_component: int
    stream_id: int
    rate_hz: int
    start: bool


@dataclass(frozen=True)
class SetupSigning:
    """A SETUP_SIGNING that passed the signature check (the link applies it)."""

    source: Source
    time_s: float
    target_system: int
    target_component: int
    secret_key: bytes
    initial_timestamp: int


Inbound = (
    Heartbeat | ManualControl | SetPositionTargetLocalNed | SetPositionTargetGlobalInt | SetAttitudeTarget |
    CommandLong | CommandInt | ParamRequestList | ParamRequestRead | ParamSet | SetMode | Timesync |
    SetGpsGlobalOrigin | RequestDataStream | SetupSigning
)


def addressed_to(msg: Inbound, system_id: int, component_id: int) -> bool:
    """True if msg is broadcast or targets (system_id, component_id), as MAVLink routing says."""
    target_system = getattr(msg, "target_system", 0)
    if target_system not in (0, system_id):
        return False
    target_component = getattr(msg, "target_component", 0)
    return target_component in (0, component_id)


def _param_id(text: str) -> str:
    if len(text) > PARAM_ID_LEN or not text.isascii() or not text.isprintable():
        raise ProtocolError(f"param_id {text!r} must be at most {PARAM_ID_LEN} printable ASCII characters")
    return text


def _axis(value: int, name: str) -> float | None:
    if value == INT16_MAX:
        return None
    if not -1000 <= value <= 1000:
        raise ProtocolError(f"MANUAL_CONTROL {name} {value} outside -1000..1000 (or 32767 for unused)")
    return value / 1000.0


def _manual_control(m: Any, source: Source, time_s: float) -> ManualControl:
    if m.z == INT16_MAX:
        throttle = None
    elif 0 <= m.z <= 1000:
        throttle = (m.z - 500) / 500.0
    else:
        raise ProtocolError(f"MANUAL_CONTROL z {m.z} outside 0..1000 (ArduSub: 500 is neutral)")
    return ManualControl(
        source, time_s, m.target, _axis(m.x, "x"), _axis(m.y, "y"), throttle, _axis(m.r, "r"), m.buttons
    )


def _vec(a: float, b: float, c: float) -> Vec3:
    return (float(a), float(b), float(c))


def _origin(m: Any, source: Source, time_s: float) -> SetGpsGlobalOrigin:
    return SetGpsGlobalOrigin(source, time_s, m.target_system, m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)


def _setup_signing(m: Any, source: Source, time_s: float) -> SetupSigning:
    key = bytes(m.secret_key)
    if len(key) != 32:
        raise ProtocolError(f"SETUP_SIGNING key has {len(key)} bytes, must have 32")
    return SetupSigning(source, time_s, m.target_system, m.target_component, key, int(m.initial_timestamp))


def _param_set(m: Any, source: Source, time_s: float) -> ParamSet:
    return ParamSet(
        source, time_s, m.target_system, m.target_component, _param_id(m.param_id), float(m.param_value), m.param_type
    )


def _param_read(m: Any, source: Source, time_s: float) -> ParamRequestRead:
    pid = _param_id(m.param_id) if m.param_index == -1 else m.param_id
    return ParamRequestRead(source, time_s, m.target_system, m.target_component, pid, m.param_index)


_TRANSLATORS = {
    MsgId.HEARTBEAT: lambda m, s, t: Heartbeat(s, t, m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status),
    MsgId.MANUAL_CONTROL: _manual_control,
    MsgId.SET_POSITION_TARGET_LOCAL_NED: lambda m, s, t: SetPositionTargetLocalNed(
        s, t, m.time_boot_ms, m.target_system, m.target_component, m.coordinate_frame, m.type_mask,
        _vec(m.x, m.y, m.z), _vec(m.vx, m.vy, m.vz), _vec(m.afx, m.afy, m.afz), float(m.yaw), float(m.yaw_rate),
    ),
    MsgId.SET_POSITION_TARGET_GLOBAL_INT: lambda m, s, t: SetPositionTargetGlobalInt(
        s, t, m.time_boot_ms, m.target_system, m.target_component, m.coordinate_frame, m.type_mask,
        m.lat_int, m.lon_int, float(m.alt), _vec(m.vx, m.vy, m.vz), _vec(m.afx, m.afy, m.afz),
        float(m.yaw), float(m.yaw_rate),
    ),
    MsgId.SET_ATTITUDE_TARGET: lambda m, s, t: SetAttitudeTarget(
        s, t, m.time_boot_ms, m.target_system, m.target_component, m.type_mask, tuple(float(v) for v in m.q),
        _vec(m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate), float(m.thrust),
    ),
    MsgId.COMMAND_LONG: lambda m, s, t: CommandLong(
        s, t, m.target_system, m.target_component, m.command, m.confirmation,
        (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7),
    ),
    MsgId.COMMAND_INT: lambda m, s, t: CommandInt(
        s, t, m.target_system, m.target_component, m.frame, m.command,
        (m.param1, m.param2, m.param3, m.param4), m.x, m.y, float(m.z),
    ),
    MsgId.PARAM_REQUEST_LIST: lambda m, s, t: ParamRequestList(s, t, m.target_system, m.target_component),
    MsgId.PARAM_REQUEST_READ: _param_read,
    MsgId.PARAM_SET: _param_set,
    MsgId.SET_MODE: lambda m, s, t: SetMode(s, t, m.target_system, m.base_mode, m.custom_mode),
    MsgId.TIMESYNC: lambda m, s, t: Timesync(s, t, m.tc1, m.ts1),
    MsgId.SET_GPS_GLOBAL_ORIGIN: _origin,
    MsgId.REQUEST_DATA_STREAM: lambda m, s, t: RequestDataStream(
        s, t, m.target_system, m.target_component, m.req_stream_id, m.req_message_rate, bool(m.start_stop)
    ),
    MsgId.SETUP_SIGNING: _setup_signing,
}


def translate(msg: Any, source: Source, time_s: float) -> Inbound | None:
    """The typed form of a decoded message, None if we do not handle its type."""
    fn = _TRANSLATORS.get(msg.get_msgId())
    if fn is None:
        return None
    return fn(msg, source, time_s)
