"""The error-state EKF (uuv_autopilot.gnc.estimator): analytic cases, Jacobians, gating, health, consistency."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from nav_runs import consistency_vehicle, fly, nees_runs, true_error
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from sitl.sensors import Dvl, FaultKind, SensorFault, SensorId, TrueMotion
from uuv_autopilot.gnc.attitude import error_angle, from_axis_angle, quat_conj, quat_mul, rotate, rotate_inverse
from uuv_autopilot.gnc.estimator import (
    Aid,
    EkfHealth,
    EstimatorConfig,
    Fusion,
    NavigationFilter,
    depth_model,
    dvl_model,
    gps_model,
    heading_model,
)
from uuv_autopilot.vehicles.sensors import DvlConfig

G = 9.81
FIELD_NED = (24.0, 4.8, 40.0)
DECLINATION = math.atan2(FIELD_NED[1], FIELD_NED[0])
INCLINATION = math.atan2(FIELD_NED[2], math.hypot(FIELD_NED[0], FIELD_NED[1]))
NOISELESS = EstimatorConfig(gyro_noise_density_rads_rthz=0.0, accel_noise_density_ms2_rthz=0.0,
                            gyro_bias_walk_rads_rts=0.0, accel_bias_walk_ms2_rts=0.0)


def aligned(q=(1.0, 0.0, 0.0, 0.0), depth_m=10.0, config=EstimatorConfig(), gps=None) -> NavigationFilter:
    """A filter aligned at rest with ideal readings at attitude q."""
    f = NavigationFilter(config)
    accel = rotate_inverse(q, (0.0, 0.0, -config.gravity_ms2))
    f.update_heading(time_s=0.0, field_ut=rotate_inverse(q, FIELD_NED))
    f.update_depth(time_s=0.0, depth_m=depth_m)
    if gps is not None:
        f.update_gps(time_s=0.0, position_ned_m=gps)
    n = int(config.alignment_s * config.imu_rate_hz) + 1
    for k in range(n):
        f.propagate(time_s=k / config.imu_rate_hz, accel_ms2=accel, gyro_rads=(0.0, 0.0, 0.0))
    assert f.aligned
    return f


def declination(config: EstimatorConfig) -> EstimatorConfig:
    """config with the test field's declination, inclination and horizontal intensity."""
    return dataclasses.replace(config, declination_rad=DECLINATION, inclination_rad=INCLINATION,
                               horizontal_field_ut=math.hypot(FIELD_NED[0], FIELD_NED[1]))


# ----------------------------------------------------------------------------- alignment and propagation


def test_alignment_at_rest_finds_attitude_depth_and_gyro_bias_without_euler_angles():
    q = Rotation.from_rotvec([0.2, -0.3, 2.5]).as_quat(scalar_first=True)
    config = declination(EstimatorConfig())
    f = NavigationFilter(config)
    bias = (0.003, -0.002, 0.001)
    f.update_heading(time_s=0.0, field_ut=rotate_inverse(q, FIELD_NED))
    f.update_depth(time_s=0.0, depth_m=7.0)
    accel = rotate_inverse(q, (0.0, 0.0, -G))
    for k in range(int(config.alignment_s * config.imu_rate_hz) + 1):
        assert f.status().health is EkfHealth.INITIALISING
        f.propagate(time_s=k / config.imu_rate_hz, accel_ms2=accel, gyro_rads=bias)
    assert f.aligned and f.status().health is EkfHealth.HEALTHY
    assert error_angle(quat_mul(quat_conj(f.q), q)) < 1e-9
    assert f.w_b == pytest.approx(bias, abs=1e-15)
    assert f.solution().position_ned_m[2] == pytest.approx(7.0, abs=1e-12)


def test_alignment_starts_again_when_the_vehicle_moves():
    config = EstimatorConfig()
    f = NavigationFilter(config)
    f.update_heading(time_s=0.0, field_ut=FIELD_NED)
    for k in range(int(config.alignment_s * config.imu_rate_hz) + 1):
        f.propagate(time_s=k / config.imu_rate_hz, accel_ms2=(3.0, 0.0, -G), gyro_rads=(0.0, 0.0, 0.0))
    assert not f.aligned  # |f| is 0.45 m/s^2 from g: accelerating
    f2 = NavigationFilter(config)
    f2.update_heading(time_s=0.0, field_ut=FIELD_NED)
    for k in range(int(config.alignment_s * config.imu_rate_hz) + 1):
        f2.propagate(time_s=k / config.imu_rate_hz, accel_ms2=(0.0, 0.0, -G), gyro_rads=(0.0, 0.0, 0.2))
    assert not f2.aligned


def _onset(f, accel, gyro):
    """One reading that starts the motion (its interval, from rest, is a ramp), then the time."""
    f.propagate(time_s=f.time_s + 0.0025, accel_ms2=accel, gyro_rads=gyro)
    return f.time_s


def test_constant_rotation_integrates_to_the_exact_quaternion():
    f = aligned(config=declination(NOISELESS))
    w = (0.3, -0.2, 0.5)
    t0 = _onset(f, rotate_inverse(f.q, (0.0, 0.0, -G)), w)
    q0 = f.q
    for k in range(1, 401):
        f.propagate(time_s=t0 + k / 400.0, accel_ms2=rotate_inverse(f.q, (0.0, 0.0, -G)), gyro_rads=w)
    expected = quat_mul(q0, from_axis_angle(w, math.sqrt(sum(x * x for x in w)) * 1.0))
    assert np.allclose(f.q, expected, atol=1e-12)


def test_constant_specific_force_integrates_to_the_exact_position():
    f = aligned(config=declination(NOISELESS))
    # a level body pointing at the field's azimuth: body x is NED (cos D, sin D)
    t0 = _onset(f, (0.2, -0.1, -G), (0.0, 0.0, 0.0))
    p0, v0 = np.array(f.p), np.array(f.v)
    for k in range(1, 801):
        f.propagate(time_s=t0 + k / 400.0, accel_ms2=(0.2, -0.1, -G), gyro_rads=(0.0, 0.0, 0.0))
    a_n = np.array(rotate(f.q, (0.2, -0.1, 0.0)))
    assert np.allclose(np.array(f.p) - p0, v0 * 2.0 + 0.5 * a_n * 4.0, atol=1e-12)
    assert np.allclose(np.array(f.v) - v0, a_n * 2.0, atol=1e-12)


def test_an_out_of_order_imu_reading_is_skipped_and_counted():
    f = aligned()
    t = f.time_s
    f.propagate(time_s=t, accel_ms2=(0.0, 0.0, -G), gyro_rads=(0.0, 0.0, 0.0))
    assert f.imu_skipped == 1 and f.time_s == t


def test_solution_is_the_body_origin_seen_through_the_imu_lever_arm():
    config = dataclasses.replace(NOISELESS, imu_position_m=(0.2, -0.1, 0.3))
    f = aligned(config=config)
    f.v = [0.5, 0.1, 0.0]
    f._w = (0.0, 0.0, 0.4)
    s = f.solution()
    assert np.allclose(np.array(f.p) - s.position_ned_m, rotate(f.q, (0.2, -0.1, 0.3)))
    # R^T v_imu = v_origin + w x r_i
    vb = np.array(rotate_inverse(f.q, f.v))
    assert np.allclose(vb - s.velocity_body_ms, np.cross(f._w, (0.2, -0.1, 0.3)))


# ----------------------------------------------------------------------------- measurement models


def _perturbed(dx, p, v, q, w):
    """The nominal state after the error dx (q x q{dtheta}; the rate sees -dw_b)."""
    dq = from_axis_angle(dx[6:9], np.linalg.norm(dx[6:9])) if np.linalg.norm(dx[6:9]) else (1.0, 0.0, 0.0, 0.0)
    return np.array(p) + dx[0:3], np.array(v) + dx[3:6], quat_mul(q, dq), np.array(w) - dx[12:15]


STATE = dict(p=(1.0, -2.0, 8.0), v=(0.4, -0.3, 0.1), q=tuple(Rotation.from_rotvec([0.3, -0.5, 1.9]).as_quat(
    scalar_first=True)), w=(0.05, -0.1, 0.3))
R_S = (0.3, -0.15, 0.2)
R_BD_T = Rotation.from_euler("zy", [45.0, 5.0], degrees=True).as_matrix().T


@pytest.mark.parametrize("model", ["depth", "dvl", "gps", "heading"])
def test_each_measurement_jacobian_matches_finite_differences(model):
    reading = rotate_inverse(STATE["q"], FIELD_NED)  # a fixed magnetometer reading

    def measure(p, v, q, w):
        if model == "depth":
            return depth_model(p=p, q=q, r_s=R_S)
        if model == "dvl":
            return dvl_model(v=v, q=q, w=w, r_s=R_S, r_bd_t=R_BD_T)
        if model == "gps":
            return gps_model(p=p, q=q, r_s=R_S)
        alpha, H, _ = heading_model(q=q, field_ut=reading, declination_rad=DECLINATION, inclination_rad=INCLINATION)
        return alpha, H

    base, H = measure(**STATE)
    eps = 1e-6
    numeric = np.zeros_like(H)
    for j in range(15):
        dx = np.zeros(15)
        dx[j] = eps
        numeric[:, j] = (np.atleast_1d(measure(*_perturbed(dx, **STATE))[0]) - np.atleast_1d(base)) / eps
    assert np.allclose(H, numeric, atol=1e-5)


def test_dvl_model_predicts_what_the_plants_dvl_reads():
    config = DvlConfig(velocity_noise_fraction=0.0, velocity_noise_ms=0.0, range_noise_m=0.0, position_m=R_S,
                       rotation=tuple(Rotation.from_euler("zy", [45.0, 5.0], degrees=True).as_quat(scalar_first=True)))
    q, w = STATE["q"], STATE["w"]
    nu = (0.4, -0.2, 0.1) + w
    reading = Dvl(config, floor_depth_m=30.0, rng=random.Random(1)).update(
        TrueMotion(0.0, (0.0, 0.0, 10.0) + q + nu, (0.0,) * 6))
    h, _ = dvl_model(v=rotate(q, nu[:3]), q=q, w=w, r_s=R_S, r_bd_t=R_BD_T)
    assert np.allclose(h, reading.velocity_ms, atol=1e-12)


# ----------------------------------------------------------------------------- updates, gating, health


def test_depth_update_pulls_the_depth_and_shrinks_its_variance():
    f = aligned(depth_m=10.0)
    before = f.covariance()[2, 2]
    for _ in range(20):
        assert f.update_depth(time_s=f.time_s, depth_m=10.02) is Fusion.FUSED
    assert f.p[2] == pytest.approx(10.02, abs=2e-3) and f.covariance()[2, 2] < before


def test_a_depth_reading_at_the_surface_is_not_fused():
    f = aligned(depth_m=10.0)
    assert f.update_depth(time_s=f.time_s, depth_m=0.0) is Fusion.SKIPPED
    assert f.status().of(Aid.DEPTH).fused == 0


def test_gps_at_the_surface_corrects_a_horizontal_offset():
    config = EstimatorConfig(gps_position_m=(0.0, 0.0, -0.3))
    f = aligned(depth_m=0.3, config=config)
    for _ in range(300):
        f.update_gps(time_s=f.time_s, position_ned_m=(3.0, -4.0, 0.0))
    assert f.p[0] == pytest.approx(3.0, abs=0.1) and f.p[1] == pytest.approx(-4.0, abs=0.1)
    assert f.status().of(Aid.GPS).fused == 300
    assert f.status().pos_horiz_variance < 1.0


def test_the_innovation_gate_rejects_an_outlier_and_counts_it():
    f = aligned()
    assert f.update_dvl(time_s=f.time_s, velocity_ms=(2.0, 0.0, 0.0), sigma_ms=(0.005,) * 3) is Fusion.REJECTED
    stats = f.status().of(Aid.DVL)
    assert (stats.fused, stats.rejected) == (0, 1)
    assert f.status().velocity_variance > 1.0
    assert f.v == [0.0, 0.0, 0.0]
    assert f.update_dvl(time_s=f.time_s, velocity_ms=(0.01, 0.0, 0.0), sigma_ms=(0.005,) * 3) is Fusion.FUSED
    assert f.status().velocity_variance < 1.0


def test_variance_ratios_are_the_root_of_nis_over_the_gate():
    f = aligned()
    P = f.covariance()
    _, H = depth_model(p=f.p, q=f.q, r_s=(0.0, 0.0, 0.0))
    s = (H @ P @ H.T).item() + f.config.depth_sigma_m ** 2
    f.update_depth(time_s=f.time_s, depth_m=10.004)
    gate = chi2.ppf(f.config.gate_probability, 1)
    assert f.status().pos_vert_variance == pytest.approx(math.sqrt((0.004 ** 2 / s) / gate), rel=1e-6)


def test_error_state_reset_keeps_the_quaternion_unit():
    f = aligned(q=tuple(Rotation.from_rotvec([0.4, 0.1, -1.0]).as_quat(scalar_first=True)),
                config=declination(EstimatorConfig()))
    for _k in range(2000):
        f.propagate(time_s=f.time_s + 0.0025, accel_ms2=(0.01, 0.0, -G), gyro_rads=(0.2, -0.1, 0.3))
        f.update_heading(time_s=f.time_s, field_ut=rotate_inverse(f.q, FIELD_NED))
        f.update_dvl(time_s=f.time_s, velocity_ms=(0.0, 0.0, 0.0), sigma_ms=(0.01,) * 3)
        assert abs(sum(c * c for c in f.q) - 1.0) < 1e-15
    P = f.covariance()
    assert np.allclose(P, P.T, atol=0.0) and np.linalg.eigvalsh(P).min() > 0.0


def test_health_turns_degraded_naming_the_missing_aid_then_unusable():
    config = EstimatorConfig(max_horizontal_sigma_m=1.5, initial_position_sigma_m=1.0)
    f = aligned(config=config)
    assert f.status().health is EkfHealth.HEALTHY
    t = f.time_s
    for k in range(1, 4 * 400):
        f.propagate(time_s=t + k / 400.0, accel_ms2=(0.0, 0.0, -G), gyro_rads=(0.0, 0.0, 0.0))
        if k % 20 == 0:
            f.update_depth(time_s=f.time_s, depth_m=10.0)
            f.update_heading(time_s=f.time_s, field_ut=FIELD_NED)
    status = f.status()
    assert status.health is EkfHealth.DEGRADED and status.missing == frozenset({Aid.DVL})
    for k in range(4 * 400, 200 * 400, 4):
        f.propagate(time_s=t + k / 400.0, accel_ms2=(0.0, 0.0, -G), gyro_rads=(0.0, 0.0, 0.0))
    status = f.status()
    assert status.health is EkfHealth.UNUSABLE and status.horizontal_sigma_m > 1.5
    assert status.missing == frozenset(Aid) - {Aid.GPS}


# ----------------------------------------------------------------------------- flights on the plant's sensors


def test_covariance_grows_while_the_dvl_is_lost_and_shrinks_when_it_returns():
    faults = [SensorFault(SensorId.DVL, FaultKind.DROPOUT, 12.0, end_s=24.0)]
    sigma, health = {}, {}
    for t, nav, _, _ in fly(1, duration_s=30.0, faults=faults):
        status = nav.status()
        sigma[round(t)] = (status.horizontal_sigma_m, status.velocity_sigma_ms)
        health[round(t)] = (status.health, status.missing)
    lost = [sigma[t] for t in range(13, 24)]
    assert all(b[0] > a[0] and b[1] > a[1] for a, b in zip(lost, lost[1:]))  # dead reckoning
    assert sigma[23][1] > 5.0 * sigma[11][1]
    assert health[11] == (EkfHealth.HEALTHY, frozenset()) and health[20] == (EkfHealth.DEGRADED, frozenset({Aid.DVL}))
    assert sigma[28][1] < 0.2 * sigma[23][1] and health[28][0] is EkfHealth.HEALTHY


def test_dead_reckoning_error_stays_inside_its_growing_covariance():
    faults = [SensorFault(SensorId.DVL, FaultKind.DROPOUT, 12.0)]
    for t, nav, bank, state in fly(2, duration_s=30.0, faults=faults):
        e = true_error(nav, bank, state)
        sigma = np.sqrt(np.diag(nav.filter.covariance()))
        assert np.all(np.abs(e[:6]) < 4.5 * sigma[:6]), t


def _nees_check(times, nees, runs):
    lo, hi = chi2.ppf(0.025, 15 * runs) / runs, chi2.ppf(0.975, 15 * runs) / runs
    mean = nees.mean(axis=0)
    inside = np.mean((mean >= lo) & (mean <= hi))
    worst = chi2.ppf(0.9999, 15 * runs) / runs
    return inside, mean, lo, hi, worst


def test_nees_stays_within_its_chi_square_bounds_over_seeded_runs():
    runs = 16
    times, nees = nees_runs(range(runs), duration_s=30.0, initial_heading_sigma_rad=1e-4,
                            initial_velocity_sigma_ms=1e-3)
    inside, mean, lo, hi, worst = _nees_check(times, nees, runs)
    assert inside >= 0.8, f"NEES {np.round(mean, 1)} inside [{lo:.1f}, {hi:.1f}] at only {inside:.0%} of the checks"
    assert mean.max() < worst and mean.min() > chi2.ppf(0.0001, 15 * runs) / runs


@pytest.mark.slow
def test_nees_stays_within_its_chi_square_bounds_over_fifty_longer_runs_at_400_hz():
    runs = 50
    times, nees = nees_runs(range(100, 100 + runs), duration_s=60.0, vehicle=consistency_vehicle(400.0),
                            initial_heading_sigma_rad=1e-4, initial_velocity_sigma_ms=1e-3, every_s=2.0)
    inside, mean, lo, hi, worst = _nees_check(times, nees, runs)
    assert inside >= 0.8, f"NEES {np.round(mean, 1)} inside [{lo:.1f}, {hi:.1f}] at only {inside:.0%} of the checks"
    assert mean.max() < worst
