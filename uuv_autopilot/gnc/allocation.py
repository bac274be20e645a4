"""Thrust allocation: a demanded wrench tau to per-thruster thrusts f within limits.

The geometry B comes from :mod:`uuv_autopilot.gnc.effectiveness`; this module is
the algorithm. Its saturation flags go back to the controller, which stops
adaptation (eq. 44-46) and integral action from winding up on the axes that
did not get what they asked for.

Symbols
=======
==========  ==========================================================  ======  =====
symbol      meaning                                                     unit    frame
==========  ==========================================================  ======  =====
tau         demanded wrench [X Y Z K M N]                               N, N m  body
B           6 x n effectiveness matrix, tau = B f                       -, m    body
f           thrust per thruster, positive along its direction d_i       N       -
f_lo, f_hi  limits -max_reverse_n, +max_forward_n (both 0 if failed)    N       -
W           diagonal cost weights (larger = use this thruster less)     -       -
P           W^-1/2 (B W^-1/2)^+, the weighted pseudo-inverse (n x 6)    -       -
N           W-orthonormal null-space basis of B (n x k), B N = 0        -       -
f0          P tau, least W-norm solution of B f = tau (least squares)   N       -
alpha       scale with achieved tau = alpha tau (1 when feasible)       -       -
z           null-space coordinates, f = alpha f0 + N z                  N       -
==========  ==========================================================  ======  =====

Algorithm (per call):

1. Fast path: f0 = P tau with P precomputed (plain floats, 6 n multiply-adds).
   If f_lo <= f0 <= f_hi, f0 is the answer: the least W-norm thrust that
   makes tau.
2. Null space: every f = alpha f0 + N z gives B f = alpha B f0, and since f0
   is W-orthogonal to range(N), |f|_W^2 = alpha^2 |f0|_W^2 + |z|^2. With
   alpha = 1 the least-norm z that keeps f within limits is a least-distance
   program, solved exactly as Lawson & Hanson do it (one NNLS on a
   (k+1) x 2n matrix). If it exists, tau is produced exactly with the least
   W-norm thrust within limits.
3. Infeasible tau: maximise alpha in [0, 1] with f_lo <= alpha f0 + N z <= f_hi,
   a (2k+1)-variable LP solved by a small simplex (Bland's rule, so it is
   deterministic and cannot cycle). Step 2 is then repeated at that alpha so
   unsaturated thrusters use the least thrust instead of an LP vertex.
   The achieved wrench is alpha tau: the direction is kept exactly.
4. Optional (fill_order, off by default): spare capacity is then given to
   single axes, one at a time in the caller's order, each raised (one LP)
   towards its demand with the others held; the wrench turns towards those
   axes, and the ones that got their full demand are no longer saturated.
5. Optional (priorities, off by default), instead of 3-4 when step 2 finds
   no exact answer: groups of axes in
   order of priority, e.g. ((3, 4, 5), (2,), (0, 1)) for attitude, then
   depth, then horizontal (as ArduSub's 6-DOF mixer keeps roll, pitch and
   yaw before throttle and forward/lateral). Starting from zero thrust,
   each group in turn is raised (one LP, its direction kept) as far toward
   its demand as the limits allow with the groups before it held, so a
   lower group never takes thrust a higher one needs. Axes in no group
   come last, together.

If B has rank < 6 (for instance after thruster failures) tau is first
projected on range(B) by f0 = P tau (least squares); axes that cannot be
produced then show up in saturated_axes and alpha scales the producible part.
An axis is saturated when |tau_achieved_j - tau_j| > abs_tol + rel_tol |tau_j|.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from operator import mul
from typing import Any

import numpy as np
from scipy.optimize import nnls

from uuv_autopilot.gnc.effectiveness import Matrix, effectiveness_matrix

NO_FAILURES: frozenset[int] = frozenset()

# singular values below this fraction of the largest count as zero (rank decision)
_RANK_RTOL = 1e-10
# pivot / reduced-cost tolerance of the simplex, on rows scaled to O(1)
_SIMPLEX_EPS = 1e-12
# the least-distance program is infeasible when its NNLS residual r has |r|^2 below this
_LDP_EPS = 1e-14
# a step-2 answer may exceed a limit by this fraction of the limit (rounding), then it is clipped
_LIMIT_SLACK = 1e-9
# an LP scale this close to the full demand means the demand is feasible (rounding)
_FEASIBLE_RTOL = 1e-12
_NONE_SATURATED = (False,) * 6
# a component of an infeasible demand below this fraction of its largest one is taken as zero
_NEGLIGIBLE = 1e-9


@dataclass(frozen=True, slots=True)
class AllocationResult:
    """One allocation: thrusts, the wrench they make, and what had to give.

    thrust_n: per thruster, N, positive along its direction (0 for failed ones).
    tau_achieved: B thrust_n, [X Y Z K M N] in N and N m (body frame).
    saturated_axes: per tau axis, True where tau_achieved differs from the demand.
    scale: alpha, tau_achieved = alpha * (the producible part of the demand);
        with fill_order, axes in it may get more, up to their demand.
    feasible: the demand was produced on every axis (no axis saturated).
    """

    thrust_n: tuple[float, ...]
    tau_achieved: tuple[float, ...]
    saturated_axes: tuple[bool, ...]
    scale: float
    feasible: bool


class _Plan:
    """What the allocator precomputes for one set of failed thrusters (index j runs over active ones)."""

    __slots__ = (
        "rank", "active", "pinv", "lower", "upper", "pinv_active", "null", "lower_active",
        "upper_active", "_row_scale", "_ldp_matrix", "_ldp_target", "_slack", "_lp_rows",
    )

    def __init__(
        self,
        b: np.ndarray,
        lower: tuple[float, ...],
        upper: tuple[float, ...],
        weights: np.ndarray,
        failed: frozenset[int],
    ):
        n = b.shape[1]
        self.active = tuple(i for i in range(n) if i not in failed)
        active = list(self.active)
        self.lower = tuple(0.0 if i in failed else lower[i] for i in range(n))
        self.upper = tuple(0.0 if i in failed else upper[i] for i in range(n))
        lo = self.lower_active = np.array([lower[i] for i in active])
        hi = self.upper_active = np.array([upper[i] for i in active])
        m = len(active)
        pinv_active = np.zeros((m, 6))
        null = np.zeros((m, 0))
        self.rank = 0
        if m:
            w_inv_sqrt = 1.0 / np.sqrt(weights[active])
            u, s, vt = np.linalg.svd(b[:, active] * w_inv_sqrt, full_matrices=True)
            self.rank = r = int(np.count_nonzero(s > s[0] * _RANK_RTOL))
            pinv_active = w_inv_sqrt[:, None] * ((vt[:r].T / s[:r]) @ u[:, :r].T)
            null = w_inv_sqrt[:, None] * vt[r:].T
        self.pinv_active = pinv_active
        self.null = null
        rows = [(0.0,) * 6] * n
        for j, i in enumerate(active):
            rows[i] = tuple(float(v) for v in pinv_active[j])
        self.pinv = tuple(rows)
        # limit rows scaled to O(1) for the LP and the least-distance program
        limit = np.maximum(np.maximum(hi, -lo), 1.0)
        self._row_scale = 1.0 / limit
        self._slack = _LIMIT_SLACK * limit
        k = null.shape[1]
        scaled_null = null * self._row_scale[:, None]
        # least distance: G z >= h with G = [-N; N] (upper, then lower limits); h is filled in per call
        self._ldp_matrix = np.zeros((k + 1, 2 * m))
        self._ldp_matrix[:k] = np.vstack([-scaled_null, scaled_null]).T
        self._ldp_target = np.zeros(k + 1)
        self._ldp_target[k] = 1.0
        # LP over [x, z+, z-]: row "upper limit of j" is +(a_j, N_j, -N_j), "lower limit" its negation
        self._lp_rows = []
        for j in range(m):
            up = [float(v) for v in scaled_null[j]] + [float(-v) for v in scaled_null[j]]
            self._lp_rows += [up, [-v for v in up]]

    def null_space_correction(self, f_base: np.ndarray) -> np.ndarray | None:
        """Least-norm z with lower <= f_base + N z <= upper (active thrusters), or None if there is none.

        Least-distance programming (Lawson & Hanson, Solving Least Squares
        Problems, ch. 23): min |z| s.t. G z >= h is one NNLS on
        E = [G^T; h^T] against e_k; its residual r gives z = -r[:k] / r[k].
        """
        null = self.null
        k = null.shape[1]
        m = null.shape[0]
        if k == 0:
            return None
        e = self._ldp_matrix.copy()
        e[k, :m] = (f_base - self.upper_active) * self._row_scale
        e[k, m:] = (self.lower_active - f_base) * self._row_scale
        u, _ = nnls(e, self._ldp_target)
        r = e @ u - self._ldp_target
        if not r[k] < -_LDP_EPS:
            return None
        z = -r[:k] / r[k]
        f = f_base + null @ z
        if np.any(f > self.upper_active + self._slack) or np.any(f < self.lower_active - self._slack):
            return None
        return z

    def grow(
        self, f_base: np.ndarray, columns: list[np.ndarray], caps: list[float]
    ) -> tuple[list[float], np.ndarray]:
        """max x_0 over x_c in [0, caps_c] with lower <= f_base + sum_c x_c columns_c + N z <= upper (an LP).

        f_base must be within the limits, so x = 0, z = 0 is feasible and the
        simplex starts there; the other columns may grow as far as they help x_0.
        Each column is scaled to max |entry| 1 on the limit-scaled rows, and
        z = z+ - z- with z+, z- >= 0. Returns (x, z).
        """
        k = self.null.shape[1]
        n_col = len(columns)
        scales = []
        coefficients = []
        for column in columns:
            a = column * self._row_scale
            a_max = float(np.max(np.abs(a)))
            a_max = a_max if a_max > 0.0 else 1.0
            scales.append(a_max)
            coefficients.append((a / a_max).tolist())
        up_rhs = ((self.upper_active - f_base) * self._row_scale).tolist()
        down_rhs = ((f_base - self.lower_active) * self._row_scale).tolist()
        rows = []
        rhs = []
        for j, a_j in enumerate(zip(*coefficients)):
            rows.append(list(a_j) + self._lp_rows[2 * j])
            rhs.append(max(up_rhs[j], 0.0))
            rows.append([-v for v in a_j] + self._lp_rows[2 * j + 1])
            rhs.append(max(down_rhs[j], 0.0))
        for c, cap in enumerate(caps):
            bound = cap * scales[c]
            if math.isfinite(bound):
                row = [0.0] * (n_col + 2 * k)
                row[c] = 1.0
                rows.append(row)
                rhs.append(bound)
        y = _simplex_max(rows, rhs, [1.0] + [0.0] * (n_col - 1 + 2 * k))
        x = [min(y[c] / scales[c], caps[c]) for c in range(n_col)]
        return x, np.array(y[n_col : n_col + k]) - np.array(y[n_col + k :])


class Allocator:
    """Maps a demanded tau to thrusts within limits; see the module docstring.

    effectiveness: B as 6 rows of n floats (uuv_autopilot.gnc.effectiveness).
    max_forward_n, max_reverse_n: per thruster, positive magnitudes, N.
    weights: per thruster, > 0, cost of its thrust in |f|_W (default all 1).
    abs_tol, rel_tol: how far an achieved axis may differ from the demand
    before it counts as saturated (N or N m, and a fraction of |tau_j|).
    fill_order: when tau is infeasible, after scaling it by alpha, raise
    these axes (indices into [X Y Z K M N]) one after the other as far as the
    limits allow, e.g. (2, 3, 4) to keep depth and attitude while surge
    saturates. Empty by default: it turns the wrench. Full rank only.
    priorities: groups of axes, highest first (module docstring, step 5);
    empty by default (the whole wrench is scaled). Full rank only; not
    together with fill_order.
    """

    def __init__(
        self,
        effectiveness: Sequence[Sequence[float]],
        max_forward_n: Sequence[float],
        max_reverse_n: Sequence[float],
        *,
        weights: Sequence[float] | None = None,
        abs_tol: float = 1e-6,
        rel_tol: float = 1e-6,
        fill_order: Sequence[int] = (),
        priorities: Sequence[Sequence[int]] = (),
    ):
        if len(effectiveness) != 6:
            raise ValueError(f"effectiveness matrix B must have 6 rows (X Y Z K M N), got {len(effectiveness)}")
        n = len(effectiveness[0])
        if n == 0 or any(len(row) != n for row in effectiveness):
            raise ValueError(
                "effectiveness matrix B must have the same number (>= 1) of columns in every row, "
                f"got {[len(r) for r in effectiveness]}"
            )
        b = np.array(effectiveness, dtype=float)
        if not np.all(np.isfinite(b)):
            raise ValueError("effectiveness matrix B must be finite")
        forward = _limits(max_forward_n, n, "max_forward_n")
        reverse = _limits(max_reverse_n, n, "max_reverse_n")
        for i in range(n):
            if forward[i] == 0.0 and reverse[i] == 0.0:
                raise ValueError(f"thruster {i} has max_forward_n = max_reverse_n = 0; mark it failed instead")
        if weights is None:
            w = np.ones(n)
        else:
            if len(weights) != n:
                raise ValueError(f"need one weight per thruster ({n}), got {len(weights)}")
            w = np.array(weights, dtype=float)
            if not np.all(np.isfinite(w)) or not np.all(w > 0.0):
                raise ValueError(f"weights must be finite and > 0, got {list(weights)}")
        if not (abs_tol >= 0.0 and rel_tol >= 0.0 and math.isfinite(abs_tol) and math.isfinite(rel_tol)):
            raise ValueError(f"abs_tol and rel_tol must be finite and >= 0, got {abs_tol}, {rel_tol}")
        self._n = n
        self._b_array = b
        self._b: Matrix = tuple(tuple(float(v) for v in row) for row in b)
        self._upper = forward
        self._lower = tuple(-r for r in reverse)
        self._weights = w
        self._abs_tol = float(abs_tol)
        self._rel_tol = float(rel_tol)
        order = tuple(fill_order)
        if any(type(j) is not int or not 0 <= j < 6 for j in order) or len(set(order)) != len(order):
            raise ValueError(f"fill_order must list distinct tau axes 0..5 (X Y Z K M N), got {order}")
        self._fill_order = order
        groups = tuple(tuple(g) for g in priorities)
        flat = [j for g in groups for j in g]
        if any(type(j) is not int or not 0 <= j < 6 for j in flat) or len(set(flat)) != len(flat) or any(
            not g for g in groups
        ):
            raise ValueError(f"priorities must be non-empty groups of distinct tau axes 0..5, got {priorities!r}")
        if groups and order:
            raise ValueError("give fill_order or priorities, not both")
        rest = tuple(j for j in range(6) if j not in flat)
        self._priorities = groups + ((rest,) if groups and rest else ())
        self._options = {"weights": weights, "abs_tol": abs_tol, "rel_tol": rel_tol}
        self._plans: dict[frozenset[int], _Plan] = {}
        self._plan(NO_FAILURES)

    def with_priorities(self, priorities: Sequence[Sequence[int]]) -> Allocator:
        """The same allocator with other priorities (() scales the whole wrench)."""
        return Allocator(self._b, [self._upper[i] for i in range(self._n)], [-v for v in self._lower],
                         priorities=priorities, **self._options)

    @property
    def priorities(self) -> tuple[tuple[int, ...], ...]:
        return self._priorities

    @classmethod
    def from_geometry(
        cls,
        positions_m: Sequence[Sequence[float]],
        directions: Sequence[Sequence[float]],
        max_forward_n: Sequence[float],
        max_reverse_n: Sequence[float],
        **options: Any,
    ) -> Allocator:
        """An allocator for thrusters at positions_m pushing along directions (body frame)."""
        return cls(effectiveness_matrix(positions_m, directions), max_forward_n, max_reverse_n, **options)

    @classmethod
    def from_vehicle(cls, vehicle: Any, **options: Any) -> Allocator:
        """An allocator for vehicle.thrusters (position_m, direction, max_forward_n, max_reverse_n)."""
        thrusters = tuple(vehicle.thrusters)
        return cls.from_geometry(
            [t.position_m for t in thrusters],
            [t.direction for t in thrusters],
            [t.max_forward_n for t in thrusters],
            [t.max_reverse_n for t in thrusters],
            **options,
        )

    @property
    def n_thrusters(self) -> int:
        return self._n

    @property
    def effectiveness(self) -> Matrix:
        """B, 6 rows of n floats."""
        return self._b

    def rank(self, failed: frozenset[int] = NO_FAILURES) -> int:
        """Rank of B without the failed thrusters: 6 means every wrench direction can be made."""
        return self._plan(failed).rank

    def allocate(self, tau: Sequence[float], failed: frozenset[int] = NO_FAILURES) -> AllocationResult:
        """Thrusts for the demanded tau = [X Y Z K M N] of eq. (24) (N, N m, body), failed ones held at 0.

        Pass the same frozenset while the failed set does not change: its
        pseudo-inverse is computed once and cached.
        """
        try:
            t0, t1, t2, t3, t4, t5 = tau
            # floats, so that numpy scalars in tau neither slow the loop down nor leak into the result
            t0, t1, t2, t3, t4, t5 = float(t0), float(t1), float(t2), float(t3), float(t4), float(t5)
        except (TypeError, ValueError):
            raise ValueError(f"tau must be 6 numbers [X Y Z K M N] (N, N m, body frame), got {tau!r}") from None
        total = t0 + t1 + t2 + t3 + t4 + t5
        if total - total != 0.0:  # a NaN or inf among them, or a sum that overflowed
            _check_finite(tau)
        plan = self._plans.get(failed) if type(failed) is frozenset else None
        if plan is None:
            plan = self._plan(failed)
        f = [p0 * t0 + p1 * t1 + p2 * t2 + p3 * t3 + p4 * t4 + p5 * t5 for p0, p1, p2, p3, p4, p5 in plan.pinv]
        for fi, lo, hi in zip(f, plan.lower, plan.upper):
            if fi > hi or fi < lo:
                return self._allocate_saturated(plan, (t0, t1, t2, t3, t4, t5), f)
        if plan.rank == 6:
            # B P = I at full rank: the demand is what f makes (to rounding), no need to form B f
            return AllocationResult(tuple(f), (t0, t1, t2, t3, t4, t5), _NONE_SATURATED, 1.0, True)
        return self._result((t0, t1, t2, t3, t4, t5), f, 1.0)

    def _plan(self, failed: Any) -> _Plan:
        key = failed if type(failed) is frozenset else frozenset(failed)
        plan = self._plans.get(key)
        if plan is None:
            for i in key:
                if type(i) is not int or not 0 <= i < self._n:
                    raise ValueError(
                        f"failed thruster indices must be ints in 0..{self._n - 1}, got {sorted(key, key=repr)}"
                    )
            plan = _Plan(self._b_array, self._lower, self._upper, self._weights, key)
            self._plans[key] = plan
        return plan

    def _result(self, tau: tuple[float, ...], f: list[float], scale: float) -> AllocationResult:
        achieved = tuple([sum(map(mul, row, f)) for row in self._b])
        abs_tol = self._abs_tol
        rel_tol = self._rel_tol
        saturated = tuple([abs(a - t) > abs_tol + rel_tol * abs(t) for a, t in zip(achieved, tau)])
        if saturated == _NONE_SATURATED:
            return AllocationResult(tuple(f), achieved, _NONE_SATURATED, scale, True)
        return AllocationResult(tuple(f), achieved, saturated, scale, False)

    def _allocate_saturated(self, plan: _Plan, tau: tuple[float, ...], f_fast: list[float]) -> AllocationResult:
        # Work with tau / max|tau_j| so that no product overflows, whatever the demand.
        tau_max = max(abs(t) for t in tau)
        unit = np.array(tau) / tau_max
        f0_unit = plan.pinv_active @ unit
        alpha = tau_max
        z = plan.null_space_correction(tau_max * f0_unit) if all(math.isfinite(v) for v in f_fast) else None
        if z is None:
            x, z_vertex = plan.grow(np.zeros(len(plan.active)), [f0_unit], [tau_max])
            if x[0] < tau_max * (1.0 - _FEASIBLE_RTOL):
                # beyond reach: components a billionth of the largest are rounding, not demand, and left in
                # they would tilt the direction the LP keeps
                snapped = np.where(np.abs(unit) > _NEGLIGIBLE, unit, 0.0)
                if self._priorities and plan.rank == 6:
                    return self._prioritised(plan, tau, snapped, tau_max)
                if not np.array_equal(snapped, unit):
                    unit = snapped
                    f0_unit = plan.pinv_active @ unit
                    x, z_vertex = plan.grow(np.zeros(len(plan.active)), [f0_unit], [tau_max])
            alpha_max = x[0]
            if alpha_max >= tau_max * (1.0 - _FEASIBLE_RTOL):
                # feasible after all: the z that make tau are (nearly) a single point, which NNLS can miss
                z = z_vertex
            else:
                alpha = alpha_max
                z = plan.null_space_correction(alpha * f0_unit)
                if z is None:
                    alpha = alpha_max * (1.0 - 1e-9)  # a little inside, where the z polytope is not a point
                    z = plan.null_space_correction(alpha * f0_unit)
                if z is None:
                    # (alpha, z_vertex alpha / alpha_max) lies between (0, 0) and the LP optimum: feasible
                    z = z_vertex * (alpha / alpha_max) if alpha_max > 0.0 else np.zeros(plan.null.shape[1])
        f_active = np.clip(alpha * f0_unit + plan.null @ z, plan.lower_active, plan.upper_active)
        if self._fill_order and alpha < tau_max and plan.rank == 6:
            f_active = self._fill(plan, unit, tau_max, alpha / tau_max, f_active)
        f = [0.0] * self._n
        for i, value in zip(plan.active, f_active.tolist()):
            f[i] = value
        return self._result(tau, f, 1.0 if alpha == tau_max else alpha / tau_max)

    def _prioritised(
        self, plan: _Plan, tau: tuple[float, ...], tau_unit: np.ndarray, tau_max: float
    ) -> AllocationResult:
        """Step 5 of the module docstring: each group raised in turn from zero thrust, the ones before it held."""
        f_active = np.zeros(len(plan.active))
        levels = [0.0] * 6
        for group in self._priorities:
            demand = np.zeros(6)
            demand[list(group)] = tau_unit[list(group)]
            if not demand.any():
                for j in group:
                    levels[j] = 1.0
                continue
            column = plan.pinv_active @ demand  # B column = this group's demand
            x, dz = plan.grow(f_active, [column], [tau_max])
            if x[0] > 0.0:
                f_active = np.clip(f_active + x[0] * column + plan.null @ dz, plan.lower_active, plan.upper_active)
            for j in group:
                levels[j] = min(x[0] / tau_max, 1.0)
        f_active = self._least_thrust(plan, np.array(levels) * tau_unit, tau_max, f_active)
        f = [0.0] * self._n
        for i, value in zip(plan.active, f_active.tolist()):
            f[i] = value
        demanded = [levels[j] for j in range(6) if tau[j] != 0.0]
        return self._result(tau, f, min(demanded) if demanded else 1.0)

    @staticmethod
    def _least_thrust(plan: _Plan, tau_unit: np.ndarray, tau_max: float, f_active: np.ndarray) -> np.ndarray:
        """The least-norm thrust for tau_unit * tau_max, unless that is numerically a single point (then f_active)."""
        for shrink in (1.0, 1.0 - 1e-9):
            f_base = plan.pinv_active @ (tau_unit * (tau_max * shrink))
            z = plan.null_space_correction(f_base)
            if z is not None:
                return np.clip(f_base + plan.null @ z, plan.lower_active, plan.upper_active)
        return f_active

    def _fill(
        self, plan: _Plan, tau_unit: np.ndarray, tau_max: float, scale: float, f_active: np.ndarray
    ) -> np.ndarray:
        """Raise the fraction beta_j of each axis's demand made, one axis at a time in fill_order.

        Every axis starts at beta_j = scale; each in turn rises as far as the
        limits allow (one LP) with the other axes held where they are, so the
        wrench turns only towards the axes the caller ranked first.
        Returns thrusts for tau_achieved_j = beta_j tau_j, least-norm where possible.
        """
        levels = [scale] * 6
        for j in self._fill_order:
            if tau_unit[j] == 0.0:
                continue
            column = plan.pinv_active[:, j] * tau_unit[j]  # B column = tau_unit_j e_j
            x, dz = plan.grow(f_active, [column], [(1.0 - levels[j]) * tau_max])
            if x[0] > 0.0:
                f_active = f_active + x[0] * column + plan.null @ dz
                f_active = np.clip(f_active, plan.lower_active, plan.upper_active)
                levels[j] = min(levels[j] + x[0] / tau_max, 1.0)
        return self._least_thrust(plan, np.array(levels) * tau_unit, tau_max, f_active)


def _limits(values: Sequence[float], n: int, name: str) -> tuple[float, ...]:
    if len(values) != n:
        raise ValueError(f"need one {name} per thruster ({n}), got {len(values)}")
    out = tuple(float(v) for v in values)
    for i, v in enumerate(out):
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} of thruster {i} must be a finite magnitude >= 0 N, got {v}")
    return out


def _check_finite(tau: Sequence[float]) -> None:
    for j, name in enumerate("XYZKMN"):
        if not math.isfinite(tau[j]):
            raise ValueError(
                f"tau[{j}] ({name}) must be finite, got {tau[j]}: the controller produced NaN or inf"
            )


def _simplex_max(rows: list[list[float]], rhs: list[float], cost: list[float]) -> list[float]:
    """max cost . x s.t. rows x <= rhs, x >= 0, for rhs >= 0 (x = 0 feasible).

    A condensed (Tucker) tableau over the nonbasic variables with Bland's rule:
    deterministic and free of cycling. Labels 0..n-1 are x, n.. the slacks.
    """
    n_var = len(cost)
    t = [list(row) for row in rows]
    b = list(rhs)
    c = list(cost)
    nonbasic = list(range(n_var))
    basic = list(range(n_var, n_var + len(t)))
    for _ in range(50 * (n_var + len(t))):
        s = -1
        for j in range(n_var):
            if c[j] > _SIMPLEX_EPS and (s < 0 or nonbasic[j] < nonbasic[s]):
                s = j
        if s < 0:
            break
        r = -1
        best = math.inf
        for i, row in enumerate(t):
            if row[s] > _SIMPLEX_EPS:
                ratio = b[i] / row[s]
                if ratio < best - _SIMPLEX_EPS or (ratio <= best + _SIMPLEX_EPS and basic[i] < basic[r]):
                    r = i
                    best = ratio
        if r < 0:
            break
        pivot = t[r][s]
        new_row = [v / pivot for v in t[r]]
        new_row[s] = 1.0 / pivot
        b_r = b[r] / pivot
        for i, row in enumerate(t):
            if i == r:
                continue
            factor = row[s]
            if factor != 0.0:
                for j in range(n_var):
                    row[j] -= factor * new_row[j]
                row[s] = -factor / pivot
                b[i] = max(b[i] - factor * b_r, 0.0)
        t[r] = new_row
        b[r] = b_r
        c_s = c[s]
        for j in range(n_var):
            c[j] -= c_s * new_row[j]
        c[s] = -c_s / pivot
        nonbasic[s], basic[r] = basic[r], nonbasic[s]
    x = [0.0] * n_var
    for i, label in enumerate(basic):
        if label < n_var:
            x[label] = b[i]
    return x
