"""Outbound telemetry: typed snapshots, MAVLink encoders and the stream scheduler.

The loop fills the frozen snapshots below; each ``encode_*`` function turns
them into pymavlink message objects using the link's MAVLink object (``mav``,
anything with the dialect's ``*_encode`` methods), ready for
:meth:`uuv_autopilot.gcs_link.GcsLink.send`. Times: ``time_s`` is the loop
clock (seconds since boot, so time_boot_ms = time_s * 1000); wall-clock values
(SYSTEM_TIME, origin timestamps) are passed in explicitly.

:class:`TelemetryScheduler` decides, per link, which streamed messages are
due. Rates come from the link's SRn_ group parameters (ArduSub defaults and
message-to-group mapping of :mod:`protocols.ardusub`), overridden per message
by SET_MESSAGE_INTERVAL (interval_us > 0; -1 disables; 0 restores the
default), plus one-shot REQUEST_MESSAGE requests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from protocols.ardusub import (
    ARDUSUB_COMPAT_VERSION,
    CAPABILITIES,
    DATA_STREAM_GROUPS,
    FIRMWARE_VERSION_TYPE_OFFICIAL,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_DATA_STREAM_ALL,
    MAV_TYPE_SUBMARINE,
    MAVLINK_VERSION,
    MESSAGE_GROUPS,
    MODE_CONTROL_SENSORS,
    PWM_NEUTRAL_US,
    PWM_SPAN_US,
    SENSORS_PRESENT,
    UNGROUPED_DEFAULT_INTERVAL_S,
    AttMask,
    Frame,
    Mode,
    MsgId,
    Result,
    Sensor,
    Severity,
    StreamGroup,
    base_mode,
    system_status,
)
from uuv_autopilot.gnc.attitude import rotate, to_euler
from uuv_autopilot.gnc.geo import GlobalOrigin, local_to_global
from uuv_autopilot.gnc.vec import Quat, Vec3
from uuv_autopilot.mavlink_messages import RequestDataStream, Timesync
from uuv_autopilot.mission.protocol import CurrentOut
from uuv_autopilot.params import ParamStore, ParamValueOut, Value

STATUSTEXT_LEN = 50
NAMED_VALUE_LEN = 10
UINT16_MAX = 65535
MAX_SERVO_CHANNELS = 16


@dataclass(frozen=True)
class VehicleSnapshot:
    """Vehicle state as the loop knows it (from the sim link)."""

    time_s: float
    position_ned_m: Vec3
    q: Quat
    velocity_body_ms: Vec3
    rates_body_rads: Vec3


@dataclass(frozen=True)
class StatusSnapshot:
    """Arming, mode and health, for HEARTBEAT, SYS_STATUS and VFR_HUD."""

    armed: bool
    mode: Mode
    failsafe_active: bool
    state_healthy: bool
    escs_healthy: bool
    pilot_input_expected: bool = False
    pilot_input_healthy: bool = True
    load_permille: int = 0
    throttle_pct: int = 50  # VFR_HUD: vertical thrust as ArduSub's bidirectional throttle, 50 neutral, > 50 up
    comm_errors: int = 0


@dataclass(frozen=True)
class ReferenceSnapshot:
    """The reference the controller tracks (desired trajectory)."""

    time_s: float
    position_ned_m: Vec3
    velocity_ned_ms: Vec3
    accel_ned_mss: Vec3
    q_d: Quat
    omega_d_body_rads: Vec3


@dataclass(frozen=True)
class EscTelemetry:
    """One ESC's last uavcan.equipment.esc.Status."""

    rpm: float
    voltage_v: float
    current_a: float
    temperature_c: float
    consumed_mah: float = 0.0
    packets: int = 0


@dataclass(frozen=True)
class EkfReport:
    """EKF_STATUS_REPORT: ArduPilot's flags and test ratios (1: on the innovation gate)."""

    flags: int
    velocity_variance: float
    pos_horiz_variance: float
    pos_vert_variance: float
    compass_variance: float


@dataclass(frozen=True)
class TelemetryFrame:
    """Everything telemetry may report at one moment; None = not known now (message skipped)."""

    time_s: float
    unix_time_s: float
    status: StatusSnapshot
    vehicle: VehicleSnapshot | None = None
    reference: ReferenceSnapshot | None = None
    outputs: tuple[float, ...] = ()
    escs: tuple[EscTelemetry | None, ...] = ()
    named_values: tuple[tuple[str, float], ...] = ()
    origin: GlobalOrigin | None = None
    home_ned_m: Vec3 | None = None
    home_alt_m: float | None = None
    mission_current: CurrentOut | None = None
    uid: int = 0
    ekf: EkfReport | None = None  # None: the estimator has had no readings


def _boot_ms(time_s: float) -> int:
    return int(time_s * 1000.0) & 0xFFFFFFFF


def _ned_velocity(v: VehicleSnapshot) -> Vec3:
    return rotate(v.q, v.velocity_body_ms)


def _clamp_int(value: float, lo: int, hi: int) -> int:
    if not math.isfinite(value):
        return 0
    return int(max(lo, min(hi, round(value))))


def _heading_cdeg(q: Quat) -> int:
    return int(round(math.degrees(to_euler(q)[2]) * 100.0)) % 36000


def encode_heartbeat(mav: Any, status: StatusSnapshot) -> Any:
    return mav.heartbeat_encode(
        MAV_TYPE_SUBMARINE,
        MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode(status.armed, status.mode),
        int(status.mode),
        int(system_status(status.armed, status.failsafe_active)),
        MAVLINK_VERSION,
    )


_STATE_SENSORS = Sensor.GYRO_3D | Sensor.ACCEL_3D | Sensor.ABSOLUTE_PRESSURE | Sensor.AHRS


def sys_status_bits(status: StatusSnapshot) -> tuple[int, int, int]:
    """(present, enabled, health) onboard-control-sensor bits, as ArduSub reports them."""
    control = MODE_CONTROL_SENSORS[status.mode]
    enabled = int(_STATE_SENSORS) | control
    if status.armed:
        enabled |= Sensor.MOTOR_OUTPUTS
    if status.pilot_input_expected:
        enabled |= Sensor.RC_RECEIVER
    # GEOFENCE healthy though absent, as GCS_MAVLINK reports a fence that has not failed: without the bit
    # MAVProxy's fence module says "fence breach" at connect
    health = SENSORS_PRESENT | Sensor.GEOFENCE
    if not status.state_healthy:
        health &= ~(int(_STATE_SENSORS) | MODE_CONTROL_SENSORS[Mode.GUIDED])
    if not status.escs_healthy:
        health &= ~Sensor.MOTOR_OUTPUTS
    if not status.pilot_input_healthy:
        health &= ~Sensor.RC_RECEIVER
    return SENSORS_PRESENT, int(enabled), int(health)


def encode_sys_status(mav: Any, status: StatusSnapshot) -> Any:
    present, enabled, health = sys_status_bits(status)
    return mav.sys_status_encode(
        present, enabled, health,
        _clamp_int(status.load_permille, 0, 1000),
        UINT16_MAX, -1, -1,
        0, _clamp_int(status.comm_errors, 0, UINT16_MAX), 0, 0, 0, 0,
        0, 0, 0,
    )


def encode_attitude(mav: Any, v: VehicleSnapshot) -> Any:
    roll, pitch, yaw = to_euler(v.q)
    p, q, r = v.rates_body_rads
    return mav.attitude_encode(_boot_ms(v.time_s), roll, pitch, yaw, p, q, r)


def encode_attitude_quaternion(mav: Any, v: VehicleSnapshot) -> Any:
    w, x, y, z = v.q
    p, q, r = v.rates_body_rads
    return mav.attitude_quaternion_encode(_boot_ms(v.time_s), w, x, y, z, p, q, r, [0.0, 0.0, 0.0, 0.0])


def encode_local_position_ned(mav: Any, v: VehicleSnapshot) -> Any:
    vn, ve, vd = _ned_velocity(v)
    x, y, z = v.position_ned_m
    return mav.local_position_ned_encode(_boot_ms(v.time_s), x, y, z, vn, ve, vd)


def encode_global_position_int(
    mav: Any, v: VehicleSnapshot, origin: GlobalOrigin, home_alt_m: float | None = None
) -> Any:
    """GLOBAL_POSITION_INT through the origin; relative_alt is to home (origin if None)."""
    lat, lon, alt = local_to_global(origin, *v.position_ned_m)
    vn, ve, vd = _ned_velocity(v)
    home = origin.alt_m if home_alt_m is None else home_alt_m
    return mav.global_position_int_encode(
        _boot_ms(v.time_s),
        int(round(lat * 1e7)), int(round(lon * 1e7)),
        _clamp_int(alt * 1000.0, -(2**31), 2**31 - 1), _clamp_int((alt - home) * 1000.0, -(2**31), 2**31 - 1),
        _clamp_int(vn * 100.0, -32768, 32767), _clamp_int(ve * 100.0, -32768, 32767),
        _clamp_int(vd * 100.0, -32768, 32767),
        _heading_cdeg(v.q),
    )


def encode_ekf_status_report(mav: Any, e: EkfReport) -> Any:
    return mav.ekf_status_report_encode(int(e.flags), e.velocity_variance, e.pos_horiz_variance,
                                        e.pos_vert_variance, e.compass_variance, 0.0, 0.0)


def encode_vfr_hud(mav: Any, v: VehicleSnapshot, status: StatusSnapshot, origin: GlobalOrigin | None) -> Any:
    vn, ve, vd = _ned_velocity(v)
    speed = math.hypot(vn, ve)
    alt = (origin.alt_m if origin is not None else 0.0) - v.position_ned_m[2]
    # throttle is uint16 0..100 on the wire
    throttle_pct = _clamp_int(status.throttle_pct, 0, 100)
    return mav.vfr_hud_encode(speed, speed, _heading_cdeg(v.q) // 100, throttle_pct, alt, -vd)


def thrust_to_pwm_us(u: float) -> int:
    """Normalised thrust -1..1 -> 1100..1900 us (1500 neutral, also for NaN), as ArduSub's thruster outputs."""
    if not math.isfinite(u):
        return PWM_NEUTRAL_US
    return _clamp_int(PWM_NEUTRAL_US + PWM_SPAN_US * u, PWM_NEUTRAL_US - PWM_SPAN_US, PWM_NEUTRAL_US + PWM_SPAN_US)


def encode_servo_output_raw(mav: Any, time_s: float, outputs: Sequence[float]) -> Any:
    """SERVO_OUTPUT_RAW from normalised thruster commands (-1..1, fraction of max thrust)."""
    if len(outputs) > MAX_SERVO_CHANNELS:
        raise ValueError(f"{len(outputs)} outputs, SERVO_OUTPUT_RAW carries at most {MAX_SERVO_CHANNELS}")
    pwm = [thrust_to_pwm_us(u) for u in outputs] + [0] * (MAX_SERVO_CHANNELS - len(outputs))
    return mav.servo_output_raw_encode(int(time_s * 1e6) & 0xFFFFFFFF, 0, *pwm)


def encode_esc_telemetry(mav: Any, escs: Sequence[EscTelemetry | None]) -> list[Any]:
    """ESC_TELEMETRY_1_TO_4 (and 5_TO_8 for more than four ESCs); None = ESC not heard."""
    if len(escs) > 8:
        raise ValueError(f"{len(escs)} ESCs, ESC_TELEMETRY carries at most 8")
    out = []
    for start, fn in ((0, mav.esc_telemetry_1_to_4_encode), (4, mav.esc_telemetry_5_to_8_encode)):
        group = list(escs[start:start + 4])
        if not group:
            break
        group += [None] * (4 - len(group))
        z = EscTelemetry(0.0, 0.0, 0.0, 0.0)
        e = [g if g is not None else z for g in group]
        out.append(fn(
            [_clamp_int(g.temperature_c, 0, 255) for g in e],
            [_clamp_int(g.voltage_v * 100.0, 0, UINT16_MAX) for g in e],
            [_clamp_int(abs(g.current_a) * 100.0, 0, UINT16_MAX) for g in e],
            [_clamp_int(g.consumed_mah, 0, UINT16_MAX) for g in e],
            [_clamp_int(abs(g.rpm), 0, UINT16_MAX) for g in e],
            [g.packets & 0xFFFF for g in e],
        ))
    return out


def encode_position_target_local_ned(mav: Any, ref: ReferenceSnapshot) -> Any:
    x, y, z = ref.position_ned_m
    vx, vy, vz = ref.velocity_ned_ms
    ax, ay, az = ref.accel_ned_mss
    yaw = to_euler(ref.q_d)[2]
    yaw_rate = rotate(ref.q_d, ref.omega_d_body_rads)[2]
    return mav.position_target_local_ned_encode(
        _boot_ms(ref.time_s), int(Frame.LOCAL_NED), 0, x, y, z, vx, vy, vz, ax, ay, az, yaw, yaw_rate
    )


def encode_attitude_target(mav: Any, ref: ReferenceSnapshot) -> Any:
    p, q, r = ref.omega_d_body_rads
    return mav.attitude_target_encode(_boot_ms(ref.time_s), int(AttMask.THROTTLE_IGNORE), list(ref.q_d), p, q, r, 0.0)


def encode_named_values(mav: Any, time_s: float, values: Sequence[tuple[str, float]]) -> list[Any]:
    """NAMED_VALUE_FLOAT per (name <= 10 ASCII chars, value), e.g. theta^ entries and V."""
    out = []
    for name, value in values:
        if not 0 < len(name) <= NAMED_VALUE_LEN or not name.isascii():
            raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} must be 1..{NAMED_VALUE_LEN} ASCII characters")
        out.append(mav.named_value_float_encode(_boot_ms(time_s), name.encode("ascii"), float(value)))
    return out


def encode_statustext(mav: Any, severity: Severity, text: str, text_id: int) -> list[Any]:
    """STATUSTEXT chunks: one message (id 0) up to 50 chars, else 50-char chunks sharing text_id.

    A multi-chunk text whose length is a multiple of 50 ends with an empty chunk,
    since receivers take a chunk shorter than 50 as the last one.
    """
    data = text.encode("ascii", errors="replace")
    if len(data) <= STATUSTEXT_LEN:
        return [mav.statustext_encode(int(severity), data, 0, 0)]
    if not 1 <= text_id <= UINT16_MAX:
        raise ValueError(f"text_id {text_id} must be 1..65535 for a chunked STATUSTEXT")
    chunks = [data[i:i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
    if len(chunks[-1]) == STATUSTEXT_LEN:
        chunks.append(b"")
    if len(chunks) > 256:
        raise ValueError(f"text of {len(data)} chars needs more than 256 STATUSTEXT chunks")
    return [mav.statustext_encode(int(severity), c, text_id, i) for i, c in enumerate(chunks)]


def encode_system_time(mav: Any, time_s: float, unix_time_s: float) -> Any:
    return mav.system_time_encode(int(unix_time_s * 1e6), _boot_ms(time_s))


def encode_timesync_reply(mav: Any, request: Timesync, now_ns: int) -> Any | None:
    """The answer to a TIMESYNC request (tc1 == 0), None for a TIMESYNC that is itself a reply."""
    if request.tc1 != 0:
        return None
    return mav.timesync_encode(int(now_ns), request.ts1)


def encode_command_ack(mav: Any, command: int, result: Result, target_system: int, target_component: int,
                       progress: int = 0, result_param2: int = 0) -> Any:
    return mav.command_ack_encode(int(command), int(result), progress, result_param2, target_system, target_component)


def flight_sw_version() -> int:
    major, minor, patch = ARDUSUB_COMPAT_VERSION
    return (major << 24) | (minor << 16) | (patch << 8) | FIRMWARE_VERSION_TYPE_OFFICIAL


def encode_autopilot_version(mav: Any, uid: int, custom_version: bytes = b"uuvpilot") -> Any:
    if len(custom_version) != 8:
        raise ValueError("custom_version must be exactly 8 bytes (flight_custom_version)")
    return mav.autopilot_version_encode(
        CAPABILITIES, flight_sw_version(), 0, 0, 0, list(custom_version), [0] * 8, [0] * 8, 0, 0, uid, [0] * 18
    )


def encode_param_value(mav: Any, p: ParamValueOut) -> Any:
    return mav.param_value_encode(p.name.encode("ascii"), p.value, p.param_type, p.count, p.index)


def encode_gps_global_origin(mav: Any, origin: GlobalOrigin, unix_time_s: float) -> Any:
    return mav.gps_global_origin_encode(
        int(round(origin.lat_deg * 1e7)), int(round(origin.lon_deg * 1e7)), int(round(origin.alt_m * 1000.0)),
        int(unix_time_s * 1e6),
    )


def encode_home_position(mav: Any, origin: GlobalOrigin, home_ned_m: Vec3, unix_time_s: float) -> Any:
    lat, lon, alt = local_to_global(origin, *home_ned_m)
    x, y, z = home_ned_m
    return mav.home_position_encode(
        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)), x, y, z,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(unix_time_s * 1e6),
    )


def encode_message_interval(mav: Any, message_id: int, interval_us: int) -> Any:
    return mav.message_interval_encode(message_id, interval_us)


STREAMED = tuple(MESSAGE_GROUPS) + tuple(UNGROUPED_DEFAULT_INTERVAL_S)
ONE_SHOT_ONLY = frozenset({MsgId.AUTOPILOT_VERSION, MsgId.GPS_GLOBAL_ORIGIN, MsgId.HOME_POSITION})
MIN_INTERVAL_S = 0.001
DISABLED = math.inf


class TelemetryScheduler:
    """Which telemetry messages are due on one GCS link (injected time)."""

    def __init__(self, link: int, store: ParamStore, now_s: float) -> None:
        self.link = link
        self._store = store
        self._override: dict[int, float] = {}
        self._next: dict[int, float] = {m: now_s for m in STREAMED}
        self._requested: list[int] = []
        self._interval: dict[int, float] = {}
        self._now_s = now_s
        self._recompute()
        store.add_listener(self._on_param)

    def _group_interval(self, group: StreamGroup) -> float:
        hz = self._store.get(group.param_name(self.link))
        return 1.0 / hz if hz > 0 else DISABLED

    def _default_interval(self, msg_id: int) -> float:
        group = MESSAGE_GROUPS.get(msg_id)
        if group is not None:
            return self._group_interval(group)
        s = UNGROUPED_DEFAULT_INTERVAL_S[msg_id]
        return s if s > 0 else DISABLED

    def _recompute(self) -> None:
        for m in STREAMED:
            interval = self._override.get(m, self._default_interval(m))
            if interval != self._interval.get(m):
                self._interval[m] = interval
                self._next[m] = self._now_s

    def _on_param(self, name: str, value: Value) -> None:
        if name.startswith(f"SR{self.link}_"):
            self._recompute()

    def interval_s(self, msg_id: int) -> float:
        """Current interval in seconds (math.inf when disabled)."""
        return self._interval[msg_id]

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL.interval_us: -1 disabled, 0 not available, else the interval."""
        if msg_id not in self._interval:
            return 0
        s = self._interval[msg_id]
        return -1 if s == DISABLED else int(round(s * 1e6))

    def set_interval(self, msg_id: int, interval_us: float) -> Result:
        """SET_MESSAGE_INTERVAL: > 0 sets, -1 disables, 0 restores the default."""
        if msg_id not in self._interval or not math.isfinite(interval_us):
            return Result.DENIED if msg_id in self._interval else Result.UNSUPPORTED
        if interval_us == -1:
            self._override[msg_id] = DISABLED
        elif interval_us == 0:
            self._override.pop(msg_id, None)
        elif interval_us > 0:
            self._override[msg_id] = max(MIN_INTERVAL_S, interval_us * 1e-6)
        else:
            return Result.DENIED
        self._recompute()
        return Result.ACCEPTED

    def request(self, msg_id: int) -> Result:
        """REQUEST_MESSAGE: send msg_id once, at the next :meth:`due`."""
        if msg_id not in self._interval and msg_id not in ONE_SHOT_ONLY:
            return Result.UNSUPPORTED
        if msg_id not in self._requested:
            self._requested.append(msg_id)
        return Result.ACCEPTED

    def due(self, now_s: float) -> list[int]:
        """Message ids to send now: one-shot requests first, then streams whose time has come."""
        self._now_s = now_s
        out = self._requested
        self._requested = []
        for m, interval in self._interval.items():
            if interval == DISABLED or now_s < self._next[m]:
                continue
            out.append(m)
            nxt = self._next[m] + interval
            self._next[m] = nxt if nxt > now_s else now_s + interval
        return out



def apply_request_data_stream(store: ParamStore, link: int, msg: RequestDataStream) -> bool:
    """Legacy REQUEST_DATA_STREAM: set this link's SRn_ rate(s), live only (not persisted).

    start_stop 0 sets the rate to 0; stream id 0 means every group. False for an unknown stream id.
    """
    if msg.stream_id == MAV_DATA_STREAM_ALL:
        groups = list(DATA_STREAM_GROUPS.values())
    elif msg.stream_id in DATA_STREAM_GROUPS:
        groups = [DATA_STREAM_GROUPS[msg.stream_id]]
    else:
        return False
    rate = min(msg.rate_hz, 50) if msg.start else 0
    for g in groups:
        store.set(g.param_name(link), rate, persist=False)
    return True
