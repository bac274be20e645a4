"""Typed settings built from the parameters, in one place, and the vehicle's own parameter defaults.

The loop never reads a parameter by name: it asks this module for the
controller (:func:`build_controller`), the modes' settings, the failsafes'
and the target limits, each a frozen dataclass built from one
:class:`~uuv_autopilot.params.ParamSnapshot`. A wrong combination raises
ValueError saying which parameter to change.

Vehicle defaults (:func:`vehicle_defaults`). Some parameters have no good
default for every vehicle: the velocity-error gains K_d and the reference
limits scale with the vehicle's mass and its thrusters
(:mod:`uuv_autopilot.gnc.tuning` states the rules). Their defaults are
derived from the vehicle file, and its ``[parameters]`` table may override
any parameter's default; :func:`param_defs_for` gives the parameter table
with those defaults, so PARAM_VALUE, the parameter file and PARAM_SET treat
them as ArduPilot treats a frame's defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from protocols.ardusub import FsGcsAction, FsPilotAction
from uuv_autopilot.failsafe import FailsafeSettings
from uuv_autopilot.gnc import tuning
from uuv_autopilot.gnc.actuator import RotorLagCompensator
from uuv_autopilot.gnc.adaptation import DeadZone
from uuv_autopilot.gnc.allocation import Allocator
from uuv_autopilot.gnc.control import TrackingGains
from uuv_autopilot.gnc.controller import AdaptationSettings, Controller, ControllerSettings, ReferenceSettings
from uuv_autopilot.gnc.lyapunov_w import WKind, WShape
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.regressor import ParameterGroup, Regressor
from uuv_autopilot.gnc.vec import Vec6
from uuv_autopilot.mission.tasks import AutoSettings
from uuv_autopilot.modes import ModeSettings, producible_wrench
from uuv_autopilot.params import PARAM_DEFS, ParamDef, ParamSnapshot, with_defaults
from uuv_autopilot.targets import TargetLimits
from uuv_autopilot.vehicles import Vehicle

# UUV_ADAPT_GROUPS bits -> parameter groups and their Gamma override (params.py documents them)
GROUP_BITS = (
    (1, ParameterGroup.INERTIA, "UUV_GAMMA_M"),
    (2, ParameterGroup.LINEAR_DAMPING, "UUV_GAMMA_DL"),
    (4, ParameterGroup.QUADRATIC_DAMPING, "UUV_GAMMA_DQ"),
    (8, ParameterGroup.RESTORING, "UUV_GAMMA_G"),
    (16, ParameterGroup.DISTURBANCE, "UUV_GAMMA_D"),
)
W_KINDS = tuple(WKind)
# ArduSub's defaults of the limits the thrusters may lower (cm/s, cm/s/s, deg/s, deg/s/s)
ARDUSUB_LIMITS = {"WPNAV_SPEED": 100.0, "WPNAV_SPEED_UP": 50.0, "WPNAV_SPEED_DN": 50.0, "WPNAV_ACCEL": 50.0,
                  "WPNAV_ACCEL_Z": 50.0, "UUV_REF_ATT_RATE": 30.0, "UUV_REF_ATT_ACC": 30.0}


@dataclass(frozen=True)
class VehicleContext:
    """What the settings need of the vehicle: the file, its model, its allocator and what the thrusters make."""

    vehicle: Vehicle
    model: Model
    allocator: Allocator
    max_wrench: tuple[float, float, float, float, float, float]
    authority: tuning.ReferenceLimits  # the speeds and accelerations the thrusters allow

    @classmethod
    def of(cls, vehicle: Vehicle) -> VehicleContext:
        allocator = Allocator.from_vehicle(vehicle, priorities=ATTITUDE_FIRST)
        model = Model.from_vehicle(vehicle)
        max_wrench = producible_wrench(allocator)
        return cls(vehicle, model, allocator, max_wrench, tuning.reference_limits(model, max_wrench))


# UUV_ALLOC_PRIO 1: what the thrusters cannot all make is given up horizontal first, then depth, attitude last
ATTITUDE_FIRST = ((3, 4, 5), (2,), (0, 1))


def vehicle_defaults(ctx: VehicleContext) -> dict[str, float]:
    """The parameter defaults of this vehicle: the tuning rules, then the file's [parameters] table."""
    own = dict(ctx.vehicle.parameters)
    base = {d.name: float(d.default) for d in PARAM_DEFS}
    speed, accel = ctx.authority.speed, ctx.authority.accel
    out: dict[str, float] = {}
    lam = own.get("UUV_LAMBDA", base["UUV_LAMBDA"])
    vehicle = ctx.vehicle
    c = base["UUV_C"]
    if vehicle.added_mass_matrix is not None:
        cruise = min(ARDUSUB_LIMITS["WPNAV_SPEED"] / 100.0, speed[0], speed[1])
        c = _round2(tuning.attitude_gain(
            inertia_diag=[ctx.model.M[j][j] for j in range(6)],
            added_mass_diag=[vehicle.added_mass_matrix[j][j] for j in range(6)],
            speed_ms=cruise, rotor_time_constant_s=max(t.time_constant_s for t in vehicle.thrusters),
        ))
        out["UUV_C"] = c
    c = own.get("UUV_C", c)
    for axis, k in zip("XYZKMN", tuning.damping_gains(ctx.model, lambda_=lam, c=c)):
        out[f"UUV_KD_{axis}"] = _round3(k)
    allowed = {
        "WPNAV_SPEED": 100.0 * min(speed[0], speed[1]),
        "WPNAV_SPEED_UP": 100.0 * speed[2],
        "WPNAV_SPEED_DN": 100.0 * speed[2],
        "WPNAV_ACCEL": 100.0 * min(accel[0], accel[1]),
        "WPNAV_ACCEL_Z": 100.0 * accel[2],
        "UUV_REF_ATT_RATE": math.degrees(min(speed[3:6])),
        "UUV_REF_ATT_ACC": math.degrees(min(accel[3:6])),
    }
    for name, cap in allowed.items():
        out[name] = min(ARDUSUB_LIMITS[name], math.floor(cap))
    out.update(own)
    return out


def _round3(x: float) -> float:
    """x to three significant digits (a parameter a person reads)."""
    if x == 0.0:
        return 0.0
    return round(x, 2 - int(math.floor(math.log10(abs(x)))))


def _round2(x: float) -> float:
    """x to two significant digits."""
    return round(x, 1 - int(math.floor(math.log10(abs(x))))) if x else 0.0


def param_defs_for(ctx: VehicleContext) -> tuple[ParamDef, ...]:
    """PARAM_DEFS with this vehicle's defaults; ConfigError names the vehicle file for a bad one."""
    origin = (f"defaults of vehicle {ctx.vehicle.name} "
              f"(rules of uuv_autopilot.gnc.tuning, [parameters] of {ctx.vehicle.origin})")
    return with_defaults(PARAM_DEFS, vehicle_defaults(ctx), origin=origin)


def _reference_motion(p: ParamSnapshot) -> tuple[Vec6, Vec6]:
    """Per body axis [u v w p q r]: the reference speed and acceleration limits (SI)."""
    horizontal = float(p.get("WPNAV_SPEED")) / 100.0
    vertical = min(float(p.get("WPNAV_SPEED_UP")), float(p.get("WPNAV_SPEED_DN"))) / 100.0
    accel = float(p.get("WPNAV_ACCEL")) / 100.0
    accel_z = float(p.get("WPNAV_ACCEL_Z")) / 100.0
    rate = math.radians(float(p.get("UUV_REF_ATT_RATE")))
    rate_acc = math.radians(float(p.get("UUV_REF_ATT_ACC")))
    return ((horizontal, horizontal, vertical, rate, rate, rate), (accel, accel, accel_z, rate_acc, rate_acc, rate_acc))


def controller_settings(p: ParamSnapshot, ctx: VehicleContext, dt_s: float) -> ControllerSettings:
    """ControllerSettings from the UUV_ and WPNAV_ parameters; ValueError says which one is wrong."""
    model = ctx.model
    kind = int(p.get("UUV_W"))
    gains = TrackingGains(
        lambda_=float(p.get("UUV_LAMBDA")),
        c=float(p.get("UUV_C")),
        k_d=tuple(float(p.get(f"UUV_KD_{a}")) for a in "XYZKMN"),
        w=WShape(W_KINDS[kind], int(p.get("UUV_P"))),
    )
    speed, accel = _reference_motion(p)
    reference = ReferenceSettings(
        position_bandwidth_rads=float(p.get("UUV_REF_POS_BW")),
        position_zeta=float(p.get("UUV_REF_POS_ZETA")),
        max_speed_ms=speed[0:3],
        max_accel_ms2=accel[0:3],
        attitude_bandwidth_rads=float(p.get("UUV_REF_ATT_BW")),
        attitude_zeta=float(p.get("UUV_REF_ATT_ZETA")),
        max_rate_rads=speed[3],
        max_angular_accel_rads2=accel[3],
    )
    adaptation = None
    if int(p.get("UUV_ADAPT")):
        mask = int(p.get("UUV_ADAPT_GROUPS"))
        chosen = [(group, name) for bit, group, name in GROUP_BITS if mask & bit]
        if not chosen:
            raise ValueError("UUV_ADAPT is 1 but UUV_ADAPT_GROUPS selects no group")
        groups = tuple(group for group, _ in chosen)
        regressor = Regressor(model, groups)
        # the motion the parameters are learned from: what the references allow, as far as the thrusters can follow
        scaled = tuning.adaptation_gains(
            regressor, model,
            reference_speed=[min(a, b) for a, b in zip(speed, ctx.authority.speed)],
            reference_accel=[min(a, b) for a, b in zip(accel, ctx.authority.accel)],
            bandwidth_rads=float(p.get("UUV_ADAPT_BW")),
        )
        base = float(p.get("UUV_GAMMA"))
        gamma: list[float] = []
        for group, name in chosen:
            given = float(p.get(name)) or base
            start = len(gamma)
            gamma.extend(scaled[start:start + group.size] if given == 0.0 else [given] * group.size)
        lower = upper = None
        if int(p.get("UUV_ADAPT_BOUND")):
            lower, upper = tuning.parameter_bounds(regressor, model, ctx.max_wrench, ctx.vehicle.adaptation_bounds)
        dz_v, dz_w = float(p.get("UUV_ADAPT_DZ_V")), float(p.get("UUV_ADAPT_DZ_W"))
        if (dz_v > 0.0) != (dz_w > 0.0):
            raise ValueError("UUV_ADAPT_DZ_V and UUV_ADAPT_DZ_W must both be > 0 (a dead zone) or both 0 (none)")
        adaptation = AdaptationSettings(
            groups=groups, gamma=tuple(gamma),
            # the nominal model as theta^(0): a vehicle starts from what its file says, not from zero
            theta0=regressor.true_theta(model),
            lower_bounds=lower, upper_bounds=upper,
            dead_zone=DeadZone(dz_v, dz_w) if dz_v > 0.0 else None,
            leakage_per_s=float(p.get("UUV_ADAPT_LEAK")),
        )
    return ControllerSettings(dt_s=dt_s, gains=gains, reference=reference, adaptation=adaptation)


def lag_compensator(p: ParamSnapshot, ctx: VehicleContext, dt_s: float) -> RotorLagCompensator | None:
    """The rotor-lag compensator UUV_THR_LAG_S asks for (None when 0), at least one period of horizon."""
    horizon_s = float(p.get("UUV_THR_LAG_S"))
    if horizon_s == 0.0:
        return None
    thrusters = ctx.vehicle.thrusters
    return RotorLagCompensator(
        time_constants_s=[t.time_constant_s for t in thrusters], dt_s=dt_s,
        horizon_periods=max(1.0, horizon_s / dt_s),
        max_forward_n=[t.max_forward_n for t in thrusters], max_reverse_n=[t.max_reverse_n for t in thrusters],
    )


def build_controller(p: ParamSnapshot, ctx: VehicleContext, dt_s: float) -> Controller:
    """The controller the parameters describe, on this vehicle's allocator (ValueError names a bad parameter)."""
    allocator = ctx.allocator if int(p.get("UUV_ALLOC_PRIO")) else ctx.allocator.with_priorities(())
    return Controller(ctx.model, controller_settings(p, ctx, dt_s), allocator, lag_compensator(p, ctx, dt_s))


@dataclass(frozen=True)
class AutopilotSettings:
    """Everything the loop reads from the parameters, typed, built once per parameter change."""

    modes: ModeSettings
    failsafe: FailsafeSettings
    limits: TargetLimits
    sysid: int  # SYSID_THISMAV
    gcs_sysid: int  # SYSID_MYGCS: whose heartbeats feed the GCS failsafe
    arming_check: int  # ARMING_CHECK bitmask
    keep_adaptation: bool  # UUV_ADAPT_KEEP
    auto: AutoSettings  # WPNAV_*, CIRCLE_RADIUS for AUTO


def autopilot_settings(p: ParamSnapshot, ctx: VehicleContext) -> AutopilotSettings:
    return AutopilotSettings(
        modes=mode_settings(p, ctx.max_wrench),
        failsafe=failsafe_settings(p),
        limits=target_limits(p),
        sysid=int(p.get("SYSID_THISMAV")),
        gcs_sysid=int(p.get("SYSID_MYGCS")),
        arming_check=int(p.get("ARMING_CHECK")),
        keep_adaptation=bool(p.get("UUV_ADAPT_KEEP")),
        auto=auto_settings(p),
    )


def auto_settings(p: ParamSnapshot) -> AutoSettings:
    """AUTO's settings from the WPNAV_ and CIRCLE_ parameters (cm to m)."""
    return AutoSettings(
        wp_radius_m=float(p.get("WPNAV_RADIUS")) / 100.0,
        circle_radius_m=float(p.get("CIRCLE_RADIUS")) / 100.0,
        speed_down_ms=float(p.get("WPNAV_SPEED_DN")) / 100.0,
        accel_mss=float(p.get("WPNAV_ACCEL")) / 100.0,
        accel_z_mss=float(p.get("WPNAV_ACCEL_Z")) / 100.0,
    )


def surface_depth_m(p: ParamSnapshot) -> float:
    """The NED depth of a surfaced vehicle: SURFACE_DEPTH is ArduSub's depth-sensor reading, an altitude (its
    -10 cm default is 10 cm below the water line, ArduSub's config.h SURFACE_DEPTH_DEFAULT)."""
    return -float(p.get("SURFACE_DEPTH")) / 100.0


def mode_settings(p: ParamSnapshot, max_wrench) -> ModeSettings:
    return ModeSettings(
        max_wrench=tuple(max_wrench),
        horizontal_speed_ms=float(p.get("WPNAV_SPEED")) / 100.0,
        pilot_speed_up_ms=float(p.get("PILOT_SPEED_UP")) / 100.0,
        pilot_speed_down_ms=float(p.get("PILOT_SPEED_DN")) / 100.0,
        yaw_rate_rads=math.radians(float(p.get("UUV_REF_ATT_RATE"))),
        yaw_accel_rads2=math.radians(float(p.get("UUV_REF_ATT_ACC"))),
        surface_depth_m=surface_depth_m(p),
        surface_speed_ms=float(p.get("WPNAV_SPEED_UP")) / 100.0,
        max_depth_m=float(p.get("UUV_MAX_DEPTH")),
    )


def failsafe_settings(p: ParamSnapshot) -> FailsafeSettings:
    return FailsafeSettings(
        gcs_action=FsGcsAction(int(p.get("FS_GCS_ENABLE"))),
        gcs_timeout_s=float(p.get("FS_GCS_TIMEOUT")),
        pilot_action=FsPilotAction(int(p.get("FS_PILOT_INPUT"))),
        pilot_timeout_s=float(p.get("FS_PILOT_TIMEOUT")),
        target_timeout_s=float(p.get("UUV_TGT_TIMEOUT")),
        state_timeout_s=float(p.get("UUV_SIM_TIMEOUT")),
        gcs_sysid=int(p.get("SYSID_MYGCS")),
    )


def target_limits(p: ParamSnapshot) -> TargetLimits:
    return TargetLimits(
        max_depth_m=float(p.get("UUV_MAX_DEPTH")),
        max_horizontal_m=float(p.get("UUV_HORIZ_LIMIT")),
        # above the water line is refused; between it and the surfaced depth the modes clamp to the latter
        min_depth_m=min(0.0, surface_depth_m(p)),
        speed_up_ms=float(p.get("WPNAV_SPEED_UP")) / 100.0,
        speed_down_ms=float(p.get("WPNAV_SPEED_DN")) / 100.0,
    )
