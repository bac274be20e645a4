"""The IMU model (sitl.sensors.imu): analytic readings, noise and bias statistics, saturation, seeding."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from plant_test_vehicles import vehicle
from scipy.spatial.transform import Rotation
from sensor_helpers import IDEAL_IMU, G, ideal, motion, unit

from sitl.physics import Plant, PlantConfig, PlantParameters
from sitl.sensors import Imu, motion_of
from uuv_autopilot.gnc.dynamics import make_derivative
from uuv_autopilot.vehicles.sensors import ImuConfig


def imu(config=IDEAL_IMU, seed=1, **kw):
    return Imu(config, gravity_ms2=G, rng=random.Random(seed), **kw)


def test_accelerometer_at_rest_reads_minus_gravity_in_body():
    sample = imu().update(motion())
    assert sample.accel_ms2 == pytest.approx((0.0, 0.0, -G), abs=1e-12)
    assert sample.gyro_rads == (0.0, 0.0, 0.0)


def test_tilted_at_rest_reads_gravity_rotated_into_the_body():
    q = unit((0.9, 0.2, -0.3, 0.25))
    sample = imu().update(motion(q=q))
    expected = Rotation.from_quat(q, scalar_first=True).inv().apply([0.0, 0.0, -G])
    assert np.allclose(sample.accel_ms2, expected, atol=1e-12)


def test_gyro_reads_a_constant_rotation_and_the_origin_accelerometer_sees_no_centripetal_term():
    nu = (0.0, 0.0, 0.0, 0.1, -0.2, 0.3)
    sample = imu().update(motion(nu=nu))
    assert sample.gyro_rads == pytest.approx(nu[3:], abs=1e-15)
    assert sample.accel_ms2 == pytest.approx((0.0, 0.0, -G), abs=1e-12)


def test_accelerometer_on_a_known_lever_arm_reads_the_centripetal_acceleration():
    r, omega = 0.5, 2.0
    sample = imu(ideal(IDEAL_IMU, position_m=(r, 0.0, 0.0))).update(motion(nu=(0.0,) * 5 + (omega,)))
    # omega x (omega x r) points to the axis: -omega^2 r along x
    assert sample.accel_ms2 == pytest.approx((-omega * omega * r, 0.0, -G), abs=1e-12)


def test_accelerometer_on_a_lever_arm_reads_the_tangential_acceleration_of_omega_dot():
    sample = imu(ideal(IDEAL_IMU, position_m=(0.0, 0.4, 0.0))).update(motion(nu_dot=(0.0,) * 5 + (3.0,)))
    # omega_dot x r = 3 e_z x 0.4 e_y = -1.2 e_x
    assert sample.accel_ms2 == pytest.approx((-1.2, 0.0, -G), abs=1e-12)


def test_specific_force_matches_the_second_difference_of_a_simulated_trajectory():
    v = vehicle()
    plant = Plant(PlantParameters.from_vehicle(v), v.thrusters, PlantConfig(physics_rate_hz=1000.0))
    plant.reset((0.0, 0.0, 5.0) + unit((0.95, 0.1, -0.2, 0.2)) + (0.3, -0.1, 0.05, 0.2, -0.1, 0.3))
    plant.bank.set_commands([0.8, -0.6, 0.5, 0.4, 0.7, -0.3, 0.2, 0.6])
    plant.advance(500)
    derivative = make_derivative(plant.params.model)
    sensor = imu(ideal(IDEAL_IMU, rate_hz=1000.0))
    states, readings = [], []
    for _ in range(3):
        plant.step()
        states.append(plant.state)
        readings.append(sensor.true_reading(motion_of(plant, derivative)))
    x = np.array([s[:3] for s in states])
    xddot = (x[2] - 2.0 * x[1] + x[0]) / (plant.h * plant.h)
    expected = Rotation.from_quat(states[1][3:7], scalar_first=True).inv().apply(xddot - [0.0, 0.0, G])
    # omega x v alone is ~1 m/s^2 here; the second difference is good to O(h^2)
    assert np.allclose(readings[1][:3], expected, atol=5e-4)


def test_white_noise_has_the_density_times_root_rate_sigma():
    config = ideal(IDEAL_IMU, gyro_noise_density_rads_rthz=1e-3, accel_noise_density_ms2_rthz=2e-3)
    sensor = imu(config, seed=7)
    samples = [sensor.update(motion(k / 400.0)) for k in range(20000)]
    gyro = np.array([s.gyro_rads for s in samples])
    accel = np.array([s.accel_ms2 for s in samples]) - [0.0, 0.0, -G]
    assert np.allclose(gyro.std(axis=0), 1e-3 * 20.0, rtol=0.03)
    assert np.allclose(accel.std(axis=0), 2e-3 * 20.0, rtol=0.03)
    assert np.allclose(gyro.mean(axis=0), 0.0, atol=4 * 0.02 / math.sqrt(20000))


def test_bias_random_walk_steps_have_the_walk_over_root_rate_sigma():
    config = ideal(IDEAL_IMU, gyro_bias_walk_rads_rts=1e-4, accel_bias_walk_ms2_rts=3e-3)
    sensor = imu(config, seed=3)
    gyro, accel = [], []
    for k in range(10000):
        sensor.update(motion(k / 400.0))
        gyro.append(list(sensor.gyro_bias_rads))
        accel.append(list(sensor.accel_bias_ms2))
    assert np.allclose(np.diff(gyro, axis=0).std(axis=0), 1e-4 / 20.0, rtol=0.04)
    assert np.allclose(np.diff(accel, axis=0).std(axis=0), 3e-3 / 20.0, rtol=0.04)


def test_turn_on_bias_and_scale_error_are_drawn_per_run_with_their_sigmas():
    config = ideal(IDEAL_IMU, gyro_turn_on_bias_rads=0.01, accel_turn_on_bias_ms2=0.05, gyro_scale_error=0.02)
    biases, scales = [], []
    for seed in range(400):
        sensor = imu(config, seed=seed)
        s = sensor.update(motion(nu=(0.0, 0.0, 0.0, 1.0, 1.0, 1.0)))
        biases.append(np.array(s.accel_ms2) - [0.0, 0.0, -G])
        scales.append(np.array(s.gyro_rads) - sensor.gyro_bias_rads - 1.0)
    assert np.allclose(np.std(biases, axis=0), 0.05, rtol=0.12)
    assert np.allclose(np.std(scales, axis=0), 0.02, rtol=0.12)


def test_readings_saturate_at_full_scale():
    config = ideal(IDEAL_IMU, gyro_saturation_rads=5.0, accel_saturation_ms2=20.0)
    s = imu(config).update(motion(nu=(0.0, 0.0, 0.0, 9.0, -1.0, -7.0), nu_dot=(30.0, 0.0, -40.0, 0.0, 0.0, 0.0)))
    assert s.gyro_rads == (5.0, -1.0, -5.0)
    assert s.accel_ms2[0] == 20.0 and s.accel_ms2[2] == -20.0


def test_a_seed_repeats_the_readings_bit_for_bit_and_another_seed_does_not():
    config = ImuConfig()
    runs = []
    for seed in (5, 5, 6):
        sensor = imu(config, seed=seed)
        runs.append([sensor.update(motion(k / 400.0, nu=(0.2, 0, 0, 0, 0, 0.1))) for k in range(50)])
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_reset_draws_new_turn_on_biases_and_restarts_the_clock():
    sensor = imu(ImuConfig(), seed=2)
    first = sensor.gyro_bias_rads[:]
    assert sensor.update(motion(0.0)) is not None
    assert sensor.update(motion(0.001)) is None  # the next reading is due at 1/400 s
    sensor.reset()
    assert sensor.gyro_bias_rads != first
    assert sensor.update(motion(0.0)) is not None
