"""Thruster model: static curve, exact first-order rotor lag, failures, ESC readings."""

from __future__ import annotations

import math

import pytest
from plant_test_vehicles import CURVE, heavy_layout, thruster

from sitl.thrusters import ThrusterBank


def one(time_constant_s=0.1, **kw):
    return ThrusterBank([thruster("t", 0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), time_constant_s=time_constant_s)], **kw)


def test_step_response_is_the_first_order_exponential():
    bank = one(0.2)
    bank.set_command(0, 0.8)
    demand = CURVE.thrust_from_command(0.8)
    h = 0.0025
    for k in range(1, 401):
        bank.step(h)
        expected = demand * (1.0 - math.exp(-k * h / 0.2))
        assert bank.thrust_n[0] == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_mean_thrust_is_the_exact_average_of_the_exponential_over_the_step():
    bank = one(0.1)
    bank.set_command(0, -0.6)
    fd = CURVE.thrust_from_command(-0.6)
    bank.step(0.01)
    f0 = bank.thrust_n[0]
    mean = bank.step(0.05)[0]
    # (1/h) integral_0^h fd + (f0 - fd) exp(-t/T) dt
    exact = fd + (f0 - fd) * 0.1 / 0.05 * (1.0 - math.exp(-0.05 / 0.1))
    assert mean == pytest.approx(exact, rel=1e-12)


def test_lag_discretisation_does_not_depend_on_the_step_size():
    a, b = one(0.15), one(0.15)
    for bank in (a, b):
        bank.set_command(0, 0.5)
    for _ in range(40):
        a.step(0.0025)
    for _ in range(10):
        b.step(0.01)
    assert a.thrust_n[0] == pytest.approx(b.thrust_n[0], rel=1e-12)


@pytest.mark.parametrize("u", [-1.5, -1.0, -0.55, -0.1, 0.0, 0.05, 0.1, 0.3, 1.0, 2.0])
def test_steady_thrust_is_the_static_curve(u):
    bank = one(0.05)
    bank.set_command(0, u)
    for _ in range(200):
        bank.step(0.01)
    assert bank.thrust_n[0] == pytest.approx(CURVE.thrust_from_command(u), abs=1e-9)


def test_curve_is_asymmetric_with_a_deadband_and_saturates():
    assert CURVE.thrust_from_command(0.09) == 0.0
    assert CURVE.thrust_from_command(1.0) == 50.0
    assert CURVE.thrust_from_command(-1.0) == -40.0
    assert CURVE.thrust_from_command(0.55) == pytest.approx(25.0)


def test_failed_thruster_gives_no_thrust_whatever_its_command():
    bank = ThrusterBank(heavy_layout())
    bank.set_commands([0.7] * 8)
    for _ in range(50):
        bank.step(0.01)
    bank.fail(3)
    assert bank.thrust_n[3] == 0.0
    bank.set_command(3, -1.0)
    mean = bank.step(0.01)
    assert mean[3] == 0.0 and bank.thrust_n[3] == 0.0
    assert bank.thrust_n[2] > 0.0
    r = bank.readings()[3]
    assert r.failed and r.rpm == 0.0 and r.current_a == 0.0


def test_readings_follow_the_rotor_and_electrical_model():
    bank = ThrusterBank(heavy_layout(), supply_resistance_ohm=0.05)
    commands = [1.0, -1.0, 0.55, 0.0, 0.3, -0.4, 0.8, 0.2]
    bank.set_commands(commands)
    for _ in range(300):
        bank.step(0.01)
    readings = bank.readings()
    currents = []
    for u, r in zip(commands, readings):
        f = CURVE.thrust_from_command(u)
        limit = 50.0 if f >= 0.0 else 40.0
        rpm = math.copysign(3000.0 * math.sqrt(abs(f) / limit), f) if f else 0.0
        current = (20.0 if f >= 0.0 else 16.0) * (abs(f) / limit) ** 1.5
        assert r.rpm == pytest.approx(rpm, rel=1e-6, abs=1e-6)
        assert r.current_a == pytest.approx(current, rel=1e-6, abs=1e-9)
        currents.append(current)
    for r in readings:
        assert r.voltage_v == pytest.approx(16.0 - 0.05 * sum(currents), rel=1e-9)
    assert readings[0].power_rating_pct == 100 and readings[3].power_rating_pct == 0


def test_thrust_gain_scales_thrust_but_not_the_electrical_model_of_the_rotor():
    bank = ThrusterBank([thruster("t", 0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))], thrust_gains=[1.2])
    bank.set_command(0, 1.0)
    for _ in range(300):
        bank.step(0.01)
    assert bank.thrust_n[0] == pytest.approx(60.0)
    assert bank.readings()[0].rpm == pytest.approx(3000.0)


def test_bad_arguments_are_refused_with_a_reason():
    with pytest.raises(ValueError, match="at least one thruster"):
        ThrusterBank([])
    with pytest.raises(ValueError, match="thrust_gains"):
        ThrusterBank(heavy_layout(), thrust_gains=[1.0])
    with pytest.raises(ValueError, match="8 thrusters"):
        ThrusterBank(heavy_layout()).set_commands([0.0])
    with pytest.raises(ValueError, match="> 0 s"):
        one().step(0.0)
