"""Adaptive tracking (Fjellstad & Fossen, eq. 44-46), with the robust modifications of Ioannou & Sun.

Symbols
=======
==============  ==========================================================  =========  =====
symbol          meaning                                                     unit       frame
==============  ==========================================================  =========  =====
theta^          estimate of the parameters of the chosen groups             mixed, SI  body
theta~          theta - theta^                                              mixed, SI  body
Phi             regressor (uuv_autopilot.gnc.regressor), eq. (44)               -          body
y_known         nominal terms of the parameters not estimated               N, N m     body
Gamma           adaptation weight, diagonal (n) or full (n x n), SPD        -          -
s               nu - nu_r (eq. 20), from the tracking law                   m/s, rad/s body
K_d s           velocity-error feedback, from the tracking law              N, N m     body
dt_s            controller sample time used for the Euler update            s          -
V               1/2 s^T M s + 1/2 theta~^T Gamma theta~ (eq. 45)            J          -
theta_0         the nominal parameters leakage pulls toward                 mixed, SI  body
sigma           leakage rate                                                1/s        -
Delta_v, Delta_w  dead-zone half-widths of s: linear, angular               m/s, rad/s body
==============  ==========================================================  =========  =====

tau = Phi theta^ + y_known - K_d s (eq. 46) and theta^_dot = -Gamma^-1 Phi^T s
(constant true parameters), which gives V_dot = -s^T (K_d + D) s for eq. (45).
The paper's law has y_known = 0 (every parameter estimated).

Beyond the paper, three modifications make the law robust to what the model
does not explain (unmodelled dynamics, delays, noise, disturbances); each is
off unless configured, so the paper's law is the default. P. A. Ioannou and
J. Sun, Robust Adaptive Control (1996), ch. 8.5:

- projection (8.5.5) keeps theta^ in a box [lower, upper]: a component at a
  bound does not move further out. With a diagonal Gamma and the true theta
  inside the box this never increases V, so projection requires a diagonal
  Gamma.
- a dead zone (8.5.4) stops adaptation while the tracking error is of the
  size noise and unmodelled dynamics make: with
  r = sqrt(|s_v|^2 / Delta_v^2 + |s_w|^2 / Delta_w^2), the update is scaled by
  max(0, 1 - 1/r), continuous in s, zero inside the ellipsoid r <= 1.
- sigma-modification (fixed leakage, 8.5.2) adds -sigma (theta^ - theta_0) to
  theta^_dot, which is -Gamma^-1 (sigma Gamma (theta^ - theta_0)) in eq. (45)'s
  weighting: V_dot <= -s^T (K_d + D) s - sigma theta~^T Gamma theta~ + sigma
  theta~^T Gamma (theta - theta_0), so theta^ stays bounded without
  persistent excitation, at the price of a bias toward theta_0.

``freeze`` stops the update (theta^_dot = 0) for anti-windup while the
thrusters saturate.

The law holds no state: the caller keeps the :class:`AdaptiveState` and
passes it back. :meth:`AdaptiveLaw.update` integrates with explicit Euler over
the control period; :meth:`AdaptiveLaw.evaluate` gives the derivative so a
simulator can integrate theta^ with the plant (e.g. RK4).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.regressor import Regressor
from uuv_autopilot.gnc.vec import Vec6


class KinematicReference(Protocol):
    """What the adaptive law needs from the tracking law (control.VirtualReference has it); read only."""

    @property
    def nu_r(self) -> Sequence[float]: ...

    @property
    def nu_r_dot(self) -> Sequence[float]: ...

    @property
    def s(self) -> Sequence[float]: ...

    @property
    def kd_s(self) -> Sequence[float]: ...


@dataclass(frozen=True, slots=True)
class AdaptiveState:
    """theta^, in the order of the regressor's names."""

    theta_hat: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class AdaptiveOutput:
    tau: Vec6  # eq. (46)
    theta_hat_dot: tuple[float, ...]  # the derivative applied (zero when frozen, projected at bounds)
    frozen: bool
    at_bound: bool  # projection held at least one parameter at a bound


def _check_vector(name: str, values, n: int, allow_inf: bool = False) -> tuple[float, ...]:
    vals = tuple(float(v) for v in values)
    if len(vals) != n:
        raise ValueError(f"{name} must have {n} entries (one per parameter), got {len(vals)}")
    for v in vals:
        if math.isnan(v) or (not allow_inf and math.isinf(v)):
            raise ValueError(f"{name} entries must be finite{' or +-inf' if allow_inf else ''}, got {vals}")
    return vals


@dataclass(frozen=True, slots=True)
class DeadZone:
    """Half-widths of the dead zone on s (module docstring): linear m/s, angular rad/s."""

    linear_ms: float
    angular_rads: float

    def __post_init__(self) -> None:
        for name in ("linear_ms", "angular_rads"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"dead-zone {name} must be a finite number > 0, got {v!r}")

    def factor(self, s: Sequence[float]) -> float:
        """max(0, 1 - 1/r): 0 inside the zone, toward 1 far outside it."""
        r2 = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]) / (self.linear_ms * self.linear_ms) + (
            s[3] * s[3] + s[4] * s[4] + s[5] * s[5]
        ) / (self.angular_rads * self.angular_rads)
        return 0.0 if r2 <= 1.0 else 1.0 - 1.0 / math.sqrt(r2)


class AdaptiveLaw:
    """tau = Phi theta^ + y_known - K_d s and theta^_dot = -Gamma^-1 Phi^T s (eq. 44-46), robust options."""

    def __init__(
        self,
        regressor: Regressor,
        gamma: Sequence,
        *,
        lower_bounds: Sequence[float] | None = None,
        upper_bounds: Sequence[float] | None = None,
        dead_zone: DeadZone | None = None,
        leakage_per_s: float = 0.0,
        theta_ref: Sequence[float] | None = None,
    ) -> None:
        if not isinstance(regressor, Regressor):
            raise ValueError(
                f"regressor must be a uuv_autopilot.gnc.regressor.Regressor, not {type(regressor).__name__}")
        self.regressor = regressor
        n = regressor.n
        self.gamma, self._gamma_inv_diag, self._gamma_inv = self._gamma(gamma, n)
        self.projection = lower_bounds is not None or upper_bounds is not None
        lo = _check_vector("lower_bounds", lower_bounds, n, True) if lower_bounds is not None else (-math.inf,) * n
        hi = _check_vector("upper_bounds", upper_bounds, n, True) if upper_bounds is not None else (math.inf,) * n
        if any(a > b for a, b in zip(lo, hi)):
            raise ValueError(f"every lower bound must be <= its upper bound, got lower {lo} and upper {hi}")
        if self.projection and self._gamma_inv_diag is None:
            raise ValueError("parameter projection needs a diagonal Gamma (a box projection can raise V otherwise)")
        self.lower_bounds, self.upper_bounds = lo, hi
        if dead_zone is not None and not isinstance(dead_zone, DeadZone):
            raise ValueError(f"dead_zone must be a DeadZone or None, got {dead_zone!r}")
        self.dead_zone = dead_zone
        if not (isinstance(leakage_per_s, (int, float)) and math.isfinite(leakage_per_s) and leakage_per_s >= 0.0):
            raise ValueError(f"leakage_per_s must be a finite rate >= 0 1/s, got {leakage_per_s!r}")
        self.leakage_per_s = float(leakage_per_s)
        if self.leakage_per_s > 0.0 and theta_ref is None:
            raise ValueError("leakage needs theta_ref, the nominal parameters it pulls theta^ toward")
        self.theta_ref = None if theta_ref is None else _check_vector("theta_ref", theta_ref, n)

    @staticmethod
    def _gamma(gamma, n):
        rows = list(gamma)
        if len(rows) == n and all(isinstance(v, numbers.Real) for v in rows):
            diag = tuple(float(v) for v in rows)
            if not all(math.isfinite(v) and v > 0.0 for v in diag):
                raise ValueError(f"diagonal Gamma entries must be finite and > 0, got {diag}")
            full = tuple(tuple(diag[i] if i == j else 0.0 for j in range(n)) for i in range(n))
            return full, tuple(1.0 / v for v in diag), None
        if len(rows) != n or any(len(r) != n for r in rows):
            raise ValueError(f"Gamma must be {n} diagonal entries or an {n}x{n} matrix for {n} parameters")
        import numpy as np  # setup only

        g = np.array(rows, dtype=float)
        if not np.all(np.isfinite(g)) or not np.allclose(g, g.T, rtol=1e-12, atol=0.0):
            raise ValueError("a full Gamma must be finite and symmetric")
        if np.linalg.eigvalsh(g).min() <= 0.0:
            raise ValueError("Gamma must be positive definite")
        full = tuple(tuple(float(v) for v in r) for r in g)
        return full, None, tuple(tuple(float(v) for v in r) for r in np.linalg.inv(g))

    def initial_state(self, theta_hat0: Sequence[float] | None = None) -> AdaptiveState:
        """theta^(0): zeros by default (the paper's choice), projected onto the bounds if they are set."""
        n = self.regressor.n
        theta = (0.0,) * n if theta_hat0 is None else _check_vector("theta_hat0", theta_hat0, n)
        lo, hi = self.lower_bounds, self.upper_bounds
        return AdaptiveState(tuple(min(hi[i], max(lo[i], theta[i])) for i in range(n)))

    def _tau_and_direction(self, theta, q, nu, ref):
        """tau of eq. (46) and Phi^T s, the direction of the update law."""
        reg = self.regressor
        nu_r, nu_r_dot, s, k = ref.nu_r, ref.nu_r_dot, ref.s, ref.kd_s
        y, g = reg.products(q, nu, nu_r, nu_r_dot, theta, s)
        yk = reg.known_term(q, nu, nu_r, nu_r_dot)
        tau = (
            y[0] + yk[0] - k[0], y[1] + yk[1] - k[1], y[2] + yk[2] - k[2],
            y[3] + yk[3] - k[3], y[4] + yk[4] - k[4], y[5] + yk[5] - k[5],
        )  # eq. (46)
        return tau, g

    def _rates(self, theta, g, s):
        """theta^_dot (dead zone, leakage, projection of the derivative) and whether a bound held it."""
        n = self.regressor.n
        gi = self._gamma_inv_diag
        dz = 1.0 if self.dead_zone is None else self.dead_zone.factor(s)
        if dz == 0.0:
            rate = [0.0] * n
        elif gi is not None:
            rate = [-dz * a * b for a, b in zip(gi, g)]  # theta^_dot = -Gamma^-1 Phi^T s
        else:
            rate = [-dz * sum(a * b for a, b in zip(row, g)) for row in self._gamma_inv]
        sigma = self.leakage_per_s
        if sigma > 0.0:
            rate = [r - sigma * (t - t0) for r, t, t0 in zip(rate, theta, self.theta_ref)]
        held = False
        if self.projection:
            lo, hi = self.lower_bounds, self.upper_bounds
            for i in range(n):
                if (theta[i] <= lo[i] and rate[i] < 0.0) or (theta[i] >= hi[i] and rate[i] > 0.0):
                    rate[i] = 0.0
                    held = True
        return rate, held

    def evaluate(self, state: AdaptiveState, *, q: Sequence[float], nu: Sequence[float],
                 ref: KinematicReference, freeze: bool = False) -> AdaptiveOutput:
        """tau (eq. 46) and theta^_dot at the current theta^, for continuous-time integration."""
        tau, g = self._tau_and_direction(state.theta_hat, q, nu, ref)
        if freeze:
            return AdaptiveOutput(tau, (0.0,) * self.regressor.n, True, False)
        rate, held = self._rates(state.theta_hat, g, ref.s)
        return AdaptiveOutput(tau, tuple(rate), False, held)

    def update(self, state: AdaptiveState, *, q: Sequence[float], nu: Sequence[float],
               ref: KinematicReference, dt_s: float, freeze: bool = False) -> tuple[AdaptiveOutput, AdaptiveState]:
        """tau from the current theta^, and theta^ after one explicit Euler step of dt_s (clamped to the box)."""
        theta = state.theta_hat
        tau, g = self._tau_and_direction(theta, q, nu, ref)
        n = self.regressor.n
        if freeze:
            return AdaptiveOutput(tau, (0.0,) * n, True, False), state
        gi = self._gamma_inv_diag
        if gi is not None and self.leakage_per_s == 0.0:
            # the autopilot's case, in one pass: the Euler step clamped to the box is the projected step
            dz = 1.0 if self.dead_zone is None else self.dead_zone.factor(ref.s)
            if dz == 0.0:
                return AdaptiveOutput(tau, (0.0,) * n, False, False), state
            c = -dz * dt_s
            if not self.projection:
                new = tuple([t + c * a * b for t, a, b in zip(theta, gi, g)])
                theta_dot = tuple([-dz * a * b for a, b in zip(gi, g)])
                return AdaptiveOutput(tau, theta_dot, False, False), AdaptiveState(new)
            out, rate, held = [], [], False
            for t, a, b, lo, hi in zip(theta, gi, g, self.lower_bounds, self.upper_bounds):
                x = t + c * a * b
                if x < lo:
                    x, held = lo, True
                elif x > hi:
                    x, held = hi, True
                out.append(x)
                rate.append((x - t) / dt_s)
            return AdaptiveOutput(tau, tuple(rate), False, held), AdaptiveState(tuple(out))
        rate, held = self._rates(theta, g, ref.s)
        stepped = [t + dt_s * r for t, r in zip(theta, rate)]
        if self.projection:
            lower, upper = self.lower_bounds, self.upper_bounds
            for i in range(n):
                if stepped[i] < lower[i]:
                    stepped[i] = lower[i]
                    held = True
                elif stepped[i] > upper[i]:
                    stepped[i] = upper[i]
                    held = True
        return AdaptiveOutput(tau, tuple(rate), False, held), AdaptiveState(tuple(stepped))

    def lyapunov(self, state: AdaptiveState, *, s: Sequence[float], true_model: Model) -> float:
        """V = 1/2 s^T M s + 1/2 theta~^T Gamma theta~ (eq. 45) with the true model's M and theta."""
        ms = true_model.mass_times(s)
        v = 0.5 * sum(s[i] * ms[i] for i in range(6))
        theta = self.regressor.true_theta(true_model)
        err = [theta[i] - state.theta_hat[i] for i in range(self.regressor.n)]
        return v + 0.5 * sum(err[i] * row[j] * err[j] for i, row in enumerate(self.gamma) for j in range(len(err)))
