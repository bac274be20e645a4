"""The pure plant: the 6-DOF rigid body driven by the thrusters, with the surface,
an optional sea floor, a water current, model error, state noise and faults.

Symbols
=======
=========  ==================================================  ==========  =====
symbol     meaning                                             unit        frame
=========  ==================================================  ==========  =====
x, q, nu   position, attitude (body->NED), [u v w p q r]       m, -, m/s   NED/body
tau        B F_avg + tau_s, wrench held over a physics step    N, N m      body
B          effectiveness matrix, tau = B f                     -, m        body
F_avg      mean thrust per thruster over the step              N           -
H          hull height (vehicle file [hull] height_m)          m           -
z          depth of the body origin                            m           NED
xi         clamp((z + H/2) / H, 0, 1): wetted part of the hull -           -
sigma      3 xi^2 - 2 xi^3, submerged fraction (C^1 smooth)    -           -
tau_s      (1 - sigma) B_0 [k ; r_b x k], the buoyancy lost    N, N m      body
k          R(q)^T e_3, NED down in the body frame              -           body
z_f        sea-floor depth (hull bottom at z + H/2)            m           NED
v_c        constant water current                              m/s         NED
=========  ==================================================  ==========  =====

Surface: the hull spans depths z - H/2 .. z + H/2 around the body origin
(attitude is ignored for this). The buoyancy B_0 of the vehicle file acts in
full when the hull is under water and falls off smoothly as it leaves:
B(z) = sigma B_0. The buoyancy lost, (1 - sigma) B_0, pushes down along k at
the centre of buoyancy; it is evaluated once per step at the depth predicted
for mid-step, z + (h/2) z_dot, which makes the discrete heave oscillator exactly
energy neutral (a force sampled at the step start would pump energy in).
A vehicle with W < B_0 floats where sigma = W / B_0:
    xi* = 1/2 - sin(asin(1 - 2 W/B_0) / 3),  draft (hull bottom depth) = H xi*,
    origin depth z* = H (xi* - 1/2)   (:func:`floating_depth`).

Sea floor (optional): a clamp with velocity zeroing. After each step, if the
hull bottom is below z_f, the origin is put back to z_f - H/2 and the downward
NED velocity is removed (upward motion is kept); attitude is left alone.

Current: constant in NED, the hydrodynamics act on the relative velocity
(uuv_autopilot.gnc.dynamics). Model error (:func:`perturb_model`) and state noise
(:class:`StateNoise`) take a seeded ``random.Random`` from the caller.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from sitl.thrusters import DEFAULT_SUPPLY_RESISTANCE_OHM, ThrusterBank
from uuv_autopilot.gnc.dynamics import make_rk4
from uuv_autopilot.gnc.effectiveness import effectiveness_matrix
from uuv_autopilot.gnc.model import Model

State13 = tuple[float, ...]
REST_STATE: State13 = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6


class Rng(Protocol):
    """What the plant needs of a seeded generator (random.Random has it)."""

    def uniform(self, a: float, b: float) -> float: ...

    def gauss(self, mu: float, sigma: float) -> float: ...

    def random(self) -> float: ...


def submerged_fraction(depth_m: float, hull_height_m: float) -> float:
    """sigma(z): 0 when the whole hull is above the water, 1 when it is all under."""
    xi = (depth_m + 0.5 * hull_height_m) / hull_height_m
    if xi >= 1.0:
        return 1.0
    if xi <= 0.0:
        return 0.0
    return xi * xi * (3.0 - 2.0 * xi)


def floating_depth(weight_n: float, buoyancy_n: float, hull_height_m: float) -> float | None:
    """Depth z* of the body origin where a surfaced vehicle floats (None if it does not float: W >= B_0)."""
    if not weight_n < buoyancy_n:
        return None
    s = weight_n / buoyancy_n
    xi = 0.5 - math.sin(math.asin(1.0 - 2.0 * s) / 3.0)
    return hull_height_m * (xi - 0.5)


@dataclass(frozen=True)
class Failure:
    """Thruster ``index`` (vehicle-file order) fails at simulation time ``time_s``."""

    index: int
    time_s: float


@dataclass(frozen=True)
class PlantConfig:
    """Plant settings that are not in the vehicle file. All faults are off by default."""

    physics_rate_hz: float = 400.0
    current_ned_ms: tuple[float, float, float] = (0.0, 0.0, 0.0)
    floor_depth_m: float | None = None
    failures: tuple[Failure, ...] = ()
    supply_resistance_ohm: float = DEFAULT_SUPPLY_RESISTANCE_OHM

    def __post_init__(self) -> None:
        if not (self.physics_rate_hz > 0.0 and math.isfinite(self.physics_rate_hz)):
            raise ValueError(f"physics rate must be a finite number > 0 Hz, got {self.physics_rate_hz!r}")
        if len(self.current_ned_ms) != 3 or not all(math.isfinite(c) for c in self.current_ned_ms):
            raise ValueError(f"water current must be 3 finite numbers N E D in m/s, got {self.current_ned_ms!r}")
        object.__setattr__(self, "current_ned_ms", tuple(float(c) for c in self.current_ned_ms))
        if self.floor_depth_m is not None and not math.isfinite(self.floor_depth_m):
            raise ValueError(f"floor depth must be finite (m, down), got {self.floor_depth_m!r}")
        for f in self.failures:
            if not f.time_s >= 0.0:
                raise ValueError(f"thruster {f.index} failure time must be >= 0 s, got {f.time_s!r}")


@dataclass(frozen=True)
class PlantParameters:
    """The physical parameters the plant integrates (possibly perturbed from the vehicle file)."""

    model: Model
    thrust_gains: tuple[float, ...]
    hull_height_m: float

    @classmethod
    def from_vehicle(cls, vehicle) -> PlantParameters:
        return cls(Model.from_vehicle(vehicle), (1.0,) * len(vehicle.thrusters), float(vehicle.hull_height_m))


@dataclass(frozen=True)
class ModelFactors:
    """Factors on the vehicle file's parameters, one per element of each group (1.0: as the file says).

    inertia scales M by a congruence, M'_ij = sqrt(f_i f_j) M_ij, so M stays symmetric positive definite and
    its diagonal scales by f_i exactly; weight scales W and B together (a neutral vehicle stays neutral),
    buoyancy B alone; cg and cb scale r_g and r_b; thrust each thruster's gain.
    """

    inertia: tuple[float, ...] = (1.0,) * 6
    damping_linear: tuple[float, ...] = (1.0,) * 6
    damping_quadratic: tuple[float, ...] = (1.0,) * 6
    weight: float = 1.0
    buoyancy: float = 1.0
    cg: tuple[float, ...] = (1.0,) * 3
    cb: tuple[float, ...] = (1.0,) * 3
    thrust: tuple[float, ...] | None = None  # None: every thruster 1.0

    def __post_init__(self) -> None:
        sizes = {"inertia": 6, "damping_linear": 6, "damping_quadratic": 6, "cg": 3, "cb": 3}
        for name, size in sizes.items():
            if len(getattr(self, name)) != size:
                raise ValueError(f"model factors {name}: {size} factors expected, got {len(getattr(self, name))}")
        for name in ("inertia", "damping_linear", "damping_quadratic", "weight", "buoyancy", "thrust"):
            value = getattr(self, name)
            for f in (value if isinstance(value, tuple) else () if value is None else (value,)):
                if not (f > 0.0 and math.isfinite(f)):
                    raise ValueError(f"model factor {name} must be a finite number > 0, got {f!r}")


def scale_model(params: PlantParameters, f: ModelFactors) -> PlantParameters:
    """params with every group scaled by its factors (ModelFactors)."""
    m = params.model
    if f.thrust is not None and len(f.thrust) != len(params.thrust_gains):
        raise ValueError(f"model factors thrust: {len(params.thrust_gains)} thrusters, {len(f.thrust)} factors")
    s = [math.sqrt(x) for x in f.inertia]
    M = tuple(tuple(s[i] * s[j] * m.M[i][j] for j in range(6)) for i in range(6))
    model = Model(
        M=M,
        d_lin=tuple(v * k for v, k in zip(m.d_lin, f.damping_linear)),
        d_quad=tuple(v * k for v, k in zip(m.d_quad, f.damping_quadratic)),
        W=m.W * f.weight, B=m.B * f.weight * f.buoyancy,
        r_g=tuple(v * k for v, k in zip(m.r_g, f.cg)), r_b=tuple(v * k for v, k in zip(m.r_b, f.cb)),
    )
    gains = params.thrust_gains if f.thrust is None else tuple(g * k for g, k in zip(params.thrust_gains, f.thrust))
    return PlantParameters(model, gains, params.hull_height_m)


def perturb_model(params: PlantParameters, fraction: float, rng: Rng) -> PlantParameters:
    """Parameters scaled by independent random factors in [1 - fraction, 1 + fraction].

    Draw order (fixed, so a seed gives the same plant): six factors for M (inertia, see
    ModelFactors); six for d_lin; six for d_quad; one common factor for W and B; three
    each for r_g and r_b; one per thruster for its thrust gain.
    """
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"model error fraction must be in [0, 1), e.g. 0.3 for +-30 %, got {fraction!r}")
    if fraction == 0.0:
        return params

    def draw(n: int) -> tuple[float, ...]:
        return tuple(rng.uniform(1.0 - fraction, 1.0 + fraction) for _ in range(n))

    factors = ModelFactors(inertia=draw(6), damping_linear=draw(6), damping_quadratic=draw(6), weight=draw(1)[0],
                           cg=draw(3), cb=draw(3), thrust=draw(len(params.thrust_gains)))
    return scale_model(params, factors)


@dataclass(frozen=True)
class NoiseSigmas:
    """Standard deviations of the noise on the reported state."""

    position_m: float = 0.0
    attitude_rad: float = 0.0
    velocity_ms: float = 0.0
    rate_rads: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position_m", "attitude_rad", "velocity_ms", "rate_rads"):
            v = getattr(self, name)
            if not (v >= 0.0 and math.isfinite(v)):
                raise ValueError(f"noise sigma {name} must be a finite number >= 0, got {v!r}")

    @property
    def any(self) -> bool:
        return bool(self.position_m or self.attitude_rad or self.velocity_ms or self.rate_rads)


class StateNoise:
    """Seeded white Gaussian noise on a 13-state (attitude: a small random rotation, body frame)."""

    def __init__(self, sigmas: NoiseSigmas, rng: Rng) -> None:
        self.sigmas = sigmas
        self._rng = rng

    def apply(self, s: Sequence[float]) -> State13:
        if not self.sigmas.any:
            return tuple(s)
        g = self._rng.gauss
        sp, sa, sv, sr = (self.sigmas.position_m, self.sigmas.attitude_rad, self.sigmas.velocity_ms,
                          self.sigmas.rate_rads)
        x = (s[0] + g(0.0, sp), s[1] + g(0.0, sp), s[2] + g(0.0, sp))
        # q * dq, dq for the rotation vector a (first order is enough for small sigma)
        a0, a1, a2 = g(0.0, sa), g(0.0, sa), g(0.0, sa)
        e, e1, e2, e3 = s[3], s[4], s[5], s[6]
        h0, h1, h2 = 0.5 * a0, 0.5 * a1, 0.5 * a2
        q = (
            e - e1 * h0 - e2 * h1 - e3 * h2,
            e * h0 + e1 + e2 * h2 - e3 * h1,
            e * h1 - e1 * h2 + e2 + e3 * h0,
            e * h2 + e1 * h1 - e2 * h0 + e3,
        )
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        q = (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
        nu = (s[7] + g(0.0, sv), s[8] + g(0.0, sv), s[9] + g(0.0, sv),
              s[10] + g(0.0, sr), s[11] + g(0.0, sr), s[12] + g(0.0, sr))
        return x + q + nu


def _wrench_function(b_rows: Sequence[Sequence[float]]):
    """tau = B f over B's non-zero entries only (a thruster layout's B is half zeros); it runs every physics step."""
    rows = tuple(tuple((j, float(c)) for j, c in enumerate(row) if c != 0.0) for row in b_rows)

    def wrench(f: Sequence[float]) -> list[float]:
        out = []
        for row in rows:
            acc = 0.0
            for j, c in row:
                acc += c * f[j]
            out.append(acc)
        return out

    return wrench


class Plant:
    """Rigid body + thrusters at a fixed physics step h = 1 / physics_rate_hz.

    ``thrusters`` are the vehicle file's (``uuv_autopilot.vehicles.Thruster``).
    ``steps`` counts physics steps since reset; simulation time is steps * h
    (a product, so it never accumulates rounding).
    """

    def __init__(self, params: PlantParameters, thrusters: Sequence, config: PlantConfig = PlantConfig()) -> None:
        self.params = params
        self.thrusters = tuple(thrusters)
        self.config = config
        if len(self.thrusters) != len(self.params.thrust_gains):
            raise ValueError(
                f"{len(self.thrusters)} thrusters but {len(self.params.thrust_gains)} thrust gains"
            )
        for f in self.config.failures:
            if not 0 <= f.index < len(self.thrusters):
                raise ValueError(
                    f"failing thruster index {f.index} out of range: "
                    f"the vehicle has thrusters 0..{len(self.thrusters) - 1}"
                )
        self.h = 1.0 / self.config.physics_rate_hz
        model = self.params.model
        self.bank = ThrusterBank(
            self.thrusters,
            supply_resistance_ohm=self.config.supply_resistance_ohm,
            thrust_gains=self.params.thrust_gains,
        )
        b = effectiveness_matrix([t.position_m for t in self.thrusters], [t.direction for t in self.thrusters])
        self._b_rows = tuple(tuple(float(v) for v in row) for row in b)
        self._rk4 = make_rk4(model)
        self._hull = self.params.hull_height_m
        self._b0 = model.B
        self._rb = model.r_b
        self._current = self.config.current_ned_ms
        self._floor_origin = (
            None if self.config.floor_depth_m is None else self.config.floor_depth_m - 0.5 * self._hull
        )
        # below this origin depth the hull is fully wet and the surface term is exactly zero
        self._surface_depth = 0.5 * self._hull
        # cheap pre-test: no vehicle rises 1 m in half a physics step
        self._surface_check_depth = self._surface_depth + 1.0
        self._wrench = _wrench_function(self._b_rows)
        self.reset()

    def reset(self, state: Sequence[float] = REST_STATE) -> None:
        """Back to ``state`` at time 0 with thrusters at rest and no failures."""
        if len(state) != 13 or not all(math.isfinite(v) for v in state):
            raise ValueError(f"plant state must be 13 finite numbers (x3, q4, nu6), got {state!r}")
        n = math.sqrt(sum(v * v for v in state[3:7]))
        if n < 1e-9:
            raise ValueError("initial attitude quaternion is zero; expected a unit quaternion [w x y z]")
        s = list(state)
        s[3:7] = [v / n for v in state[3:7]]
        self.state: State13 = tuple(float(v) for v in s)
        self.steps = 0
        self.bank.reset()
        self._pending = sorted(self.config.failures, key=lambda f: f.time_s)
        self._next_failure_s = self._pending[0].time_s if self._pending else math.inf
        self.tau = (0.0,) * 6

    @property
    def time_s(self) -> float:
        return self.steps * self.h

    def surface_wrench(self, s: Sequence[float]) -> tuple[float, ...] | None:
        """tau_s for state s at the mid-step predicted depth; None while the hull is fully under water."""
        _, _, z, e, ex, ey, ez, u, v, w = s[:10]
        k0 = 2.0 * (ex * ez - e * ey)
        k1 = 2.0 * (ey * ez + e * ex)
        k2 = 1.0 - 2.0 * (ex * ex + ey * ey)
        z_dot = k0 * u + k1 * v + k2 * w  # third row of R(q) times v
        zm = z + 0.5 * self.h * z_dot
        if zm >= self._surface_depth:
            return None
        lost = (1.0 - submerged_fraction(zm, self._hull)) * self._b0
        f0, f1, f2 = lost * k0, lost * k1, lost * k2
        rx, ry, rz = self._rb
        return (f0, f1, f2, ry * f2 - rz * f1, rz * f0 - rx * f2, rx * f1 - ry * f0)

    def step(self) -> State13:
        """One physics step: failures due, thrusters, tau = B F_avg (+ surface), RK4, floor."""
        h = self.h
        if self.steps * h >= self._next_failure_s:
            self._apply_failures()
        tau = self._wrench(self.bank.step(h))
        s = self.state
        if s[2] < self._surface_check_depth:
            ts = self.surface_wrench(s)
            if ts is not None:
                tau = [tau[i] + ts[i] for i in range(6)]
        self.tau = tau
        s = self._rk4(s, tau, h, self._current)
        if self._floor_origin is not None and s[2] > self._floor_origin:
            s = self._floor_clamp(s)
        self.state = s
        self.steps += 1
        return s

    def advance(self, n: int) -> State13:
        """n physics steps."""
        for _ in range(n):
            self.step()
        return self.state

    def _apply_failures(self) -> None:
        t = self.steps * self.h
        while self._pending and self._pending[0].time_s <= t:
            self.bank.fail(self._pending.pop(0).index)
        self._next_failure_s = self._pending[0].time_s if self._pending else math.inf

    def _floor_clamp(self, s: State13) -> State13:
        e, ex, ey, ez = s[3:7]
        u, v, w = s[7:10]
        # R(q) third row and the body-frame image of e_3 are the same vector k
        k0 = 2.0 * (ex * ez - e * ey)
        k1 = 2.0 * (ey * ez + e * ex)
        k2 = 1.0 - 2.0 * (ex * ex + ey * ey)
        down = k0 * u + k1 * v + k2 * w
        if down > 0.0:
            u, v, w = u - down * k0, v - down * k1, w - down * k2
        return (s[0], s[1], self._floor_origin, e, ex, ey, ez, u, v, w) + tuple(s[10:13])
