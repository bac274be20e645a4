"""Gains and limits that fit a vehicle: the rules that scale the law to its mass and its thrusters.

The paper's numbers (K_d = I, Gamma = 0.02 I) fit its 185 kg vehicle only: on
a 13.5 kg BlueROV2 Heavy, Gamma^-1 = 50 adapts a 0.45 kg m^2 roll inertia a
hundred times faster, relative to its size, than the paper's 40 kg m^2. The
rules below make every gain relative to the vehicle, so one set of
dimensionless settings fits both shipped vehicles (and the vehicle file may
override any result through its ``[parameters]`` table).

Attitude gain (eq. 29): c, the rate at which the attitude error decays,
must beat what moving through the water does to the attitude. A body whose
added masses differ feels the Munk moment: pitching by theta while moving at
u, it turns further with (Z_wdot - X_udot) u^2 theta (Fossen 2011, ch. 6.2;
roll with Z_wdot - Y_vdot, yaw with Y_vdot - X_udot), a negative stiffness.
Its frequency at the speed limit v, omega_M = sqrt(|dM_A| v^2 / M_jj), is
3.1 rad/s for the BlueROV2 Heavy (0.37 kg m^2 of pitch inertia against
12 kg of added-mass difference) and 0.4 rad/s for the paper's vehicle. So
c = max(1, omega_M), the paper's c = 1 where that suffices, and at most
1 / (3 T) for rotors of time constant T (their lag, compensated, stays a
third of the loop's period). lambda stays the paper's 1/s.

Velocity-error gain (eq. 24): K_d,j = omega_s,j M_jj, i.e. the error s
decays at least at omega_s (rad/s) on every axis whatever the vehicle's own
damping adds; omega_s = 2 lambda on the translational axes and 2 c on the
rotational ones keeps that loop twice as fast as the position and attitude
loops it serves (eq. 35, 29).

Reference limits (the reference models' speed and acceleration caps): the
smaller of ArduSub's default and what the thrusters allow, so that cruising
at the speed limit costs at most half of the thrust on that axis (the
vehicle's damping d_lin v + d_quad v^2 = 1/2 tau_max) and accelerating at
the limit at most a quarter (M_jj a = 1/4 tau_max): the rest is left for
attitude, disturbances and the tracking law itself.

Adaptation gain (eq. 45), per parameter i acting on axis j:

    Gamma_i^-1 = omega_a^2 M_jj / phi_i^2

with phi_i the size of parameter i's regressor column at the reference
motion of its axis: the acceleration a_j for an inertia, the speed v_j for a
linear damping, v_j^2 for a quadratic one, 1 for the restoring and
disturbance terms, where a_j and v_j are the reference models' limits or, if
smaller, what the thrusters allow (uuv_autopilot.settings passes them). Linearised about the reference motion,
the error s and the estimate theta~_i then obey
M_jj s_dot = -K_d,j s - phi_i theta~_i, theta~_i_dot = Gamma_i^-1 phi_i s,
i.e. s'' + omega_s s' + omega_a^2 s = 0: every parameter is learned at
the bandwidth omega_a (rad/s) whatever the vehicle's size, and with
omega_a <= omega_s / 2 that loop is not underdamped. For the disturbance
this is integral action with K_i = omega_a^2 M_jj beside K_d = omega_s M_jj.
(The paper's Gamma = 0.02 on its vehicle, with the autopilot's reference
limits, is omega_a = 0.24 rad/s for the translational inertias and
0.58 rad/s for the rotational ones.)

Bounds (projection, adaptation.AdaptiveLaw): inertia within a factor range of
its nominal (default 0.5 to 2), damping within 0 to 4 times its scale, the
net weight within 10 % of W around its nominal, the moment arm within
W x 2 cm of its nominal, the disturbance within half of what the thrusters
make on its axis.

Symbols
=======
===========  ===============================================  ==========  =====
symbol       meaning                                          unit        frame
===========  ===============================================  ==========  =====
M_jj         diagonal of the model's M                        kg, kg m^2  body
tau_max,j    largest force/moment the thrusters make on j     N, N m      body
omega_s      velocity-error bandwidth, K_d = omega_s diag(M)  rad/s       -
omega_M      Munk-moment frequency at the speed limit          rad/s       body
M_A          added mass (its diagonal)                         kg, kg m^2  body
v_j          reference speed (m/s) or rate (rad/s) of axis j  SI          body
omega_a      adaptation bandwidth                             rad/s       -
a_j          reference acceleration of axis j                 SI          body
phi_i        regressor column size at the reference motion    mixed, SI   body
theta_s,i    scale of parameter i (bounds)                    mixed, SI   -
===========  ===============================================  ==========  =====
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.regressor import Regressor
from uuv_autopilot.gnc.vec import Vec6

CRUISE_SHARE = 0.5  # of tau_max spent on damping at the speed limit
ACCEL_SHARE = 0.25  # of tau_max spent on M a at the acceleration limit
KD_PER_LOOP_GAIN = 2.0  # omega_s = 2 lambda (translation), 2 c (rotation)
ROTOR_LAG_PER_PERIOD = 3.0  # c <= 1 / (3 T)


@dataclass(frozen=True)
class AdaptationBounds:
    """The vehicle file's ``[adaptation]`` table: how far theta^ may leave the nominal model."""

    inertia_range: tuple[float, float] = (0.5, 2.0)  # x nominal
    damping_range: tuple[float, float] = (0.0, 4.0)  # x scale (nominal, or the axis kind's mean where it is 0)
    net_weight_fraction: float = 0.1  # |W - B - nominal| <= this x W
    moment_arm_m: float = 0.02  # |moment arm - nominal| <= W x this
    disturbance_fraction: float = 0.5  # |disturbance_j| <= this x tau_max,j

    def __post_init__(self) -> None:
        for name in ("inertia_range", "damping_range"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= 1.0 <= hi):
                raise ValueError(f"{name} must be [low, high] with 0 <= low <= 1 <= high, got {[lo, hi]}")
        if self.inertia_range[0] <= 0.0:
            raise ValueError(f"inertia_range low must be > 0 (an inertia is positive), got {self.inertia_range[0]}")
        for name in ("net_weight_fraction", "moment_arm_m", "disturbance_fraction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")


def damping_gains(model: Model, *, lambda_: float, c: float) -> Vec6:
    """K_d,j = 2 lambda M_jj (translation), 2 c M_jj (rotation) (module docstring)."""
    return tuple(KD_PER_LOOP_GAIN * (lambda_ if j < 3 else c) * model.M[j][j] for j in range(6))


def attitude_gain(
    *, inertia_diag: Sequence[float], added_mass_diag: Sequence[float], speed_ms: float, rotor_time_constant_s: float
) -> float:
    """c = max(1, omega_M) at most 1 / (3 T) (module docstring); inertia and added mass: diagonals [u..r]."""
    a = added_mass_diag
    munk = ((abs(a[2] - a[1]), inertia_diag[3]),
            (abs(a[2] - a[0]), inertia_diag[4]),
            (abs(a[1] - a[0]), inertia_diag[5]))
    omega_m = max(math.sqrt(d * speed_ms * speed_ms / m) for d, m in munk)
    c = max(1.0, omega_m)
    if rotor_time_constant_s > 0.0:
        c = min(c, max(1.0, 1.0 / (ROTOR_LAG_PER_PERIOD * rotor_time_constant_s)))
    return c


def _speed_for_drag(d_lin: float, d_quad: float, force: float) -> float:
    """v >= 0 with d_lin v + d_quad v^2 = force (inf if the vehicle has no damping on that axis)."""
    if d_quad > 0.0:
        return (-d_lin + math.sqrt(d_lin * d_lin + 4.0 * d_quad * force)) / (2.0 * d_quad)
    return force / d_lin if d_lin > 0.0 else math.inf


@dataclass(frozen=True)
class ReferenceLimits:
    """What the thrusters allow per axis [u v w p q r]: speed (m/s, rad/s) and acceleration (m/s^2, rad/s^2)."""

    speed: Vec6
    accel: Vec6


def reference_limits(model: Model, max_wrench: Sequence[float]) -> ReferenceLimits:
    """Speeds where damping takes CRUISE_SHARE of tau_max and accelerations worth ACCEL_SHARE of it."""
    speed = tuple(
        _speed_for_drag(model.d_lin[j], model.d_quad[j], CRUISE_SHARE * max_wrench[j]) for j in range(6)
    )
    accel = tuple(ACCEL_SHARE * max_wrench[j] / model.M[j][j] for j in range(6))
    return ReferenceLimits(speed, accel)


def _axis(name: str) -> int | None:
    """The body axis (0..5) a parameter acts on, None for a NED-frame force."""
    tail = name.rsplit("_", 1)[-1]
    if tail in ("u", "v", "w", "p", "q", "r"):
        return "uvwpqr".index(tail)
    if name == "w_minus_b_n":
        return 2
    if name.startswith("moment_arm_"):
        return 3 + "xyz".index(name[len("moment_arm_")])
    if name.startswith("m_dist_"):
        return 3 + "xyz".index(name[-1])
    return None  # f_dist_n/e/d: a force fixed in NED, on whichever body axes the attitude gives


def parameter_scales(
    regressor: Regressor, model: Model, max_wrench: Sequence[float], bounds: AdaptationBounds
) -> tuple[float, ...]:
    """theta_s per parameter (module docstring), every one > 0."""
    nominal = regressor.true_theta(model)
    translational_force = min(max_wrench[0:3])
    out = []
    for name, value in zip(regressor.names, nominal):
        j = _axis(name)
        if name.startswith("d_"):
            same = model.d_lin if name.startswith("d_lin") else model.d_quad
            kind = same[0:3] if j < 3 else same[3:6]
            fallback = sum(kind) / 3.0
            # a zero nominal (no damping measured on that axis): its kind's mean, or else the inertia per second
            scale = abs(value) or fallback or model.M[j][j]
        elif name == "w_minus_b_n":
            scale = bounds.net_weight_fraction * model.W
        elif name.startswith("moment_arm_"):
            scale = bounds.moment_arm_m * model.W
        elif name.startswith("f_dist_"):
            scale = bounds.disturbance_fraction * translational_force
        elif name.startswith("m_dist_"):
            scale = bounds.disturbance_fraction * max_wrench[j]
        else:  # inertia
            scale = abs(value)
        out.append(scale if scale > 0.0 else 1.0)
    return tuple(out)


def parameter_bounds(
    regressor: Regressor, model: Model, max_wrench: Sequence[float], bounds: AdaptationBounds
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(lower, upper) for projection (module docstring); the nominal always lies inside."""
    nominal = regressor.true_theta(model)
    scales = parameter_scales(regressor, model, max_wrench, bounds)
    lo, hi = [], []
    for name, value, scale in zip(regressor.names, nominal, scales):
        if name.startswith("m_") and not name.startswith("m_dist_"):
            lo.append(bounds.inertia_range[0] * value)
            hi.append(bounds.inertia_range[1] * value)
        elif name.startswith("d_"):
            lo.append(bounds.damping_range[0] * value)
            hi.append(max(bounds.damping_range[1] * scale, value))
        else:  # restoring and disturbance: symmetric about the nominal, by the scale
            lo.append(value - scale)
            hi.append(value + scale)
    return tuple(lo), tuple(hi)


def adaptation_gains(
    regressor: Regressor,
    model: Model,
    *,
    reference_speed: Sequence[float],
    reference_accel: Sequence[float],
    bandwidth_rads: float,
) -> tuple[float, ...]:
    """Gamma_i = phi_i^2 / (omega_a^2 M_jj) (module docstring); reference speeds and accelerations per body axis."""
    if not (math.isfinite(bandwidth_rads) and bandwidth_rads > 0.0):
        raise ValueError(f"the adaptation bandwidth must be a finite number > 0 rad/s, got {bandwidth_rads!r}")
    for what, values in (("reference_speed", reference_speed), ("reference_accel", reference_accel)):
        if len(values) != 6 or not all(math.isfinite(v) and v > 0.0 for v in values):
            raise ValueError(f"{what} must be 6 finite values > 0 (SI, per body axis), got {tuple(values)}")
    w2 = bandwidth_rads * bandwidth_rads
    mean_mass = sum(model.M[j][j] for j in range(3)) / 3.0
    out = []
    for name in regressor.names:
        j = _axis(name)
        mass = mean_mass if j is None else model.M[j][j]
        if name.startswith("m_") and not name.startswith("m_dist_"):
            phi = reference_accel[j]
        elif name.startswith("d_lin_"):
            phi = reference_speed[j]
        elif name.startswith("d_quad_"):
            phi = reference_speed[j] ** 2
        else:  # restoring and disturbance: unit columns
            phi = 1.0
        out.append(phi * phi / (w2 * mass))
    return tuple(out)
