"""Phi theta + y_known reproduces the model exactly, for every choice of parameter groups (eq. 44)."""

import dataclasses
import itertools

import numpy as np
import pytest
from closed_loop import coupled_model, paper_model
from hypothesis import given, settings
from hypothesis import strategies as st

from uuv_autopilot.gnc.regressor import ALL_GROUPS, ParameterGroup, Regressor

settings.register_profile("regressor", deadline=None, max_examples=40)
settings.load_profile("regressor")

COMBINATIONS = [c for r in range(1, 5) for c in itertools.combinations(ALL_GROUPS, r)]
seeds = st.integers(0, 2**31 - 1)
# coupled M (known inertia always present) and a diagonal, heavy, bottom-heavy vehicle
MODELS = (coupled_model(), dataclasses.replace(paper_model(), W=1830.0, r_g=(0.01, 0.0, 0.05)))


def random_inputs(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return tuple(q), tuple(rng.normal(size=6)), tuple(rng.normal(size=6)), tuple(rng.normal(size=6))


@pytest.mark.parametrize("groups", COMBINATIONS, ids=lambda c: "+".join(g.name for g in c))
@given(seed=seeds)
def test_phi_theta_plus_known_term_equals_the_model(groups, seed):
    rng = np.random.default_rng(seed)
    q, nu, nu_r, nu_r_dot = random_inputs(rng)
    for model in MODELS:
        reg = Regressor(model, groups)
        theta = reg.true_theta(model)
        expected = model.inverse_dynamics(q, nu, nu_r, nu_r_dot)
        got = np.array(reg.phi_theta(q, nu, nu_r, nu_r_dot, theta)) + reg.known_term(q, nu, nu_r, nu_r_dot)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9)
        phi = np.array(reg.matrix(q, nu, nu_r, nu_r_dot))
        assert phi.shape == (6, reg.n)
        np.testing.assert_allclose(phi @ theta + reg.known_term(q, nu, nu_r, nu_r_dot), expected,
                                   rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("groups", COMBINATIONS, ids=lambda c: "+".join(g.name for g in c))
@given(seed=seeds)
def test_fast_products_match_the_explicit_matrix(groups, seed):
    rng = np.random.default_rng(seed)
    reg = Regressor(coupled_model(), groups)
    q, nu, nu_r, nu_r_dot = random_inputs(rng)
    theta = rng.normal(size=reg.n) * 100.0
    s = rng.normal(size=6)
    phi = np.array(reg.matrix(q, nu, nu_r, nu_r_dot))
    y, g = reg.products(q, nu, nu_r, nu_r_dot, tuple(theta), tuple(s))
    np.testing.assert_allclose(y, phi @ theta, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(g, phi.T @ s, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(reg.phi_t_s(q, nu, nu_r, nu_r_dot, tuple(s)), phi.T @ s, atol=1e-12)


@given(seed=seeds)
def test_regressor_is_linear_in_theta_for_varied_models(seed):
    # the same Phi reproduces two different vehicles once their own theta is used
    rng = np.random.default_rng(seed)
    a, b = paper_model(), coupled_model()
    reg_a, reg_b = Regressor(a, ALL_GROUPS), Regressor(b, ALL_GROUPS)
    q, nu, nu_r, nu_r_dot = random_inputs(rng)
    phi = np.array(reg_a.matrix(q, nu, nu_r, nu_r_dot))
    np.testing.assert_allclose(phi @ reg_b.true_theta(b) + reg_b.known_term(q, nu, nu_r, nu_r_dot),
                               b.inverse_dynamics(q, nu, nu_r, nu_r_dot), rtol=1e-12, atol=1e-9)


def test_known_term_is_zero_when_everything_is_estimated_on_a_diagonal_vehicle():
    reg = Regressor(paper_model(), ALL_GROUPS)
    rng = np.random.default_rng(0)
    assert reg.known_term(*random_inputs(rng)) == (0.0,) * 6


def test_known_term_keeps_off_diagonal_inertia():
    reg = Regressor(coupled_model(), ALL_GROUPS)
    rng = np.random.default_rng(1)
    assert np.abs(reg.known_term(*random_inputs(rng))).max() > 0.1


def test_names_true_theta_and_group_order():
    model = coupled_model()
    reg = Regressor(model, [ParameterGroup.RESTORING, ParameterGroup.INERTIA])  # any order given
    assert reg.groups == (ParameterGroup.INERTIA, ParameterGroup.RESTORING)
    assert reg.n == 10 and len(reg.names) == 10
    assert reg.names[:2] == ("m_u", "m_v") and reg.names[6] == "w_minus_b_n"
    theta = reg.true_theta(model)
    assert theta[:6] == tuple(model.M[i][i] for i in range(6))
    assert theta[6] == pytest.approx(model.W - model.B)
    np.testing.assert_allclose(theta[7:], model.W * np.array(model.r_g) - model.B * np.array(model.r_b))
    assert Regressor(model, ALL_GROUPS).n == 28


def test_regressor_rejects_bad_selections():
    with pytest.raises(ValueError, match="at least one"):
        Regressor(paper_model(), [])
    with pytest.raises(ValueError, match="ParameterGroup"):
        Regressor(paper_model(), ["inertia"])
    with pytest.raises(ValueError, match="Model"):
        Regressor(None, ALL_GROUPS)


def test_the_disturbance_is_a_ned_force_and_a_body_moment_acting_on_the_vehicle():
    # GIVEN theta of the disturbance group: a force fixed in NED and a moment fixed in the body
    from uuv_autopilot.gnc.attitude import from_axis_angle, rotate_inverse

    model = paper_model()
    reg = Regressor(model, (ParameterGroup.DISTURBANCE,))
    q = from_axis_angle((0.3, -0.5, 0.8), 1.1)
    theta = (3.0, -2.0, 5.0, 0.4, -0.7, 0.2)
    zero = (0.0,) * 6
    # THEN Phi theta is what the thrusters must make less: -[R^T f_w ; m_w]
    y = reg.phi_theta(q, zero, zero, zero, theta)
    np.testing.assert_allclose(y[:3], -np.array(rotate_inverse(q, theta[:3])), atol=1e-12)
    np.testing.assert_allclose(y[3:], -np.array(theta[3:]), atol=1e-12)
    assert reg.true_theta(model) == (0.0,) * 6 and reg.names[0] == "f_dist_n"
