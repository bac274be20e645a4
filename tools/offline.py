"""Offline closed-loop simulator: the controller and an RK4 plant in one process, no I/O but the log.

Two ways to run the loop:

- :func:`simulate`, sampled: the plant (state x, q, nu) is integrated with
  RK4 (uuv_autopilot.gnc.dynamics) at step h; the controller runs every control
  period T = n h (n >= 1), its output held over the period (zero-order hold)
  and theta^ advanced by one Euler step, as on a vehicle. Actuation is ideal
  (tau straight into the plant) or through the thrusters as the real stack
  has them: the controller's thrust demand -> command via the thrust curve ->
  int14 on the wire -> the plant's own thruster bank (sitl.thrusters: the
  curve, first-order rotor lag) -> B F.
- :func:`simulate_continuous`: the continuous-time law, as the paper analyses
  it: plant state and theta^ form one ODE, the law is evaluated at every RK4
  stage with the reference at that stage's time, ideal actuation.

Symbols
=======
=========  ====================================  ======  =====
symbol     meaning                               unit    frame
=========  ====================================  ======  =====
h          plant integration step                s       -
T          control period (a multiple of h)      s       -
f_cmd      thrust demand the controller sends    N       -
f          thrust a rotor makes (lagged)         N       -
=========  ====================================  ======  =====
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

import numpy as np

from protocols.dronecan import command_from_int14, int14_from_thrust
from sitl.thrusters import ThrusterBank
from uuv_autopilot.controller_log import ControllerLogWriter
from uuv_autopilot.gnc.adaptation import AdaptiveState
from uuv_autopilot.gnc.controller import Controller, ControllerOutput, ControllerState
from uuv_autopilot.gnc.dynamics import RigidBodyState, make_derivative, make_rk4
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.reference_attitude import AngleAxisReference, AngleAxisReferenceState
from uuv_autopilot.gnc.reference_position import PositionReference, PositionReferenceState, PositionTarget


class Actuation(Enum):
    IDEAL = "ideal"  # tau demanded = tau applied
    THRUSTERS = "thrusters"  # allocation, int14 quantisation, thrust curve, rotor lag


class Reference(Protocol):
    """A reference generator the simulator steps once per control period."""

    def initial(self) -> object: ...

    def signals(self, state: object) -> tuple[PositionReferenceState, object]: ...

    def step(self, state: object, time_s: float) -> object: ...


class ContinuousReference(Reference, Protocol):
    """A reference that can also say where it is half a period after time_s."""

    def midpoint(self, state: object, time_s: float) -> object: ...


@dataclass(frozen=True)
class PaperReference:
    """Section 4: x_d and alpha_d third-order filtered square waves, q_d about a fixed axis.

    position_target(t) is the NED target (tools.square_wave.paper_position_target_m),
    angle_target(t) the angle about the attitude generator's axis.
    """

    position: PositionReference
    attitude: AngleAxisReference
    position_target: Callable[[float], tuple[float, float, float]]
    angle_target: Callable[[float], float]
    _half: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # the same filters over half a period: the exact midpoint, the target being held over a period
        p, a = self.position, self.attitude
        object.__setattr__(self, "_half", (
            dataclasses.replace(p, dt_s=0.5 * p.dt_s),
            dataclasses.replace(a, dt_s=0.5 * a.dt_s),
        ))

    def initial(self) -> tuple[PositionReferenceState, AngleAxisReferenceState]:
        return self.position.initial_state(x0_m=(0.0, 0.0, 0.0)), self.attitude.initial_state(alpha0_rad=0.0)

    def signals(self, state):
        return state[0], self.attitude.attitude(state[1])

    def step(self, state, time_s: float):
        return self._step(self.position, self.attitude, state, time_s)

    def midpoint(self, state, time_s: float):
        return self._step(*self._half, state, time_s)

    def _step(self, position, attitude, state, time_s):
        target = PositionTarget(self.position_target(time_s))
        return (position.step(state[0], target=target),
                attitude.step(state[1], alpha_t_rad=self.angle_target(time_s)))


@dataclass(frozen=True)
class OfflineResult:
    """Per control period: time, position error norm, attitude error angle, tau; and the final state."""

    time_s: np.ndarray
    position_error_m: np.ndarray
    attitude_error_rad: np.ndarray
    tau: np.ndarray  # periods x 6, demanded
    theta_hat: np.ndarray  # periods x n_theta
    V45: np.ndarray  # eq. (45) where the true parameters are known, else NaN
    final: RigidBodyState


def simulate(
    *,
    controller: Controller,
    plant: Model,
    reference: Reference,
    duration_s: float,
    plant_step_s: float,
    initial: RigidBodyState,
    actuation: Actuation = Actuation.IDEAL,
    thrusters: Sequence = (),
    log: ControllerLogWriter | None = None,
    current_ned: tuple[float, float, float] = (0.0, 0.0, 0.0),
    failed: frozenset[int] = frozenset(),
) -> OfflineResult:
    """Run the closed loop for duration_s; see the module docstring.

    thrusters: the vehicle file's thrusters (uuv_autopilot.vehicles.Thruster), for THRUSTERS actuation.
    """
    dt = controller.settings.dt_s
    n_sub = round(dt / plant_step_s)
    if n_sub < 1 or abs(n_sub * plant_step_s - dt) > 1e-9 * dt:
        raise ValueError(f"the plant step {plant_step_s} s must divide the control period {dt} s")
    if actuation is Actuation.THRUSTERS and (not thrusters or controller.allocator is None):
        raise ValueError("thruster actuation needs the vehicle's thrusters and a controller with an allocator")
    step = make_rk4(plant)
    law = controller.adaptive_law
    true_theta_known = law is not None
    x = initial.as_vector()
    ref_state = reference.initial()
    state0 = controller.initial_state(position_m=x[0:3], q=x[3:7])
    adaptive, rotor = state0.adaptive, state0.rotor
    bank = curves = wrench = None
    if actuation is Actuation.THRUSTERS:
        bank = ThrusterBank(thrusters)
        for i in failed:
            bank.fail(i)
        curves = tuple(t.curve for t in thrusters)
        wrench = _wrench(controller.allocator.effectiveness)
    periods = int(round(duration_s / dt))
    times, pos_err, att_err, taus, thetas, v45s = [], [], [], [], [], []
    for k in range(periods):
        t = k * dt
        pos, q, nu = x[0:3], x[3:7], x[7:13]
        pr, ar = reference.signals(ref_state)
        adaptive_next, rotor, out = controller.track(
            adaptive, position_m=pos, q=q, nu=nu, position_ref=pr, attitude_ref=ar, failed=failed, rotor=rotor
        )
        v45 = law.lyapunov(adaptive, s=out.tracking.s, true_model=plant) if true_theta_known else math.nan
        if log is not None:
            log.write(time_s=t, position_m=pos, q=q, nu=nu,
                      state=ControllerState(pr, ar, adaptive), output=out, V45=v45)
        times.append(t)
        e = out.tracking.e
        pos_err.append(math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]))
        att_err.append(out.tracking.error_angle_rad)
        taus.append(out.tau_demanded)
        thetas.append(out.theta_hat)
        v45s.append(v45)
        if bank is None:
            for _ in range(n_sub):
                x = step(x, out.tau_achieved, plant_step_s, current_ned)
        else:
            # the wire: int14 of the command through each thruster's curve, as the autopilot sends it
            bank.set_commands([command_from_int14(v) for v in int14_from_thrust(out.command_n, curves)])
            for _ in range(n_sub):
                x = step(x, wrench(bank.step(plant_step_s)), plant_step_s, current_ned)
        adaptive = adaptive_next
        ref_state = reference.step(ref_state, t)
    return OfflineResult(
        np.array(times), np.array(pos_err), np.array(att_err), np.array(taus).reshape(-1, 6),
        np.array(thetas).reshape(len(times), -1), np.array(v45s),
        RigidBodyState.from_vector(periods * dt, x),
    )



def simulate_continuous(
    *,
    controller: Controller,
    plant: Model,
    reference: ContinuousReference,
    duration_s: float,
    initial: RigidBodyState,
    log: ControllerLogWriter | None = None,
    current_ned: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> OfflineResult:
    """The continuous-time closed loop, one RK4 step of the joint (x, q, nu, theta^) per control period.

    tau (eq. 24 or 46) and theta^_dot (eq. 46) are evaluated at each stage, with the reference
    at the stage's time (reference.midpoint for t + h/2); actuation is ideal. The result holds
    the values at the start of each period, as :func:`simulate`.
    """
    if controller.allocator is not None:
        raise ValueError("the continuous-time loop has ideal actuation: build the controller without an allocator")
    h = controller.settings.dt_s
    f = make_derivative(plant)
    law, adaptive_law = controller.law, controller.adaptive_law
    n_theta = 0 if adaptive_law is None else adaptive_law.regressor.n

    def closed_loop(x, theta, ref):
        pr, ar = reference.signals(ref)
        pos, q, nu = x[0:3], x[3:7], x[7:13]
        vr = law.virtual_reference(position_m=pos, q=q, nu=nu, x_d_m=pr.x_d, x_d_dot_ms=pr.v_d,
                                   x_d_ddot_ms2=pr.a_d, q_d=ar.q_d, omega_d_rads=ar.omega_d,
                                   omega_d_dot_rads2=ar.omega_d_dot)
        if adaptive_law is None:
            tau, theta_dot = law.model_based_tau(vr, q=q, nu=nu), ()  # eq. (24)
        else:
            out = adaptive_law.evaluate(AdaptiveState(theta), q=q, nu=nu, ref=vr)
            tau, theta_dot = out.tau, out.theta_hat_dot  # eq. (46)
        return f(x, tau, current_ned), theta_dot, vr, tau

    plant_model = controller.model
    x = initial.as_vector()
    theta = () if adaptive_law is None else adaptive_law.initial_state(controller.settings.adaptation.theta0).theta_hat
    ref = reference.initial()
    periods = int(round(duration_s / h))
    times, pos_err, att_err, taus, thetas, v45s = [], [], [], [], [], []
    for k in range(periods):
        t = k * h
        mid, nxt = reference.midpoint(ref, t), reference.step(ref, t)
        k1, l1, vr, tau = closed_loop(x, theta, ref)
        x2 = [x[i] + 0.5 * h * k1[i] for i in range(13)]
        k2, l2, _, _ = closed_loop(x2, tuple(theta[i] + 0.5 * h * l1[i] for i in range(n_theta)), mid)
        x3 = [x[i] + 0.5 * h * k2[i] for i in range(13)]
        k3, l3, _, _ = closed_loop(x3, tuple(theta[i] + 0.5 * h * l2[i] for i in range(n_theta)), mid)
        x4 = [x[i] + h * k3[i] for i in range(13)]
        k4, l4, _, _ = closed_loop(x4, tuple(theta[i] + h * l3[i] for i in range(n_theta)), nxt)

        v45 = math.nan
        if adaptive_law is not None:
            v45 = adaptive_law.lyapunov(AdaptiveState(theta), s=vr.s, true_model=plant)
        if log is not None:
            pr, ar = reference.signals(ref)
            names = () if adaptive_law is None else adaptive_law.regressor.names
            out = ControllerOutput(tau, tau, (), (False,) * 6, vr, 0.5 * _quadratic(plant_model, vr.s), theta, False,
                                   names)
            log.write(time_s=t, position_m=x[0:3], q=x[3:7], nu=x[7:13],
                      state=ControllerState(pr, ar, None), output=out, V45=v45)
        times.append(t)
        e = vr.e
        pos_err.append(math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]))
        att_err.append(vr.error_angle_rad)
        taus.append(tau)
        thetas.append(theta)
        v45s.append(v45)

        x = [x[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(13)]
        n = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
        x[3:7] = [v / n for v in x[3:7]]
        x = tuple(x)
        theta = tuple(theta[i] + h / 6.0 * (l1[i] + 2.0 * (l2[i] + l3[i]) + l4[i]) for i in range(n_theta))
        ref = nxt
    return OfflineResult(
        np.array(times), np.array(pos_err), np.array(att_err), np.array(taus).reshape(-1, 6),
        np.array(thetas).reshape(len(times), -1), np.array(v45s),
        RigidBodyState.from_vector(periods * h, x),
    )


def _wrench(b: Sequence[Sequence[float]]) -> Callable[[Sequence[float]], tuple[float, ...]]:
    rows = tuple(tuple(row) for row in b)
    return lambda f: tuple(sum(bi * fi for bi, fi in zip(row, f)) for row in rows)


def _quadratic(model: Model, s: Sequence[float]) -> float:
    """s^T M s."""
    ms = model.mass_times(s)
    return sum(s[i] * ms[i] for i in range(6))
