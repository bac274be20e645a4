"""uuv-plot on a navigation log: a nav.csv written by the autopilot's own writer from the estimator fed the plant's
sensor models along the kinematic lawnmower (exact truth), drawn with its 3-sigma bounds and summarised."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from protocols.errors import ConfigError
from sitl.sensors import SensorBank
from tools import plot
from tools.nav_truth import lawnmower
from tools.plot_nav import nav_metrics
from uuv_autopilot.estimation import StateEstimation, StateSource
from uuv_autopilot.nav_log import NavLogWriter, read_nav_log
from uuv_autopilot.vehicles import load_vehicle

DURATION_S = 40.0  # 20 s aligning at rest, then moving off on the first leg


@dataclass(frozen=True)
class Truth:
    time_s: float
    position_ned_m: tuple
    q: tuple
    velocity_body_ms: tuple
    rates_body_rads: tuple


@pytest.fixture(scope="module")
def nav_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("nav") / "nav.csv"
    vehicle = load_vehicle("bluerov2_heavy")
    bank = SensorBank(vehicle, floor_depth_m=25.0, seed=2)
    est = StateEstimation(vehicle, StateSource.ESTIMATE)
    writer = NavLogWriter(path, metadata={"vehicle": "bluerov2_heavy"}, min_period_s=0.1)
    rate = vehicle.sensors.imu.rate_hz
    for k, motion in enumerate(lawnmower().run(rate_hz=rate, duration_s=DURATION_S)):
        r = bank.update(motion)
        for sample in (r.imu, r.pressure, r.magnetometer, r.dvl, r.gps):
            if sample is not None:
                est.add(sample)
        if k % 4 == 0:  # a 100 Hz tick
            est.update()
            s = motion.state
            writer.write(Truth(motion.time_s, s[0:3], s[3:7], s[7:10], s[10:13]), est)
    writer.close()
    return path


def png_ok(path) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_uuv_plot_tells_a_navigation_log_by_its_first_line_draws_it_and_prints_rms_and_p99(nav_csv, tmp_path,
                                                                                            capsys):
    assert plot.log_kind(nav_csv) == plot.KIND_NAV
    assert plot.main([str(nav_csv), "--out", str(tmp_path), "--json", str(tmp_path / "m.json")]) == plot.EXIT_OK
    out = capsys.readouterr().out
    for name in ("position_error", "velocity_error", "attitude_error"):
        png = tmp_path / f"nav_{name}.png"
        assert png.exists() and png_ok(png) and f"figure: {png}" in out
    for line in ("position", "velocity", "attitude", "heading"):
        assert any(row.strip().startswith(line) for row in out.splitlines()), out
    assert "RMS" in out and "p99" in out and "within 3 sigma" in out


def test_the_navigation_metrics_agree_with_the_error_columns_the_autopilot_wrote(nav_csv):
    log = read_nav_log(nav_csv)
    m = nav_metrics(log)
    aligned = log["health"] >= 1
    assert 0 < m.aligned_rows == aligned.sum() < m.rows  # the alignment rows are left out
    err_pos, err_att = log["err_pos_m"][aligned], log["err_att_deg"][aligned]
    assert m.rms_position_m == pytest.approx(math.sqrt(np.mean(err_pos ** 2)), rel=1e-9)
    assert m.p99_position_m == pytest.approx(np.percentile(err_pos, 99), rel=1e-9)
    assert m.rms_attitude_deg == pytest.approx(math.sqrt(np.mean(err_att ** 2)), rel=1e-9)
    # bottom lock, 20 s moving: decimetres at most and a fraction of a degree (the nav_study's order)
    assert m.p99_position_m < 0.5 and m.p99_velocity_ms < 0.05 and m.p99_attitude_deg < 1.0
    assert m.p99_heading_deg < 1.0
    assert all(0.0 <= w <= 1.0 for w in m.within_3_sigma)


def test_a_navigation_log_without_an_aligned_row_is_an_error_naming_the_file(tmp_path, capsys):
    path = tmp_path / "early.csv"
    vehicle = load_vehicle("bluerov2_heavy")
    writer = NavLogWriter(path)
    writer.write(Truth(0.0, (0.0, 0.0, 2.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3),
                 StateEstimation(vehicle, StateSource.ESTIMATE))
    writer.close()
    with pytest.raises(ConfigError, match="no row with an aligned estimate"):
        nav_metrics(read_nav_log(path))
    assert plot.main([str(path)]) == plot.EXIT_FAILED
    assert str(path) in capsys.readouterr().err
