"""The DVL model (sitl.sensors.dvl): velocity through the mounting, bottom lock, altitude, noise, dropouts."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sensor_helpers import IDEAL_DVL, ideal, motion

from protocols.sensor_samples import DvlStatus
from sitl.sensors import Dvl
from uuv_autopilot.vehicles.sensors import DvlConfig

YAW45 = tuple(Rotation.from_euler("z", 45.0, degrees=True).as_quat(scalar_first=True))


def dvl(config=IDEAL_DVL, floor=20.0, seed=1, **kw):
    return Dvl(config, floor_depth_m=floor, rng=random.Random(seed), **kw)


def test_dvl_reads_the_transducer_velocity_in_its_instrument_frame():
    config = ideal(IDEAL_DVL, position_m=(0.3, -0.2, 0.1), rotation=YAW45)
    nu = (0.5, -0.1, 0.05, 0.02, -0.03, 0.2)
    s = dvl(config).update(motion(nu=nu))
    body = np.array(nu[:3]) + np.cross(nu[3:], config.position_m)
    expected = Rotation.from_quat(YAW45, scalar_first=True).inv().apply(body)
    assert s.status is DvlStatus.LOCKED
    assert np.allclose(s.velocity_ms, expected, atol=1e-12)


def test_dvl_altitude_is_the_height_above_a_flat_floor_when_level():
    s = dvl(ideal(IDEAL_DVL, position_m=(0.0, 0.0, 0.2))).update(motion(x=(0.0, 0.0, 5.0)))
    assert s.altitude_m == pytest.approx(20.0 - 5.2, abs=1e-12)


def test_tilted_dvl_reports_the_mean_beam_range_times_cos_alpha():
    q = tuple(Rotation.from_euler("y", 10.0, degrees=True).as_quat(scalar_first=True))
    sensor = dvl()
    ranges = sensor.beam_ranges_m(motion(x=(0.0, 0.0, 5.0), q=q).state)
    beams_ned = Rotation.from_quat(q, scalar_first=True).apply(IDEAL_DVL.beams)
    assert np.allclose(ranges, 15.0 / beams_ned[:, 2])
    s = sensor.update(motion(x=(0.0, 0.0, 5.0), q=q))
    assert s.altitude_m == pytest.approx(np.mean(ranges) * math.cos(math.radians(22.5)))
    assert s.altitude_m > 15.0  # not tilt-corrected, as a DVL reports it


@pytest.mark.parametrize("depth_m, floor_m", [(5.0, 60.0), (5.0, 5.02), (-0.5, 20.0), (5.0, None)],
                         ids=["beyond range", "too close", "out of the water", "no floor"])
def test_dvl_has_no_lock_beyond_its_range(depth_m, floor_m):
    s = dvl(floor=floor_m).update(motion(x=(0.0, 0.0, depth_m), nu=(0.4, 0.0, 0.0, 0.0, 0.0, 0.0)))
    assert s.status is DvlStatus.NO_LOCK
    assert all(math.isnan(v) for v in s.velocity_ms) and math.isnan(s.altitude_m)


def test_dvl_loses_lock_when_a_steep_roll_takes_beams_out_of_range():
    q = tuple(Rotation.from_euler("x", 60.0, degrees=True).as_quat(scalar_first=True))
    assert dvl(floor=40.0).update(motion(x=(0.0, 0.0, 5.0), q=q)).status is DvlStatus.NO_LOCK
    assert dvl(floor=40.0).update(motion(x=(0.0, 0.0, 5.0))).status is DvlStatus.LOCKED


def test_dvl_velocity_noise_matches_the_four_beam_sigma():
    config = DvlConfig(rate_hz=400.0, velocity_noise_fraction=0.01, velocity_noise_ms=0.003)
    sensor = dvl(config, seed=11)
    nu = (1.2, 0.0, 0.0, 0.0, 0.0, 0.0)
    v = np.array([sensor.update(motion(k / 400.0, nu=nu)).velocity_ms for k in range(20000)])
    assert np.allclose(v.mean(axis=0), nu[:3], atol=5e-4)
    assert np.allclose(v.std(axis=0), config.velocity_sigma_ms(1.2), rtol=0.03)


def test_dvl_dropouts_come_in_bursts_of_the_configured_rate_and_length():
    config = ideal(IDEAL_DVL, rate_hz=10.0, dropout_rate_hz=0.5, dropout_duration_s=0.5)
    sensor = dvl(config, seed=4)
    locked = np.array([sensor.update(motion(k / 10.0)).locked for k in range(40000)])
    starts = np.flatnonzero(locked[:-1] & ~locked[1:])
    lost = (~locked).mean()
    expected = 0.5 * 0.5 / (1.0 + 0.5 * 0.5)  # fraction of time lost: mean lost / (mean lost + mean up)
    assert lost == pytest.approx(expected, rel=0.08)
    assert (~locked).sum() / len(starts) / 10.0 == pytest.approx(0.5, rel=0.08)  # mean burst, s


def test_dvl_reads_at_its_own_rate_with_the_interval_since_the_last_reading():
    sensor = dvl(ideal(IDEAL_DVL, rate_hz=8.0))
    samples = [s for k in range(400) if (s := sensor.update(motion(k / 400.0))) is not None]
    assert len(samples) == 8
    assert all(s.interval_s == pytest.approx(0.125) for s in samples)
    assert samples[3].time_s == pytest.approx(0.375)
