"""uuv-plot on a controller log from the offline paper study, a truth log written by sitl.truth_log's writer,
a scenario CSV, and a file of no known kind."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from protocols.errors import ConfigError
from sitl.truth_log import TruthLogHeader, TruthLogWriter
from tools import plot
from tools.offline import Actuation
from tools.paper import PaperSettings, cycle_metrics, run
from tools.scenarios import CSV_COLUMNS, _CsvLog


@pytest.fixture(scope="module")
def paper_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("paper") / "paper_adaptive.csv"
    result = run(dataclasses.replace(PaperSettings(), duration_s=40.0), adaptive=True, log_path=str(path))
    return path, result


def png_ok(path) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_controller_log_metrics_per_cycle_match_the_paper_tool(paper_log):
    path, result = paper_log
    m = plot.analyse(path, cycle_s=20.0)
    ref = cycle_metrics(result)
    assert m.kind == "controller" and len(m.cycles) == len(ref) == 2
    for mine, theirs in zip(m.cycles, ref):
        assert mine.rms_position_error_m == pytest.approx(theirs.rms_position_error_m, rel=1e-9)
        assert mine.max_position_error_m == pytest.approx(theirs.max_position_error_m, rel=1e-9)
        assert mine.rms_attitude_error_deg == pytest.approx(theirs.rms_attitude_error_deg, rel=1e-9)
        assert mine.max_abs_tau == pytest.approx(theirs.max_abs_tau, rel=1e-9)
    assert m.max_position_error_m == pytest.approx(float(result.position_error_m.max()))
    assert m.saturation_fraction == 0.0  # ideal actuation never saturates


def test_controller_log_figures_and_printed_metrics(paper_log, tmp_path, capsys):
    path, _ = paper_log
    assert plot.main([str(path), "--out", str(tmp_path), "--cycle", "20", "--json", str(tmp_path / "m.json")]) == 0
    out = capsys.readouterr().out
    for name in ("position", "attitude_error", "tau", "theta", "lyapunov"):
        png = tmp_path / f"paper_adaptive_{name}.png"
        assert png.exists() and png_ok(png), name
    assert "position error  RMS" in out and "cycle  start s" in out
    data = json.loads((tmp_path / "m.json").read_text())
    assert data["kind"] == "controller" and len(data["cycles"]) == 2


def test_thruster_run_gets_a_thrust_figure_and_a_saturation_fraction(tmp_path):
    path = tmp_path / "thr.csv"
    settings = dataclasses.replace(PaperSettings(), duration_s=4.0, actuation=Actuation.THRUSTERS)
    run(settings, adaptive=False, log_path=str(path))
    written = plot.figures(path, str(tmp_path))
    assert str(tmp_path / "thr_thrust.png") in written
    m = plot.analyse(path)
    assert 0.0 <= m.saturation_fraction <= 1.0 and m.max_abs_thrust_n > 0.0


def write_truth_log(path, n=50):
    header = TruthLogHeader(vehicle="paper", thrusters=("t0", "t1"), esc_indices=(0, 1), physics_rate_hz=400.0,
                            odometry_rate_hz=100.0, clock="lockstep", seed=1, model_error=0.0)
    w = TruthLogWriter(path, header)
    for k in range(n):
        t = 0.01 * k
        depth = 1.0 + 0.02 * k
        half = 0.5 * 0.01 * k
        state = (0.1 * k, 0.0, depth, math.cos(half), 0.0, 0.0, math.sin(half), 0.1, 0, 0, 0, 0, 1.0)
        cmd = (1.0 if k < 10 else 0.2, -0.5)
        w.write(t, state, (40.0 * cmd[0], 40.0 * cmd[1]), cmd, k, stalled=k >= 45)
    w.close()


def test_truth_log_figures_and_metrics(tmp_path, capsys):
    path = tmp_path / "truth.csv"
    write_truth_log(path)
    m = plot.analyse(path)
    assert m.kind == "truth" and m.samples == 50
    assert m.min_depth_m == pytest.approx(1.0) and m.max_depth_m == pytest.approx(1.98)
    assert m.saturation_fraction == pytest.approx(10 / 50)
    assert m.stalled_fraction == pytest.approx(5 / 50)
    assert m.max_abs_thrust_n == pytest.approx(40.0)
    assert plot.main([str(path), "--out", str(tmp_path / "figs")]) == 0
    for name in ("trajectory", "attitude", "thrust", "commands"):
        assert png_ok(tmp_path / "figs" / f"truth_{name}.png"), name
    assert "truth log, 50 rows" in capsys.readouterr().out


def test_scenario_log_metrics_use_its_own_cycle(tmp_path, capsys):
    path = tmp_path / "scn.csv"
    log = _CsvLog(str(path), [("scenario", "paper"), ("cycle_s", "2.0")])
    for k in range(41):
        t = 0.1 * k
        err = 0.5 if t < 2.0 else 0.1
        row = dict.fromkeys(CSV_COLUMNS, 0.0)
        row.update(time_s=t, q_w=1.0, ref_q_w=1.0, tgt_q_w=1.0, pos_d_m=3.0 + err, ref_d_m=3.0, err_d_m=err,
                   err_pos_m=err, err_angle_deg=2.0 * err)
        log.write([row[c] for c in CSV_COLUMNS])
    log.close()
    assert plot.main([str(path), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    m = plot.analyse(path, cycle_s=2.0)
    assert [c.rms_position_error_m for c in m.cycles] == pytest.approx([0.5, 0.1])
    assert [c.max_attitude_error_deg for c in m.cycles] == pytest.approx([1.0, 0.2])
    assert "scenario log" in out and "    2      2.0" in out
    for name in ("position", "attitude_error", "attitude"):
        assert png_ok(tmp_path / f"scn_{name}.png")


def test_unknown_file_kind_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "other.csv"
    path.write_text("a,b\n1,2\n")
    assert plot.main([str(path)]) == 1
    err = capsys.readouterr().err
    assert "unknown kind of log" in err and "controller log" in err and "truth log" in err and "scenario log" in err
    with pytest.raises(ConfigError, match="cannot read"):
        plot.log_kind(tmp_path / "missing.csv")


def test_cycle_must_be_positive(paper_log):
    path, _ = paper_log
    assert plot.main([str(path), "--cycle", "0", "--no-figures"]) == 2
    assert np.isfinite(plot.analyse(path).rms_position_error_m)


def write_mission_run(folder, auto_from_s=0.5):
    """A stack's log folder: a truth log flown in MANUAL (a 3 m excursion east) then in AUTO (north, a sine
    0.1 m east of the line), the controller log's mode column, and the mission (a waypoint 6 m north)."""
    from tools.mission_files import write_mission
    from uuv_autopilot.controller_log import MAGIC, columns
    from uuv_autopilot.mission.items import Mission, MissionItem
    from uuv_autopilot.mission.store import encode_mission

    header = TruthLogHeader(vehicle="bluerov2_heavy", thrusters=(), esc_indices=(), physics_rate_hz=400.0,
                            odometry_rate_hz=100.0, clock="lockstep", seed=1, model_error=0.0,
                            command="uuv-plant --home 63.454,10.376,0.0,0.0")
    w = TruthLogWriter(folder / "truth.csv", header)
    names = columns(0, (), ("mode", "armed"))
    rows = []
    for k in range(160):
        t = 0.05 * k
        if t < auto_from_s:
            n, e = 0.0, 3.0 if 0.1 <= t < 0.3 else 0.0
        else:
            n = min(6.0, t - auto_from_s)
            e = 0.1 * math.sin(math.pi * n / 6.0)
        w.write(t, (n, e, 2.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6, (), (), k, stalled=False)
        row = dict.fromkeys(names, 0.0)
        row.update(time_s=t, pos_n_m=n, pos_e_m=e, pos_d_m=2.0, mode=3.0 if t >= auto_from_s else 19.0)
        rows.append(",".join(repr(row[c]) for c in names))
    w.close()
    (folder / "controller.csv").write_text("\n".join([MAGIC, ",".join(names)] + rows) + "\n")
    mission = Mission((MissionItem(0, 0, 16, x=634540000, y=103760000),
                       MissionItem(1, 1, 16, x=60000, y=0, z=2.0)))  # LOCAL_NED: 6 m north, 2 m deep
    (folder / "mission.txt").write_bytes(encode_mission(mission))
    write_mission(folder / "other.plan", Mission(mission.items[:1] + (MissionItem(1, 1, 16, x=0, y=60000, z=2.0),)))


def test_a_truth_log_with_its_mission_beside_it_draws_the_mission_and_measures_the_track_off_it_in_auto(
        tmp_path, capsys):
    write_mission_run(tmp_path)
    path = tmp_path / "truth.csv"
    m = plot.analyse(path)
    # the sine's 0.1 m, not the MANUAL excursion's 3 m: only the AUTO rows count, from where AUTO started
    assert m.max_off_mission_path_m == pytest.approx(0.1, abs=1e-3)
    assert m.mission_file == str(tmp_path / "mission.txt")
    assert plot.main([str(path), "--out", str(tmp_path / "figs")]) == 0
    assert png_ok(tmp_path / "figs" / "truth_trajectory.png")
    assert "mission path    0.100 m at most off it in AUTO" in capsys.readouterr().out
    # another mission (6 m east) given on the command line: the track is then up to 6 m off it
    other = plot.analyse(path, mission_file=str(tmp_path / "other.plan"))
    assert other.max_off_mission_path_m == pytest.approx(6.0, abs=1e-6)  # at the end: 6 m north of its start


def test_planned_path_is_autos_carrot_with_each_navigation_item_where_it_is_reached():
    from tools.mission_path import origin_from_command, planned_path
    from uuv_autopilot.mission.items import Mission, MissionItem

    mission = Mission((MissionItem(0, 0, 16), MissionItem(1, 1, 16, x=40000, y=0, z=3.0),
                       MissionItem(2, 2, 178, param2=0.3), MissionItem(3, 1, 18, param1=1.0, param3=2.0, x=40000,
                                                                        y=40000, z=3.0), MissionItem(4, 1, 21)))
    origin = origin_from_command("uuv-plant --home 47.0,8.0,400.0,0.0")
    assert (origin.lat_deg, origin.alt_m) == (47.0, 400.0)
    path = planned_path(mission, origin, (0.0, 0.0, 3.0))
    assert path.complete and [seq for seq, _ in path.reached] == [1, 3, 4]
    east = path.points_m[:, 1]
    assert east.max() == pytest.approx(6.0, abs=0.01)  # round the circle of 2 m about (4, 4): out to east 6
    assert path.points_m[-1][2] == pytest.approx(0.1)  # NAV_LAND: up to SURFACE_DEPTH (-10 cm: 10 cm deep)
