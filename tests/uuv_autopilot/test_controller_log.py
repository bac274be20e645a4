"""The controller log: what is written reads back, column by column."""

import math

import pytest

from protocols.errors import ConfigError
from uuv_autopilot.controller_log import ControllerLogWriter, columns, is_controller_log, read_log
from uuv_autopilot.gnc.controller import Controller, ControllerSettings, Setpoint
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.reference_attitude import AttitudeTarget
from uuv_autopilot.gnc.reference_position import PositionTarget
from uuv_autopilot.vehicles import load_vehicle


def _one_period():
    c = Controller(Model.from_vehicle(load_vehicle("paper")), ControllerSettings(dt_s=0.1))
    s = c.initial_state(position_m=(0, 0, 1), q=(1, 0, 0, 0))
    sp = Setpoint(PositionTarget((1, 2, 3)), AttitudeTarget((1, 0, 0, 0)))
    _, out = c.update(s, position_m=(0.5, 0, 1), q=(1, 0, 0, 0), nu=(0.1,) + (0.0,) * 5, setpoint=sp)
    return s, out


def test_written_rows_read_back_with_their_units(tmp_path):
    s, out = _one_period()
    path = tmp_path / "c.csv"
    with ControllerLogWriter(path, n_thrusters=0, extra=("mode",), metadata={"vehicle": "paper"}) as w:
        for k in range(3):
            w.write(time_s=0.1 * k, position_m=(0.5, 0, 1), q=(1, 0, 0, 0), nu=(0.1,) + (0.0,) * 5,
                    state=s, output=out, extra=(4,))
    log = read_log(path)
    assert is_controller_log(path)
    assert log.names == columns(0, (), ("mode",))
    assert dict(log.metadata) == {"vehicle": "paper"}
    assert list(log["time_s"]) == pytest.approx([0.0, 0.1, 0.2])
    assert log["err_n_m"][0] == pytest.approx(0.5, abs=1e-3)  # x - x_d, the reference one step toward 1 m
    assert log["tau_X_n"][0] == pytest.approx(out.tau_demanded[0])
    assert math.isnan(log["V45_j"][0])
    assert log["mode"][2] == 4


def test_a_run_killed_mid_row_keeps_the_complete_rows(tmp_path):
    s, out = _one_period()
    path = tmp_path / "c.csv"
    with ControllerLogWriter(path, n_thrusters=0) as w:
        w.write(time_s=0.0, position_m=(0, 0, 1), q=(1, 0, 0, 0), nu=(0.0,) * 6, state=s, output=out)
    with open(path, "a") as f:
        f.write("0.1,0.0,0.")
    assert read_log(path).data.shape[0] == 1


def test_another_file_is_refused_with_the_expected_first_line(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match="controller log v1"):
        read_log(path)


def test_parameters_the_running_law_does_not_estimate_are_logged_as_nan(tmp_path):
    from uuv_autopilot.gnc.controller import AdaptationSettings
    from uuv_autopilot.gnc.regressor import ALL_GROUPS, ParameterGroup

    c = Controller(Model.from_vehicle(load_vehicle("paper")),
                   ControllerSettings(dt_s=0.1, adaptation=AdaptationSettings(groups=(ParameterGroup.RESTORING,))))
    s = c.initial_state(position_m=(0, 0, 1), q=(1, 0, 0, 0))
    sp = Setpoint(PositionTarget((1, 2, 3)), AttitudeTarget((1, 0, 0, 0)))
    _, out = c.update(s, position_m=(0.5, 0, 1), q=(1, 0, 0, 0), nu=(0.1,) + (0.0,) * 5, setpoint=sp)
    every = tuple(n for g in ALL_GROUPS for n in g.parameter_names)
    path = tmp_path / "c.csv"
    with ControllerLogWriter(path, n_thrusters=0, theta_names=every) as w:
        w.write(time_s=0.0, position_m=(0.5, 0, 1), q=(1, 0, 0, 0), nu=(0.1,) + (0.0,) * 5, state=s, output=out)
    log = read_log(path)
    restoring = [n for n in every if n in out.theta_names]
    assert restoring and all(math.isfinite(log[f"theta_{n}"][0]) for n in restoring)
    assert all(math.isnan(log[f"theta_{n}"][0]) for n in every if n not in restoring)


def test_a_log_rate_keeps_one_row_per_period_of_the_log_time(tmp_path):
    s, out = _one_period()
    path = tmp_path / "c.csv"
    with ControllerLogWriter(path, n_thrusters=0, min_period_s=0.05) as w:
        for k in range(101):  # 1 s at 100 Hz
            w.write(time_s=0.01 * k, position_m=(0, 0, 1), q=(1, 0, 0, 0), nu=(0.0,) * 6, state=s, output=out)
    assert list(read_log(path)["time_s"]) == pytest.approx([0.05 * j for j in range(21)], abs=1e-9)


def test_the_controller_log_and_the_tlog_share_one_cap_and_stop_at_whole_records(tmp_path, caplog):
    from uuv_autopilot.gcs_link import TlogWriter
    from uuv_autopilot.log_budget import LogBudget

    s, out = _one_period()
    budget = LogBudget(20_000)
    tlog = TlogWriter(tmp_path / "a.tlog", budget=budget)
    path = tmp_path / "c.csv"
    with ControllerLogWriter(path, n_thrusters=0, budget=budget) as w:
        for k in range(100):
            w.write(time_s=0.01 * k, position_m=(0, 0, 1), q=(1, 0, 0, 0), nu=(0.0,) * 6, state=s, output=out)
            tlog.write(b"\xfd" + bytes(40))
    tlog.close()
    total = path.stat().st_size + (tmp_path / "a.tlog").stat().st_size
    assert 19_000 < total <= 20_000 and budget.spent
    assert (tmp_path / "a.tlog").stat().st_size % 49 == 0  # whole packets: 8-byte time + 41
    assert 0 < read_log(path).data.shape[0] < 100  # whole rows: it reads back
    assert sum("reached their cap of 0.02 MB (--log-max-mb)" in r.getMessage() for r in caplog.records) == 1
