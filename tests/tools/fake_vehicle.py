"""A small fake vehicle for ground-station tests: the autopilot's own GCS link, parameter
protocol and telemetry encoders on a real UDP socket, around toy kinematics.

It runs in a thread. Its clock (time_boot_ms) runs ``speed`` times the wall clock, like
a lockstep stack faster than real time. Commands: arm (refusable with a STATUSTEXT
reason), DO_SET_MODE, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE(STATUSTEXT) (answered with
``state_text``, as the autopilot says why it is disarmed); everything else UNSUPPORTED.
In GUIDED and armed it moves toward the last position target at ``max_speed_ms`` and
turns toward the last attitude target at ``max_rate_rads`` (vehicle time), or follows a
target with velocity feed-forward exactly when ``follow_feed_forward`` is set. A position
target above the surface (z < 0) is refused as the autopilot refuses it (a
"Target refused: ..." STATUSTEXT), and ``failsafe_at=(T, REASON)`` disarms it at vehicle
time T with the autopilot's texts, as one of its failsafes would.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

from protocols.ardusub import (
    FORCE_ARM_MAGIC,
    STATE_TEXT_MESSAGE,
    TARGET_REFUSED,
    Cmd,
    Frame,
    Mode,
    MsgId,
    Result,
    Severity,
)
from uuv_autopilot.gcs_link import GcsLink, Signing
from uuv_autopilot.gnc.attitude import error_quaternion, integrate, normalize, to_axis_angle
from uuv_autopilot.mavlink_messages import (
    CommandLong,
    Heartbeat,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    SetAttitudeTarget,
    SetPositionTargetLocalNed,
)
from uuv_autopilot.params import ParamProtocol, ParamStore
from uuv_autopilot.telemetry import (
    StatusSnapshot,
    VehicleSnapshot,
    encode_attitude,
    encode_attitude_quaternion,
    encode_command_ack,
    encode_heartbeat,
    encode_local_position_ned,
    encode_param_value,
    encode_statustext,
)


@dataclass
class FakeState:
    armed: bool = False
    mode: Mode = Mode.MANUAL
    position: tuple = (0.0, 0.0, 0.0)
    q: tuple = (1.0, 0.0, 0.0, 0.0)
    target_position: tuple | None = None
    target_velocity: tuple = (0.0, 0.0, 0.0)
    target_q: tuple | None = None
    commands: list = field(default_factory=list)
    position_targets: list = field(default_factory=list)
    attitude_targets: list = field(default_factory=list)
    gcs_heartbeats: int = 0
    state_text: str = "Disarmed since boot"


class FakeVehicle:
    def __init__(self, gcs_port: int, *, speed: float = 1.0, refuse_arm: str | None = None,
                 drop_param_indices: tuple[int, ...] = (), max_speed_ms: float = 2.0, max_rate_rads: float = 2.0,
                 follow_feed_forward: bool = False, start_position=(0.0, 0.0, 0.0),
                 signing_key: bytes | None = None, failsafe_at: tuple[float, str] | None = None) -> None:
        self.link = GcsLink(f"udpout:127.0.0.1:{gcs_port}", signing=Signing(key=signing_key))
        self.speed = speed
        self.refuse_arm = refuse_arm
        self.drop_once = set(drop_param_indices)
        self.max_speed_ms = max_speed_ms
        self.max_rate_rads = max_rate_rads
        self.follow_feed_forward = follow_feed_forward
        self.failsafe_at = failsafe_at
        self.store = ParamStore()
        self.params = ParamProtocol(self.store)
        self.state = FakeState(position=tuple(start_position))
        self.intervals = {MsgId.LOCAL_POSITION_NED: 0.2, MsgId.ATTITUDE_QUATERNION: 0.1, MsgId.ATTITUDE: 0.1}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._wall0 = time.monotonic()
        self._text_id = 0

    def __enter__(self) -> FakeVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.link.close()

    def now(self) -> float:
        return (time.monotonic() - self._wall0) * self.speed

    def _status(self) -> StatusSnapshot:
        return StatusSnapshot(armed=self.state.armed, mode=self.state.mode, failsafe_active=False,
                              state_healthy=True, escs_healthy=True)

    def _snapshot(self, t: float) -> VehicleSnapshot:
        return VehicleSnapshot(t, self.state.position, self.state.q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def _text(self, severity: Severity, text: str) -> None:
        self._text_id += 1
        for m in encode_statustext(self.link.mav, severity, text, self._text_id):
            self.link.send(m)

    def _ack(self, msg: CommandLong, result: Result) -> None:
        self.link.send(encode_command_ack(self.link.mav, msg.command, result, msg.source.system, msg.source.component))

    def _command(self, msg: CommandLong) -> None:
        s = self.state
        s.commands.append(msg)
        if msg.command == Cmd.COMPONENT_ARM_DISARM:
            if msg.params[0] == 1.0 and self.refuse_arm and msg.params[1] != FORCE_ARM_MAGIC:
                self._text(Severity.CRITICAL, self.refuse_arm)
                self._ack(msg, Result.DENIED)
                return
            s.armed = msg.params[0] == 1.0
            self._ack(msg, Result.ACCEPTED)
        elif msg.command == Cmd.DO_SET_MODE:
            try:
                mode = Mode(int(msg.params[1]))
            except ValueError:
                self._text(Severity.WARNING, f"mode {int(msg.params[1])} unknown")
                self._ack(msg, Result.DENIED)
                return
            s.mode = mode
            s.target_position, s.target_q = s.position, s.q
            self._ack(msg, Result.ACCEPTED)
        elif msg.command == Cmd.REQUEST_MESSAGE and int(msg.params[0]) == STATE_TEXT_MESSAGE:
            self._text(Severity.INFO, s.state_text)
            self._ack(msg, Result.ACCEPTED)
        elif msg.command == Cmd.SET_MESSAGE_INTERVAL:
            interval_us = msg.params[1]
            try:
                mid = MsgId(int(msg.params[0]))
            except ValueError:
                self._ack(msg, Result.DENIED)
                return
            if interval_us > 0:
                self.intervals[mid] = interval_us / 1e6
            self._ack(msg, Result.ACCEPTED)
        else:
            self._ack(msg, Result.UNSUPPORTED)

    def _handle(self, msg, t: float) -> None:
        s = self.state
        if isinstance(msg, CommandLong):
            self._command(msg)
        elif isinstance(msg, ParamRequestList):
            self.params.request_list(0)
        elif isinstance(msg, ParamRequestRead):
            value = self.params.request_read(msg)
            if value is not None:
                self.link.send(encode_param_value(self.link.mav, value))
        elif isinstance(msg, ParamSet):
            value, reason = self.params.set(msg)
            if reason:
                self._text(Severity.WARNING, reason)
            if value is not None:
                self.link.send(encode_param_value(self.link.mav, value))
        elif isinstance(msg, SetPositionTargetLocalNed):
            s.position_targets.append((t, msg))
            if s.mode == Mode.GUIDED and not msg.type_mask & 7 and msg.position[2] < 0.0:
                self._text(Severity.WARNING, f"{TARGET_REFUSED}depth {msg.position[2]:.1f} m above surface 0.0")
            elif s.mode == Mode.GUIDED and msg.frame == Frame.LOCAL_NED and not msg.type_mask & 7:
                s.target_position = tuple(msg.position)
                s.target_velocity = tuple(msg.velocity) if not msg.type_mask & 0x38 else (0.0, 0.0, 0.0)
            elif s.mode == Mode.GUIDED and msg.frame == Frame.LOCAL_OFFSET_NED and not msg.type_mask & 7:
                s.target_position = tuple(a + b for a, b in zip(s.position, msg.position))
        elif isinstance(msg, SetAttitudeTarget):
            s.attitude_targets.append((t, msg))
            if s.mode == Mode.GUIDED:
                s.target_q = normalize(msg.q)
        elif isinstance(msg, Heartbeat):
            s.gcs_heartbeats += 1

    def _failsafe_disarm(self, reason: str) -> None:
        """Disarm as a failsafe of the autopilot does: its texts, and its answer to a later question why."""
        self.state.armed = False
        self._text(Severity.CRITICAL, f"Disarmed by failsafe: {reason}")
        self.state.state_text = f"Disarmed by failsafe: {reason} (0 s ago)"

    def _move(self, dt: float) -> None:
        s = self.state
        if not (s.armed and s.mode == Mode.GUIDED):
            return
        if s.target_position is not None:
            if self.follow_feed_forward:
                s.position = s.target_position
            else:
                d = [b - a for a, b in zip(s.position, s.target_position)]
                dist = math.sqrt(sum(x * x for x in d))
                step = min(dist, self.max_speed_ms * dt)
                if dist > 0:
                    s.position = tuple(a + x / dist * step for a, x in zip(s.position, d))
        if s.target_q is not None:
            if self.follow_feed_forward:
                s.q = s.target_q
            else:
                axis, angle = to_axis_angle(error_quaternion(s.q, s.target_q))
                turn = min(angle, self.max_rate_rads * dt)
                if angle > 1e-9:
                    s.q = integrate(s.q, tuple(a * turn / dt for a in axis), dt)

    def _run(self) -> None:
        last_sent: dict = {}
        last_hb = -1.0
        last_t = self.now()
        while not self._stop.is_set():
            t = self.now()
            for msg in self.link.poll(t):
                self._handle(msg, t)
            for value in self.params.pending(0, t):
                if value.index in self.drop_once:
                    self.drop_once.discard(value.index)
                    continue
                self.link.send(encode_param_value(self.link.mav, value))
            if self.failsafe_at is not None and self.state.armed and t >= self.failsafe_at[0]:
                self._failsafe_disarm(self.failsafe_at[1])
                self.failsafe_at = None
            self._move(t - last_t)
            last_t = t
            if time.monotonic() - last_hb >= 0.2:
                last_hb = time.monotonic()
                self.link.send(encode_heartbeat(self.link.mav, self._status()))
            snap = self._snapshot(t)
            for mid, encode in ((MsgId.LOCAL_POSITION_NED, encode_local_position_ned),
                                (MsgId.ATTITUDE_QUATERNION, encode_attitude_quaternion),
                                (MsgId.ATTITUDE, encode_attitude)):
                if t - last_sent.get(mid, -1e9) >= self.intervals[mid]:
                    last_sent[mid] = t
                    self.link.send(encode(self.link.mav, snap))
            time.sleep(0.002)

