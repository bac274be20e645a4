"""COMMAND_LONG / COMMAND_INT / SET_MODE handling and the pre-arm checks (pure decisions).

:func:`handle_command` takes a typed command and a :class:`CommandContext`
snapshot and returns a :class:`CommandOutcome`: the MAV_RESULT of the
COMMAND_ACK, the STATUSTEXTs to send and at most one action for the loop to
carry out (arm, disarm, change mode, set a message interval, send a message,
take a reposition target). Every result is final when the action is applied
as given, except message intervals and message requests, whose result is the
telemetry scheduler's (it knows which messages exist). Nothing here touches a socket or a clock.

=====================================  ======================================================
command                                behaviour (ArduSub where it has one)
=====================================  ======================================================
COMPONENT_ARM_DISARM (400)             p1 1 arm / 0 disarm; p2 21196 skips the pre-arm checks.
                                       Arm refused: FAILED + "PreArm: <check>" STATUSTEXT.
DO_SET_MODE (176)                      p1 base_mode (CUSTOM_MODE_ENABLED required), p2 custom_mode
SET_MODE (message #11)                 same rules; acknowledged as ArduPilot does (command = 11)
SET_MESSAGE_INTERVAL (511)             p1 message id, p2 interval us (-1 off, 0 default)
GET_MESSAGE_INTERVAL (510)             answered with MESSAGE_INTERVAL
REQUEST_MESSAGE (512)                  p1 message id: sent once (STATUSTEXT: why armed or disarmed)
REQUEST_AUTOPILOT_CAPABILITIES (520)   p1 1: AUTOPILOT_VERSION
DO_REPOSITION (192)                    COMMAND_INT only: a GUIDED target through the origin
DO_SET_HOME (179)                      p1 1: home here (fresh state needed); else p5 lat, p6 lon, p7 alt
                                       (AMSL), within HOME_MAX_DISTANCE_M of the origin (ArduPilot's 50 km)
DO_SET_MISSION_CURRENT (224)           p1 the item to fly next (the mission protocol's set-current)
MISSION_START (300)                    armed: AUTO, from p1 when it is > 0 (ArduSub: FAILED disarmed)
anything else                          UNSUPPORTED
=====================================  ======================================================

Mode changes: ACRO and CIRCLE are refused UNSUPPORTED, a number that is
no ArduSub mode DENIED, both with the reason; modes that hold depth or
position (ALT_HOLD, SURFACE, POSHOLD, GUIDED, AUTO) need fresh sim-link state
(TEMPORARILY_REJECTED otherwise, as ArduSub refuses them without a depth
sensor or position estimate). Whether AUTO has a mission it can fly is
judged where the mode is made (:func:`uuv_autopilot.modes.create_mode`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from protocols.ardusub import (
    FORCE_ARM_MAGIC,
    ArmingCheck,
    Cmd,
    Mode,
    ModeFlag,
    MsgId,
    Result,
    Severity,
)
from uuv_autopilot.gnc.geo import GlobalOrigin, global_to_local
from uuv_autopilot.mavlink_messages import CommandInt, CommandLong, SetMode
from uuv_autopilot.modes import refusal
from uuv_autopilot.modes.base import Pose
from uuv_autopilot.targets import (
    GuidedPositionTarget,
    Rejected,
    TargetLimits,
    reposition_changes_mode,
    reposition_target,
)

NEEDS_STATE = frozenset({Mode.ALT_HOLD, Mode.SURFACE, Mode.POSHOLD, Mode.GUIDED, Mode.AUTO})
HOME_MAX_DISTANCE_M = 50_000.0  # AP_AHRS::set_home refuses a home this far from the EKF origin


@dataclass(frozen=True)
class ArmingInputs:
    """What the pre-arm checks look at."""

    state_age_s: float | None  # age of the last ODOMETRY, None = never
    state_timeout_s: float  # UUV_SIM_TIMEOUT
    esc_alive: tuple[bool, ...]
    params_problem: str | None  # why the parameters cannot make a controller, None = fine
    arming_check: int  # ARMING_CHECK bitmask
    ekf_problem: str | None = None  # flying on the estimate: why it is not one to arm on ('PreArm: ...')
    gcs_sysid: int = 255  # SYSID_MYGCS
    gcs_heartbeat_age_s: float | None = None  # since SYSID_MYGCS's last heartbeat, None = never heard
    gcs_timeout_s: float | None = None  # FS_GCS_TIMEOUT, None = the GCS failsafe is disabled


@dataclass(frozen=True)
class CommandContext:
    armed: bool
    mode: Mode
    arming: ArmingInputs
    pose: Pose | None  # None while the state is stale
    limits: TargetLimits
    origin: GlobalOrigin | None
    home_alt_m: float | None


@dataclass(frozen=True)
class ArmAction:
    force: bool


@dataclass(frozen=True)
class DisarmAction:
    force: bool


@dataclass(frozen=True)
class ModeAction:
    mode: Mode


@dataclass(frozen=True)
class IntervalAction:
    message_id: int
    interval_us: float


@dataclass(frozen=True)
class GetIntervalAction:
    message_id: int


@dataclass(frozen=True)
class SendMessageAction:
    message_id: int


@dataclass(frozen=True)
class RepositionAction:
    target: GuidedPositionTarget
    switch_to_guided: bool


@dataclass(frozen=True)
class SetHomeAction:
    home_ned_m: tuple[float, float, float]


@dataclass(frozen=True)
class MissionCurrentAction:
    seq: int


@dataclass(frozen=True)
class MissionStartAction:
    first_seq: int | None  # None: where the mission stands


Action = (
    ArmAction | DisarmAction | ModeAction | IntervalAction | GetIntervalAction | SendMessageAction |
    RepositionAction | SetHomeAction | MissionCurrentAction | MissionStartAction
)


@dataclass(frozen=True)
class CommandOutcome:
    command: int  # the id the COMMAND_ACK carries
    result: Result
    texts: tuple[tuple[Severity, str], ...] = ()
    action: Action | None = None


def _refuse(command: int, result: Result, text: str, severity: Severity = Severity.WARNING) -> CommandOutcome:
    """An outcome with one STATUSTEXT that says why the command was not carried out."""
    return CommandOutcome(command, result, ((severity, text),))


def _checks_enabled(mask: int, bit: ArmingCheck) -> bool:
    return bool(mask & ArmingCheck.ALL) or bool(mask & bit)


def prearm_failure(a: ArmingInputs) -> str | None:
    """The first failed pre-arm check as 'PreArm: ...' (ArduPilot's wording), None if all pass."""
    if _checks_enabled(a.arming_check, ArmingCheck.INS):
        if a.ekf_problem is not None:
            return a.ekf_problem
        if a.state_age_s is None:
            return "PreArm: no sim-link state (is the plant running?)"
        if a.state_age_s > a.state_timeout_s:
            return f"PreArm: sim-link state stale ({a.state_age_s:.1f} s old)"
    if _checks_enabled(a.arming_check, ArmingCheck.SYSTEM):
        dead = [str(i) for i, alive in enumerate(a.esc_alive) if not alive]
        if dead:
            return f"PreArm: ESC {','.join(dead)} not alive"
    if _checks_enabled(a.arming_check, ArmingCheck.PARAMETERS) and a.params_problem is not None:
        return f"PreArm: {a.params_problem}"
    if (_checks_enabled(a.arming_check, ArmingCheck.RC) and a.gcs_timeout_s is not None
            and a.gcs_heartbeat_age_s is not None and a.gcs_heartbeat_age_s > a.gcs_timeout_s):
        # armed, the GCS failsafe would act at once: say whose heartbeat it waits for (ArduSub's SYSID_MYGCS)
        return f"PreArm: MYGCS {a.gcs_sysid} heartbeat lost (SYSID_MYGCS)"
    return None


def mode_change(custom_mode: int, ctx: CommandContext, command: int) -> CommandOutcome:
    """The outcome of a request to switch to ArduSub mode custom_mode."""
    why = refusal(custom_mode)
    if why is not None:
        result = Result.UNSUPPORTED if why.known else Result.DENIED
        return _refuse(command, result, why.reason)
    mode = Mode(custom_mode)
    if mode in NEEDS_STATE and ctx.pose is None:
        return _refuse(command, Result.TEMPORARILY_REJECTED, f"{mode.name} needs fresh sim-link state")
    return CommandOutcome(command, Result.ACCEPTED, action=ModeAction(mode))


def handle_set_mode(msg: SetMode, ctx: CommandContext) -> CommandOutcome:
    """SET_MODE (#11): base_mode must carry CUSTOM_MODE_ENABLED."""
    if not msg.base_mode & ModeFlag.CUSTOM_MODE_ENABLED:
        return _refuse(MsgId.SET_MODE, Result.DENIED, "SET_MODE needs base_mode CUSTOM_MODE_ENABLED")
    return mode_change(msg.custom_mode, ctx, MsgId.SET_MODE)


def _int_param(value: float) -> int | None:
    if not math.isfinite(value) or value != int(value):
        return None
    return int(value)


def _arm_disarm(command: int, p: tuple[float, ...], ctx: CommandContext) -> CommandOutcome:
    force = math.isfinite(p[1]) and int(p[1]) == FORCE_ARM_MAGIC
    if p[0] == 1.0:
        if ctx.armed:
            return CommandOutcome(command, Result.ACCEPTED)
        if not force:
            failure = prearm_failure(ctx.arming)
            if failure is not None:
                return _refuse(command, Result.FAILED, failure, Severity.CRITICAL)
        elif ctx.pose is None:
            # force skips the checks, never the rule: no control on stale data
            return _refuse(command, Result.FAILED, "Arm: no fresh sim-link state to control on", Severity.CRITICAL)
        return CommandOutcome(command, Result.ACCEPTED, action=ArmAction(force))
    if p[0] == 0.0:
        if not ctx.armed:
            return CommandOutcome(command, Result.ACCEPTED)
        return CommandOutcome(command, Result.ACCEPTED, action=DisarmAction(force))
    return _refuse(command, Result.DENIED, "ARM_DISARM param1 must be 1 (arm) or 0")


def _common(command: int, p: tuple[float, ...], ctx: CommandContext) -> CommandOutcome | None:
    """Commands that mean the same as COMMAND_LONG and COMMAND_INT; None if not one of them."""
    if command == Cmd.COMPONENT_ARM_DISARM:
        return _arm_disarm(command, p, ctx)
    if command == Cmd.DO_SET_MODE:
        base = _int_param(p[0])
        custom = _int_param(p[1])
        if base is None or custom is None:
            return _refuse(command, Result.DENIED, "DO_SET_MODE params must be integers")
        if not base & ModeFlag.CUSTOM_MODE_ENABLED:
            return _refuse(command, Result.DENIED, "DO_SET_MODE needs base_mode CUSTOM_MODE_ENABLED")
        return mode_change(custom, ctx, command)
    if command in (Cmd.SET_MESSAGE_INTERVAL, Cmd.GET_MESSAGE_INTERVAL, Cmd.REQUEST_MESSAGE):
        msg_id = _int_param(p[0])
        if msg_id is None or not 0 <= msg_id < 1 << 24:
            return _refuse(command, Result.DENIED, "param1 must be a message id")
        if command == Cmd.GET_MESSAGE_INTERVAL:
            return CommandOutcome(command, Result.ACCEPTED, action=GetIntervalAction(msg_id))
        if command == Cmd.SET_MESSAGE_INTERVAL:
            interval = p[1]
            if not math.isfinite(interval) or (interval < 0 and interval != -1):
                return _refuse(command, Result.DENIED, "Interval must be -1, 0 or > 0 us")
            return CommandOutcome(command, Result.ACCEPTED, action=IntervalAction(msg_id, interval))
        return CommandOutcome(command, Result.ACCEPTED, action=SendMessageAction(msg_id))
    if command == Cmd.DO_SET_HOME:
        return _set_home(p, ctx)
    if command == Cmd.DO_SET_MISSION_CURRENT:
        seq = _int_param(p[0])
        if seq is None or seq < 0:
            return _refuse(command, Result.DENIED, "DO_SET_MISSION_CURRENT param1 must be an item number >= 0")
        return CommandOutcome(command, Result.ACCEPTED, action=MissionCurrentAction(seq))
    if command == Cmd.MISSION_START:
        if not ctx.armed:
            return _refuse(command, Result.FAILED, "Mission start: arm first")
        first = _int_param(p[0])
        if first is None or first < 0:
            return _refuse(command, Result.DENIED, "MISSION_START param1 must be an item number >= 0")
        if ctx.pose is None:
            return _refuse(command, Result.TEMPORARILY_REJECTED, "AUTO needs fresh sim-link state")
        return CommandOutcome(command, Result.ACCEPTED, action=MissionStartAction(first or None))
    if command == Cmd.REQUEST_AUTOPILOT_CAPABILITIES:
        if p[0] != 1.0:
            return CommandOutcome(command, Result.ACCEPTED)
        return CommandOutcome(command, Result.ACCEPTED, action=SendMessageAction(MsgId.AUTOPILOT_VERSION))
    return None


def _set_home(p: tuple[float, ...], ctx: CommandContext) -> CommandOutcome:
    command = Cmd.DO_SET_HOME
    if p[0] == 1.0:
        if ctx.pose is None:
            return _refuse(command, Result.TEMPORARILY_REJECTED, "Set home: no fresh sim-link state")
        return CommandOutcome(command, Result.ACCEPTED, action=SetHomeAction(tuple(ctx.pose.position_ned_m)))
    if ctx.origin is None:
        return _refuse(command, Result.FAILED, "Set home: no global origin: send SET_GPS_GLOBAL_ORIGIN")
    lat, lon, alt = p[4], p[5], p[6]
    if not all(math.isfinite(v) for v in (lat, lon, alt)) or not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return _refuse(command, Result.DENIED, "Set home: lat -90..90, lon -180..180, alt finite")
    home = global_to_local(ctx.origin, lat, lon, alt)
    if math.hypot(home[0], home[1]) > HOME_MAX_DISTANCE_M:
        return _refuse(command, Result.FAILED, f"Set home: more than {HOME_MAX_DISTANCE_M / 1000:.0f} km from origin")
    return CommandOutcome(command, Result.ACCEPTED, action=SetHomeAction(home))


def _reposition(cmd: CommandInt, ctx: CommandContext) -> CommandOutcome:
    command = Cmd.DO_REPOSITION
    if ctx.pose is None:
        return _refuse(command, Result.TEMPORARILY_REJECTED, "Reposition needs fresh sim-link state")
    switch = False
    if ctx.mode is not Mode.GUIDED:
        if not reposition_changes_mode(cmd):
            return _refuse(command, Result.DENIED, "Reposition: set GUIDED or param2 bit 0")
        switch = True
    target = reposition_target(cmd, ctx.pose.position_ned_m, ctx.limits, ctx.origin, ctx.home_alt_m)
    if isinstance(target, Rejected):
        return _refuse(command, Result.DENIED, f"Reposition refused: {target.reason}")
    return CommandOutcome(command, Result.ACCEPTED, action=RepositionAction(target, switch))


def handle_command(cmd: CommandLong | CommandInt, ctx: CommandContext) -> CommandOutcome:
    """The outcome of one COMMAND_LONG or COMMAND_INT addressed to us."""
    if isinstance(cmd, CommandInt):
        if cmd.command == Cmd.DO_REPOSITION:
            return _reposition(cmd, ctx)
        # COMMAND_INT carries latitude and longitude as degrees * 1e7 (MAV_FRAME_GLOBAL*)
        scale = 1e-7 if cmd.command == Cmd.DO_SET_HOME else 1.0
        p = tuple(cmd.params) + (float(cmd.x) * scale, float(cmd.y) * scale, cmd.z)
    else:
        if cmd.command == Cmd.DO_REPOSITION:
            return _refuse(cmd.command, Result.COMMAND_INT_ONLY, "DO_REPOSITION: send as COMMAND_INT")
        p = tuple(cmd.params)
    outcome = _common(cmd.command, p, ctx)
    if outcome is None:
        return CommandOutcome(cmd.command, Result.UNSUPPORTED)
    return outcome
