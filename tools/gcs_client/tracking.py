"""The vehicle's last reports, kept message by message: the state behind the ground station's telemetry snapshot.

Vehicle time is the largest time_boot_ms of the timed messages (:data:`TIMED`),
taken back when it jumps back by more than :data:`REBOOT_JUMP_S` (the vehicle
rebooted). ATTITUDE_QUATERNION is the exact attitude; ATTITUDE's Euler angles
are taken only while no quaternion is newer than :data:`QUATERNION_PREFERRED_S`.
A STATUSTEXT longer than one message arrives in chunks of
:data:`STATUSTEXT_CHUNK` characters under one id, the last one shorter, and is
handed on reassembled. PARAM_VALUEs are kept by name, with the type each name
was last reported with.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tools.gcs_client.reports import ParamValue, Quat, StatusText, Telemetry, Vec3, VehicleHeartbeat
from uuv_autopilot.gnc.attitude import from_euler, normalize

STATUSTEXT_CHUNK = 50
REBOOT_JUMP_S = 5.0
QUATERNION_PREFERRED_S = 0.5

# Messages whose time_boot_ms is the vehicle's clock.
TIMED = frozenset({"ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "SYSTEM_TIME",
                   "GLOBAL_POSITION_INT", "POSITION_TARGET_LOCAL_NED", "ATTITUDE_TARGET", "NAMED_VALUE_FLOAT"})


@dataclass
class TelemetryTracker:
    """What one vehicle last reported; :meth:`update` with each of its messages, :meth:`snapshot` to read."""

    heartbeat: VehicleHeartbeat | None = None
    vehicle_time_s: float | None = None
    timed_at_s: float | None = None  # the receiver's monotonic time of the last timed message
    position_time_s: float | None = None
    position: Vec3 | None = None
    velocity: Vec3 | None = None
    attitude_time_s: float | None = None
    quaternion_time_s: float | None = None
    q: Quat | None = None
    rates: Vec3 | None = None
    esc_rpm: list[int] = field(default_factory=list)
    sensors_health: int | None = None
    named: dict[str, float] = field(default_factory=dict)
    texts: list[StatusText] = field(default_factory=list)
    param_values: dict[str, ParamValue] = field(default_factory=dict)
    param_types: dict[str, int] = field(default_factory=dict)
    _chunks: dict[int, list[str]] = field(default_factory=dict)

    def update(self, msg, now_s: float, vehicle: tuple[int, int]) -> None:
        """One message of the vehicle (system id, component id) = vehicle, received at monotonic time now_s."""
        kind = msg.get_type()
        if kind in TIMED:
            t = msg.time_boot_ms / 1000.0
            if self.vehicle_time_s is None or t > self.vehicle_time_s or t < self.vehicle_time_s - REBOOT_JUMP_S:
                self.vehicle_time_s = t
            self.timed_at_s = now_s
        if kind == "HEARTBEAT":
            if (msg.get_srcSystem(), msg.get_srcComponent()) == vehicle:
                self.heartbeat = VehicleHeartbeat(msg.get_srcSystem(), msg.get_srcComponent(), msg.type,
                                                  msg.autopilot, msg.base_mode, msg.custom_mode, msg.system_status)
        elif kind == "LOCAL_POSITION_NED":
            self.position_time_s = msg.time_boot_ms / 1000.0
            self.position = (msg.x, msg.y, msg.z)
            self.velocity = (msg.vx, msg.vy, msg.vz)
        elif kind == "ATTITUDE_QUATERNION":
            self.attitude_time_s = self.quaternion_time_s = msg.time_boot_ms / 1000.0
            self.q = normalize((msg.q1, msg.q2, msg.q3, msg.q4))
            self.rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        elif kind == "ATTITUDE":
            t = msg.time_boot_ms / 1000.0
            if self.quaternion_time_s is None or t > self.quaternion_time_s + QUATERNION_PREFERRED_S:
                self.attitude_time_s = t
                self.q = from_euler(msg.roll, msg.pitch, msg.yaw)
                self.rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        elif kind in ("ESC_TELEMETRY_1_TO_4", "ESC_TELEMETRY_5_TO_8"):
            start = 0 if kind.endswith("1_TO_4") else 4
            if len(self.esc_rpm) < start + 4:
                self.esc_rpm.extend([0] * (start + 4 - len(self.esc_rpm)))
            self.esc_rpm[start:start + 4] = list(msg.rpm)
        elif kind == "SYS_STATUS":
            self.sensors_health = msg.onboard_control_sensors_health
        elif kind == "NAMED_VALUE_FLOAT":
            self.named[msg.name] = msg.value
        elif kind == "STATUSTEXT":
            self._statustext(msg, now_s)
        elif kind == "PARAM_VALUE":
            pv = ParamValue(msg.param_id, float(msg.param_value), msg.param_type, msg.param_index, msg.param_count)
            self.param_types[pv.name] = pv.param_type
            self.param_values[pv.name] = pv

    def _statustext(self, msg, now_s: float) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", errors="replace")
        if msg.id == 0:
            self.texts.append(StatusText(now_s, msg.severity, text))
            return
        chunks = self._chunks.setdefault(msg.id, [])
        chunks.append(text)
        if len(text) < STATUSTEXT_CHUNK:
            del self._chunks[msg.id]
            self.texts.append(StatusText(now_s, msg.severity, "".join(chunks)))

    def snapshot(self) -> Telemetry:
        return Telemetry(
            heartbeat=self.heartbeat, vehicle_time_s=self.vehicle_time_s, position_time_s=self.position_time_s,
            position_ned_m=self.position, velocity_ned_ms=self.velocity, attitude_time_s=self.attitude_time_s,
            q=self.q, rates_body_rads=self.rates, esc_rpm=tuple(self.esc_rpm), sensors_health=self.sensors_health,
            named_values=tuple(sorted(self.named.items())), statustexts=tuple(self.texts),
        )

    def take_statustexts(self) -> tuple[StatusText, ...]:
        """The STATUSTEXTs received since the last call (oldest first)."""
        texts, self.texts = tuple(self.texts), []
        return texts
