"""The stack on sensors: uuv-plant's simulated IMU, compass, pressure, DVL and GPS, uuv-autopilot's EKF flying on them.

Real processes in lockstep on udp_multicast (tools.flight.Flight, tools.stack.Stack: own ports, hard wall-clock
limits, children stopped in all cases). Judged on the plant's ground-truth log and the autopilot's navigation log
(estimate beside truth), in simulation time, so a loaded machine slows the runs without changing what they show.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from sitl.truth_log import read_truth_log
from tools.flight import Flight, attitude_errors_deg
from tools.stack import BusChoice, Stack, StackConfig
from uuv_autopilot.gnc.attitude import from_euler
from uuv_autopilot.nav_log import read_nav_log

pytestmark = pytest.mark.slow

FLOOR = ("--floor-depth", "20")  # the DVL needs a floor within its 50 m range for bottom lock
TARGET = (2.0, 0.0, 3.0)
YAW_RAD = math.radians(90.0)  # uuv-gcs goto 2 0 3 --yaw 90
# The vehicle starts at the surface, as in the README. While its GPS antenna is out of the water (until it has
# sunk 0.3 m) a fix may come, and with 2 m of GPS noise it moves the horizontal estimate off the true start by
# up to metres: the estimator's own sigma says by how much. So the horizontal error is judged against that sigma,
# and its drift once submerged, where only the DVL and the IMU carry it, against centimetres.
HORIZONTAL_SIGMAS = 3.0
HORIZONTAL_DRIFT_M = 0.08  # DVL-aided dead reckoning over 40 s: its velocity noise integrates to 1-2 cm an axis
VERTICAL_M = 0.05  # the pressure sensor: 2 mm of noise
ATTITUDE_RMS_DEG = 1.0  # gravity and the compass: tenths of a degree
ATTITUDE_MAX_DEG = 2.0
REACHED_M = 0.03  # the estimate at the target, as the end-to-end test holds the truth on the truth
REACHED_DEG = 2.0 + ATTITUDE_MAX_DEG  # the truth's attitude: 2 deg on the truth, plus the estimate's error


def test_goto_flown_on_the_estimate_reaches_the_target_and_the_estimate_stays_near_the_truth(tmp_path, record_property):
    with Flight(tmp_path, plant_args=FLOOR, state="estimate") as f:
        f.run_for(1.0)
        f.arm_guided()
        t0 = f.send_position(TARGET, yaw_rad=YAW_RAD)
        f.run_until(t0 + 40.0, wall_timeout_s=300.0)
        truth = f.truth()
        texts = f.texts()
    nav = read_nav_log(f.stack.nav_log_path)  # complete once the autopilot has stopped (it closes its logs)
    flown = nav["time_s"] >= t0
    err = {a: (nav[f"est_{a}_m"] - nav[f"true_{a}_m"])[flown] for a in "ned"}
    horizontal = np.hypot(err["n"], err["e"])
    sigma_h = np.hypot(nav["sd_pn_m"], nav["sd_pe_m"])[flown]
    # once the antenna is under water (the body 0.5 m down) no fix comes: the error only drifts from there
    first = int(np.argmax(nav["true_d_m"][flown] > 0.5))
    drift = np.hypot(err["n"][first:] - err["n"][first], err["e"][first:] - err["e"][first])
    att = nav["err_att_deg"][flown]
    est_final = np.array([nav["est_n_m"][-1], nav["est_e_m"][-1], nav["est_d_m"][-1]])
    measured = {
        "estimate_reached_m": float(np.linalg.norm(est_final - np.asarray(TARGET))),
        "truth_final_m": float(np.linalg.norm(truth.position_ned_m[-1] - np.asarray(TARGET))),
        "truth_final_attitude_deg": float(attitude_errors_deg(from_euler(0.0, 0.0, YAW_RAD), truth.q[-1:])[0]),
        "horizontal_error_m": (float(horizontal.min()), float(horizontal.max())),
        "horizontal_sigmas_max": float((horizontal / sigma_h).max()), "horizontal_drift_m": float(drift.max()),
        "vertical_error_max_m": float(np.abs(err["d"]).max()),
        "position_error_rms_m": float(np.sqrt(np.mean(nav["err_pos_m"][flown] ** 2))),
        "attitude_error_rms_deg": float(np.sqrt(np.mean(att ** 2))), "attitude_error_max_deg": float(att.max()),
        "texts": texts,
    }
    record_property("measured", measured)
    assert np.all(nav["flying_estimate"] == 1.0), measured
    assert np.all(nav["health"][flown] == 1.0), measured  # healthy the whole flight: depth, DVL, heading fused
    assert measured["horizontal_sigmas_max"] <= HORIZONTAL_SIGMAS, measured
    assert measured["horizontal_drift_m"] <= HORIZONTAL_DRIFT_M, measured
    assert measured["vertical_error_max_m"] <= VERTICAL_M, measured
    assert measured["attitude_error_rms_deg"] <= ATTITUDE_RMS_DEG, measured
    assert measured["attitude_error_max_deg"] <= ATTITUDE_MAX_DEG, measured
    assert measured["estimate_reached_m"] <= REACHED_M, measured
    assert measured["truth_final_attitude_deg"] <= REACHED_DEG, measured


def run_unarmed(tmp_path, name: str, seed: int) -> tuple[bytes, bytes]:
    """10 s of lockstep on sensors, the vehicle sinking from 3 m, a 3 s DVL dropout; (truth rows, nav log rows)."""
    config = StackConfig(
        log_dir=tmp_path / name, bus=BusChoice.parse("udp_multicast"), gcs_links=(), seed=seed, duration_s=10.0,
        state="estimate", plant_args=(*FLOOR, "--initial-depth", "3", "--sensor-fault", "dvl:dropout@4-7"),
    )
    stack = Stack(config)
    try:
        stack.start()
        deadline = time.monotonic() + 120.0
        while stack.plant.poll() is None:  # the plant stops by itself at --duration
            assert time.monotonic() < deadline, "the plant did not reach --duration within 120 s wall"
            stack.poll_monitor(0.1)
        assert stack.plant.poll() == 0, stack.plant.exit().describe()
    finally:
        stack.stop()
    truth = read_truth_log(stack.truth_log_path())
    assert truth.time_s[-1] == pytest.approx(10.0)
    rows = np.column_stack([truth.time_s, truth.position_ned_m, truth.q, truth.velocity_body_ms])
    nav_text = stack.nav_log_path.read_bytes()
    body = nav_text[nav_text.index(b"\ntime_s,"):]  # from the header on: the metadata names no path or time
    return rows.tobytes(), body


def test_a_lockstep_run_on_sensors_repeats_bit_for_bit_with_the_same_seed(tmp_path):
    a_truth, a_nav = run_unarmed(tmp_path, "a", seed=7)
    b_truth, b_nav = run_unarmed(tmp_path, "b", seed=7)
    assert a_truth == b_truth
    assert a_nav == b_nav
    nav = read_nav_log(tmp_path / "a" / "nav.csv")
    assert len(nav["time_s"]) == 1000 and np.any(nav["health"] == 2)  # the dropout degraded it, then it recovered
    assert nav["health"][-1] == 1 and np.nanmax(nav["err_pos_m"]) < 0.1
    _, c_nav = run_unarmed(tmp_path, "c", seed=8)
    assert c_nav != a_nav  # the sensor noise is the seed's
