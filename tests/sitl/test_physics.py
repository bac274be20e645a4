"""The pure plant: energy, equilibria, surface, sea floor, current, faults, model error, noise."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from plant_test_vehicles import vehicle
from scipy.spatial.transform import Rotation

from sitl.physics import (
    REST_STATE,
    Failure,
    NoiseSigmas,
    Plant,
    PlantConfig,
    PlantParameters,
    StateNoise,
    floating_depth,
    perturb_model,
    submerged_fraction,
)

H = 0.0025
S = 1.0 / math.sqrt(2.0)


def plant(v=None, **config):
    v = v if v is not None else vehicle()
    return Plant(PlantParameters.from_vehicle(v), v.thrusters, PlantConfig(**config))


def at(depth_m, q=(1.0, 0.0, 0.0, 0.0), nu=(0.0,) * 6):
    return (0.0, 0.0, depth_m) + tuple(q) + tuple(nu)


def coupled_mass_vehicle(**kw):
    """A vehicle whose M has off-diagonal coupling (from perturb_model's congruence)."""
    v = vehicle(r_g_m=(0.0, 0.0, 0.0), **kw)
    p = PlantParameters.from_vehicle(v)
    m = p.model
    coupling = [[0.0] * 6 for _ in range(6)]
    coupling[0][4] = coupling[4][0] = 0.4
    coupling[1][3] = coupling[3][1] = -0.3
    coupling[2][5] = coupling[5][2] = 0.2
    M = tuple(tuple(m.M[i][j] + coupling[i][j] for j in range(6)) for i in range(6))
    return v, M


def down_velocity(s):
    """NED down component of the velocity: third row of R(q) times v."""
    r = Rotation.from_quat(s[3:7], scalar_first=True).as_matrix()
    return float(r[2] @ np.array(s[7:10]))


def test_kinetic_energy_is_constant_without_damping_thrust_or_restoring_moments():
    v, M = coupled_mass_vehicle(d_lin=(0.0,) * 6, d_quad=(0.0,) * 6)
    p = plant(v)
    from uuv_autopilot.gnc.model import Model

    m = p.params.model
    model = Model(M=M, d_lin=m.d_lin, d_quad=m.d_quad, W=m.W, B=m.B, r_g=(0.0, 0.0, 0.0), r_b=(0.0, 0.0, 0.0))
    p = Plant(PlantParameters(model, p.params.thrust_gains, p.params.hull_height_m), v.thrusters)
    p.reset(at(20.0, nu=(0.5, -0.3, 0.2, 0.8, -0.6, 1.1)))
    e0 = model.kinetic_energy(p.state[7:])
    for _ in range(4 * 400):
        p.step()
    # RK4 at h = 2.5 ms: the global error is O(h^4); 1e-7 relative is orders above it
    assert model.kinetic_energy(p.state[7:]) == pytest.approx(e0, rel=1e-7)


def test_kinetic_energy_never_increases_with_damping():
    v = vehicle(r_g_m=(0.0, 0.0, 0.0))
    p = plant(v)
    p.reset(at(20.0, q=(0.9, 0.3, -0.2, 0.1), nu=(1.0, -0.8, 0.5, 1.5, -1.0, 2.0)))
    model = p.params.model
    last = model.kinetic_energy(p.state[7:])
    for _ in range(2000):
        p.step()
        e = model.kinetic_energy(p.state[7:])
        assert e <= last * (1.0 + 1e-12)
        last = e
    assert last < 1e-3 * model.kinetic_energy((1.0, -0.8, 0.5, 1.5, -1.0, 2.0))


def test_neutrally_buoyant_vehicle_at_rest_stays_exactly_at_rest():
    p = plant()
    start = at(5.0)
    p.reset(start)
    for _ in range(4000):
        p.step()
    assert p.state == start


def test_constant_surge_thrust_settles_where_thrust_balances_damping():
    v = vehicle()
    p = plant(v)
    p.reset(at(10.0))
    u_cmd = 0.6
    p.bank.set_commands([u_cmd] * 4 + [0.0] * 4)
    x_force = 4.0 * S * v.thrusters[0].curve.thrust_from_command(u_cmd)
    dl, dq = v.linear_damping[0], v.quadratic_damping[0]
    # X = (d_lin + d_quad |u|) u  ->  u* = (-d_lin + sqrt(d_lin^2 + 4 d_quad X)) / (2 d_quad)
    u_star = (-dl + math.sqrt(dl * dl + 4.0 * dq * x_force)) / (2.0 * dq)
    p.advance(30 * 400)
    nu = p.state[7:]
    assert nu[0] == pytest.approx(u_star, rel=1e-9)
    assert max(abs(x) for x in nu[1:]) < 1e-9
    assert p.tau[0] == pytest.approx(x_force, rel=1e-9)


def test_quaternion_norm_stays_one_while_tumbling():
    p = plant(vehicle(d_lin=(0.0,) * 6, d_quad=(0.0,) * 6))
    p.reset(at(30.0, q=(0.5, 0.5, 0.5, 0.5), nu=(0.2, 0.1, -0.1, 3.0, -2.0, 4.0)))
    p.bank.set_commands([0.9, -0.4, 0.3, 0.6, -0.8, 0.2, 0.5, -0.7])
    for _ in range(5000):
        p.step()
        q = p.state[3:7]
        assert abs(math.sqrt(sum(x * x for x in q)) - 1.0) < 1e-14


def test_submerged_fraction_is_smooth_monotonic_and_saturates():
    hull = 0.4
    zs = np.linspace(-0.3, 0.3, 601)
    sigma = np.array([submerged_fraction(z, hull) for z in zs])
    assert sigma[0] == 0.0 and sigma[-1] == 1.0
    assert np.all(np.diff(sigma) >= 0.0)
    slope = np.diff(sigma) / np.diff(zs)
    # C^1: the slope has no jump (it goes to zero at both ends of the hull)
    assert np.max(np.abs(np.diff(slope))) < 0.05
    assert submerged_fraction(0.0, hull) == pytest.approx(0.5)


@pytest.mark.parametrize("ratio", [0.3, 0.5, 0.8, 0.98])
def test_floating_depth_is_where_buoyancy_equals_weight(ratio):
    z = floating_depth(ratio * 100.0, 100.0, 0.25)
    assert submerged_fraction(z, 0.25) == pytest.approx(ratio, rel=1e-12)
    assert -0.125 < z < 0.125


def test_surfaced_vehicle_floats_at_the_expected_draft():
    v = vehicle(weight_n=0.8 * 196.2)
    p = plant(v)
    p.reset(at(1.5))
    shallowest = math.inf
    for _ in range(60 * 400):
        p.step()
        shallowest = min(shallowest, p.state[2])
    z_star = floating_depth(v.weight_n, v.buoyancy_n, v.hull_height_m)
    draft = z_star + 0.5 * v.hull_height_m
    assert p.state[2] == pytest.approx(z_star, abs=1e-6)
    assert draft == pytest.approx(v.hull_height_m * (0.5 - math.sin(math.asin(1.0 - 1.6) / 3.0)))
    # it never flies out of the water
    assert shallowest > -0.5 * v.hull_height_m
    assert max(abs(x) for x in p.state[7:]) < 1e-6


def test_surface_heave_oscillation_gains_no_energy_without_damping():
    v = vehicle(weight_n=0.7 * 196.2, d_lin=(0.0,) * 6, d_quad=(0.0,) * 6)
    p = plant(v)
    z_star = floating_depth(v.weight_n, v.buoyancy_n, v.hull_height_m)
    p.reset(at(z_star + 0.02))
    # one window (2 s) holds more than one heave period (about 1.2 s)
    peaks = []
    for k in range(20 * 400):
        p.step()
        if k % 800 == 0:
            peaks.append(0.0)
        peaks[-1] = max(peaks[-1], p.state[2] - z_star)
    assert max(peaks) < 0.02 * 1.001
    assert min(peaks[1:]) > 0.02 * 0.99


def test_sea_floor_stops_a_heavy_vehicle_and_zeroes_its_descent():
    v = vehicle(weight_n=1.2 * 196.2)
    p = plant(v, floor_depth_m=3.0)
    p.reset(at(2.0, nu=(0.3, 0.0, 0.5, 0.0, 0.0, 0.0)))
    deepest = 0.0
    for _ in range(20 * 400):
        p.step()
        deepest = max(deepest, p.state[2])
    bottom = 3.0 - 0.5 * v.hull_height_m
    assert deepest == bottom and p.state[2] == bottom
    assert abs(down_velocity(p.state)) < 1e-12
    # it can still leave the floor upwards
    p.bank.set_commands([0.0] * 4 + [-1.0, 1.0, 1.0, -1.0])
    p.advance(4 * 400)
    assert p.state[2] < bottom - 0.5


def test_neutral_vehicle_drifts_with_the_water_current():
    current = (0.3, -0.2, 0.0)
    p = plant(current_ned_ms=current)
    p.reset(at(10.0))
    p.advance(40 * 400)
    # the Munk moment may turn it on the way; at rest relative to the water it moves with it
    r = Rotation.from_quat(p.state[3:7], scalar_first=True).as_matrix()
    assert r @ np.array(p.state[7:10]) == pytest.approx(current, abs=1e-6)
    assert p.state[10:] == pytest.approx((0.0,) * 3, abs=1e-6)


def test_thruster_fails_at_its_time_and_stays_failed():
    p = plant(failures=(Failure(index=2, time_s=0.5),))
    p.reset(at(10.0))
    p.bank.set_commands([0.8] * 8)
    p.advance(199)
    assert p.bank.thrust_n[2] > 0.0 and not p.bank.failed[2]
    p.advance(2)
    assert p.bank.failed[2] and p.bank.thrust_n[2] == 0.0
    p.bank.set_command(2, 1.0)
    p.advance(100)
    assert p.bank.thrust_n[2] == 0.0
    p.reset(at(10.0))
    assert not any(p.bank.failed)


def test_failure_index_outside_the_vehicle_is_refused():
    with pytest.raises(ValueError, match="out of range"):
        plant(failures=(Failure(index=8, time_s=1.0),))


def test_model_error_scales_each_parameter_within_bounds_and_is_seeded():
    base = PlantParameters.from_vehicle(vehicle(r_b_m=(0.01, -0.02, -0.03)))
    a = perturb_model(base, 0.3, random.Random(7))
    b = perturb_model(base, 0.3, random.Random(7))
    c = perturb_model(base, 0.3, random.Random(8))
    assert a == b and a != c
    M0, M1 = np.array(base.model.M), np.array(a.model.M)
    ratios = np.diag(M1) / np.diag(M0)
    assert np.all((ratios >= 0.7) & (ratios <= 1.3)) and np.ptp(ratios) > 0.0
    assert np.allclose(M1, M1.T) and np.all(np.linalg.eigvalsh(M1) > 0.0)
    for before, after in ((base.model.d_lin, a.model.d_lin), (base.model.d_quad, a.model.d_quad),
                          (base.model.r_b, a.model.r_b), (base.thrust_gains, a.thrust_gains)):
        for x0, x1 in zip(before, after):
            assert abs(x1) <= 1.3 * abs(x0) + 1e-15 and abs(x1) >= 0.7 * abs(x0) - 1e-15
    assert a.model.W / a.model.B == pytest.approx(base.model.W / base.model.B)
    assert perturb_model(base, 0.0, random.Random(7)) == base


def test_state_noise_is_seeded_and_has_the_given_spread():
    sig = NoiseSigmas(position_m=0.1, attitude_rad=0.01, velocity_ms=0.05, rate_rads=0.02)
    s = at(5.0)
    n1 = StateNoise(sig, random.Random(3))
    n2 = StateNoise(sig, random.Random(3))
    draws = np.array([n1.apply(s) for _ in range(4000)])
    assert np.array_equal(draws, np.array([n2.apply(s) for _ in range(4000)]))
    assert np.std(draws[:, 0]) == pytest.approx(0.1, rel=0.1)
    assert np.std(draws[:, 7]) == pytest.approx(0.05, rel=0.1)
    assert np.std(draws[:, 12]) == pytest.approx(0.02, rel=0.1)
    # attitude: rotation angle ~ 2 |eps|, each axis sigma 0.01
    assert np.std(2.0 * draws[:, 4]) == pytest.approx(0.01, rel=0.1)
    assert np.allclose(np.linalg.norm(draws[:, 3:7], axis=1), 1.0)
    assert StateNoise(NoiseSigmas(), random.Random(3)).apply(s) == s


def test_simulation_time_is_steps_times_h_without_accumulated_rounding():
    p = plant(physics_rate_hz=400.0)
    p.reset(REST_STATE)
    p.advance(400 * 25)
    assert p.time_s == 25.0


def test_bad_state_and_config_are_refused_with_a_reason():
    with pytest.raises(ValueError, match="13 finite"):
        plant().reset((0.0,) * 12)
    with pytest.raises(ValueError, match="quaternion is zero"):
        plant().reset((0.0,) * 13)
    with pytest.raises(ValueError, match="physics rate"):
        PlantConfig(physics_rate_hz=0.0)
    with pytest.raises(ValueError, match="current"):
        PlantConfig(current_ned_ms=(0.0, math.nan, 0.0))
    with pytest.raises(ValueError, match="fraction"):
        perturb_model(PlantParameters.from_vehicle(vehicle()), 1.0, random.Random(0))


@pytest.mark.parametrize("name", ["bluerov2_heavy", "paper"])
def test_tau_is_the_effectiveness_matrix_times_the_mean_thrust(name):
    from uuv_autopilot.gnc.effectiveness import effectiveness_matrix, wrench
    from uuv_autopilot.vehicles import load_vehicle

    v = load_vehicle(name)
    p = Plant(PlantParameters.from_vehicle(v), v.thrusters)
    p.reset(at(10.0))
    rng = np.random.default_rng(4)
    p.bank.set_commands(list(rng.uniform(-1.0, 1.0, len(v.thrusters))))
    p.step()
    b = effectiveness_matrix([t.position_m for t in v.thrusters], [t.direction for t in v.thrusters])
    assert p.tau == pytest.approx(wrench(b, p.bank.mean_thrust_n), rel=1e-12, abs=1e-12)
    assert max(abs(x) for x in p.tau) > 1.0


def test_benchmark_plant_runs_every_thruster_outside_its_deadband():
    from tools.bench import benchmark_plant
    from uuv_autopilot.vehicles import load_vehicle

    p = benchmark_plant(load_vehicle("bluerov2_heavy"))
    assert all(abs(f) > 0.5 for f in p.bank.thrust_n)
    assert p.state[2] > 1.0  # deep: the surface term is not what is timed
