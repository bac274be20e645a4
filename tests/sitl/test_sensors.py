"""Magnetometer, pressure and GPS models, faults, sample clocks and the seeded bank (sitl.sensors)."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sensor_helpers import IDEAL_GPS, IDEAL_MAG, IDEAL_PRESSURE, G, ideal, motion, unit

from protocols.sensor_samples import DvlStatus, GpsFix
from sitl.sensors import (
    FaultKind,
    Gps,
    Magnetometer,
    PressureSensor,
    Schedule,
    SensorBank,
    SensorFault,
    SensorId,
    port_depth_m,
)
from uuv_autopilot.gnc.geo import GlobalOrigin, global_to_local
from uuv_autopilot.vehicles import load_vehicle
from uuv_autopilot.vehicles.sensors import SiteConfig

SITE = SiteConfig()
RHO = 1025.0


def pressure(config=IDEAL_PRESSURE, seed=1, **kw):
    return PressureSensor(config, site=SITE, water_density_kgm3=RHO, gravity_ms2=G, rng=random.Random(seed), **kw)


def gps(config=IDEAL_GPS, seed=1, **kw):
    return Gps(config, site=SITE, rng=random.Random(seed), **kw)


# ----------------------------------------------------------------------------- magnetometer


def test_magnetometer_reads_the_site_field_in_the_body_frame_plus_hard_iron():
    q = unit((0.7, -0.1, 0.3, 0.6))
    sensor = Magnetometer(ideal(IDEAL_MAG, hard_iron_ut=(1.0, -2.0, 3.0)), site=SITE, rng=random.Random(1))
    s = sensor.update(motion(q=q))
    expected = Rotation.from_quat(q, scalar_first=True).inv().apply(SITE.field_ned_ut) + [1.0, -2.0, 3.0]
    assert np.allclose(s.field_ut, expected, atol=1e-12)


def test_magnetometer_noise_has_its_sigma():
    sensor = Magnetometer(ideal(IDEAL_MAG, noise_ut=0.5), site=SITE, rng=random.Random(9))
    m = np.array([sensor.update(motion(k / 50.0)).field_ut for k in range(10000)])
    assert np.allclose(m.std(axis=0), 0.5, rtol=0.04)


# ----------------------------------------------------------------------------- pressure


def test_pressure_is_the_atmosphere_plus_the_water_column_at_the_port():
    q = tuple(Rotation.from_euler("y", 30.0, degrees=True).as_quat(scalar_first=True))
    config = ideal(IDEAL_PRESSURE, position_m=(-0.4, 0.0, 0.1))
    s = pressure(config).update(motion(x=(1.0, 2.0, 8.0), q=q))
    z_port = 8.0 + Rotation.from_quat(q, scalar_first=True).apply(config.position_m)[2]
    assert s.pressure_pa == pytest.approx(SITE.atmospheric_pressure_pa + RHO * G * z_port, abs=1e-6)
    assert port_depth_m(motion(x=(1.0, 2.0, 8.0), q=q).state, config.position_m) == pytest.approx(z_port)
    assert s.temperature_c == SITE.water_temperature_c


@pytest.mark.parametrize("depth_m", [0.0, -0.1, -1.0])
def test_pressure_at_and_above_the_surface_reads_the_atmosphere(depth_m):
    s = pressure().update(motion(x=(0.0, 0.0, depth_m)))
    assert s.pressure_pa == SITE.atmospheric_pressure_pa


def test_pressure_is_quantised_to_the_output_step():
    s = pressure(ideal(IDEAL_PRESSURE, resolution_pa=10.0)).update(motion(x=(0.0, 0.0, 3.0001)))
    assert s.pressure_pa / 10.0 == round(s.pressure_pa / 10.0)
    assert abs(s.pressure_pa - (SITE.atmospheric_pressure_pa + RHO * G * 3.0001)) <= 5.0


def test_pressure_noise_and_drift_have_their_sigmas():
    noisy = pressure(ideal(IDEAL_PRESSURE, noise_pa=20.0), seed=4)
    p = np.array([noisy.update(motion(k / 20.0)).pressure_pa for k in range(10000)])
    assert p.std() == pytest.approx(20.0, rel=0.04)
    finals = []
    for seed in range(300):
        drifting = pressure(ideal(IDEAL_PRESSURE, drift_pa_rts=2.0), seed=seed)
        for k in range(200):  # 10 s at 20 Hz
            drifting.update(motion(k / 20.0))
        finals.append(drifting.drift_pa)
    assert np.std(finals) == pytest.approx(2.0 * math.sqrt(10.0), rel=0.12)


# ----------------------------------------------------------------------------- GPS


def test_gps_has_no_fix_under_water():
    s = gps().update(motion(x=(0.0, 0.0, 2.0)))
    assert s.fix is GpsFix.NO_FIX and math.isnan(s.lat_deg)


def test_gps_fixes_the_antenna_after_its_time_to_fix_at_the_surface():
    config = ideal(IDEAL_GPS, position_m=(0.1, 0.0, -0.3), time_to_fix_s=2.0, rate_hz=5.0)
    sensor = gps(config)
    x = (10.0, -4.0, 0.05)  # antenna 25 cm out of the water
    samples = [sensor.update(motion(k / 5.0, x=x)) for k in range(15)]
    fixes = [s.fix for s in samples]
    assert fixes[:10] == [GpsFix.NO_FIX] * 10 and fixes[10:] == [GpsFix.FIX_3D] * 5
    origin = GlobalOrigin(SITE.latitude_deg, SITE.longitude_deg, SITE.altitude_m)
    ned = global_to_local(origin, samples[-1].lat_deg, samples[-1].lon_deg, samples[-1].alt_m)
    assert np.allclose(ned, (10.1, -4.0, -0.25), atol=1e-6)


def test_gps_loses_its_fix_when_the_antenna_goes_under_and_needs_the_time_to_fix_again():
    sensor = gps(ideal(IDEAL_GPS, time_to_fix_s=1.0, rate_hz=5.0))
    depths = [-0.5] * 10 + [1.0] * 3 + [-0.5] * 10
    fixes = [sensor.update(motion(k / 5.0, x=(0.0, 0.0, d))).fix for k, d in enumerate(depths)]
    assert fixes[9] is GpsFix.FIX_3D
    assert fixes[10:18] == [GpsFix.NO_FIX] * 8  # 3 readings under, then 5 readings (1 s) re-acquiring
    assert fixes[18] is GpsFix.FIX_3D


def test_gps_noise_has_its_horizontal_vertical_and_velocity_sigmas():
    config = ideal(IDEAL_GPS, horizontal_noise_m=2.0, vertical_noise_m=3.0, velocity_noise_ms=0.05, time_to_fix_s=0.0)
    sensor = gps(config, seed=3)
    origin = GlobalOrigin(SITE.latitude_deg, SITE.longitude_deg, SITE.altitude_m)
    pos, vel = [], []
    for k in range(4000):
        s = sensor.update(motion(k / 5.0, x=(0.0, 0.0, -1.0)))
        pos.append(global_to_local(origin, s.lat_deg, s.lon_deg, s.alt_m))
        vel.append(s.velocity_ned_ms)
    assert np.allclose(np.std(pos, axis=0), (2.0, 2.0, 3.0), rtol=0.05)
    assert np.allclose(np.std(vel, axis=0), 0.05, rtol=0.05)


# ----------------------------------------------------------------------------- clocks and faults


@pytest.mark.parametrize("rate_hz, expected", [(400.0, 400), (8.0, 8), (7.0, 7), (1000.0, 400)])
def test_a_sensor_clock_gives_its_rate_on_a_400_hz_plant(rate_hz, expected):
    clock = Schedule(rate_hz)
    assert sum(clock.due(k / 400.0) for k in range(400)) == expected


def _pressures(faults, n=100):
    sensor = pressure(ideal(IDEAL_PRESSURE, noise_pa=5.0, rate_hz=10.0), faults=faults)
    return [sensor.update(motion(k / 10.0, x=(0.0, 0.0, 1.0 + 0.01 * k))) for k in range(n)]


def test_a_dropout_fault_stops_the_readings_from_its_time_until_its_end():
    out = _pressures([SensorFault(SensorId.PRESSURE, FaultKind.DROPOUT, 2.0, end_s=5.0)])
    assert all(s is not None for s in out[:20]) and all(s is None for s in out[20:50])
    assert all(s is not None for s in out[50:])


def test_a_frozen_sensor_repeats_its_last_reading_with_fresh_timestamps():
    healthy = _pressures([])
    frozen = _pressures([SensorFault(SensorId.PRESSURE, FaultKind.FROZEN, 3.0)])
    assert frozen[:30] == healthy[:30]
    assert {s.pressure_pa for s in frozen[30:]} == {healthy[29].pressure_pa}
    assert [s.time_s for s in frozen[30:]] == [s.time_s for s in healthy[30:]]


def test_a_stuck_sensor_reads_the_faults_value_and_a_biased_one_adds_it():
    stuck = _pressures([SensorFault(SensorId.PRESSURE, FaultKind.STUCK, 1.0, value=(2.0e5,))])
    assert {s.pressure_pa for s in stuck[10:]} == {2.0e5}
    healthy = _pressures([])
    biased = _pressures([SensorFault(SensorId.PRESSURE, FaultKind.BIAS, 1.0, value=(500.0,))])
    assert [b.pressure_pa - h.pressure_pa for b, h in zip(biased[10:], healthy[10:])] == pytest.approx([500.0] * 90)


def test_faults_of_another_sensor_change_nothing_here():
    assert _pressures([SensorFault(SensorId.DVL, FaultKind.DROPOUT, 0.0)]) == _pressures([])


def test_a_fault_value_must_fit_the_sensors_reading_vector():
    with pytest.raises(ValueError, match="needs 1 values"):
        _pressures([SensorFault(SensorId.PRESSURE, FaultKind.BIAS, 1.0, value=(1.0, 2.0))])
    with pytest.raises(ValueError, match="needs value"):
        SensorFault(SensorId.DVL, FaultKind.STUCK, 1.0)
    with pytest.raises(ValueError, match="0 <= time_s < end_s"):
        SensorFault(SensorId.DVL, FaultKind.DROPOUT, 5.0, end_s=4.0)


def test_a_stuck_dvl_reads_as_locked_and_a_dropped_one_gives_nothing():
    v = load_vehicle("bluerov2_heavy")
    faults = [SensorFault(SensorId.DVL, FaultKind.STUCK, 0.0, value=(0.1, 0.0, 0.0, 3.0)),
              SensorFault(SensorId.GPS, FaultKind.DROPOUT, 0.0)]
    bank = SensorBank(v, floor_depth_m=None, seed=1, faults=faults)
    r = bank.update(motion())
    assert r.dvl.status is DvlStatus.LOCKED and r.dvl.velocity_ms == (0.1, 0.0, 0.0) and r.dvl.altitude_m == 3.0
    assert r.gps is None


# ----------------------------------------------------------------------------- the bank


def _run(seed, faults=()):
    bank = SensorBank(load_vehicle("bluerov2_heavy"), floor_depth_m=25.0, seed=seed, faults=faults)
    return [bank.update(motion(k / 400.0, nu=(0.5, 0.0, 0.0, 0.0, 0.0, 0.05))) for k in range(800)]


def test_a_seed_repeats_every_reading_of_the_bank_bit_for_bit():
    a, b = _run(3), _run(3)
    assert a == b
    assert _run(4) != a
    counts = {name: sum(getattr(r, name) is not None for r in a) for name in ("imu", "magnetometer", "pressure",
                                                                                 "dvl", "gps")}
    assert counts == {"imu": 800, "magnetometer": 100, "pressure": 40, "dvl": 16, "gps": 10}


def test_a_fault_on_one_sensor_leaves_the_other_sensors_noise_unchanged():
    a = _run(3)
    b = _run(3, [SensorFault(SensorId.DVL, FaultKind.DROPOUT, 0.5)])
    assert [r.imu for r in a] == [r.imu for r in b] and [r.pressure for r in a] == [r.pressure for r in b]
    assert [r.dvl for r in b[200:]] == [None] * 600
