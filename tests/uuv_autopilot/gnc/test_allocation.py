"""Properties of the effectiveness matrix and the thrust allocator.

Fixture: a BlueROV2 Heavy-like layout (4 horizontal thrusters at 45 degrees
at the corners, 4 vertical ones) with the asymmetric limits of a T200 at
16 V (51.5 N forward, 40.2 N reverse); scipy's linprog is the oracle for the
largest achievable scale of an infeasible wrench.
"""

import math
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from uuv_autopilot.gnc.allocation import AllocationResult, Allocator
from uuv_autopilot.gnc.effectiveness import effectiveness_matrix, wrench
from uuv_autopilot.vehicles import load_vehicle, shipped_vehicles

C45 = math.sqrt(0.5)
POSITIONS_M = (
    (0.156, 0.111, 0.085),
    (0.156, -0.111, 0.085),
    (-0.156, 0.111, 0.085),
    (-0.156, -0.111, 0.085),
    (0.120, 0.218, 0.0),
    (0.120, -0.218, 0.0),
    (-0.120, 0.218, 0.0),
    (-0.120, -0.218, 0.0),
)
DIRECTIONS = (
    (C45, -C45, 0.0),
    (C45, C45, 0.0),
    (-C45, -C45, 0.0),
    (-C45, C45, 0.0),
    (0.0, 0.0, -1.0),
    (0.0, 0.0, 1.0),
    (0.0, 0.0, 1.0),
    (0.0, 0.0, -1.0),
)
VERTICAL = frozenset({4, 5, 6, 7})
FORWARD_N = 51.5
REVERSE_N = 40.2

# name -> (max_forward_n, max_reverse_n, weights)
CONFIGS = {
    "asymmetric": ([FORWARD_N] * 8, [REVERSE_N] * 8, None),
    "weighted": ([FORWARD_N] * 8, [REVERSE_N] * 8, [1.0, 2.0, 0.5, 1.0, 3.0, 1.0, 1.0, 0.7]),
    # one thruster that cannot reverse, and uneven strengths
    "mixed": (
        [51.5, 30.0, 51.5, 45.0, 60.0, 51.5, 20.0, 51.5],
        [40.2, 0.0, 40.2, 30.0, 40.2, 10.0, 40.2, 40.2],
        None,
    ),
}
ALLOCATORS = {
    name: Allocator.from_geometry(POSITIONS_M, DIRECTIONS, forward, reverse, weights=weights)
    for name, (forward, reverse, weights) in CONFIGS.items()
}
ASYMMETRIC = ALLOCATORS["asymmetric"]
WEIGHTED = ALLOCATORS["weighted"]


def limits(name, failed=frozenset()):
    """(lower, upper) thrust per thruster of configuration name, 0 for failed ones."""
    forward, reverse, _ = CONFIGS[name]
    lo = np.array([0.0 if i in failed else -r for i, r in enumerate(reverse)])
    hi = np.array([0.0 if i in failed else f for i, f in enumerate(forward)])
    return lo, hi


def assert_within_limits(result, lo, hi):
    f = np.array(result.thrust_n)
    assert np.all(f <= hi) and np.all(f >= lo), f"thrust {f} outside [{lo}, {hi}]"


def assert_consistent(allocator, result, tol=1e-9):
    """tau_achieved is what the thrusts make, and the flags match it."""
    b = np.array(allocator.effectiveness)
    np.testing.assert_allclose(b @ np.array(result.thrust_n), result.tau_achieved, atol=tol)
    assert all(math.isfinite(v) for v in result.thrust_n + result.tau_achieved + (result.scale,))
    assert 0.0 <= result.scale <= 1.0
    assert result.feasible == (not any(result.saturated_axes))


unit = st.floats(0.0, 1.0)
allocator_names = st.sampled_from(sorted(ALLOCATORS))


@st.composite
def thrusts_within_limits(draw, name, failed=frozenset()):
    lo, hi = limits(name, failed)
    return np.array([lo[i] + draw(unit) * (hi[i] - lo[i]) for i in range(len(lo))])


@st.composite
def directions6(draw):
    d = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(6)])
    assume(np.linalg.norm(d) > 0.1)
    return d / np.linalg.norm(d)


def largest_scale(name, tau, failed=frozenset(), cap=1.0):
    """max alpha in [0, cap] with B f = alpha tau within limits, by scipy's HiGHS LP.

    The LP runs on the unit direction of tau, so HiGHS's absolute tolerances do not
    swallow the tiny scales of huge demands.
    """
    b = np.array(ALLOCATORS[name].effectiveness)
    lo, hi = limits(name, failed)
    magnitude = np.linalg.norm(tau)
    cost = np.zeros(1 + b.shape[1])
    cost[0] = -1.0
    res = linprog(
        cost,
        A_eq=np.hstack([-np.asarray(tau)[:, None] / magnitude, b]),
        b_eq=np.zeros(6),
        bounds=[(0.0, None)] + list(zip(lo, hi)),
        method="highs",
    )
    assert res.status == 0
    return min(res.x[0] / magnitude, math.inf if cap is None else cap)


# ---------------------------------------------------------------- geometry


@settings(deadline=None, max_examples=100)
@given(
    st.lists(st.tuples(*[st.floats(-2.0, 2.0)] * 3), min_size=1, max_size=10),
    st.data(),
)
def test_effectiveness_columns_are_unit_force_and_its_moment_about_the_origin(positions, data):
    direction = st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda d: np.linalg.norm(d) > 1e-3)
    directions = [data.draw(direction) for _ in positions]
    b = np.array(effectiveness_matrix(positions, directions))
    assert b.shape == (6, len(positions))
    for i, (r, d) in enumerate(zip(positions, directions)):
        d_unit = np.array(d) / np.linalg.norm(d)
        np.testing.assert_allclose(b[:3, i], d_unit, atol=1e-12)
        np.testing.assert_allclose(b[3:, i], np.cross(r, d_unit), atol=1e-12)


@settings(deadline=None, max_examples=100)
@given(st.data())
def test_wrench_is_the_sum_of_thruster_forces_and_their_moments(data):
    f = data.draw(thrusts_within_limits("asymmetric"))
    expected = np.zeros(6)
    for r, d, fi in zip(POSITIONS_M, DIRECTIONS, f):
        force = fi * np.array(d)
        expected += np.concatenate([force, np.cross(r, force)])
    np.testing.assert_allclose(wrench(ASYMMETRIC.effectiveness, f), expected, atol=1e-12)


def test_bluerov_layout_has_full_rank_and_two_null_directions():
    assert ASYMMETRIC.rank() == 6
    b = np.array(ASYMMETRIC.effectiveness)
    assert b.shape[1] - np.linalg.matrix_rank(b) == 2


def test_zero_direction_and_mismatched_geometry_are_rejected():
    with pytest.raises(ValueError, match="direction of thruster 1 is zero"):
        effectiveness_matrix([(0, 0, 0), (1, 0, 0)], [(1, 0, 0), (0, 0, 0)])
    with pytest.raises(ValueError, match="one direction per thruster"):
        effectiveness_matrix([(0, 0, 0)], [])
    with pytest.raises(ValueError, match="must be finite"):
        effectiveness_matrix([(0, math.nan, 0)], [(1, 0, 0)])


# ---------------------------------------------------------------- feasible wrenches


@settings(deadline=None, max_examples=300)
@given(allocator_names, st.data())
def test_any_feasible_wrench_is_reproduced_exactly_within_limits(name, data):
    allocator = ALLOCATORS[name]
    lo, hi = limits(name)
    f = data.draw(thrusts_within_limits(name))
    tau = np.array(allocator.effectiveness) @ f
    result = allocator.allocate(tuple(tau))
    assert_within_limits(result, lo, hi)
    np.testing.assert_allclose(np.array(allocator.effectiveness) @ np.array(result.thrust_n), tau, atol=1e-9)
    assert result.feasible and result.scale == 1.0 and result.saturated_axes == (False,) * 6
    assert_consistent(allocator, result)


def test_a_wrench_on_the_edge_of_reach_keeps_its_smallest_components():
    # every thruster at a limit but one a hair inside: the moments it makes are 1e-10 of the heave
    # force, real demand that the snapping of rounding in beyond-reach demands must not remove
    allocator = ALLOCATORS["asymmetric"]
    f = np.array([-40.2, -40.2, -40.2, -40.2, -40.19999991, 51.5, 51.5, -40.2])
    tau = np.array(allocator.effectiveness) @ f
    result = allocator.allocate(tuple(tau))
    np.testing.assert_allclose(np.array(allocator.effectiveness) @ np.array(result.thrust_n), tau, atol=1e-9)
    assert result.feasible


def null_space_only_wrench(name, seed):
    """A wrench that thrusts within limits make but whose least-norm solution P tau exceeds a limit."""
    b = np.array(ALLOCATORS[name].effectiveness)
    lo, hi = limits(name)
    rng = np.random.default_rng(seed)
    pinv = np.linalg.pinv(b)
    while True:
        tau = b @ rng.uniform(lo, hi)
        f0 = pinv @ tau
        if np.any(f0 > hi) or np.any(f0 < lo):
            return tau


@pytest.mark.parametrize("seed", range(5))
def test_wrench_feasible_only_through_the_null_space_is_reproduced(seed):
    tau = null_space_only_wrench("asymmetric", seed)
    lo, hi = limits("asymmetric")
    f0 = np.linalg.pinv(np.array(ASYMMETRIC.effectiveness)) @ tau
    assert np.any(f0 > hi) or np.any(f0 < lo)  # the least-norm solution alone would not do
    result = ASYMMETRIC.allocate(tuple(tau))
    assert result.feasible and result.scale == 1.0
    assert_within_limits(result, lo, hi)
    np.testing.assert_allclose(result.tau_achieved, tau, atol=1e-9)
    assert_consistent(ASYMMETRIC, result)


def weighted_null_basis(allocator, weights):
    b = np.array(allocator.effectiveness)
    active = list(range(b.shape[1]))
    _, s, vt = np.linalg.svd(b[:, active] / np.sqrt(weights[active]))
    null = np.zeros((b.shape[1], len(active) - int(np.sum(s > 1e-10 * s[0]))))
    null[active] = vt[len(active) - null.shape[1] :].T / np.sqrt(weights[active])[:, None]
    return null


@settings(deadline=None, max_examples=200)
@given(st.data())
def test_thrust_within_limits_has_least_weighted_norm_of_all_feasible_thrusts(data):
    # |f|_W may not fall along any feasible null-space direction (a convex problem: local = global)
    weights = np.array([1.0, 2.0, 0.5, 1.0, 3.0, 1.0, 1.0, 0.7])
    lo, hi = limits("weighted")
    tau = np.array(WEIGHTED.effectiveness) @ data.draw(thrusts_within_limits("weighted"))
    f = np.array(WEIGHTED.allocate(tuple(tau)).thrust_n)
    null = weighted_null_basis(WEIGHTED, weights)
    norm = f @ (weights * f)
    for angle in np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False):
        for step in (1e-3, 1e-1, 1.0):
            g = f + step * (null @ np.array([np.cos(angle), np.sin(angle)]))
            if np.all(g <= hi) and np.all(g >= lo):
                assert g @ (weights * g) >= norm - 1e-9


# ---------------------------------------------------------------- infeasible wrenches


@settings(deadline=None, max_examples=200, suppress_health_check=[HealthCheck.filter_too_much])
@given(allocator_names, directions6(), st.floats(1.0, 1e6))
def test_infeasible_wrench_keeps_its_direction_within_limits_and_flags_every_demanded_axis(
    name, direction, excess
):
    allocator = ALLOCATORS[name]
    lo, hi = limits(name)
    alpha_unit = largest_scale(name, direction, cap=None)  # largest feasible multiple of the unit direction
    tau = direction * alpha_unit * (1.0 + 1e-3) * excess
    result = allocator.allocate(tuple(tau))
    assert_within_limits(result, lo, hi)
    assert_consistent(allocator, result, tol=1e-9 * np.max(np.abs(tau)) + 1e-9)
    np.testing.assert_allclose(result.tau_achieved, result.scale * tau, rtol=1e-7, atol=1e-7)
    assert not result.feasible
    assert result.saturated_axes == tuple(bool(abs(t) * (1 - result.scale) > 1e-6 + 1e-6 * abs(t)) for t in tau)
    assert result.scale == pytest.approx(largest_scale(name, tau), rel=1e-7)


def test_saturated_surge_uses_the_vertical_thrusters_only_for_the_least_norm_pitch_trim():
    # Pure X beyond reach: the horizontal thrusters at z = 0.085 m also make a pitch moment, which
    # the vertical ones cancel; they must do it with least thrust, not fight along their own null
    # direction as an arbitrary LP vertex would.
    result = ASYMMETRIC.allocate((1000.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert not result.feasible and result.saturated_axes == (True, False, False, False, False, False)
    b = np.array(ASYMMETRIC.effectiveness)
    f = np.array(result.thrust_n)
    vertical = sorted(VERTICAL)
    assert result.scale == pytest.approx(largest_scale("asymmetric", (1000.0, 0, 0, 0, 0, 0)), rel=1e-9)
    least = np.linalg.pinv(b[:, vertical]) @ (np.array(result.tau_achieved) - b[:, :4] @ f[:4])
    np.testing.assert_allclose(f[vertical], least, atol=1e-7)


FILL_ORDER = (2, 3, 4, 5, 0, 1)  # depth and attitude before surge and sway
FILLING = Allocator.from_geometry(
    POSITIONS_M, DIRECTIONS, [FORWARD_N] * 8, [REVERSE_N] * 8, fill_order=FILL_ORDER
)


def test_filling_makes_the_heave_demand_that_saturated_surge_would_scale_down():
    tau = (1000.0, 0.0, 50.0, 0.0, 0.0, 0.0)
    scaled = ASYMMETRIC.allocate(tau)
    filled = FILLING.allocate(tau)
    assert scaled.saturated_axes == (True, False, True, False, False, False)
    assert filled.saturated_axes == (True, False, False, False, False, False)
    assert filled.tau_achieved[2] == pytest.approx(50.0, abs=1e-7)
    assert filled.tau_achieved[0] == pytest.approx(scaled.tau_achieved[0], rel=1e-9)
    assert filled.scale == scaled.scale


def most_of_axis(tau, j, levels):
    """max beta_j in [0, 1] with B f = beta o tau within limits and beta_i = levels[i] for i != j (HiGHS)."""
    b = np.array(ASYMMETRIC.effectiveness)
    lo, hi = limits("asymmetric")
    cost = np.zeros(6 + 8)
    cost[j] = -1.0
    bounds = [(0.0, 1.0) if i == j else (levels[i], levels[i]) for i in range(6)] + list(zip(lo, hi))
    res = linprog(cost, A_eq=np.hstack([-np.diag(tau), b]), b_eq=np.zeros(6), bounds=bounds, method="highs")
    assert res.status == 0
    return res.x[j]


# every axis demanded, so that every fraction beta_j is defined
everywhere_demanded = st.lists(
    st.tuples(st.sampled_from((-1.0, 1.0)), st.floats(0.05, 1.0)).map(lambda sm: sm[0] * sm[1]), min_size=6, max_size=6
)


@settings(deadline=None, max_examples=40)
@given(everywhere_demanded, st.floats(100.0, 3000.0))
def test_filling_raises_each_axis_in_order_as_far_as_the_limits_allow(direction, magnitude):
    tau = np.array(direction) / np.linalg.norm(direction) * magnitude
    scaled = ASYMMETRIC.allocate(tuple(tau))
    assume(not scaled.feasible)
    result = FILLING.allocate(tuple(tau))
    assert_within_limits(result, *limits("asymmetric"))
    assert_consistent(FILLING, result, tol=1e-7)
    assert result.scale == scaled.scale
    levels = np.array(result.tau_achieved) / tau
    assert np.all(levels >= scaled.scale - 1e-7) and np.all(levels <= 1.0 + 1e-7)
    # oracle: the same sequence of one-axis LPs, by HiGHS
    expected = [scaled.scale] * 6
    for j in FILL_ORDER:
        expected[j] = max(most_of_axis(tau, j, expected), scaled.scale)
    np.testing.assert_allclose(levels, expected, atol=1e-6)


def test_fill_order_must_name_distinct_axes():
    with pytest.raises(ValueError, match="fill_order must list distinct tau axes"):
        Allocator.from_geometry(POSITIONS_M, DIRECTIONS, [FORWARD_N] * 8, [REVERSE_N] * 8, fill_order=(2, 2))


def test_zero_wrench_gives_zero_thrust():
    result = ASYMMETRIC.allocate((0.0,) * 6)
    assert result == AllocationResult((0.0,) * 8, (0.0,) * 6, (False,) * 6, 1.0, True)


# ---------------------------------------------------------------- failures and rank deficiency


@settings(deadline=None, max_examples=200)
@given(allocator_names, st.sampled_from(range(8)), st.data())
def test_failed_thruster_gets_no_thrust_and_the_rest_reproduce_what_they_can_make(name, failed_index, data):
    allocator = ALLOCATORS[name]
    failed = frozenset({failed_index})
    lo, hi = limits(name, failed)
    f = data.draw(thrusts_within_limits(name, failed))
    tau = np.array(allocator.effectiveness) @ f
    result = allocator.allocate(tuple(tau), failed)
    assert result.thrust_n[failed_index] == 0.0
    assert_within_limits(result, lo, hi)
    assert result.feasible
    np.testing.assert_allclose(result.tau_achieved, tau, atol=1e-9)
    assert_consistent(allocator, result)


@settings(deadline=None, max_examples=100)
@given(directions6(), st.floats(1.0, 1e4))
def test_failed_thruster_infeasible_wrench_scales_to_the_best_the_rest_can_do(direction, magnitude):
    failed = frozenset({2})
    tau = direction * magnitude
    result = ASYMMETRIC.allocate(tuple(tau), failed)
    assert result.thrust_n[2] == 0.0
    assert_within_limits(result, *limits("asymmetric", failed))
    assert result.scale == pytest.approx(largest_scale("asymmetric", tau, failed), rel=1e-7, abs=1e-9)
    np.testing.assert_allclose(result.tau_achieved, result.scale * tau, rtol=1e-7, atol=1e-7)


def test_losing_every_vertical_thruster_flags_heave_but_not_the_undemanded_axes():
    assert ASYMMETRIC.rank(VERTICAL) == 3
    result = ASYMMETRIC.allocate((0.0, 0.0, 30.0, 0.0, 0.0, 0.0), VERTICAL)
    assert result.saturated_axes == (False, False, True, False, False, False)
    assert not result.feasible
    np.testing.assert_allclose(result.thrust_n, np.zeros(8), atol=1e-12)
    # yaw alone is still made by the horizontal thrusters
    yaw = ASYMMETRIC.allocate((0.0, 0.0, 0.0, 0.0, 0.0, 5.0), VERTICAL)
    assert yaw.feasible and yaw.tau_achieved == pytest.approx((0.0, 0.0, 0.0, 0.0, 0.0, 5.0), abs=1e-9)


@settings(deadline=None, max_examples=150)
@given(directions6(), st.floats(1e-3, 1e4), st.sets(st.sampled_from(range(8)), min_size=3, max_size=6))
def test_rank_deficient_allocation_flags_the_axes_it_cannot_produce(direction, magnitude, failed):
    failed = frozenset(failed)
    b = np.array(ASYMMETRIC.effectiveness)
    active = [i for i in range(8) if i not in failed]
    tau = direction * magnitude
    producible = b[:, active] @ np.linalg.pinv(b[:, active]) @ tau  # projection on range(B)
    result = ASYMMETRIC.allocate(tuple(tau), failed)
    assert ASYMMETRIC.rank(failed) == np.linalg.matrix_rank(b[:, active])
    assert all(result.thrust_n[i] == 0.0 for i in failed)
    assert_within_limits(result, *limits("asymmetric", failed))
    assert_consistent(ASYMMETRIC, result)
    np.testing.assert_allclose(result.tau_achieved, result.scale * producible, atol=1e-7 * magnitude + 1e-9)
    for j in range(6):
        gap = abs(result.scale * producible[j] - tau[j])
        tol = 1e-6 + 1e-6 * abs(tau[j])  # the allocator's default abs_tol and rel_tol
        if gap > 2.0 * tol:
            assert result.saturated_axes[j]
        elif gap < 0.5 * tol:
            assert not result.saturated_axes[j]


def test_with_every_thruster_failed_nothing_is_made_and_every_demanded_axis_is_flagged():
    everything = frozenset(range(8))
    assert ASYMMETRIC.rank(everything) == 0
    result = ASYMMETRIC.allocate((10.0, 0.0, -5.0, 0.0, 1.0, 0.0), everything)
    assert result.thrust_n == (0.0,) * 8 and result.tau_achieved == (0.0,) * 6
    assert result.saturated_axes == (True, False, True, False, True, False) and not result.feasible


def test_failed_set_given_as_set_or_tuple_matches_the_frozenset_result():
    tau = (20.0, -10.0, 15.0, 1.0, -0.5, 2.0)
    expected = ASYMMETRIC.allocate(tau, frozenset({1, 6}))
    assert ASYMMETRIC.allocate(tau, {1, 6}) == expected
    assert ASYMMETRIC.allocate(tau, (6, 1)) == expected


def test_bad_failed_index_is_rejected():
    with pytest.raises(ValueError, match="failed thruster indices must be ints in 0..7"):
        ASYMMETRIC.allocate((0.0,) * 6, frozenset({8}))


# ---------------------------------------------------------------- robustness


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("axis", [0, 5])
def test_nan_or_inf_demand_raises_a_clear_value_error(bad, axis):
    tau = [1.0] * 6
    tau[axis] = bad
    with pytest.raises(ValueError, match=rf"tau\[{axis}\] \(\w\) must be finite"):
        ASYMMETRIC.allocate(tau)


def test_demand_of_the_wrong_length_raises():
    with pytest.raises(ValueError, match="tau must be 6 numbers"):
        ASYMMETRIC.allocate((1.0, 2.0, 3.0))


@settings(deadline=None, max_examples=200)
@given(allocator_names, st.lists(st.floats(-1e300, 1e300), min_size=6, max_size=6))
def test_any_finite_demand_gives_finite_thrust_within_limits(name, tau):
    allocator = ALLOCATORS[name]
    result = allocator.allocate(tau)
    assert_within_limits(result, *limits(name))
    assert all(math.isfinite(v) for v in result.thrust_n + result.tau_achieved + (result.scale,))
    assert 0.0 <= result.scale <= 1.0


BIG = sys.float_info.max


@pytest.mark.parametrize(
    "tau", [(BIG,) * 6, (BIG, -BIG, BIG, -BIG, BIG, -BIG), (BIG, 0.0, 0.0, 0.0, 0.0, 0.0), (5e-324,) * 6]
)
@pytest.mark.parametrize("allocator", [ASYMMETRIC, FILLING], ids=["scaled", "filled"])
def test_demands_at_the_ends_of_the_float_range_stay_finite_and_get_at_least_their_scale(tau, allocator):
    result = allocator.allocate(tau)
    assert_within_limits(result, *limits("asymmetric"))
    assert all(math.isfinite(v) for v in result.thrust_n + result.tau_achieved + (result.scale,))
    achieved, demanded = np.array(result.tau_achieved), np.array(tau)
    if allocator is ASYMMETRIC:
        np.testing.assert_allclose(achieved, result.scale * demanded, atol=1e-6)
    else:  # filling may only add, towards the demand
        assert np.all(achieved * np.sign(demanded) >= result.scale * np.abs(demanded) - 1e-6)
        assert np.all(achieved[demanded == 0.0] == pytest.approx(0.0, abs=1e-9))


def test_allocation_is_deterministic_across_calls_and_instances():
    again = Allocator.from_geometry(POSITIONS_M, DIRECTIONS, [FORWARD_N] * 8, [REVERSE_N] * 8)
    for seed in range(3):
        tau = tuple(np.random.default_rng(seed).normal(size=6) * 200.0)
        assert ASYMMETRIC.allocate(tau) == ASYMMETRIC.allocate(tau) == again.allocate(tau)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"max_reverse_n": [-1.0] * 8}, "max_reverse_n of thruster 0 must be a finite magnitude >= 0 N"),
        ({"max_forward_n": [51.5] * 7}, "need one max_forward_n per thruster"),
        ({"max_forward_n": [0.0] * 8, "max_reverse_n": [0.0] * 8}, "thruster 0 has max_forward_n = max_reverse_n = 0"),
        ({"weights": [1.0] * 7 + [0.0]}, "weights must be finite and > 0"),
    ],
)
def test_bad_configuration_is_rejected_with_the_field_named(kwargs, message):
    args = {"max_forward_n": [FORWARD_N] * 8, "max_reverse_n": [REVERSE_N] * 8} | kwargs
    with pytest.raises(ValueError, match=message):
        Allocator.from_geometry(POSITIONS_M, DIRECTIONS, args.pop("max_forward_n"), args.pop("max_reverse_n"), **args)


def test_from_vehicle_reads_only_the_thruster_geometry_and_limits():
    thrusters = tuple(
        SimpleNamespace(position_m=r, direction=d, max_forward_n=FORWARD_N, max_reverse_n=REVERSE_N)
        for r, d in zip(POSITIONS_M, DIRECTIONS)
    )
    allocator = Allocator.from_vehicle(SimpleNamespace(thrusters=thrusters))
    assert allocator.effectiveness == ASYMMETRIC.effectiveness
    tau = (300.0, 0.0, 100.0, 0.0, 0.0, 10.0)
    assert allocator.allocate(tau) == ASYMMETRIC.allocate(tau)


@pytest.mark.parametrize("vehicle_name", shipped_vehicles())
def test_shipped_vehicles_give_full_rank_allocators_whose_columns_match_the_vehicle_geometry(vehicle_name):
    vehicle = load_vehicle(vehicle_name)
    allocator = Allocator.from_vehicle(vehicle)
    assert allocator.rank() == 6
    b = np.array(allocator.effectiveness)
    np.testing.assert_allclose(b.T, [t.wrench_per_newton for t in vehicle.thrusters], atol=1e-12)
    rng = np.random.default_rng(7)
    lo = np.array([-t.max_reverse_n for t in vehicle.thrusters])
    hi = np.array([t.max_forward_n for t in vehicle.thrusters])
    for _ in range(20):
        tau = b @ rng.uniform(lo, hi)
        result = allocator.allocate(tuple(tau))
        assert result.feasible
        np.testing.assert_allclose(result.tau_achieved, tau, atol=1e-9)
        assert_within_limits(result, lo, hi)


ATTITUDE_FIRST = ((3, 4, 5), (2,), (0, 1))


def test_attitude_first_keeps_the_whole_moment_when_the_forces_cannot_all_be_made():
    # GIVEN a surge and sway far beyond the thrusters and a moment they can make
    plain = ALLOCATORS["asymmetric"]
    first = plain.with_priorities(ATTITUDE_FIRST)
    tau = (400.0, 300.0, 20.0, 3.0, -2.0, 6.0)
    # THEN the direction-keeping allocator scales the moment down with the forces, attitude-first does not
    kept = plain.allocate(tau)
    assert kept.saturated_axes[3] and kept.tau_achieved[5] < 0.5 * tau[5]
    result = first.allocate(tau)
    np.testing.assert_allclose(result.tau_achieved[2:], tau[2:], rtol=1e-6, atol=1e-6)
    assert result.saturated_axes == (True, True, False, False, False, False)
    # the horizontal forces keep their direction and get as much as is left
    assert result.tau_achieved[0] / result.tau_achieved[1] == pytest.approx(tau[0] / tau[1], rel=1e-6)
    assert result.tau_achieved[0] > kept.tau_achieved[0]
    assert_within_limits(result, -np.array([REVERSE_N] * 8), np.array([FORWARD_N] * 8))


@given(st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8))
def test_priorities_change_nothing_while_the_demand_is_feasible(fractions):
    plain = ALLOCATORS["asymmetric"]
    first = plain.with_priorities(ATTITUDE_FIRST)
    f = np.array(fractions) * 0.9 * np.where(np.array(fractions) > 0, FORWARD_N, REVERSE_N)
    tau = tuple(np.array(plain.effectiveness) @ f)
    a, b = plain.allocate(tau), first.allocate(tau)
    assert b.feasible
    np.testing.assert_allclose(b.thrust_n, a.thrust_n, rtol=1e-9, atol=1e-9)


def test_a_moment_beyond_the_thrusters_keeps_its_direction_and_gives_up_nothing_to_heave():
    # GIVEN roll and pitch beyond what the vertical thrusters make, with heave (the same thrusters) and surge
    first = ALLOCATORS["asymmetric"].with_priorities(ATTITUDE_FIRST)
    tau = (50.0, 0.0, 30.0, 200.0, 100.0, 0.0)
    result = first.allocate(tau)
    # THEN the moment is as large as the thrusters make it in its own direction (heave takes nothing from it),
    # and surge, on the horizontal thrusters the moment does not use, is made in full
    alone = ALLOCATORS["asymmetric"].allocate((0.0, 0.0, 0.0, 200.0, 100.0, 0.0))
    k, m = result.tau_achieved[3], result.tau_achieved[4]
    assert k / m == pytest.approx(2.0, rel=1e-6) and k == pytest.approx(alone.tau_achieved[3], rel=1e-6) and k < 200.0
    assert result.tau_achieved[0] == pytest.approx(50.0, rel=1e-9)


@pytest.mark.parametrize("priorities", [((0, 0),), ((0,), (0, 1)), ((6,),), ((),)])
def test_bad_priorities_are_refused(priorities):
    with pytest.raises(ValueError, match="priorities"):
        ALLOCATORS["asymmetric"].with_priorities(priorities)
