"""uuv-plot's time series: lines broken at disarmed gaps, theta^ by family with its nominal and true values."""

from __future__ import annotations

import random

import numpy as np
import pytest

from sitl.physics import PlantParameters, perturb_model
from sitl.truth_log import TruthLogHeader, TruthLogWriter
from tools import plot
from tools.plot_series import FAMILIES, break_gaps, theta_families, theta_reference
from uuv_autopilot.controller_log import ControllerLogWriter
from uuv_autopilot.gnc.controller import AdaptationSettings, Controller, ControllerSettings, Setpoint
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.reference_attitude import AttitudeTarget
from uuv_autopilot.gnc.reference_position import PositionTarget
from uuv_autopilot.gnc.regressor import ALL_GROUPS, ParameterGroup
from uuv_autopilot.vehicles import load_vehicle

EVERY = tuple(n for g in ALL_GROUPS for n in g.parameter_names)


def test_a_nan_row_goes_into_each_gap_and_nowhere_else():
    t = np.array([0.0, 0.1, 0.2, 0.3, 5.0, 5.1, 5.2, 9.0, 9.1])
    x = np.arange(len(t), dtype=float)
    t2, x2 = break_gaps(t, x)
    assert len(t2) == len(t) + 2 and np.isnan(x2).sum() == 2
    assert np.isnan(x2[4]) and 0.3 < t2[4] < 5.0 and np.isnan(x2[8]) and 5.2 < t2[8] < 9.0
    assert list(x2[~np.isnan(x2)]) == list(x)  # the rows themselves untouched, in order
    steady = np.arange(0.0, 1.0, 0.01)
    assert break_gaps(steady, steady)[1] is steady  # no gap: nothing inserted
    rows = np.ones((len(t), 3))
    assert break_gaps(t, rows)[1].shape == (len(t) + 2, 3)  # a 2-D block gets whole NaN rows


def test_theta_is_grouped_by_family_and_unit_in_the_regressors_order():
    families = theta_families(EVERY)
    assert [f[0] for f in families] == [f[0] for f in FAMILIES]
    assert families[0] == ("inertia, translation", "kg", ("m_u", "m_v", "m_w"))
    assert families[1] == ("inertia, rotation", "kg m^2", ("m_p", "m_q", "m_r"))
    assert sum(len(f[2]) for f in families) == len(EVERY) == 28
    assert theta_families(("m_u", "f_dist_d")) == [("inertia, translation", "kg", ("m_u",)),
                                                   ("disturbance, force (NED)", "N", ("f_dist_d",))]


def _truth_header(path, *, model_error, seed):
    header = TruthLogHeader(vehicle="bluerov2_heavy", thrusters=("t",), esc_indices=(0,), physics_rate_hz=400.0,
                            odometry_rate_hz=100.0, clock="lockstep", seed=seed, model_error=model_error)
    TruthLogWriter(path, header).close()


def test_the_true_values_are_the_plants_model_with_its_seeded_error(tmp_path):
    _truth_header(tmp_path / "truth.csv", model_error=0.3, seed=3)
    ref = theta_reference("bluerov2_heavy", tmp_path / "controller.csv")
    vehicle = load_vehicle("bluerov2_heavy")
    nominal = Model.from_vehicle(vehicle)
    plant = perturb_model(PlantParameters.from_vehicle(vehicle), 0.3, random.Random("3:model-error")).model
    assert ref.nominal["m_u"] == nominal.M[0][0] and ref.nominal["d_lin_q"] == nominal.d_lin[4]
    assert ref.true["m_u"] == plant.M[0][0] and ref.true["m_u"] != ref.nominal["m_u"]
    assert ref.true["w_minus_b_n"] == pytest.approx(plant.W - plant.B)
    assert "model error 0.3, seed 3" in ref.true_source


def test_without_a_truth_log_only_the_nominal_values_are_known(tmp_path):
    ref = theta_reference("paper", tmp_path / "controller.csv")
    assert ref.nominal and not ref.true and "no plant truth log" in ref.true_source
    assert theta_reference("no_such_vehicle", tmp_path / "c.csv") is None
    offline = theta_reference("paper", tmp_path / "c.csv", offline=True)
    assert offline.true == offline.nominal


def test_a_session_log_with_disarmed_gaps_gets_broken_lines_and_a_theta_panel_per_family(tmp_path):
    vehicle = load_vehicle("bluerov2_heavy")
    settings = ControllerSettings(dt_s=0.1, adaptation=AdaptationSettings(
        groups=(ParameterGroup.INERTIA, ParameterGroup.DISTURBANCE)))
    c = Controller(Model.from_vehicle(vehicle), settings)
    s = c.initial_state(position_m=(0, 0, 1), q=(1, 0, 0, 0))
    sp = Setpoint(PositionTarget((1, 0, 2)), AttitudeTarget((1, 0, 0, 0)))
    path = tmp_path / "controller.csv"
    _truth_header(tmp_path / "truth.csv", model_error=0.2, seed=1)
    with ControllerLogWriter(path, n_thrusters=0, theta_names=EVERY, metadata={"vehicle": vehicle.name},
                             extra=("mode", "armed")) as w:
        for k in list(range(50)) + list(range(300, 350)):  # armed, 25 s disarmed, armed again
            s, out = c.update(s, position_m=(0.0, 0, 1), q=(1, 0, 0, 0), nu=(0.0,) * 6, setpoint=sp)
            w.write(time_s=0.1 * k, position_m=(0.0, 0, 1), q=(1, 0, 0, 0), nu=(0.0,) * 6, state=s, output=out,
                    extra=(4.0, 1.0))
    written = plot.figures(path, str(tmp_path))
    assert str(tmp_path / "controller_theta.png") in written
    # the lines of every figure break at the gap: the figures are drawn from break_gaps' rows
    log = plot.read_log(path)
    t, data = break_gaps(log["time_s"], log.data)
    assert len(t) == len(log["time_s"]) + 1 and np.isnan(data[50]).all()
