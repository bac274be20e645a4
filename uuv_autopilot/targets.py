"""Validation and conversion of GUIDED targets into the local NED frame (pure).

Symbols
=======
=========  ==============================================  ======  ===========
symbol     meaning                                         unit    frame
=========  ==============================================  ======  ===========
p          current position [x y z] (z = depth)            m       NED
q          current attitude [eta eps1 eps2 eps3]           -       body -> NED
psi        current heading (zyx yaw of q)                  rad     NED
p_d        target position                                 m       NED
v_d, a_d   target velocity, acceleration feed-forward      m/s(^2) NED
psi_d      target yaw, r_d target yaw rate                 rad(/s) NED
q_d        target attitude                                 -       D -> NED
omega_ff   body-rate feed-forward                          rad/s   body (FRD)
=========  ==============================================  ======  ===========

Frame semantics, type_mask rules and the global frames are specified in
:mod:`protocols.ardusub`. Each function returns a frozen target or a
:class:`Rejected` whose ``reason`` says what was wrong and what is allowed in
at most 50 characters; the loop announces it after :data:`protocols.ardusub.TARGET_REFUSED`
(a refused DO_REPOSITION after "Reposition refused: "). Unused fields may hold anything
(NaN included); used fields must be finite.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from protocols.ardusub import (
    DO_REPOSITION_FLAGS_CHANGE_MODE,
    GLOBAL_AMSL_FRAMES,
    GLOBAL_RELATIVE_FRAMES,
    LOCAL_FRAMES,
    TERRAIN_FRAMES,
    Frame,
    PositionFields,
    decode_attitude_mask,
    decode_position_mask,
    frame_name,
    local_frame_position,
    local_frame_vector,
    local_frame_yaw,
)
from uuv_autopilot.gnc.geo import GlobalOrigin, global_to_local
from uuv_autopilot.gnc.vec import Quat, Vec3, is_finite
from uuv_autopilot.mavlink_messages import (
    CommandInt,
    SetAttitudeTarget,
    SetPositionTargetGlobalInt,
    SetPositionTargetLocalNed,
)

QUAT_NORM_TOLERANCE = 0.05
INT32_MAX = 2147483647


@dataclass(frozen=True)
class TargetLimits:
    """Where targets may lie; speeds map SET_ATTITUDE_TARGET thrust to a depth rate."""

    max_depth_m: float
    max_horizontal_m: float
    min_depth_m: float = 0.0
    center_ne_m: tuple[float, float] = (0.0, 0.0)
    speed_up_ms: float = 2.5
    speed_down_ms: float = 1.5


@dataclass(frozen=True)
class GuidedPositionTarget:
    """A validated position/velocity target in local NED.

    None means the field is not commanded. depth_only: only the depth of
    position_ned_m was commanded; its x, y are the current position.
    """

    time_s: float
    position_ned_m: Vec3 | None
    depth_only: bool
    velocity_ned_ms: Vec3 | None
    accel_ned_mss: Vec3 | None
    yaw_rad: float | None
    yaw_rate_rads: float | None
    sample_time_s: float | None = None  # the sender's time_boot_ms (None when it sent 0)

    @property
    def is_trajectory_sample(self) -> bool:
        """Position, velocity and acceleration together: a sample of a trajectory, to follow as given."""
        return (self.position_ned_m is not None and not self.depth_only and self.velocity_ned_ms is not None
                and self.accel_ned_mss is not None)


@dataclass(frozen=True)
class GuidedAttitudeTarget:
    """A validated attitude target; depth_rate_ms (+ = deeper) is None when thrust is ignored."""

    time_s: float
    q_d: Quat
    body_rate_ff_rads: Vec3
    depth_rate_ms: float | None
    sample_time_s: float | None = None  # the sender's time_boot_ms (None when it sent 0)
    rates_given: bool = False  # all three body rates used: a sample of an attitude trajectory


@dataclass(frozen=True)
class Rejected:
    reason: str


def heading(q: Quat) -> float:
    """zyx yaw of q (rad), the heading ArduPilot rotates body-frame targets by."""
    e, x, y, z = q
    return math.atan2(2.0 * (e * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def wrap_pi(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _sample_time(time_boot_ms: int) -> float | None:
    return time_boot_ms / 1000.0 if time_boot_ms > 0 else None


def _check_position(p: Vec3, limits: TargetLimits, depth_only: bool) -> str | None:
    z = p[2]
    if z < limits.min_depth_m:
        return f"depth {z:.1f} m above surface {limits.min_depth_m:.1f}"
    if z > limits.max_depth_m:
        return f"depth {z:.1f} m below max {limits.max_depth_m:.1f}"
    if not depth_only:
        r = math.hypot(p[0] - limits.center_ne_m[0], p[1] - limits.center_ne_m[1])
        if r > limits.max_horizontal_m:
            return f"{r:.0f} m out, limit {limits.max_horizontal_m:.0f} m"
    return None


def _motion_fields(fields: PositionFields, velocity: Vec3, accel: Vec3, to_ned: Callable[[Vec3], Vec3] | None):
    """(velocity, acceleration) targets, None where masked out, mapped to NED by to_ned (None: NED already)."""
    velocity_ms = None
    if fields.velocity:
        if not is_finite(velocity):
            return Rejected("vx/vy/vz is not finite")
        velocity_ms = velocity if to_ned is None else to_ned(velocity)
    accel_ms2 = None
    if fields.acceleration:
        if not is_finite(accel):
            return Rejected("afx/afy/afz is not finite")
        accel_ms2 = accel if to_ned is None else to_ned(accel)
    return velocity_ms, accel_ms2


def _yaw_fields(fields: PositionFields, yaw: float, yaw_rate: float, to_absolute: Callable[[float], float] | None):
    yaw_rad = None
    if fields.yaw:
        if not math.isfinite(yaw):
            return Rejected("yaw is not finite")
        yaw_rad = wrap_pi(yaw if to_absolute is None else to_absolute(yaw))
    yaw_rate_rads = None
    if fields.yaw_rate:
        if not math.isfinite(yaw_rate):
            return Rejected("yaw_rate is not finite")
        yaw_rate_rads = yaw_rate
    return yaw_rad, yaw_rate_rads


def local_position_target(msg: SetPositionTargetLocalNed, here_ned_m: Vec3, q: Quat,
                          limits: TargetLimits) -> GuidedPositionTarget | Rejected:
    """SET_POSITION_TARGET_LOCAL_NED -> local NED target (ArduSub frame semantics) from the pose here_ned_m, q."""
    if msg.frame not in LOCAL_FRAMES:
        return Rejected(f"{frame_name(msg.frame)} unsupported: use LOCAL_NED/BODY_NED")
    fields = decode_position_mask(msg.type_mask)
    if isinstance(fields, str):
        return Rejected(fields)
    frame = Frame(msg.frame)
    psi = heading(q)
    here = here_ned_m
    position = None
    if fields.position:
        p = msg.position
        if fields.depth_only:
            if not math.isfinite(p[2]):
                return Rejected("z is not finite")
            depth = local_frame_position(frame, (0.0, 0.0, p[2]), here, psi)[2]  # offset frames add the depth
            position = (here[0], here[1], depth)
        else:
            if not is_finite(p):
                return Rejected("x/y/z is not finite")
            position = local_frame_position(frame, p, here, psi)
        problem = _check_position(position, limits, fields.depth_only)
        if problem:
            return Rejected(problem)
    motion = _motion_fields(fields, msg.velocity, msg.accel, lambda v: local_frame_vector(frame, v, psi))
    if isinstance(motion, Rejected):
        return motion
    yaws = _yaw_fields(fields, msg.yaw, msg.yaw_rate, lambda yaw: local_frame_yaw(frame, yaw, psi))
    if isinstance(yaws, Rejected):
        return yaws
    return GuidedPositionTarget(msg.time_s, position, fields.depth_only, motion[0], motion[1], yaws[0], yaws[1],
                          _sample_time(msg.time_boot_ms))


def _global_depth(frame: Frame, alt_m: float, origin: GlobalOrigin, home_alt_m: float | None) -> float:
    if frame in GLOBAL_RELATIVE_FRAMES:
        base = origin.alt_m if home_alt_m is None else home_alt_m
        return origin.alt_m - (base + alt_m)
    return origin.alt_m - alt_m


def _check_latlon(lat_int: int, lon_int: int) -> str | None:
    if not -900000000 <= lat_int <= 900000000:
        return f"lat {lat_int * 1e-7:.2f} outside -90..90 deg"
    if not -1800000000 <= lon_int <= 1800000000:
        return f"lon {lon_int * 1e-7:.2f} outside -180..180"
    return None


def _global_frame_problem(frame: int, origin: GlobalOrigin | None) -> str | None:
    if frame in TERRAIN_FRAMES:
        return "Terrain frames unsupported: no altimeter"
    if frame not in GLOBAL_AMSL_FRAMES | GLOBAL_RELATIVE_FRAMES:
        return f"{frame_name(frame)} unsupported: use GLOBAL_INT"
    if origin is None:
        return "No global origin: send SET_GPS_GLOBAL_ORIGIN"
    return None


def global_position_target(
    msg: SetPositionTargetGlobalInt,
    here_ned_m: Vec3,
    limits: TargetLimits,
    origin: GlobalOrigin | None,
    home_alt_m: float | None = None,
) -> GuidedPositionTarget | Rejected:
    """SET_POSITION_TARGET_GLOBAL_INT -> local NED target through the global origin.

    home_alt_m (AMSL) is the reference of the relative-alt frames; None = origin altitude.
    Velocity and acceleration are NED; yaw is absolute.
    """
    problem = _global_frame_problem(msg.frame, origin)
    if problem:
        return Rejected(problem)
    fields = decode_position_mask(msg.type_mask)
    if isinstance(fields, str):
        return Rejected(fields)
    frame = Frame(msg.frame)
    position = None
    if fields.position:
        if not math.isfinite(msg.alt_m):
            return Rejected("alt is not finite")
        z = _global_depth(frame, msg.alt_m, origin, home_alt_m)
        if fields.depth_only:
            position = (here_ned_m[0], here_ned_m[1], z)
        else:
            problem = _check_latlon(msg.lat_int, msg.lon_int)
            if problem:
                return Rejected(problem)
            x, y, _ = global_to_local(origin, msg.lat_int * 1e-7, msg.lon_int * 1e-7, origin.alt_m)
            position = (x, y, z)
        problem = _check_position(position, limits, fields.depth_only)
        if problem:
            return Rejected(problem)
    motion = _motion_fields(fields, msg.velocity, msg.accel, None)
    if isinstance(motion, Rejected):
        return motion
    yaws = _yaw_fields(fields, msg.yaw, msg.yaw_rate, None)
    if isinstance(yaws, Rejected):
        return yaws
    return GuidedPositionTarget(msg.time_s, position, fields.depth_only, motion[0], motion[1], yaws[0], yaws[1],
                          _sample_time(msg.time_boot_ms))


def reposition_changes_mode(cmd: CommandInt) -> bool:
    """True if a MAV_CMD_DO_REPOSITION allows switching to GUIDED (param2 bit 0)."""
    p2 = cmd.params[1]
    return math.isfinite(p2) and int(p2) & DO_REPOSITION_FLAGS_CHANGE_MODE == DO_REPOSITION_FLAGS_CHANGE_MODE


def reposition_target(
    cmd: CommandInt,
    here_ned_m: Vec3,
    limits: TargetLimits,
    origin: GlobalOrigin | None,
    home_alt_m: float | None = None,
) -> GuidedPositionTarget | Rejected:
    """MAV_CMD_DO_REPOSITION (COMMAND_INT) -> position target.

    x/y = INT32_MAX keeps the current horizontal position, z = NaN the current
    depth; param4 is the yaw in degrees (NaN keeps the current heading target).
    """
    problem = _global_frame_problem(cmd.frame, origin)
    if problem:
        return Rejected(problem)
    frame = Frame(cmd.frame)
    keep_horizontal = cmd.x == INT32_MAX or cmd.y == INT32_MAX
    if keep_horizontal:
        x, y = here_ned_m[0], here_ned_m[1]
    else:
        problem = _check_latlon(cmd.x, cmd.y)
        if problem:
            return Rejected(problem)
        x, y, _ = global_to_local(origin, cmd.x * 1e-7, cmd.y * 1e-7, origin.alt_m)
    if math.isnan(cmd.z):
        z = here_ned_m[2]
    elif math.isfinite(cmd.z):
        z = _global_depth(frame, cmd.z, origin, home_alt_m)
    else:
        return Rejected("alt is infinite: give m or NaN")
    position = (x, y, z)
    problem = _check_position(position, limits, keep_horizontal)
    if problem:
        return Rejected(problem)
    yaw_deg = cmd.params[3]
    if math.isnan(yaw_deg):
        yaw_rad = None
    elif math.isfinite(yaw_deg):
        yaw_rad = wrap_pi(math.radians(yaw_deg))
    else:
        return Rejected("yaw is infinite: give deg or NaN")
    return GuidedPositionTarget(cmd.time_s, position, keep_horizontal, None, None, yaw_rad, None)


def attitude_target(msg: SetAttitudeTarget, limits: TargetLimits) -> GuidedAttitudeTarget | Rejected:
    """SET_ATTITUDE_TARGET -> attitude target; any unit quaternion is accepted.

    |q| within 1 +- QUAT_NORM_TOLERANCE is normalised, further off is refused.
    Thrust (when used) is ArduSub's climb command, clamped to 0..1.
    """
    fields = decode_attitude_mask(msg.type_mask)
    if isinstance(fields, str):
        return Rejected(fields)
    if not is_finite(msg.q):
        return Rejected("quaternion is not finite")
    n = math.sqrt(sum(c * c for c in msg.q))
    if abs(n - 1.0) > QUAT_NORM_TOLERANCE:
        return Rejected(f"Quaternion norm {n:.3g}, must be 1+-{QUAT_NORM_TOLERANCE}")
    q_d = (msg.q[0] / n, msg.q[1] / n, msg.q[2] / n, msg.q[3] / n)
    used = (fields.roll_rate, fields.pitch_rate, fields.yaw_rate)
    rates = tuple(r if u else 0.0 for r, u in zip(msg.body_rates, used))
    if not is_finite(rates):
        return Rejected("body rate is not finite")
    depth_rate = None
    if fields.thrust:
        if not math.isfinite(msg.thrust):
            return Rejected("thrust is not finite")
        t = min(1.0, max(0.0, msg.thrust))
        if t > 0.5:
            depth_rate = -(t - 0.5) * 2.0 * limits.speed_up_ms
        else:
            depth_rate = (0.5 - t) * 2.0 * limits.speed_down_ms
    return GuidedAttitudeTarget(msg.time_s, q_d, rates, depth_rate, _sample_time(msg.time_boot_ms), all(used))
