"""The state the controller flies on (uuv_autopilot.estimation): readings queued and fed once, in order, the
estimate only once the filter is usable, the pre-arm reasons and the health announcements."""

import math

import pytest

from protocols.ardusub import Severity
from protocols.sensor_samples import ImuSample, MagSample
from sitl.sensors import FaultKind, SensorBank, SensorFault, SensorId, TrueMotion
from uuv_autopilot.estimation import StateEstimation, StateSource
from uuv_autopilot.gnc.estimator import EkfHealth
from uuv_autopilot.vehicles import load_vehicle

VEHICLE = load_vehicle("bluerov2_heavy")
DEPTH_M = 2.0
AT_REST = (0.0, 0.0, DEPTH_M, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6


def readings(seconds: float, *, seed: int = 1, faults=(), start_s: float = 0.0, bank=None):
    """The sensors of a vehicle at rest 2 m deep over a floor at 10 m, in the order the plant sends them."""
    bank = bank or SensorBank(VEHICLE, floor_depth_m=10.0, seed=seed, faults=faults)
    out = []
    for k in range(int(round(start_s * 400)), int(round((start_s + seconds) * 400)) + 1):
        r = bank.update(TrueMotion(k / 400.0, AT_REST, (0.0,) * 6))
        out += [s for s in (r.imu, r.magnetometer, r.pressure, r.dvl, r.gps) if s is not None]
    return out, bank


def fed(source=StateSource.ESTIMATE, seconds=3.0, **kw) -> StateEstimation:
    est = StateEstimation(VEHICLE, source)
    samples, _ = readings(seconds, **kw)
    for s in samples:
        est.add(s)
    est.update()
    return est


def test_the_estimate_is_none_until_the_filter_is_aligned_then_the_vehicle_at_rest():
    est = fed(seconds=1.0)
    assert est.status.health is EkfHealth.INITIALISING and est.estimate() is None
    assert est.prearm_problem() == "PreArm: EKF not ready (aligning, hold still)"
    est = fed(seconds=3.0)
    sol = est.estimate()
    assert est.status.health is EkfHealth.HEALTHY and est.prearm_problem() is None
    assert sol.time_s == pytest.approx(3.0)
    assert sol.position_ned_m == pytest.approx((0.0, 0.0, DEPTH_M), abs=0.05)
    assert est.error((0.0, 0.0, DEPTH_M), (1.0, 0.0, 0.0, 0.0)).attitude_rad < math.radians(1.0)


def test_with_no_readings_at_all_arming_on_the_estimate_says_the_ekf_has_no_imu_data():
    est = StateEstimation(VEHICLE, StateSource.ESTIMATE)
    est.update()
    assert est.status is None and est.estimate() is None
    assert est.prearm_problem() == "PreArm: EKF has no IMU data (plant --no-sensors?)"
    assert StateEstimation(VEHICLE, StateSource.TRUTH).prearm_problem() is None


def test_a_reading_not_newer_than_the_last_of_its_sensor_is_dropped():
    samples, _ = readings(0.5)
    est = StateEstimation(VEHICLE, StateSource.ESTIMATE)
    for s in samples[:10] + samples[:10] + samples[10:]:  # the plant's t = 0 readings re-sent, as at start
        est.add(s)
    est.update()
    assert est.dropped == 10 and est.samples == len(samples)


def test_a_reset_forgets_the_filter_but_keeps_the_readings_queued_for_the_new_plant():
    est = fed(seconds=3.0)
    samples, _ = readings(0.5)
    for s in samples:
        est.add(s)
    est.reset()  # the restarted plant's readings start again at t = 0 and must not be dropped as old
    est.update()
    assert est.dropped == 0 and est.samples == len(samples) and est.status.health is EkfHealth.INITIALISING


def test_health_changes_are_announced_once_each():
    faults = [SensorFault(SensorId.DVL, FaultKind.DROPOUT, 4.0, 7.0)]
    samples, _ = readings(9.0, faults=faults)
    est = StateEstimation(VEHICLE, StateSource.ESTIMATE)
    texts = []
    for k in range(0, len(samples), 20):
        for s in samples[k:k + 20]:
            est.add(s)
        est.update()
        text = est.health_text()
        if text is not None:
            texts.append(text)
    assert texts == [(Severity.INFO, "EKF aligned, healthy"), (Severity.WARNING, "EKF degraded: no dvl"),
                     (Severity.INFO, "EKF healthy")]


def test_an_imu_reading_advances_the_filters_time_others_do_not():
    est = fed(seconds=3.0)
    t = est.time_s
    est.add(MagSample(3.0025, (20.0, 0.0, 40.0)))
    est.update()
    assert est.time_s == t
    est.add(ImuSample(3.0025, (0.0, 0.0, -VEHICLE.gravity_ms2), (0.0, 0.0, 0.0)))
    est.update()
    assert est.time_s == pytest.approx(3.0025)


def test_flying_on_the_truth_the_filters_news_is_information_marked_as_the_shadows():
    faults = [SensorFault(SensorId.DVL, FaultKind.DROPOUT, 3.0)]
    samples, _ = readings(6.0, faults=faults)
    est = StateEstimation(VEHICLE, StateSource.TRUTH)
    texts = []
    for k in range(0, len(samples), 20):
        for s in samples[k:k + 20]:
            est.add(s)
        est.update()
        text = est.health_text()
        if text is not None:
            texts.append(text)
    assert texts == [(Severity.INFO, "EKF aligned, healthy (shadow)"), (Severity.INFO, "EKF degraded: no dvl (shadow)")]
