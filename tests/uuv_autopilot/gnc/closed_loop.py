"""Test helpers: an analytic desired trajectory and closed-loop integrators for the tracking law.

Not a test module (no test_ prefix); imported by the control and adaptation tests.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from uuv_autopilot.gnc.attitude import from_axis_angle, quat_mul, rotate_inverse
from uuv_autopilot.gnc.control import TrackingLaw
from uuv_autopilot.gnc.controller import Controller, ControllerSettings
from uuv_autopilot.gnc.dynamics import make_derivative, make_rk4
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.reference_attitude import AttitudeReferenceState
from uuv_autopilot.gnc.reference_position import PositionReferenceState
from uuv_autopilot.gnc.vec import cross3

NO_CURRENT = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Flown:
    """What the model-based law (eq. 24) gives, as the autopilot flies it (Controller.track)."""

    tau: tuple
    s: tuple
    nu_r: tuple
    nu_r_dot: tuple
    e: tuple
    q_err: tuple
    error_angle_rad: float
    V: float
    W: float
    gain_clamped: bool


@functools.cache
def _controller(law: TrackingLaw) -> Controller:
    # a period short enough that the sampled-law clamp of W' (WShape.for_sample_time) never applies
    return Controller(law.model, ControllerSettings(dt_s=1e-9, gains=law.gains))


def flown(law: TrackingLaw, *, position_m, q, nu, x_d_m, x_d_dot_ms, x_d_ddot_ms2, q_d, omega_d_rads,
          omega_d_dot_rads2) -> Flown:
    """eq. (24) through the flying path: Controller.track, no adaptation, no allocation."""
    _, _, out = _controller(law).track(
        None, position_m=position_m, q=q, nu=nu,
        position_ref=PositionReferenceState(tuple(x_d_m), tuple(x_d_dot_ms), tuple(x_d_ddot_ms2)),
        attitude_ref=AttitudeReferenceState(tuple(q_d), tuple(omega_d_rads), tuple(omega_d_dot_rads2)),
    )
    r = out.tracking
    return Flown(out.tau_demanded, r.s, r.nu_r, r.nu_r_dot, r.e, r.q_err, r.error_angle_rad, out.V, r.W,
                 r.gain_clamped)


def paper_model() -> Model:
    """Section 4: M = diag{215,265,265,40,80,80}, D linear + quadratic, neutrally buoyant."""
    return Model(
        M=np.diag([215.0, 265.0, 265.0, 40.0, 80.0, 80.0]).tolist(),
        d_lin=(70.0, 100.0, 100.0, 30.0, 50.0, 50.0),
        d_quad=(100.0, 200.0, 200.0, 50.0, 100.0, 100.0),
        W=1815.0,
        B=1815.0,
        r_g=(0.0, 0.0, 0.0),
        r_b=(0.0, 0.0, 0.0),
    )


def coupled_model() -> Model:
    """A vehicle with off-diagonal M blocks, net weight and a CG below and aside the CB."""
    m = np.diag([215.0, 265.0, 265.0, 40.0, 80.0, 80.0])
    m[0, 4] = m[4, 0] = 12.0
    m[1, 3] = m[3, 1] = -8.0
    m[2, 5] = m[5, 2] = 5.0
    m[0, 1] = m[1, 0] = 3.0
    return Model(
        M=m.tolist(),
        d_lin=(70.0, 100.0, 100.0, 30.0, 50.0, 50.0),
        d_quad=(100.0, 200.0, 200.0, 50.0, 100.0, 100.0),
        W=1830.0,
        B=1815.0,
        r_g=(0.01, -0.02, 0.05),
        r_b=(0.0, 0.0, 0.0),
    )


class Reference:
    """x_d(t) sinusoids (NED); q_d(t) = exp(n1 a(t)/2) exp(n2 b(t)/2) with analytic D-frame rates.

    omega_d^D = R(q_b)^T n1 a_dot + n2 b_dot and
    omega_d_dot^D = R(q_b)^T n1 a_ddot - (n2 b_dot) x (R(q_b)^T n1 a_dot) + n2 b_ddot.
    """

    def __init__(self, *, amp_m=(1.0, -0.5, 0.8), freq=(0.3, 0.5, 0.2), a0=0.4, a1=0.6, wa=0.4, b1=0.5, wb=0.7,
                 n1=(1.0, 1.0, 1.0), n2=(0.0, 1.0, -0.5), q_offset=(1.0, 0.0, 0.0, 0.0)):
        self.amp = amp_m
        self.freq = freq
        self.a0, self.a1, self.wa, self.b1, self.wb = a0, a1, wa, b1, wb
        self.n1 = tuple(np.array(n1) / np.linalg.norm(n1))
        self.n2 = tuple(np.array(n2) / np.linalg.norm(n2))
        self.q_offset = q_offset

    def position(self, t):
        x = tuple(a * math.sin(f * t) for a, f in zip(self.amp, self.freq))
        v = tuple(a * f * math.cos(f * t) for a, f in zip(self.amp, self.freq))
        acc = tuple(-a * f * f * math.sin(f * t) for a, f in zip(self.amp, self.freq))
        return x, v, acc

    def attitude(self, t):
        a = self.a0 + self.a1 * math.sin(self.wa * t)
        a_dot = self.a1 * self.wa * math.cos(self.wa * t)
        a_ddot = -self.a1 * self.wa ** 2 * math.sin(self.wa * t)
        b = self.b1 * math.sin(self.wb * t)
        b_dot = self.b1 * self.wb * math.cos(self.wb * t)
        b_ddot = -self.b1 * self.wb ** 2 * math.sin(self.wb * t)
        q_a = from_axis_angle(self.n1, a)
        q_b = from_axis_angle(self.n2, b)
        # a constant offset q_o on the left does not change the D-frame rates
        q_d = quat_mul(self.q_offset, quat_mul(q_a, q_b))
        n1_b = rotate_inverse(q_b, self.n1)
        w_b = tuple(v * b_dot for v in self.n2)
        omega = tuple(n1_b[i] * a_dot + w_b[i] for i in range(3))
        cr = cross3(w_b, tuple(v * a_dot for v in n1_b))
        omega_dot = tuple(n1_b[i] * a_ddot - cr[i] + self.n2[i] * b_ddot for i in range(3))
        return q_d, omega, omega_dot

    def kwargs(self, t):
        x, v, acc = self.position(t)
        q_d, w, w_dot = self.attitude(t)
        return dict(x_d_m=x, x_d_dot_ms=v, x_d_ddot_ms2=acc, q_d=q_d, omega_d_rads=w, omega_d_dot_rads2=w_dot)


class ConstantReference:
    """A fixed target pose: x_d and q_d constant, all rates zero."""

    def __init__(self, x_d=(0.0, 0.0, 0.0), q_d=(1.0, 0.0, 0.0, 0.0)):
        zero = (0.0, 0.0, 0.0)
        self._kw = dict(x_d_m=x_d, x_d_dot_ms=zero, x_d_ddot_ms2=zero, q_d=q_d,
                        omega_d_rads=zero, omega_d_dot_rads2=zero)

    def kwargs(self, t):
        return self._kw


def law_inputs(state, ref, t):
    return dict(position_m=state[0:3], q=state[3:7], nu=state[7:13], **ref.kwargs(t))


def simulate_sampled(law, plant: Model, ref, state, *, dt_s, t_end_s):
    """Controller sampled every dt_s, tau held over the step (ideal actuation into make_rk4)."""
    step = make_rk4(plant)
    t = 0.0
    outs = []
    for _ in range(int(round(t_end_s / dt_s))):
        out = flown(law, **law_inputs(state, ref, t))
        outs.append(out)
        state = step(state, out.tau, dt_s)
        t += dt_s
    return state, outs


def continuous_rk4_step(f, state, t, h):
    """One RK4 step of d state/dt = f(state, t) on a flat list state, quaternion renormalised at [3:7]."""
    n = len(state)
    k1 = f(state, t)
    k2 = f([state[i] + 0.5 * h * k1[i] for i in range(n)], t + 0.5 * h)
    k3 = f([state[i] + 0.5 * h * k2[i] for i in range(n)], t + 0.5 * h)
    k4 = f([state[i] + h * k3[i] for i in range(n)], t + h)
    out = [state[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(n)]
    qn = math.sqrt(sum(v * v for v in out[3:7]))
    out[3:7] = [v / qn for v in out[3:7]]
    return out


def closed_loop_derivative(law, plant: Model, ref):
    """Continuous-time closed loop: the law evaluated at every RK4 stage."""
    f = make_derivative(plant)

    def deriv(state, t):
        out = flown(law, **law_inputs(state, ref, t))
        return f(tuple(state), out.tau, NO_CURRENT)

    return deriv


def simulate_continuous(law, plant: Model, ref, state, *, h, t_end_s):
    """The law evaluated at every RK4 stage (no sample-and-hold), outputs logged once per step."""
    f = closed_loop_derivative(law, plant, ref)
    state = list(state)
    t = 0.0
    outs = []
    for _ in range(int(round(t_end_s / h))):
        outs.append(flown(law, **law_inputs(state, ref, t)))
        state = continuous_rk4_step(f, state, t, h)
        t += h
    return state, outs
