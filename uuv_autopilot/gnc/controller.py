"""The GNC pipeline of one control period: reference models, tracking law, adaptation, allocation.

Both the autopilot loop and the offline simulator run this, so what flies is
what is studied. It is pure: :meth:`Controller.update` takes the previous
:class:`ControllerState` and returns the next one with a
:class:`ControllerOutput`; nothing is kept between calls.

Order within a period t_k -> t_k+1 (:meth:`Controller.update`):

0. the reference models take their step to t_k toward the setpoint of this
   period, so a new target acts in the very period it arrives (a mode may
   then pin free axes of the reference to the measured state: ``follow``);
1. the law runs on the measured state at t_k against that reference
   (eq. 20-43), with the model (eq. 24) or the adaptive estimate (eq. 46);
2. axes the setpoint overrides (pilot modes) take the pilot's wrench;
3. the allocator maps tau to thrusts; saturation, or a pilot override,
   freezes the adaptation for this period (anti-windup, beyond the paper:
   theta^ learns only from what the law itself commanded);
3a. with a rotor-lag compensator (uuv_autopilot.gnc.actuator), the thrust
   demand that makes the allocated thrust through the rotors' lag; a demand
   clamped at a thruster's limit freezes the adaptation too;
4. theta^ takes one Euler step of dt_s (eq. 46 update law) for t_k+1.

Symbols
=======
==========  =========================================  ==========  =========
symbol      meaning                                    unit        frame
==========  =========================================  ==========  =========
x, q, nu    measured position, attitude, velocity      m, -, SI    NED, body
x_d, q_d    reference position and attitude            m, -        NED
omega_d     reference rate and its derivative          rad/s(^2)   D
tau         demanded generalised force (eq. 24/46)     N, N m      body
f           thrust per thruster                        N           -
theta^      adaptive parameter estimate (eq. 46)       SI          body
dt_s        control period                             s           -
==========  =========================================  ==========  =========
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from uuv_autopilot.gnc.actuator import LagState, RotorLagCompensator
from uuv_autopilot.gnc.adaptation import AdaptiveLaw, AdaptiveState, DeadZone
from uuv_autopilot.gnc.allocation import NO_FAILURES, Allocator
from uuv_autopilot.gnc.control import TrackingGains, TrackingLaw, VirtualReference
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.reference_attitude import AttitudeReference, AttitudeReferenceState, AttitudeTarget
from uuv_autopilot.gnc.reference_position import PositionReference, PositionReferenceState, PositionTarget
from uuv_autopilot.gnc.regressor import ParameterGroup, Regressor
from uuv_autopilot.gnc.vec import Vec6

NO_OVERRIDE: tuple[float | None, ...] = (None,) * 6


@dataclass(frozen=True)
class ReferenceSettings:
    """Bandwidths (rad/s), damping ratios and limits of the two reference models."""

    position_bandwidth_rads: float = 0.5
    position_zeta: float = 1.0
    # one limit for every axis, or one per NED axis (gnc.reference_position.PositionReference)
    max_speed_ms: float | tuple[float, float, float] | None = None
    max_accel_ms2: float | tuple[float, float, float] | None = None
    attitude_bandwidth_rads: float = 1.0
    attitude_zeta: float = 1.0
    max_rate_rads: float | None = None
    max_angular_accel_rads2: float | None = None


@dataclass(frozen=True)
class AdaptationSettings:
    """Which parameters theta^ holds (eq. 44), Gamma (eq. 45), theta^(0), and the robust options.

    The defaults are the paper's law; bounds, dead_zone and leakage_per_s are
    the modifications of uuv_autopilot.gnc.adaptation (leakage pulls toward theta0).
    """

    groups: tuple[ParameterGroup, ...] = (ParameterGroup.INERTIA,)
    gamma: float | Sequence = 0.02  # one value for all (the paper: 0.02 I), n values, or n x n
    theta0: Sequence[float] | None = None  # None: zeros (the paper); the autopilot starts from its model's theta
    lower_bounds: Sequence[float] | None = None
    upper_bounds: Sequence[float] | None = None
    freeze_on_saturation: bool = True
    dead_zone: DeadZone | None = None
    leakage_per_s: float = 0.0


@dataclass(frozen=True)
class ControllerSettings:
    dt_s: float
    gains: TrackingGains = field(default_factory=TrackingGains)
    reference: ReferenceSettings = field(default_factory=ReferenceSettings)
    adaptation: AdaptationSettings | None = None  # None: the model-based law (eq. 24)

    def __post_init__(self) -> None:
        if not (isinstance(self.dt_s, (int, float)) and math.isfinite(self.dt_s) and self.dt_s > 0.0):
            raise ValueError(f"dt_s must be a finite control period > 0 s, got {self.dt_s!r}")


@dataclass(frozen=True)
class Setpoint:
    """What a mode asks of the controller for one period.

    wrench_override: per axis [X Y Z K M N], None = the law's tau, a number =
    that force or moment (N, N m, body) straight from the pilot.
    """

    position: PositionTarget
    attitude: AttitudeTarget
    wrench_override: tuple[float | None, ...] = NO_OVERRIDE


@dataclass(frozen=True)
class ControllerState:
    position_ref: PositionReferenceState
    attitude_ref: AttitudeReferenceState
    adaptive: AdaptiveState | None
    rotor: LagState | None = None  # the compensator's rotor thrust estimate (None without one)


@dataclass(frozen=True)
class ControllerOutput:
    tau_demanded: Vec6  # after overrides, before allocation
    tau_achieved: Vec6  # what the thrusters make (= tau_demanded when not allocating)
    thrust_n: tuple[float, ...]  # per thruster, allocated; empty when not allocating
    saturated_axes: tuple[bool, ...]
    tracking: VirtualReference  # nu_r, nu_r_dot, s, e = [x~; eps~], q~, error angle, W
    V: float  # 1/2 s^T M s, eq. (21), with the nominal M
    theta_hat: tuple[float, ...]  # empty without adaptation
    adaptation_frozen: bool
    theta_names: tuple[str, ...] = ()  # the regressor's names of theta_hat's entries
    command_n: tuple[float, ...] = ()  # the thrust demand to send: thrust_n through the lag compensator
    lag_limited: bool = False  # the compensator clamped a demand at a thruster's limit


class Controller:
    """Reference models + tracking law (+ adaptation) (+ allocation) for one vehicle.

    allocator None means ideal actuation: tau_achieved = tau_demanded.
    lag: a rotor-lag compensator at this controller's period (needs an allocator), or None.
    """

    def __init__(
        self,
        model: Model,
        settings: ControllerSettings,
        allocator: Allocator | None = None,
        lag: RotorLagCompensator | None = None,
    ):
        self.model = model
        self.settings = settings
        self.allocator = allocator
        if lag is not None:
            if allocator is None or lag.n != allocator.n_thrusters:
                raise ValueError("a rotor-lag compensator needs an allocator with as many thrusters")
            if abs(lag.dt_s - settings.dt_s) > 1e-12 * settings.dt_s:
                raise ValueError(
                    f"the compensator's period {lag.dt_s} s differs from the controller's {settings.dt_s} s")
        self.lag = lag
        # a sampled law needs the clamped attitude gain bounded by the rate (WShape.for_sample_time)
        gains = settings.gains
        w = gains.w.for_sample_time(c=gains.c, dt_s=settings.dt_s)
        if w is not gains.w:
            gains = dataclasses.replace(gains, w=w)
        self.law = TrackingLaw(model, gains)
        r = settings.reference
        self.position_reference = PositionReference(
            bandwidth_rads=r.position_bandwidth_rads, dt_s=settings.dt_s, zeta=r.position_zeta,
            max_speed_ms=r.max_speed_ms, max_accel_ms2=r.max_accel_ms2,
        )
        self.attitude_reference = AttitudeReference(
            bandwidth_rads=r.attitude_bandwidth_rads, dt_s=settings.dt_s, zeta=r.attitude_zeta,
            max_rate_rads=r.max_rate_rads, max_accel_rads2=r.max_angular_accel_rads2,
        )
        a = settings.adaptation
        self._freeze_on_saturation = a is not None and a.freeze_on_saturation
        if a is None:
            self.adaptive_law = None
        else:
            regressor = Regressor(model, a.groups)
            gamma = (float(a.gamma),) * regressor.n if isinstance(a.gamma, (int, float)) else a.gamma
            self.adaptive_law = AdaptiveLaw(
                regressor, gamma, lower_bounds=a.lower_bounds, upper_bounds=a.upper_bounds,
                dead_zone=a.dead_zone, leakage_per_s=a.leakage_per_s,
                theta_ref=a.theta0 if a.leakage_per_s > 0.0 else None,
            )

    def initial_state(self, *, position_m: Sequence[float], q: Sequence[float]) -> ControllerState:
        """References at rest at the given pose, theta^ = theta^(0)."""
        adaptive = None
        if self.adaptive_law is not None:
            adaptive = self.adaptive_law.initial_state(self.settings.adaptation.theta0)
        return ControllerState(
            self.position_reference.initial_state(x0_m=position_m),
            self.attitude_reference.initial_state(q0=q),
            adaptive,
            None if self.lag is None else self.lag.reset(),
        )

    def hold(self, state: ControllerState, *, position_m: Sequence[float], q: Sequence[float]) -> ControllerState:
        """References restarted at rest at the given pose, theta^ and the rotor estimate kept (mode entry)."""
        return ControllerState(
            self.position_reference.initial_state(x0_m=position_m),
            self.attitude_reference.initial_state(q0=q),
            state.adaptive,
            state.rotor,
        )

    def coast(self, state: ControllerState) -> ControllerState:
        """The state one period after zero thrust was sent (disarmed, or not controlling): the rotors spin down."""
        if self.lag is None or state.rotor is None:
            return state
        return dataclasses.replace(state, rotor=self.lag.coast(state.rotor))

    def reset_adaptation(self, state: ControllerState) -> ControllerState:
        """theta^ back to theta^(0), the nominal model (UUV_ADAPT_KEEP 0 at arming; a plant restart)."""
        if self.adaptive_law is None:
            return state
        return dataclasses.replace(state, adaptive=self.adaptive_law.initial_state(self.settings.adaptation.theta0))

    def carry_over(self, old: Controller, state: ControllerState) -> ControllerState:
        """state of old, for this controller (rebuilt after a parameter change): what still fits is kept.

        theta^ is kept where the estimated parameters are the same (projected onto this
        controller's bounds), else theta^(0); the rotor estimate where both compensate.
        """
        adaptive = None
        if self.adaptive_law is not None:
            kept = state.adaptive
            same = (old.adaptive_law is not None
                    and old.adaptive_law.regressor.names == self.adaptive_law.regressor.names)
            theta = kept.theta_hat if same and kept is not None else self.settings.adaptation.theta0
            adaptive = self.adaptive_law.initial_state(theta)
        rotor = None
        if self.lag is not None:
            rotor = (state.rotor if state.rotor is not None and len(state.rotor.thrust_n) == self.lag.n
                     else self.lag.reset())
        return ControllerState(state.position_ref, state.attitude_ref, adaptive, rotor)

    def track(
        self,
        adaptive: AdaptiveState | None,
        *,
        position_m: Sequence[float],
        q: Sequence[float],
        nu: Sequence[float],
        position_ref: PositionReferenceState,
        attitude_ref: AttitudeReferenceState,
        wrench_override: tuple[float | None, ...] = NO_OVERRIDE,
        failed: frozenset[int] = NO_FAILURES,
        rotor: LagState | None = None,
    ) -> tuple[AdaptiveState | None, LagState | None, ControllerOutput]:
        """Steps 1-4 of the module docstring on a given reference; theta^ and F^ for the next period.

        The offline simulator calls this with the paper's own reference
        generator; :meth:`update` calls it with the built-in reference models.
        rotor: the compensator's estimate (ControllerState.rotor), when there is a compensator.
        """
        if self.adaptive_law is not None and adaptive is None:
            raise ValueError("this controller adapts: pass the AdaptiveState of initial_state() or the last period")
        pr, ar = position_ref, attitude_ref
        ref = self.law.virtual_reference(
            position_m=position_m, q=q, nu=nu,
            x_d_m=pr.x_d, x_d_dot_ms=pr.v_d, x_d_ddot_ms2=pr.a_d,
            q_d=ar.q_d, omega_d_rads=ar.omega_d, omega_d_dot_rads2=ar.omega_d_dot,
        )
        next_adaptive, theta = adaptive, ()
        if self.adaptive_law is None:
            tau = self.law.model_based_tau(ref, q=q, nu=nu)  # eq. (24)
        else:
            # tau from theta^(t_k); theta^(t_k+1) for the next period, dropped below if the thrusters saturate
            out, next_adaptive = self.adaptive_law.update(adaptive, q=q, nu=nu, ref=ref, dt_s=self.settings.dt_s)
            tau = out.tau  # eq. (46)
            theta = adaptive.theta_hat
        if wrench_override is not NO_OVERRIDE:
            tau = tuple(tau[i] if wrench_override[i] is None else float(wrench_override[i]) for i in range(6))

        if self.allocator is None:
            achieved, thrust, saturated = tau, (), (False,) * 6
        else:
            result = self.allocator.allocate(tau, failed)
            achieved, thrust, saturated = result.tau_achieved, result.thrust_n, result.saturated_axes
        command, next_rotor, limited = thrust, rotor, False
        if self.lag is not None:
            if rotor is None:
                raise ValueError("this controller compensates rotor lag: pass ControllerState.rotor")
            lagged, next_rotor = self.lag.update(rotor, thrust_n=thrust, failed=failed)
            command, limited = lagged.command_n, lagged.limited

        frozen = False
        if self.adaptive_law is not None:
            # theta^ learns only from what the law itself commanded: not while the thrusters
            # saturate (or cannot follow the demand), and not while the pilot holds some of the axes
            piloted = wrench_override is not NO_OVERRIDE and any(v is not None for v in wrench_override)
            if piloted or (self._freeze_on_saturation and (limited or True in saturated)):
                next_adaptive, frozen = adaptive, True

        s0, s1, s2, s3, s4, s5 = ref.s
        m0, m1, m2, m3, m4, m5 = self.model.mass_times(ref.s)
        v_21 = 0.5 * (s0 * m0 + s1 * m1 + s2 * m2 + s3 * m3 + s4 * m4 + s5 * m5)  # eq. (21)
        names = () if self.adaptive_law is None else self.adaptive_law.regressor.names
        return next_adaptive, next_rotor, ControllerOutput(
            tau, achieved, thrust, saturated, ref, v_21, theta, frozen, names, command, limited
        )

    def update(
        self,
        state: ControllerState,
        *,
        position_m: Sequence[float],
        q: Sequence[float],
        nu: Sequence[float],
        setpoint: Setpoint,
        failed: frozenset[int] = NO_FAILURES,
        follow: Callable[[ControllerState], ControllerState] | None = None,
    ) -> tuple[ControllerState, ControllerOutput]:
        """One control period with the built-in reference models (module docstring, steps 0-4).

        Returns the reference the law used, with theta^ for the next period, and the output.
        """
        reference = self.advance(state, setpoint)
        if follow is not None:
            reference = follow(reference)
        adaptive, rotor, out = self.track(
            reference.adaptive, position_m=position_m, q=q, nu=nu,
            position_ref=reference.position_ref, attitude_ref=reference.attitude_ref,
            wrench_override=setpoint.wrench_override, failed=failed, rotor=reference.rotor,
        )
        return ControllerState(reference.position_ref, reference.attitude_ref, adaptive, rotor), out

    def advance(self, state: ControllerState, setpoint: Setpoint) -> ControllerState:
        """The reference models one period later, toward the setpoint (step 0)."""
        return ControllerState(
            self.position_reference.step(state.position_ref, target=setpoint.position),
            self.attitude_reference.step(state.attitude_ref, target=setpoint.attitude),
            state.adaptive,
            state.rotor,
        )
