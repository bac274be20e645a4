"""Truth log: documented CSV format, exact float round trip, truncated tail, clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.truth_log import TruthLogHeader, TruthLogWriter, column_names, read_truth_log

HEADER = TruthLogHeader(
    vehicle="test", thrusters=("a", "b"), esc_indices=(0, 3), physics_rate_hz=400.0, odometry_rate_hz=100.0,
    clock="lockstep", seed=5, model_error=0.3, command="uuv-plant --seed 5",
)


def write_rows(path, rows=3):
    w = TruthLogWriter(path, HEADER)
    for k in range(rows):
        t = k * 0.01
        state = (t, -t, 1.0 + t, math.cos(t), 0.0, 0.0, math.sin(t), 0.1 / 3, 0.0, 0.0, 0.0, 0.0, 1e-17)
        w.write(t, state, (1.0 / 3.0 + k, -2.5), (0.25, -0.125 * k), k, k == 2)
    w.close()
    w.close()  # idempotent


def test_rows_read_back_bit_for_bit_with_the_header(tmp_path):
    path = tmp_path / "t.csv"
    write_rows(path)
    log = read_truth_log(path)
    assert log.header == HEADER
    assert log.time_s.tolist() == [0.0, 0.01, 0.02]
    assert log.thrust_n[:, 0].tolist() == [1.0 / 3.0, 1.0 / 3.0 + 1, 1.0 / 3.0 + 2]
    assert log.velocity_body_ms[0, 0] == 0.1 / 3 and log.rates_body_rads[0, 2] == 1e-17
    assert log.q[1].tolist() == [math.cos(0.01), 0.0, 0.0, math.sin(0.01)]
    assert log.commands[2].tolist() == [0.25, -0.25]
    assert log.rawcommands.tolist() == [0, 1, 2] and log.stalled.tolist() == [False, False, True]


def test_file_is_documented_csv_with_a_commented_header(tmp_path):
    path = tmp_path / "t.csv"
    write_rows(path, rows=1)
    lines = path.read_text().splitlines()
    assert lines[0] == "# format: uuv-plant truth log 1"
    assert "# thrusters: a,b" in lines and "# seed: 5" in lines
    assert lines[10] == ",".join(column_names(2))
    assert lines[10].startswith("time_s,x_m,y_m,z_m,qw,qx,qy,qz,u_ms") and lines[10].endswith("rawcommands,stalled")
    data = np.loadtxt(path, delimiter=",", comments="#", skiprows=11, ndmin=2)
    assert data.shape == (1, 14 + 4 + 2)


def test_a_row_cut_short_at_the_end_is_dropped(tmp_path):
    path = tmp_path / "t.csv"
    write_rows(path)
    text = path.read_text()
    path.write_text(text[:-25])
    assert len(read_truth_log(path).time_s) == 2


def test_corrupt_rows_and_foreign_files_are_reported_with_the_line(tmp_path):
    path = tmp_path / "t.csv"
    write_rows(path)
    lines = path.read_text().splitlines(keepends=True)
    lines[12] = "1,2,3\n"
    path.write_text("".join(lines))
    with pytest.raises(ValueError, match=r"t\.csv:13: not a row of 20 numbers"):
        read_truth_log(path)
    other = tmp_path / "o.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a truth log"):
        read_truth_log(other)


def test_writer_refuses_rows_of_the_wrong_shape_and_writes_after_close(tmp_path):
    w = TruthLogWriter(tmp_path / "t.csv", HEADER)
    with pytest.raises(ValueError, match="13 state values and 2 thrusts"):
        w.write(0.0, (0.0,) * 13, (0.0,), (0.0, 0.0), 0, False)
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write(0.0, (0.0,) * 13, (0.0, 0.0), (0.0, 0.0), 0, False)


def _row(w, k, dt=0.01):
    t = k * dt
    w.write(t, (t, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0), k, False)


def test_a_log_rate_keeps_one_row_per_period_of_simulated_time(tmp_path):
    path = tmp_path / "t.csv"
    w = TruthLogWriter(path, HEADER, min_period_s=0.1)
    for k in range(101):  # 1 s at the 100 Hz sim link
        _row(w, k)
    w.close()
    times = read_truth_log(path).time_s
    assert times.tolist() == pytest.approx([0.1 * j for j in range(11)], abs=1e-9)


def test_a_size_cap_stops_at_a_whole_row_and_says_so_once(tmp_path, caplog):
    path = tmp_path / "t.csv"
    w = TruthLogWriter(path, HEADER, max_bytes=2000)
    for k in range(200):
        _row(w, k)
    w.close()
    assert path.stat().st_size <= 2000 and w.full
    log = read_truth_log(path)  # still a readable log: whole rows only
    n = len(log.time_s)
    assert 0 < n < 200 and log.time_s.tolist() == pytest.approx([0.01 * j for j in range(n)])
    warnings = [r.getMessage() for r in caplog.records if "cap" in r.getMessage()]
    assert warnings == [f"truth log {path} reached its cap of 0.002 MB (--log-max-mb): no more rows"]


def test_the_header_reads_alone(tmp_path):
    from sitl.truth_log import read_truth_header

    path = tmp_path / "t.csv"
    write_rows(path)
    assert read_truth_header(path) == HEADER
