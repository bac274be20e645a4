"""Properties of the adaptive law (eq. 44-46): Lyapunov decrease, freeze, projection."""

import dataclasses
import math

import numpy as np
import pytest
from closed_loop import Reference, continuous_rk4_step, coupled_model, flown, law_inputs, paper_model
from hypothesis import given, settings
from hypothesis import strategies as st

from uuv_autopilot.gnc.adaptation import AdaptiveLaw, AdaptiveState, DeadZone
from uuv_autopilot.gnc.attitude import from_axis_angle
from uuv_autopilot.gnc.control import TrackingGains, TrackingLaw
from uuv_autopilot.gnc.dynamics import make_derivative, make_rk4
from uuv_autopilot.gnc.regressor import ALL_GROUPS, ParameterGroup, Regressor

settings.register_profile("adaptation", deadline=None, max_examples=40)
settings.load_profile("adaptation")

NO_CURRENT = (0.0, 0.0, 0.0)
GROUP_CHOICES = [
    ALL_GROUPS,
    (ParameterGroup.INERTIA,),
    (ParameterGroup.LINEAR_DAMPING, ParameterGroup.QUADRATIC_DAMPING),
    (ParameterGroup.RESTORING, ParameterGroup.QUADRATIC_DAMPING),
]


def random_case(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    q_d = rng.normal(size=4)
    q_d /= np.linalg.norm(q_d)
    state = tuple(rng.normal(size=3)) + tuple(q) + tuple(rng.normal(size=6) * 0.5)
    des = dict(x_d_m=tuple(rng.normal(size=3)), x_d_dot_ms=tuple(rng.normal(size=3)),
               x_d_ddot_ms2=tuple(rng.normal(size=3)), q_d=tuple(q_d),
               omega_d_rads=tuple(rng.normal(size=3)), omega_d_dot_rads2=tuple(rng.normal(size=3)))
    return state, des


@pytest.mark.parametrize("groups", GROUP_CHOICES, ids=lambda c: "+".join(g.name for g in c))
@given(seed=st.integers(0, 2**31 - 1))
def test_adaptive_tau_with_true_theta_is_the_model_based_law(groups, seed):
    rng = np.random.default_rng(seed)
    model = coupled_model()
    law = TrackingLaw(model, TrackingGains(k_d=(3.0, 2.0, 1.0, 1.5, 0.5, 2.5)))
    adaptive = AdaptiveLaw(Regressor(model, groups), (0.02,) * Regressor(model, groups).n)
    state, des = random_case(rng)
    kw = dict(position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    ref = law.virtual_reference(**kw)
    st_true = adaptive.initial_state(adaptive.regressor.true_theta(model))
    out = adaptive.evaluate(st_true, q=state[3:7], nu=state[7:13], ref=ref)
    np.testing.assert_allclose(out.tau, flown(law, **kw).tau, rtol=1e-12, atol=1e-9)


def adaptive_derivative(law, adaptive, plant, ref):
    f = make_derivative(plant)

    def deriv(x, t):
        s13 = x[:13]
        r = law.virtual_reference(**law_inputs(s13, ref, t))
        out = adaptive.evaluate(AdaptiveState(tuple(x[13:])), q=s13[3:7], nu=s13[7:13], ref=r)
        return tuple(f(tuple(s13), out.tau, NO_CURRENT)) + out.theta_hat_dot

    return deriv


@pytest.mark.parametrize("groups", [ALL_GROUPS, (ParameterGroup.INERTIA, ParameterGroup.RESTORING)],
                         ids=["all", "inertia+restoring"])
def test_lyapunov_45_never_increases_in_continuous_time(groups):
    # GIVEN the true plant, theta^(0) = 0 and a moving reference
    plant = coupled_model()
    law = TrackingLaw(plant, TrackingGains())
    reg = Regressor(plant, groups)  # the nominal model supplies only the unselected (exact) parameters
    adaptive = AdaptiveLaw(reg, (0.02,) * reg.n)
    ref = Reference()
    x = list((0.5, -0.5, 0.3) + from_axis_angle((1.0, 0.0, 1.0), 1.0) + (0.2, 0.0, -0.1, 0.3, 0.0, 0.1)) + [0.0] * reg.n
    f = adaptive_derivative(law, adaptive, plant, ref)

    def v45_and_rate(x, t):
        r = law.virtual_reference(**law_inputs(x[:13], ref, t))
        v = adaptive.lyapunov(AdaptiveState(tuple(x[13:])), s=r.s, true_model=plant)
        s = np.array(r.s)
        d = np.array(plant.d_lin) + np.array(plant.d_quad) * np.abs(x[7:13])
        return v, -(s @ (np.array(law.gains.k_d) @ s) + s @ (d * s))

    h, t = 0.005, 0.0
    v_prev, _ = v45_and_rate(x, t)
    v_first = v_prev
    for _ in range(600):
        v0, r0 = v45_and_rate(x, t)
        _, rm = v45_and_rate(continuous_rk4_step(f, x, t, 0.5 * h), t + 0.5 * h)
        x = continuous_rk4_step(f, x, t, h)
        t += h
        v1, r1 = v45_and_rate(x, t)
        # THEN V of eq. (45) decreases at the rate -s^T (K_d + D) s
        assert v1 <= v0 + 1e-9 * v_first
        assert v1 - v0 == pytest.approx(h / 6.0 * (r0 + 4.0 * rm + r1), rel=1e-3, abs=1e-7 * v_first)
    assert v1 < v_first


def test_freeze_keeps_theta_and_still_gives_tau():
    rng = np.random.default_rng(4)
    model = paper_model()
    law = TrackingLaw(model)
    reg = Regressor(model, ALL_GROUPS)
    adaptive = AdaptiveLaw(reg, (0.02,) * reg.n)
    state, des = random_case(rng)
    ref = law.virtual_reference(position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    st0 = adaptive.initial_state(np.linspace(1.0, reg.n, reg.n))
    out, st1 = adaptive.update(st0, q=state[3:7], nu=state[7:13], ref=ref, dt_s=0.1, freeze=True)
    assert st1 == st0 and out.frozen and out.theta_hat_dot == (0.0,) * reg.n
    live, st2 = adaptive.update(st0, q=state[3:7], nu=state[7:13], ref=ref, dt_s=0.1)
    assert out.tau == live.tau  # tau uses theta^ either way
    assert not live.frozen and st2 != st0


@given(seed=st.integers(0, 2**31 - 1))
def test_update_is_an_euler_step_of_minus_gamma_inverse_phi_t_s(seed):
    rng = np.random.default_rng(seed)
    model = coupled_model()
    law = TrackingLaw(model)
    reg = Regressor(model, ALL_GROUPS)
    a = rng.normal(size=(reg.n, reg.n))
    gamma = a @ a.T + reg.n * np.eye(reg.n)
    adaptive = AdaptiveLaw(reg, gamma.tolist())
    state, des = random_case(rng)
    ref = law.virtual_reference(position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    st0 = adaptive.initial_state(rng.normal(size=reg.n))
    out, st1 = adaptive.update(st0, q=state[3:7], nu=state[7:13], ref=ref, dt_s=0.05)
    phi_t_s = np.array(reg.matrix(state[3:7], state[7:13], ref.nu_r, ref.nu_r_dot)).T @ ref.s
    rate = -np.linalg.solve(gamma, phi_t_s)
    np.testing.assert_allclose(out.theta_hat_dot, rate, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(st1.theta_hat, np.array(st0.theta_hat) + 0.05 * rate, rtol=1e-12, atol=1e-12)


def test_projection_holds_parameters_at_their_bounds():
    model = paper_model()
    law = TrackingLaw(model)
    reg = Regressor(model, ALL_GROUPS)
    # inertias >= 10, damping >= 0, restoring and disturbance free
    lower = (10.0,) * 6 + (0.0,) * 12 + (-1e4,) * 10
    adaptive = AdaptiveLaw(reg, (0.02,) * reg.n, lower_bounds=lower, upper_bounds=(1e4,) * reg.n)
    # theta^(0) = 0 is projected onto the bounds
    st0 = adaptive.initial_state()
    assert st0.theta_hat[:6] == (10.0,) * 6 and st0.theta_hat[6:] == (0.0,) * 22
    step = make_rk4(model)
    ref = Reference()
    x = (1.0, -1.0, 0.5) + from_axis_angle((0.0, 1.0, 0.0), 2.0) + (0.0,) * 6
    st, t, held_seen = st0, 0.0, False
    for _ in range(300):
        r = law.virtual_reference(**law_inputs(x, ref, t))
        out, st = adaptive.update(st, q=x[3:7], nu=x[7:13], ref=r, dt_s=0.05)
        held_seen |= out.at_bound
        assert all(lo <= v <= 1e4 for lo, v in zip(lower, st.theta_hat))
        x = step(x, out.tau, 0.05)
        t += 0.05
    assert held_seen
    assert min(st.theta_hat[:6]) >= 10.0


def test_projection_of_the_derivative_only_blocks_outward_motion():
    reg = Regressor(paper_model(), (ParameterGroup.LINEAR_DAMPING,))
    adaptive = AdaptiveLaw(reg, (1.0,) * 6, lower_bounds=(0.0,) * 6)
    ref = type("Ref", (), dict(nu_r=(1.0, -1.0, 0.0, 0.0, 0.0, 0.0), nu_r_dot=(0.0,) * 6,
                               s=(1.0, 1.0, 0.0, 0.0, 0.0, 0.0), kd_s=(0.0,) * 6))()
    # Phi^T s = [1, -1, 0...]: parameter 0 wants to decrease (blocked at 0), parameter 1 to increase
    out = adaptive.evaluate(AdaptiveState((0.0,) * 6), q=(1.0, 0.0, 0.0, 0.0), nu=(0.0,) * 6, ref=ref)
    assert out.theta_hat_dot[0] == 0.0 and out.theta_hat_dot[1] == 1.0 and out.at_bound


def test_adaptive_errors_shrink_on_a_periodic_reference():
    # GIVEN the paper's vehicle, Gamma = 0.02 I, theta^(0) = 0, 0.1 s sample time, a sinusoidal
    # reference and 18 parameters (the section-4 square waves are in test_paper.py)
    plant = paper_model()
    law = TrackingLaw(plant)
    reg = Regressor(plant, (ParameterGroup.INERTIA, ParameterGroup.LINEAR_DAMPING,
                            ParameterGroup.QUADRATIC_DAMPING))
    adaptive = AdaptiveLaw(reg, (0.02,) * reg.n)
    step = make_rk4(plant)
    ref = Reference(amp_m=(2.0, 2.0, 2.0), freq=(0.31, 0.31, 0.31), wa=0.31, wb=0.0, b1=0.0)
    x = (0.0, 0.0, 0.0) + ref.attitude(0.0)[0] + (0.0,) * 6
    st, t, errs = adaptive.initial_state(), 0.0, []
    for _ in range(1200):
        r = law.virtual_reference(**law_inputs(x, ref, t))
        out, st = adaptive.update(st, q=x[3:7], nu=x[7:13], ref=r, dt_s=0.1)
        errs.append(np.linalg.norm(r.e[:3]) + r.error_angle_rad)
        x = step(x, out.tau, 0.1)
        t += 0.1
    first, last = max(errs[:200]), max(errs[-200:])
    # THEN the error of the last 20 s is far below that of the first 20 s
    assert last < 0.2 * first
    assert all(math.isfinite(v) for v in st.theta_hat)


def test_adaptive_law_rejects_bad_configuration():
    reg = Regressor(paper_model(), (ParameterGroup.RESTORING,))
    with pytest.raises(ValueError, match="4 diagonal entries or an 4x4"):
        AdaptiveLaw(reg, (1.0, 1.0))
    with pytest.raises(ValueError, match="> 0"):
        AdaptiveLaw(reg, (1.0, 0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="positive definite"):
        AdaptiveLaw(reg, (-np.eye(4)).tolist())
    with pytest.raises(ValueError, match="diagonal Gamma"):
        AdaptiveLaw(reg, (2.0 * np.eye(4)).tolist(), lower_bounds=(0.0,) * 4)
    with pytest.raises(ValueError, match="<= its upper"):
        AdaptiveLaw(reg, (1.0,) * 4, lower_bounds=(1.0,) * 4, upper_bounds=(0.0,) * 4)
    with pytest.raises(ValueError, match="4 entries"):
        AdaptiveLaw(reg, (1.0,) * 4).initial_state((0.0,) * 3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        AdaptiveState((1.0,)).theta_hat = (2.0,)


def _inputs(seed, groups=ALL_GROUPS):
    rng = np.random.default_rng(seed)
    model = coupled_model()
    law = TrackingLaw(model)
    reg = Regressor(model, groups)
    state, des = random_case(rng)
    ref = law.virtual_reference(position_m=state[0:3], q=state[3:7], nu=state[7:13], **des)
    return rng, model, reg, state, ref


def test_the_dead_zone_stops_adaptation_inside_it_and_scales_it_continuously_outside():
    zone = DeadZone(0.05, 0.02)
    assert zone.factor((0.03, 0.0, 0.0, 0.0, 0.01, 0.0)) == 0.0
    on_edge = zone.factor((0.05, 0.0, 0.0, 0.0, 0.0, 0.0))
    just_out = zone.factor((0.0500001, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert on_edge == 0.0 and 0.0 < just_out < 1e-5  # no jump at the edge
    assert zone.factor((5.0, 0.0, 0.0, 0.0, 0.0, 0.0)) == pytest.approx(0.99)
    _, _, reg, state, ref = _inputs(7)
    law = AdaptiveLaw(reg, (0.02,) * reg.n, dead_zone=DeadZone(1e3, 1e3))  # every s of the case is inside
    st0 = law.initial_state(reg.true_theta(coupled_model()))
    out, st1 = law.update(st0, q=state[3:7], nu=state[7:13], ref=ref, dt_s=0.1)
    assert st1 == st0 and out.theta_hat_dot == (0.0,) * reg.n


@given(seed=st.integers(0, 2**31 - 1))
def test_leakage_adds_minus_sigma_times_the_distance_from_the_nominal(seed):
    rng, model, reg, state, ref = _inputs(seed)
    nominal = reg.true_theta(model)
    plain = AdaptiveLaw(reg, (0.02,) * reg.n)
    leaky = AdaptiveLaw(reg, (0.02,) * reg.n, leakage_per_s=0.3, theta_ref=nominal)
    theta = AdaptiveState(tuple(np.array(nominal) + rng.normal(size=reg.n)))
    a = plain.evaluate(theta, q=state[3:7], nu=state[7:13], ref=ref)
    b = leaky.evaluate(theta, q=state[3:7], nu=state[7:13], ref=ref)
    expected = np.array(a.theta_hat_dot) - 0.3 * (np.array(theta.theta_hat) - np.array(nominal))
    np.testing.assert_allclose(b.theta_hat_dot, expected, rtol=1e-12, atol=1e-12)


@given(seed=st.integers(0, 2**31 - 1))
def test_the_projected_euler_step_is_the_derivative_step_clamped_to_the_box(seed):
    rng, model, reg, state, ref = _inputs(seed)
    nominal = np.array(reg.true_theta(model))
    lower, upper = nominal - 0.5, nominal + 0.5
    law = AdaptiveLaw(reg, tuple(rng.uniform(1e-3, 1e-1, reg.n)), lower_bounds=lower, upper_bounds=upper,
                      dead_zone=DeadZone(0.01, 0.01))
    st0 = law.initial_state(nominal + rng.uniform(-0.5, 0.5, reg.n))
    out, st1 = law.update(st0, q=state[3:7], nu=state[7:13], ref=ref, dt_s=0.05)
    rate = law.evaluate(st0, q=state[3:7], nu=state[7:13], ref=ref).theta_hat_dot
    np.testing.assert_allclose(st1.theta_hat, np.clip(np.array(st0.theta_hat) + 0.05 * np.array(rate), lower, upper),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out.theta_hat_dot, (np.array(st1.theta_hat) - st0.theta_hat) / 0.05, atol=1e-9)


def test_leakage_needs_the_nominal_it_pulls_toward():
    reg = Regressor(paper_model(), (ParameterGroup.INERTIA,))
    with pytest.raises(ValueError, match="theta_ref"):
        AdaptiveLaw(reg, (1.0,) * 6, leakage_per_s=0.1)
    with pytest.raises(ValueError, match="dead-zone"):
        DeadZone(0.0, 0.1)
