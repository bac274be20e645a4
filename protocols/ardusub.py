"""The ArduSub-compatible MAVLink vocabulary of uuv-autopilot (stdlib only).

Spec
====
Identity
    HEARTBEAT type MAV_TYPE_SUBMARINE (12), autopilot MAV_AUTOPILOT_ARDUPILOTMEGA
    (3), custom_mode = ArduSub mode number (:class:`Mode`), sent at 1 Hz.
    base_mode is computed as ArduSub's GCS_MAVLINK_Sub::base_mode():
    STABILIZE_ENABLED | MANUAL_INPUT_ENABLED | CUSTOM_MODE_ENABLED always,
    GUIDED_ENABLED in AUTO, GUIDED, CIRCLE and POSHOLD, SAFETY_ARMED when armed
    (:func:`base_mode`). system_status is CRITICAL while any failsafe is active,
    else ACTIVE when armed, else STANDBY (:func:`system_status`).
Modes
    STABILIZE 0, ACRO 1, ALT_HOLD 2, AUTO 3, GUIDED 4, CIRCLE 7, SURFACE 9,
    POSHOLD 16, MANUAL 19 (ArduSub's Mode::Number). Set by SET_MODE
    (base_mode must carry CUSTOM_MODE_ENABLED) or MAV_CMD_DO_SET_MODE
    (param1 = base_mode, param2 = custom_mode).
SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT type_mask (:class:`PosMask`)
    bit set = field ignored. Position, velocity and acceleration each count as
    used only when none of their three bits is set (ArduSub: any x/y/z ignore
    bit ignores the whole position); one exception: a position mask ignoring
    x and y but using z is a depth-only target. FORCE_SET (bit 9) is ignored,
    as ArduPilot does. Combinations honoured (:func:`decode_position_mask`):
    pos, vel, pos+vel, vel+acc, pos+vel+acc, depth-only, yaw/yaw-rate only;
    acceleration without velocity and undefined bits are refused.
Local frames (:data:`LOCAL_FRAMES`), ArduSub semantics
    LOCAL_NED (1)         position/velocity/acceleration in the local NED frame.
    LOCAL_OFFSET_NED (7)  position is an NED offset from the current position.
    BODY_NED (8), BODY_OFFSET_NED (9), BODY_FRD (12)
                          position is an offset from the current position,
                          x/y rotated by the current heading (yaw only, z is
                          down); velocity and acceleration rotated the same way.
    yaw is absolute except in BODY_OFFSET_NED, where it adds to the current yaw.
    :func:`local_frame_position`, :func:`local_frame_vector` and
    :func:`local_frame_yaw` say what a target in each of them means in
    LOCAL_NED, given the current position and heading (zyx yaw).
Global frames (:data:`GLOBAL_FRAMES`), through the settable global origin
    GLOBAL / GLOBAL_INT (0, 5)                  alt is AMSL, m.
    GLOBAL_RELATIVE_ALT / _RELATIVE_ALT_INT (3, 6)  alt relative to home, m.
    Terrain frames (10, 11) are refused: the vehicle has no altimeter.
SET_ATTITUDE_TARGET type_mask (:class:`AttMask`)
    bits 0..2 ignore the body roll/pitch/yaw rate feed-forward, bit 6 ignores
    thrust, bit 7 ignores the attitude. The attitude must be used (a rate-only
    target is refused); THRUST_BODY_SET (bit 5) is refused. When thrust is used
    it is ArduSub's climb command: 0.5 holds depth, 1.0 rises at
    WPNAV_SPEED_UP, 0.0 sinks at WPNAV_SPEED_DN (linear between).
Refusals
    A refused GUIDED target (SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET carry no
    acknowledgement) is announced as a WARNING STATUSTEXT starting with
    :data:`TARGET_REFUSED`, so a ground station can tell it from other texts.
    A repeated refusal is announced once, not once per target.
    MAV_CMD_REQUEST_MESSAGE for STATUSTEXT (:data:`STATE_TEXT_MESSAGE`) is
    answered with one STATUSTEXT saying why the vehicle is armed or disarmed
    (which failsafe disarmed it, and when), for a ground station that was not
    listening when it happened.
Commands
    COMPONENT_ARM_DISARM param1 1/0; param2 = 21196 (:data:`FORCE_ARM_MAGIC`)
    skips the pre-arm checks or forces a disarm, as ArduPilot.
    DO_REPOSITION only as COMMAND_INT (ArduSub): param2 bit 0 allows the
    switch to GUIDED, param4 yaw in deg (NaN keeps it), x/y lat/lon 1e7, z alt.
Streams (:class:`StreamGroup`, ArduSub defaults)
    SRn_ parameters hold a rate in Hz per group and link; SET_MESSAGE_INTERVAL
    overrides one message on one link. :data:`MESSAGE_GROUPS` maps each message
    we stream to its group (ArduPilot's mapping, plus ATTITUDE_QUATERNION in
    EXTRA1 and the two target messages in EXT_STAT, which ArduPilot streams only
    on request).
Failsafes
    FS_GCS_ENABLE (:class:`FsGcsAction`), FS_PILOT_INPUT (:class:`FsPilotAction`)
    use ArduSub's values. ARMING_CHECK bits follow ArduPilot's positions where
    the meaning matches (:class:`ArmingCheck`).
Signing
    As ArduPilot: with a key, only correctly signed packets are accepted, except
    RADIO_STATUS and RADIO (:data:`UNSIGNED_ACCEPTED`); SETUP_SIGNING is obeyed
    when it passes that check (so from any link while no key is set), an
    all-zero key with timestamp 0 disables signing.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

MAV_TYPE_SUBMARINE = 12
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_COMP_ID_AUTOPILOT1 = 1
MAVLINK_VERSION = 3

FORCE_ARM_MAGIC = 21196
TARGET_REFUSED = "Target refused: "  # the STATUSTEXT prefix of a refused GUIDED target (Refusals)
STATE_TEXT_MESSAGE = 253  # REQUEST_MESSAGE(STATUSTEXT): why the vehicle is armed or disarmed (Refusals)

Vec3 = tuple[float, float, float]

# ArduSub release whose MAVLink behaviour we reproduce; QGroundControl picks its
# ArduSub feature set from AUTOPILOT_VERSION.flight_sw_version.
ARDUSUB_COMPAT_VERSION = (4, 1, 0)
FIRMWARE_VERSION_TYPE_OFFICIAL = 255


class Mode(enum.IntEnum):
    """ArduSub custom_mode numbers."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    CIRCLE = 7
    SURFACE = 9
    POSHOLD = 16
    MANUAL = 19


class ModeFlag(enum.IntFlag):
    """MAV_MODE_FLAG bits of HEARTBEAT.base_mode."""

    CUSTOM_MODE_ENABLED = 1
    TEST_ENABLED = 2
    AUTO_ENABLED = 4
    GUIDED_ENABLED = 8
    STABILIZE_ENABLED = 16
    HIL_ENABLED = 32
    MANUAL_INPUT_ENABLED = 64
    SAFETY_ARMED = 128


class MavState(enum.IntEnum):
    BOOT = 1
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5


_GUIDED_MODES = frozenset({Mode.AUTO, Mode.GUIDED, Mode.CIRCLE, Mode.POSHOLD})


def base_mode(armed: bool, mode: Mode) -> int:
    """HEARTBEAT.base_mode for (armed, mode), as ArduSub computes it."""
    flags = ModeFlag.STABILIZE_ENABLED | ModeFlag.MANUAL_INPUT_ENABLED | ModeFlag.CUSTOM_MODE_ENABLED
    if mode in _GUIDED_MODES:
        flags |= ModeFlag.GUIDED_ENABLED
    if armed:
        flags |= ModeFlag.SAFETY_ARMED
    return int(flags)


def system_status(armed: bool, any_failsafe: bool) -> MavState:
    """HEARTBEAT.system_status, as ArduSub's GCS_MAVLINK_Sub::system_status()."""
    if any_failsafe:
        return MavState.CRITICAL
    return MavState.ACTIVE if armed else MavState.STANDBY


def mode_from_number(custom_mode: int) -> Mode | None:
    """The Mode for an ArduSub custom_mode number, None if it is not one."""
    try:
        return Mode(custom_mode)
    except ValueError:
        return None


def requested_mode(base_mode_field: int, custom_mode: float) -> Mode | str:
    """The mode a SET_MODE (base_mode, custom_mode) or DO_SET_MODE (param1, param2) asks for.

    As ArduPilot, only custom modes are understood: base_mode must carry
    CUSTOM_MODE_ENABLED. Returns the reason text when the request is refused.
    """
    if not math.isfinite(base_mode_field) or not int(base_mode_field) & ModeFlag.CUSTOM_MODE_ENABLED:
        return "Set mode: base_mode lacks CUSTOM_MODE_ENABLED"
    if not math.isfinite(custom_mode) or custom_mode != int(custom_mode):
        return f"Set mode: custom_mode {custom_mode} not an integer"
    mode = mode_from_number(int(custom_mode))
    if mode is None:
        return f"Mode {int(custom_mode)} unknown to ArduSub"
    return mode


class Frame(enum.IntEnum):
    """MAV_FRAME values we know about."""

    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    LOCAL_ENU = 4
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    LOCAL_OFFSET_NED = 7
    BODY_NED = 8
    BODY_OFFSET_NED = 9
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11
    BODY_FRD = 12


LOCAL_FRAMES = frozenset(
    {Frame.LOCAL_NED, Frame.LOCAL_OFFSET_NED, Frame.BODY_NED, Frame.BODY_OFFSET_NED, Frame.BODY_FRD})
OFFSET_FRAMES = frozenset({Frame.LOCAL_OFFSET_NED, Frame.BODY_NED, Frame.BODY_OFFSET_NED, Frame.BODY_FRD})
HEADING_ROTATED_FRAMES = frozenset({Frame.BODY_NED, Frame.BODY_OFFSET_NED, Frame.BODY_FRD})
GLOBAL_AMSL_FRAMES = frozenset({Frame.GLOBAL, Frame.GLOBAL_INT})
GLOBAL_RELATIVE_FRAMES = frozenset({Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT})
GLOBAL_FRAMES = GLOBAL_AMSL_FRAMES | GLOBAL_RELATIVE_FRAMES
TERRAIN_FRAMES = frozenset({Frame.GLOBAL_TERRAIN_ALT, Frame.GLOBAL_TERRAIN_ALT_INT})


def frame_name(frame: int) -> str:
    try:
        return Frame(frame).name
    except ValueError:
        return f"frame {frame}"


def _rotate_by_heading(heading_rad: float, v: Vec3) -> Vec3:
    """v with its north/east part rotated by a heading (about down, which stays): heading-level axes to NED."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], float(v[2]))


def _floats(v: Vec3) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _check_local(frame: Frame) -> None:
    if frame not in LOCAL_FRAMES:
        raise ValueError(f"{frame_name(frame)} is not a local frame: {', '.join(f.name for f in sorted(LOCAL_FRAMES))}")


def local_frame_position(frame: Frame, position: Vec3, current_ned_m: Vec3,
                         heading_rad: float) -> Vec3:
    """The LOCAL_NED position a local-frame position means: BODY frames rotate it by the heading, offset frames
    add the current position (spec: Local frames). A depth-only target's depth is this position's z for (0, 0, z)."""
    _check_local(frame)
    p = _rotate_by_heading(heading_rad, position) if frame in HEADING_ROTATED_FRAMES else _floats(position)
    if frame in OFFSET_FRAMES:
        return (p[0] + current_ned_m[0], p[1] + current_ned_m[1], p[2] + current_ned_m[2])
    return p


def local_frame_vector(frame: Frame, v: Vec3, heading_rad: float) -> Vec3:
    """The NED velocity or acceleration a local-frame one means: BODY frames rotate it by the heading."""
    _check_local(frame)
    return _rotate_by_heading(heading_rad, v) if frame in HEADING_ROTATED_FRAMES else _floats(v)


def local_frame_yaw(frame: Frame, yaw_rad: float, heading_rad: float) -> float:
    """The absolute yaw a local-frame yaw means (not wrapped): BODY_OFFSET_NED adds the current heading."""
    _check_local(frame)
    return heading_rad + yaw_rad if frame == Frame.BODY_OFFSET_NED else yaw_rad


class PosMask(enum.IntFlag):
    """POSITION_TARGET_TYPEMASK bits (bit set = field ignored)."""

    X_IGNORE = 1
    Y_IGNORE = 2
    Z_IGNORE = 4
    VX_IGNORE = 8
    VY_IGNORE = 16
    VZ_IGNORE = 32
    AX_IGNORE = 64
    AY_IGNORE = 128
    AZ_IGNORE = 256
    FORCE_SET = 512
    YAW_IGNORE = 1024
    YAW_RATE_IGNORE = 2048


POS_IGNORE = PosMask.X_IGNORE | PosMask.Y_IGNORE | PosMask.Z_IGNORE
VEL_IGNORE = PosMask.VX_IGNORE | PosMask.VY_IGNORE | PosMask.VZ_IGNORE
ACC_IGNORE = PosMask.AX_IGNORE | PosMask.AY_IGNORE | PosMask.AZ_IGNORE
POS_MASK_DEFINED = 0xFFF


class AttMask(enum.IntFlag):
    """ATTITUDE_TARGET_TYPEMASK bits (bit set = field ignored, except bit 5)."""

    BODY_ROLL_RATE_IGNORE = 1
    BODY_PITCH_RATE_IGNORE = 2
    BODY_YAW_RATE_IGNORE = 4
    THRUST_BODY_SET = 32
    THROTTLE_IGNORE = 64
    ATTITUDE_IGNORE = 128


ATT_MASK_DEFINED = 0xE7


@dataclass(frozen=True)
class PositionFields:
    """Which fields of a SET_POSITION_TARGET_* message are honoured."""

    position: bool
    depth_only: bool
    velocity: bool
    acceleration: bool
    yaw: bool
    yaw_rate: bool


@dataclass(frozen=True)
class AttitudeFields:
    """Which fields of a SET_ATTITUDE_TARGET message are honoured."""

    attitude: bool
    roll_rate: bool
    pitch_rate: bool
    yaw_rate: bool
    thrust: bool


def decode_position_mask(type_mask: int) -> PositionFields | str:
    """The honoured fields for a position type_mask, or why it is refused."""
    if type_mask & ~POS_MASK_DEFINED:
        return f"type_mask 0x{type_mask:x}: bits above 11 undefined"
    pos_bits = type_mask & POS_IGNORE
    depth_only = pos_bits == (PosMask.X_IGNORE | PosMask.Y_IGNORE)
    use_pos = pos_bits == 0 or depth_only
    if pos_bits and not depth_only and pos_bits != POS_IGNORE:
        return "type_mask: give x,y,z together (or z alone)"
    use_vel = not type_mask & VEL_IGNORE
    if type_mask & VEL_IGNORE and (type_mask & VEL_IGNORE) != VEL_IGNORE:
        return "type_mask: give vx,vy,vz together or none"
    use_acc = not type_mask & ACC_IGNORE
    if type_mask & ACC_IGNORE and (type_mask & ACC_IGNORE) != ACC_IGNORE:
        return "type_mask: give ax,ay,az together or none"
    if use_acc and not use_vel:
        return "type_mask: accel needs velocity too"
    if depth_only and (use_vel or use_acc):
        return "type_mask: depth-only target takes no vel/acc"
    use_yaw = not type_mask & PosMask.YAW_IGNORE
    use_yaw_rate = not type_mask & PosMask.YAW_RATE_IGNORE
    if not (use_pos or use_vel or use_yaw or use_yaw_rate):
        return "type_mask ignores every field"
    return PositionFields(use_pos, depth_only, use_vel, use_acc, use_yaw, use_yaw_rate)


def decode_attitude_mask(type_mask: int) -> AttitudeFields | str:
    """The honoured fields for an attitude type_mask, or why it is refused."""
    if type_mask & ~ATT_MASK_DEFINED:
        return f"type_mask 0x{type_mask:x}: undefined bits set"
    if type_mask & AttMask.ATTITUDE_IGNORE:
        return "type_mask ignores attitude: send a quaternion"
    if type_mask & AttMask.THRUST_BODY_SET:
        return "type_mask THRUST_BODY_SET unsupported"
    return AttitudeFields(
        attitude=True,
        roll_rate=not type_mask & AttMask.BODY_ROLL_RATE_IGNORE,
        pitch_rate=not type_mask & AttMask.BODY_PITCH_RATE_IGNORE,
        yaw_rate=not type_mask & AttMask.BODY_YAW_RATE_IGNORE,
        thrust=not type_mask & AttMask.THROTTLE_IGNORE,
    )


def position_mask(fields: PositionFields) -> int:
    """The type_mask that honours exactly ``fields`` (for POSITION_TARGET_LOCAL_NED)."""
    mask = 0
    if not fields.position:
        mask |= POS_IGNORE
    elif fields.depth_only:
        mask |= PosMask.X_IGNORE | PosMask.Y_IGNORE
    if not fields.velocity:
        mask |= VEL_IGNORE
    if not fields.acceleration:
        mask |= ACC_IGNORE
    if not fields.yaw:
        mask |= PosMask.YAW_IGNORE
    if not fields.yaw_rate:
        mask |= PosMask.YAW_RATE_IGNORE
    return int(mask)


class FsGcsAction(enum.IntEnum):
    """FS_GCS_ENABLE values (ArduSub)."""

    DISABLED = 0
    WARN_ONLY = 1
    DISARM = 2
    DEPTH_HOLD = 3
    SURFACE = 4


class FsPilotAction(enum.IntEnum):
    """FS_PILOT_INPUT values (ArduSub)."""

    DISABLED = 0
    WARN_ONLY = 1
    DISARM = 2


class ArmingCheck(enum.IntFlag):
    """ARMING_CHECK bits; positions follow ArduPilot where the meaning matches."""

    ALL = 1
    INS = 16  # state estimate: fresh sim-link state; on --state estimate, the EKF aligned and usable
    PARAMETERS = 32
    RC = 64  # ArduPilot's RC channels: a sub's pilot link is its ground station (SYSID_MYGCS heartbeat)
    SYSTEM = 8192  # every ESC alive


class Result(enum.IntEnum):
    """MAV_RESULT."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8


class Severity(enum.IntEnum):
    """MAV_SEVERITY."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class Cmd(enum.IntEnum):
    """MAV_CMD values the autopilot knows."""

    NAV_LOITER_UNLIM = 17
    NAV_LAND = 21
    DO_SET_MODE = 176
    DO_SET_HOME = 179
    DO_REPOSITION = 192
    DO_SET_MISSION_CURRENT = 224
    MISSION_START = 300
    COMPONENT_ARM_DISARM = 400
    GET_MESSAGE_INTERVAL = 510
    SET_MESSAGE_INTERVAL = 511
    REQUEST_MESSAGE = 512
    REQUEST_AUTOPILOT_CAPABILITIES = 520


DO_REPOSITION_FLAGS_CHANGE_MODE = 1


class MsgId(enum.IntEnum):
    """MAVLink message ids used on the GCS link."""

    HEARTBEAT = 0
    SYS_STATUS = 1
    SYSTEM_TIME = 2
    SET_MODE = 11
    PARAM_REQUEST_READ = 20
    PARAM_REQUEST_LIST = 21
    PARAM_VALUE = 22
    PARAM_SET = 23
    ATTITUDE = 30
    ATTITUDE_QUATERNION = 31
    LOCAL_POSITION_NED = 32
    GLOBAL_POSITION_INT = 33
    SERVO_OUTPUT_RAW = 36
    MISSION_CURRENT = 42
    MISSION_ITEM_REACHED = 46
    SET_GPS_GLOBAL_ORIGIN = 48
    GPS_GLOBAL_ORIGIN = 49
    REQUEST_DATA_STREAM = 66
    MANUAL_CONTROL = 69
    VFR_HUD = 74
    COMMAND_INT = 75
    COMMAND_LONG = 76
    COMMAND_ACK = 77
    SET_ATTITUDE_TARGET = 82
    ATTITUDE_TARGET = 83
    SET_POSITION_TARGET_LOCAL_NED = 84
    POSITION_TARGET_LOCAL_NED = 85
    SET_POSITION_TARGET_GLOBAL_INT = 86
    RADIO_STATUS = 109
    TIMESYNC = 111
    AUTOPILOT_VERSION = 148
    RADIO = 166
    EKF_STATUS_REPORT = 193
    HOME_POSITION = 242
    MESSAGE_INTERVAL = 244
    NAMED_VALUE_FLOAT = 251
    STATUSTEXT = 253
    SETUP_SIGNING = 256
    ODOMETRY = 331
    ESC_TELEMETRY_1_TO_4 = 11030
    ESC_TELEMETRY_5_TO_8 = 11031


UNSIGNED_ACCEPTED = frozenset({MsgId.RADIO_STATUS, MsgId.RADIO})


class StreamGroup(enum.Enum):
    """ArduPilot stream groups: SRn_<name> parameters, MAV_DATA_STREAM id, ArduSub default Hz."""

    RAW_SENS = ("RAW_SENS", 1, 2)
    EXT_STAT = ("EXT_STAT", 2, 2)
    RC_CHAN = ("RC_CHAN", 3, 2)
    RAW_CTRL = ("RAW_CTRL", 4, 0)
    POSITION = ("POSITION", 6, 3)
    EXTRA1 = ("EXTRA1", 10, 10)
    EXTRA2 = ("EXTRA2", 11, 10)
    EXTRA3 = ("EXTRA3", 12, 3)
    PARAMS = ("PARAMS", None, 0)
    ADSB = ("ADSB", None, 0)

    def __init__(self, suffix: str, data_stream_id: int | None, default_hz: int) -> None:
        self.suffix = suffix
        self.data_stream_id = data_stream_id
        self.default_hz = default_hz

    def param_name(self, link: int) -> str:
        return f"SR{link}_{self.suffix}"


MAV_DATA_STREAM_ALL = 0
DATA_STREAM_GROUPS = {g.data_stream_id: g for g in StreamGroup if g.data_stream_id is not None}

MESSAGE_GROUPS: dict[int, StreamGroup] = {
    MsgId.SYS_STATUS: StreamGroup.EXT_STAT,
    MsgId.NAMED_VALUE_FLOAT: StreamGroup.EXT_STAT,
    MsgId.POSITION_TARGET_LOCAL_NED: StreamGroup.EXT_STAT,
    MsgId.ATTITUDE_TARGET: StreamGroup.EXT_STAT,
    MsgId.MISSION_CURRENT: StreamGroup.EXT_STAT,
    MsgId.GLOBAL_POSITION_INT: StreamGroup.POSITION,
    MsgId.LOCAL_POSITION_NED: StreamGroup.POSITION,
    MsgId.SERVO_OUTPUT_RAW: StreamGroup.RC_CHAN,
    MsgId.ATTITUDE: StreamGroup.EXTRA1,
    MsgId.ATTITUDE_QUATERNION: StreamGroup.EXTRA1,
    MsgId.ESC_TELEMETRY_1_TO_4: StreamGroup.EXTRA1,
    MsgId.ESC_TELEMETRY_5_TO_8: StreamGroup.EXTRA1,
    MsgId.VFR_HUD: StreamGroup.EXTRA2,
    MsgId.SYSTEM_TIME: StreamGroup.EXTRA3,
    MsgId.EKF_STATUS_REPORT: StreamGroup.EXTRA3,
}

# Streamed outside the SRn_ groups: default interval in seconds (0 = on request only).
UNGROUPED_DEFAULT_INTERVAL_S: dict[int, float] = {
    MsgId.HEARTBEAT: 1.0,
    MsgId.GPS_GLOBAL_ORIGIN: 0.0,
    MsgId.HOME_POSITION: 0.0,
    MsgId.AUTOPILOT_VERSION: 0.0,
}


class Capability(enum.IntFlag):
    """MAV_PROTOCOL_CAPABILITY bits we claim in AUTOPILOT_VERSION."""

    MISSION_FLOAT = 1
    PARAM_FLOAT = 2
    MISSION_INT = 4
    COMMAND_INT = 8
    SET_ATTITUDE_TARGET = 64
    SET_POSITION_TARGET_LOCAL_NED = 128
    SET_POSITION_TARGET_GLOBAL_INT = 256
    MAVLINK2 = 8192
    PARAM_ENCODE_C_CAST = 131072


CAPABILITIES = int(
    Capability.MISSION_FLOAT
    | Capability.PARAM_FLOAT
    | Capability.MISSION_INT
    | Capability.COMMAND_INT
    | Capability.SET_ATTITUDE_TARGET
    | Capability.SET_POSITION_TARGET_LOCAL_NED
    | Capability.SET_POSITION_TARGET_GLOBAL_INT
    | Capability.MAVLINK2
    | Capability.PARAM_ENCODE_C_CAST
)


class Sensor(enum.IntFlag):
    """MAV_SYS_STATUS_SENSOR bits used in SYS_STATUS."""

    GYRO_3D = 1
    ACCEL_3D = 2
    ABSOLUTE_PRESSURE = 8
    ANGULAR_RATE_CONTROL = 1024
    ATTITUDE_STABILIZATION = 2048
    YAW_POSITION = 4096
    Z_ALTITUDE_CONTROL = 8192
    XY_POSITION_CONTROL = 16384
    MOTOR_OUTPUTS = 32768
    RC_RECEIVER = 65536
    GEOFENCE = 1048576
    AHRS = 2097152


class EkfFlag(enum.IntFlag):
    """EKF_STATUS_REPORT.flags (ESTIMATOR_STATUS_FLAGS) as ArduPilot's EKF sets them."""

    ATTITUDE = 1
    VELOCITY_HORIZ = 2
    VELOCITY_VERT = 4
    POS_HORIZ_REL = 8
    POS_HORIZ_ABS = 16
    POS_VERT_ABS = 32
    POS_VERT_AGL = 64
    CONST_POS_MODE = 128
    PRED_POS_HORIZ_REL = 256
    PRED_POS_HORIZ_ABS = 512
    UNINITIALIZED = 1024


# ArduSub's MAVLINK_SENSOR_PRESENT_DEFAULT plus the pilot input (MANUAL_CONTROL) as RC receiver.
SENSORS_PRESENT = int(
    Sensor.GYRO_3D
    | Sensor.ACCEL_3D
    | Sensor.ABSOLUTE_PRESSURE
    | Sensor.ANGULAR_RATE_CONTROL
    | Sensor.ATTITUDE_STABILIZATION
    | Sensor.YAW_POSITION
    | Sensor.Z_ALTITUDE_CONTROL
    | Sensor.XY_POSITION_CONTROL
    | Sensor.MOTOR_OUTPUTS
    | Sensor.RC_RECEIVER
    | Sensor.AHRS
)

_ATTITUDE_CONTROL = Sensor.ANGULAR_RATE_CONTROL | Sensor.ATTITUDE_STABILIZATION | Sensor.YAW_POSITION
_FULL_CONTROL = _ATTITUDE_CONTROL | Sensor.Z_ALTITUDE_CONTROL | Sensor.XY_POSITION_CONTROL
MODE_CONTROL_SENSORS: dict[Mode, int] = {
    Mode.MANUAL: 0,
    Mode.ACRO: int(Sensor.ANGULAR_RATE_CONTROL),
    Mode.STABILIZE: int(_ATTITUDE_CONTROL),
    Mode.ALT_HOLD: int(_ATTITUDE_CONTROL | Sensor.Z_ALTITUDE_CONTROL),
    Mode.SURFACE: int(_ATTITUDE_CONTROL | Sensor.Z_ALTITUDE_CONTROL),
    Mode.POSHOLD: int(_FULL_CONTROL),
    Mode.GUIDED: int(_FULL_CONTROL),
    Mode.AUTO: int(_FULL_CONTROL),
    Mode.CIRCLE: int(_FULL_CONTROL),
}

PWM_NEUTRAL_US = 1500
PWM_SPAN_US = 400
