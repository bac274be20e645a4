"""GcsClient: a ground station's requests to its vehicle, on a :class:`VehicleConnection`.

The command protocol (COMMAND_LONG answered by COMMAND_ACK, retried with a
rising confirmation, the STATUSTEXT reason of a refusal collected), the
parameter protocol (read, set with its PARAM_VALUE echo, the whole list with
the missing indices read again) and the GUIDED target messages
(SET_POSITION_TARGET_LOCAL_NED, SET_ATTITUDE_TARGET: the fields given are
used, the rest masked). Reply timeouts are wall-clock; a request the vehicle
never answers raises NoVehicleError, saying so when the vehicle signs and we
do not.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

from protocols.ardusub import (
    FORCE_ARM_MAGIC,
    STATE_TEXT_MESSAGE,
    AttMask,
    Cmd,
    Frame,
    Mode,
    ModeFlag,
    PositionFields,
    Result,
    position_mask,
)
from protocols.errors import LinkError
from tools.gcs_client.connection import DEFAULT_CONNECT, GCS_COMPONENT_ID, GCS_SYSTEM_ID, VehicleConnection
from tools.gcs_client.reports import (
    PARAM_TYPE_REAL32,
    CommandAck,
    NoVehicleError,
    ParamSetResult,
    ParamValue,
    StatusText,
    command_name,
    parse_mode,
)
from uuv_autopilot.gcs_link import DatagramSocket
from uuv_autopilot.gnc.attitude import normalize
from uuv_autopilot.params import to_float32

PARAM_NAME_MAX = 16
REASON_WAIT_S = 0.3  # how long the STATUSTEXT reason of a refusal may lag its answer


class GcsClient(VehicleConnection):
    """A ground station that commands one vehicle: :class:`VehicleConnection` plus the request protocols.

    reply_timeout_s and retries are the defaults of every request (each takes its own too).
    """

    def __init__(self, connect: str = DEFAULT_CONNECT, *, system_id: int = GCS_SYSTEM_ID,
                 component_id: int = GCS_COMPONENT_ID, heartbeat_period_s: float = 1.0,
                 stale_after_s: float = 5.0, reply_timeout_s: float = 1.0, retries: int = 3,
                 signing_key: bytes | None = None, signing_link_id: int = 1, sock: DatagramSocket | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if reply_timeout_s <= 0.0 or retries < 0:
            raise ValueError(f"reply timeout must be > 0 s and retries >= 0, got {reply_timeout_s}, {retries}")
        super().__init__(connect, system_id=system_id, component_id=component_id,
                         heartbeat_period_s=heartbeat_period_s, stale_after_s=stale_after_s,
                         signing_key=signing_key, signing_link_id=signing_link_id, sock=sock, clock=clock)
        self.reply_timeout_s = reply_timeout_s
        self.retries = retries

    def _reply(self, timeout_s: float | None, retries: int | None) -> tuple[float, int]:
        return (self.reply_timeout_s if timeout_s is None else timeout_s,
                self.retries if retries is None else retries)

    # -- commands ------------------------------------------------------------------------------------------

    def command_long(self, command: int, params: Sequence[float] = (), *, timeout_s: float | None = None,
                     retries: int | None = None, reason_wait_s: float = REASON_WAIT_S) -> CommandAck:
        """Send COMMAND_LONG (retrying with a rising confirmation) and return its COMMAND_ACK.

        IN_PROGRESS answers extend the wait. For a result other than ACCEPTED
        the STATUSTEXTs up to reason_wait_s after the ACK are collected, as
        autopilots give the reason there.
        """
        p = list(params) + [0.0] * (7 - len(params))
        if len(p) != 7:
            raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(params)}")
        timeout_s, retries = self._reply(timeout_s, retries)
        sysid, compid = self.target
        self.take_statustexts()
        for confirmation in range(retries + 1):
            self._tx.command_long_send(sysid, compid, int(command), confirmation, *p)
            deadline = self._now() + timeout_s
            while self._now() < deadline:
                for msg in self.poll(max(0.0, deadline - self._now())):
                    if msg.get_type() != "COMMAND_ACK" or msg.command != command:
                        continue
                    if msg.result == Result.IN_PROGRESS:
                        deadline = self._now() + timeout_s
                        continue
                    if msg.result != Result.ACCEPTED:
                        self.poll_for(reason_wait_s)
                    return CommandAck(int(command), int(msg.result), self.take_statustexts())
        raise NoVehicleError(f"no COMMAND_ACK for {command_name(command)} after {retries + 1} tries "
                             f"({timeout_s:g} s each): the vehicle stopped answering{self.signing_hint()}")

    def set_mode(self, mode: Mode | str) -> CommandAck:
        """MAV_CMD_DO_SET_MODE with ArduSub's custom mode number."""
        mode = parse_mode(mode) if isinstance(mode, str) else Mode(mode)
        return self.command_long(Cmd.DO_SET_MODE, (float(ModeFlag.CUSTOM_MODE_ENABLED), float(mode)))

    def arm(self, *, force: bool = False) -> CommandAck:
        return self.command_long(Cmd.COMPONENT_ARM_DISARM, (1.0, float(FORCE_ARM_MAGIC) if force else 0.0))

    def disarm(self, *, force: bool = False) -> CommandAck:
        return self.command_long(Cmd.COMPONENT_ARM_DISARM, (0.0, float(FORCE_ARM_MAGIC) if force else 0.0))

    def state_text(self) -> str | None:
        """Why the vehicle is armed or disarmed, in its own words (REQUEST_MESSAGE(STATUSTEXT), see
        protocols.ardusub Refusals): which failsafe disarmed it and when. None when it cannot say."""
        try:
            ack = self.command_long(Cmd.REQUEST_MESSAGE, (float(STATE_TEXT_MESSAGE),), retries=1, reason_wait_s=0.0)
        except NoVehicleError:
            return None
        # other texts may come in the same breath (its answer to our heartbeat): the state text is the one that
        # says armed or disarmed
        said = [t.text for t in ack.statustexts if t.text.startswith(("Armed", "Disarmed"))] if ack.accepted else []
        return said[-1] if said else None

    def explain_state(self, recent: Sequence[StatusText] = ()) -> str | None:
        """Why the vehicle disarmed or changed mode: the last failsafe or disarm text among recent, else state_text."""
        for t in reversed(recent):
            if t.text.startswith(("Disarmed", "Failsafe:", "Error:")):
                return t.text
        return self.state_text()

    def set_message_interval(self, message_id: int, rate_hz: float) -> CommandAck:
        """Stream message_id at rate_hz (0 restores the default, negative disables)."""
        if rate_hz > 0.0:
            interval_us = 1e6 / rate_hz
        else:
            interval_us = 0.0 if rate_hz == 0.0 else -1.0
        return self.command_long(Cmd.SET_MESSAGE_INTERVAL, (float(message_id), interval_us))

    # -- parameters ----------------------------------------------------------------------------------------

    def param_get(self, name: str, *, timeout_s: float | None = None,
                  retries: int | None = None) -> ParamValue | None:
        """PARAM_REQUEST_READ by name; None when the vehicle does not answer (it has no such parameter)."""
        _check_param_name(name)
        timeout_s, retries = self._reply(timeout_s, retries)
        sysid, compid = self.target
        self.tracker.param_values.pop(name, None)
        for _ in range(retries + 1):
            self._tx.param_request_read_send(sysid, compid, name.encode("ascii"), -1)
            if self._wait_param(name, timeout_s):
                return self.tracker.param_values[name]
        return None

    def _wait_param(self, name: str, timeout_s: float) -> bool:
        deadline = self._now() + timeout_s
        while self._now() < deadline:
            for msg in self.poll(max(0.0, deadline - self._now())):
                if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
                    return True
        return False

    def param_set(self, name: str, value: float, *, timeout_s: float | None = None,
                  retries: int | None = None) -> ParamSetResult:
        """PARAM_SET, answered by a PARAM_VALUE echo; refused when the echo differs (reason from STATUSTEXT).

        The param_type sent is the one the vehicle reported for the name (REAL32 before any report).
        """
        _check_param_name(name)
        if not math.isfinite(value):
            raise ValueError(f"parameter value must be finite, got {value!r}")
        timeout_s, retries = self._reply(timeout_s, retries)
        sysid, compid = self.target
        ptype = self.tracker.param_types.get(name, PARAM_TYPE_REAL32)
        self.take_statustexts()
        self.tracker.param_values.pop(name, None)
        for _ in range(retries + 1):
            self._tx.param_set_send(sysid, compid, name.encode("ascii"), float(value), ptype)
            if self._wait_param(name, timeout_s):
                echo = self.tracker.param_values[name]
                accepted = _same_value(echo, value)
                if not accepted:
                    self.poll_for(REASON_WAIT_S)
                texts = self.take_statustexts()
                return ParamSetResult(name, float(value), echo, accepted,
                                      "" if accepted else "; ".join(t.text for t in texts))
        raise NoVehicleError(f"no PARAM_VALUE echo for {name} after {retries + 1} PARAM_SETs: "
                             f"the vehicle has no parameter {name} or stopped answering{self.signing_hint()}")

    def param_list(self, *, quiet_s: float = 0.5, retries: int | None = None,
                   timeout_s: float = 30.0) -> tuple[ParamValue, ...]:
        """Every parameter: PARAM_REQUEST_LIST, then PARAM_REQUEST_READ by index for the ones that did not arrive."""
        retries = self.retries if retries is None else retries
        sysid, compid = self.target
        got: dict[int, ParamValue] = {}
        count: int | None = None
        deadline = self._now() + timeout_s

        def collect(wait_s: float) -> None:
            nonlocal count
            last = self._now()
            while self._now() - last < wait_s and self._now() < deadline:
                for msg in self.poll(0.05):
                    if msg.get_type() == "PARAM_VALUE" and 0 <= msg.param_index < 65535:
                        count = msg.param_count
                        got[msg.param_index] = self.tracker.param_values[msg.param_id]
                        last = self._now()
                if count is not None and len(got) >= count:
                    return

        self._tx.param_request_list_send(sysid, compid)
        collect(quiet_s * 2)
        for _ in range(retries):
            if count is None:
                self._tx.param_request_list_send(sysid, compid)
            else:
                missing = [i for i in range(count) if i not in got]
                if not missing:
                    break
                for index in missing:
                    self._tx.param_request_read_send(sysid, compid, b"", index)
            collect(quiet_s)
        if count is None:
            raise NoVehicleError("no PARAM_VALUE in answer to PARAM_REQUEST_LIST: the vehicle does not answer"
                                 + self.signing_hint())
        missing = [i for i in range(count) if i not in got]
        if missing:
            raise LinkError(f"parameter list incomplete after {retries} retries: {len(missing)} of {count} "
                            f"missing (indices {missing[:10]}{'...' if len(missing) > 10 else ''})")
        return tuple(got[i] for i in range(count))

    # -- targets -------------------------------------------------------------------------------------------

    def _time_boot_ms(self, sample_time_s: float | None = None) -> int:
        vt = self.tracker.vehicle_time_s if sample_time_s is None else sample_time_s
        return int(round(vt * 1000.0)) & 0xFFFFFFFF if vt is not None else 0

    def send_position_target(self, position_ned_m: Sequence[float] | None = None, *,
                             velocity_ned_ms: Sequence[float] | None = None,
                             accel_ned_mss: Sequence[float] | None = None,
                             yaw_rad: float | None = None, yaw_rate_rads: float | None = None,
                             frame: Frame = Frame.LOCAL_NED, sample_time_s: float | None = None) -> int:
        """One SET_POSITION_TARGET_LOCAL_NED; the fields given are used, the rest masked. Returns type_mask.

        sample_time_s: the vehicle time the target is a sample of (time_boot_ms; default: the vehicle's
        time as last seen), so that a trajectory's samples are spaced by their own times.
        """
        if accel_ned_mss is not None and velocity_ned_ms is None:
            raise ValueError("an acceleration feed-forward needs a velocity too (ArduSub type_mask rule)")
        if position_ned_m is None and velocity_ned_ms is None and yaw_rad is None and yaw_rate_rads is None:
            raise ValueError("a position target needs a position, a velocity, a yaw or a yaw rate")
        mask = position_mask(PositionFields(
            position=position_ned_m is not None, depth_only=False, velocity=velocity_ned_ms is not None,
            acceleration=accel_ned_mss is not None, yaw=yaw_rad is not None, yaw_rate=yaw_rate_rads is not None,
        ))
        p = tuple(position_ned_m) if position_ned_m is not None else (0.0, 0.0, 0.0)
        v = tuple(velocity_ned_ms) if velocity_ned_ms is not None else (0.0, 0.0, 0.0)
        a = tuple(accel_ned_mss) if accel_ned_mss is not None else (0.0, 0.0, 0.0)
        sysid, compid = self.target
        self._tx.set_position_target_local_ned_send(
            self._time_boot_ms(sample_time_s), sysid, compid, int(frame), mask, *p, *v, *a,
            yaw_rad if yaw_rad is not None else 0.0, yaw_rate_rads if yaw_rate_rads is not None else 0.0)
        return mask

    def send_attitude_target(self, q: Sequence[float], *, body_rates_rads: Sequence[float] | None = None,
                             sample_time_s: float | None = None) -> int:
        """One SET_ATTITUDE_TARGET: any quaternion [w x y z] (normalised here), body-rate feed-forward if given."""
        if len(q) != 4 or not all(math.isfinite(c) for c in q):
            raise ValueError(f"quaternion must be 4 finite numbers w x y z, got {tuple(q)!r}")
        qn = normalize(q)
        mask = int(AttMask.THROTTLE_IGNORE)
        if body_rates_rads is None:
            mask |= int(AttMask.BODY_ROLL_RATE_IGNORE | AttMask.BODY_PITCH_RATE_IGNORE | AttMask.BODY_YAW_RATE_IGNORE)
            rates = (0.0, 0.0, 0.0)
        else:
            rates = tuple(float(r) for r in body_rates_rads)
        sysid, compid = self.target
        self._tx.set_attitude_target_send(self._time_boot_ms(sample_time_s), sysid, compid, mask, list(qn), *rates, 0.0)
        return mask


def _check_param_name(name: str) -> None:
    if not 0 < len(name) <= PARAM_NAME_MAX or not name.isascii():
        raise ValueError(f"parameter name {name!r} must be 1..16 ASCII characters")


def _same_value(echo: ParamValue, requested: float) -> bool:
    if echo.is_integer:
        return float(requested).is_integer() and int(echo.value) == int(requested)
    try:
        as32 = to_float32(requested)
    except OverflowError:
        return False
    return echo.value == as32 or math.isclose(echo.value, requested, rel_tol=1e-6, abs_tol=1e-9)
