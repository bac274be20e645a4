"""Properties of the 6-DOF model of eq. (9)-(11), checked against explicit numpy algebra."""

import math

import numpy as np
import pytest
from closed_loop import paper_model
from hypothesis import given, settings
from hypothesis import strategies as st

from uuv_autopilot.gnc.attitude import rotation_matrix
from uuv_autopilot.gnc.model import Model

settings.register_profile("model", deadline=None, max_examples=100)
settings.load_profile("model")

vec6 = st.tuples(*[st.floats(-3.0, 3.0, allow_nan=False)] * 6)
seeds = st.integers(0, 2**31 - 1)


def coupled_model(seed: int) -> Model:
    """A random symmetric positive-definite M with off-diagonal blocks, offset CG and CB."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(6, 6))
    m = a @ a.T + 6.0 * np.eye(6)
    return Model(
        M=m.tolist(),
        d_lin=tuple(rng.uniform(0.0, 50.0, 6)),
        d_quad=tuple(rng.uniform(0.0, 50.0, 6)),
        W=float(rng.uniform(100.0, 200.0)),
        B=float(rng.uniform(100.0, 200.0)),
        r_g=tuple(rng.uniform(-0.1, 0.1, 3)),
        r_b=tuple(rng.uniform(-0.1, 0.1, 3)),
    )


def random_unit_quaternion(rng) -> tuple:
    q = rng.normal(size=4)
    return tuple(q / np.linalg.norm(q))


def skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def restoring_reference(model: Model, q) -> np.ndarray:
    k = np.array(rotation_matrix(q)).T @ [0.0, 0.0, 1.0]
    f_g = model.W * k  # weight acts down (+z NED) at r_g
    f_b = -model.B * k  # buoyancy acts up at r_b
    force = f_g + f_b
    moment = np.cross(model.r_g, f_g) + np.cross(model.r_b, f_b)
    return -np.concatenate([force, moment])


@given(vec6, seeds)
def test_coriolis_is_skew_symmetric_with_and_without_coupling(nu, seed):
    for model in (paper_model(), coupled_model(seed)):
        c = np.array(model.coriolis_matrix(nu))
        np.testing.assert_allclose(c, -c.T, atol=1e-12)


@given(vec6, seeds)
def test_coriolis_matrix_is_eq_11(nu, seed):
    model = coupled_model(seed)
    m = np.array(model.M)
    a = m[:3, :3] @ nu[:3] + m[:3, 3:] @ nu[3:]
    b = m[3:, :3] @ nu[:3] + m[3:, 3:] @ nu[3:]
    ref = np.block([[np.zeros((3, 3)), -skew(a)], [-skew(a), -skew(b)]])
    np.testing.assert_allclose(model.coriolis_matrix(nu), ref, atol=1e-12)


@given(vec6, vec6, seeds)
def test_coriolis_times_equals_matrix_product(nu, x, seed):
    model = coupled_model(seed)
    ref = np.array(model.coriolis_matrix(nu)) @ x
    np.testing.assert_allclose(model.coriolis_times(nu, x), ref, atol=1e-9)


@given(vec6, seeds)
def test_coriolis_does_no_work(nu, seed):
    model = coupled_model(seed)
    assert abs(np.dot(nu, model.coriolis_times(nu, nu))) < 1e-8


@given(vec6, vec6)
def test_damping_is_strictly_positive(nu, y):
    model = paper_model()
    if np.linalg.norm(y) < 1e-6:
        return
    assert np.dot(y, model.damping_times(nu, y)) > 0.0


@given(seeds)
def test_restoring_matches_weight_and_buoyancy_at_their_centres(seed):
    rng = np.random.default_rng(seed)
    model = coupled_model(seed)
    q = random_unit_quaternion(rng)
    np.testing.assert_allclose(model.restoring(q), restoring_reference(model, q), atol=1e-12)


def test_restoring_moment_rights_a_bottom_heavy_vehicle():
    # GIVEN centre of gravity 5 cm below the centre of buoyancy (z down)
    model = Model(
        M=np.eye(6).tolist(), d_lin=(0.0,) * 6, d_quad=(0.0,) * 6,
        W=100.0, B=100.0, r_g=(0.0, 0.0, 0.05), r_b=(0.0, 0.0, 0.0),
    )
    # WHEN rolled by +0.3 rad and pitched by +0.2 rad
    roll = (math.cos(0.15), math.sin(0.15), 0.0, 0.0)
    pitch = (math.cos(0.1), 0.0, math.sin(0.1), 0.0)
    # THEN g(q) (which sits on the left of eq. 9) pushes the angle back: g_K > 0, g_M > 0
    assert model.restoring(roll)[3] == pytest.approx(100.0 * 0.05 * math.sin(0.3))
    assert model.restoring(pitch)[4] == pytest.approx(100.0 * 0.05 * math.sin(0.2))
    assert model.restoring((1.0, 0.0, 0.0, 0.0)) == pytest.approx((0.0,) * 6)


@given(vec6, vec6, vec6, seeds)
def test_inverse_dynamics_is_sum_of_model_terms(nu, nu_r, nu_r_dot, seed):
    rng = np.random.default_rng(seed)
    model = coupled_model(seed)
    q = random_unit_quaternion(rng)
    ref = (
        np.array(model.M) @ nu_r_dot
        + np.array(model.coriolis_matrix(nu)) @ nu_r
        + (np.array(model.d_lin) + np.array(model.d_quad) * np.abs(nu)) * nu_r
        + restoring_reference(model, q)
    )
    np.testing.assert_allclose(model.inverse_dynamics(q, nu, nu_r, nu_r_dot), ref, atol=1e-9)


@given(vec6, vec6, seeds)
def test_acceleration_solves_eq_9(nu, tau, seed):
    rng = np.random.default_rng(seed)
    model = coupled_model(seed)
    q = random_unit_quaternion(rng)
    nu_dot = model.acceleration(q, nu, tau)
    # M nu_dot + C nu + D nu + g = tau  <=>  inverse_dynamics(q, nu, nu, nu_dot) = tau
    np.testing.assert_allclose(model.inverse_dynamics(q, nu, nu, nu_dot), tau, atol=1e-9)


@given(seeds)
def test_m_inv_is_inverse_of_m(seed):
    model = coupled_model(seed)
    np.testing.assert_allclose(np.array(model.M_inv) @ np.array(model.M), np.eye(6), atol=1e-10)


@given(vec6, seeds, st.booleans())
def test_inverse_mass_times_undoes_mass_times(x, seed, diagonal):
    model = coupled_model(seed)
    if diagonal:  # the diagonal fast path, as for both shipped vehicles
        model = Model(M=np.diag(np.diag(model.M)).tolist(), d_lin=model.d_lin, d_quad=model.d_quad,
                      W=model.W, B=model.B, r_g=model.r_g, r_b=model.r_b)
    np.testing.assert_allclose(model.inverse_mass_times(model.mass_times(x)), x, atol=1e-9)
    np.testing.assert_allclose(model.inverse_mass_times(x), np.array(model.M_inv) @ x, atol=1e-12)


@given(vec6, seeds)
def test_kinetic_energy_is_half_nu_m_nu(nu, seed):
    model = coupled_model(seed)
    assert model.kinetic_energy(nu) == pytest.approx(0.5 * np.dot(nu, np.array(model.M) @ nu), abs=1e-9)


def test_m_inv_of_a_singular_m_says_what_is_wrong():
    model = Model(
        M=np.zeros((6, 6)).tolist(), d_lin=(0.0,) * 6, d_quad=(0.0,) * 6,
        W=0.0, B=0.0, r_g=(0.0, 0.0, 0.0), r_b=(0.0, 0.0, 0.0),
    )
    with pytest.raises(ValueError, match="positive definite"):
        _ = model.M_inv
    with pytest.raises(ValueError, match="positive definite"):
        model.inverse_mass_times((1.0,) * 6)


def test_model_rejects_wrong_shapes():
    with pytest.raises(ValueError, match="6x6"):
        Model(M=np.eye(5).tolist(), d_lin=(0.0,) * 6, d_quad=(0.0,) * 6,
              W=0.0, B=0.0, r_g=(0.0, 0.0, 0.0), r_b=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="6 elements"):
        Model(M=np.eye(6).tolist(), d_lin=(0.0,) * 5, d_quad=(0.0,) * 6,
              W=0.0, B=0.0, r_g=(0.0, 0.0, 0.0), r_b=(0.0, 0.0, 0.0))
