"""Properties of the GNC pipeline (uuv_autopilot.gnc.controller)."""

import dataclasses
import math

import pytest

from uuv_autopilot.gnc.allocation import Allocator
from uuv_autopilot.gnc.controller import AdaptationSettings, Controller, ControllerSettings, Setpoint
from uuv_autopilot.gnc.dynamics import make_rk4
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.reference_attitude import AttitudeTarget
from uuv_autopilot.gnc.reference_position import PositionTarget
from uuv_autopilot.gnc.regressor import ParameterGroup
from uuv_autopilot.vehicles import load_vehicle


@pytest.fixture(scope="module")
def rov():
    v = load_vehicle("bluerov2_heavy")
    return v, Model.from_vehicle(v), Allocator.from_vehicle(v)


def _fly(controller, model, setpoint, seconds, x0=(0.0, 0.0, 2.0), q0=(1.0, 0.0, 0.0, 0.0), failed=frozenset()):
    step = make_rk4(model)
    state = controller.initial_state(position_m=x0, q=q0)
    x = tuple(x0) + tuple(q0) + (0.0,) * 6
    out = None
    dt = controller.settings.dt_s
    for _ in range(int(round(seconds / dt))):
        state, out = controller.update(state, position_m=x[0:3], q=x[3:7], nu=x[7:13], setpoint=setpoint,
                                       failed=failed)
        for _ in range(4):
            x = step(x, out.tau_achieved, dt / 4)
    return x, state, out


def test_pipeline_settles_at_a_position_and_attitude_step(rov):
    vehicle, model, allocator = rov
    c = Controller(model, ControllerSettings(dt_s=0.05), allocator)
    q_t = (math.cos(0.5), 0.0, 0.0, math.sin(0.5))  # 57 deg yaw
    x, _, out = _fly(c, model, Setpoint(PositionTarget((1.0, -0.5, 2.5)), AttitudeTarget(q_t)), 40.0)
    assert math.dist(x[0:3], (1.0, -0.5, 2.5)) < 0.02
    assert out.tracking.error_angle_rad < math.radians(0.5)
    assert not any(out.saturated_axes)


def test_wrench_override_replaces_only_the_overridden_axes(rov):
    _, model, _ = rov
    c = Controller(model, ControllerSettings(dt_s=0.05))
    s0 = c.initial_state(position_m=(0, 0, 1), q=(1, 0, 0, 0))
    kw = dict(position_m=(0.3, 0, 1), q=(1, 0, 0, 0), nu=(0.1, 0.0, 0.0, 0.0, 0.0, 0.05))
    free = Setpoint(PositionTarget((0, 0, 1)), AttitudeTarget((1, 0, 0, 0)))
    pilot = Setpoint(free.position, free.attitude, (12.0, None, -3.0, None, None, None))
    _, a = c.update(s0, setpoint=free, **kw)
    _, b = c.update(s0, setpoint=pilot, **kw)
    assert b.tau_demanded[0] == 12.0 and b.tau_demanded[2] == -3.0
    for i in (1, 3, 4, 5):
        assert b.tau_demanded[i] == a.tau_demanded[i]


def test_adaptation_freezes_while_the_thrusters_saturate(rov):
    vehicle, model, _ = rov
    weak = Allocator.from_vehicle(vehicle)
    tiny = Allocator(weak.effectiveness, [0.5] * 8, [0.5] * 8)
    settings = ControllerSettings(dt_s=0.05, adaptation=AdaptationSettings(groups=(ParameterGroup.INERTIA,)))
    c = Controller(model, settings, tiny)
    s0 = c.initial_state(position_m=(0, 0, 1), q=(1, 0, 0, 0))
    sp = Setpoint(PositionTarget((5, 0, 1)), AttitudeTarget((1, 0, 0, 0)))
    s1, out = c.update(s0, position_m=(0, 0, 1), q=(1, 0, 0, 0), nu=(-5.0, 0, 0, 0, 0, 0), setpoint=sp)
    assert any(out.saturated_axes) and out.adaptation_frozen
    assert s1.adaptive == s0.adaptive


def test_adaptation_moves_theta_when_not_saturated(rov):
    _, model, allocator = rov
    settings = ControllerSettings(dt_s=0.05, adaptation=AdaptationSettings(groups=(ParameterGroup.INERTIA,)))
    c = Controller(model, settings, allocator)
    s0 = c.initial_state(position_m=(0, 0, 1), q=(1, 0, 0, 0))
    sp = Setpoint(PositionTarget((0.2, 0, 1)), AttitudeTarget((1, 0, 0, 0)))
    s1, out = c.update(s0, position_m=(0, 0, 1), q=(1, 0, 0, 0), nu=(-0.05, 0, 0, 0, 0, 0), setpoint=sp)
    assert not out.adaptation_frozen
    assert s1.adaptive.theta_hat != s0.adaptive.theta_hat


def test_failed_thruster_is_excluded_and_the_pose_still_held(rov):
    vehicle, model, allocator = rov
    c = Controller(model, ControllerSettings(dt_s=0.05), allocator)
    sp = Setpoint(PositionTarget((0.5, 0.0, 2.0)), AttitudeTarget((1, 0, 0, 0)))
    x, _, out = _fly(c, model, sp, 30.0, failed=frozenset({0}))
    assert out.thrust_n[0] == 0.0
    assert math.dist(x[0:3], (0.5, 0.0, 2.0)) < 0.05


def test_upside_down_target_is_reached_without_singularity(rov):
    _, model, allocator = rov
    c = Controller(model, ControllerSettings(dt_s=0.05), allocator)
    sp = Setpoint(PositionTarget((0, 0, 2)), AttitudeTarget((0.0, 1.0, 0.0, 0.0)))  # 180 deg roll
    x, _, out = _fly(c, model, sp, 40.0)
    assert out.tracking.error_angle_rad < math.radians(1.0)
    assert abs(abs(x[4]) - 1.0) < 1e-3


def test_adaptation_freezes_while_the_pilot_overrides_an_axis(rov):
    _, model, allocator = rov
    settings = ControllerSettings(dt_s=0.05, adaptation=AdaptationSettings(groups=(ParameterGroup.INERTIA,)))
    c = Controller(model, settings, allocator)
    s0 = c.initial_state(position_m=(0, 0, 1), q=(1, 0, 0, 0))
    pilot = Setpoint(PositionTarget((0.2, 0, 1)), AttitudeTarget((1, 0, 0, 0)), (2.0, None, None, None, None, None))
    s1, out = c.update(s0, position_m=(0, 0, 1), q=(1, 0, 0, 0), nu=(-0.05, 0, 0, 0, 0, 0), setpoint=pilot)
    assert out.adaptation_frozen and s1.adaptive == s0.adaptive


def test_singular_w_gain_is_bounded_by_the_sample_time(rov):
    from uuv_autopilot.gnc.control import TrackingGains
    from uuv_autopilot.gnc.lyapunov_w import WKind, WShape

    _, model, _ = rov
    gains = TrackingGains(c=1.0, w=WShape(WKind.NEG_LOG_ABS, 1, dw_limit=20.0))
    slow = Controller(model, ControllerSettings(dt_s=0.1, gains=gains))
    fast = Controller(model, ControllerSettings(dt_s=0.01, gains=gains))
    assert slow.law.gains.w.dw_limit * 1.0 * 0.1 <= 0.5
    assert fast.law.gains.w.dw_limit == 20.0
    with pytest.raises(ValueError, match="too steep"):
        Controller(model, ControllerSettings(dt_s=0.5, gains=TrackingGains(c=2.0, w=WShape(WKind.INV_ABS_POW, 3))))


def test_an_adaptive_controller_refuses_a_missing_adaptive_state(rov):
    _, model, _ = rov
    c = Controller(model, ControllerSettings(dt_s=0.05, adaptation=AdaptationSettings()))
    s = c.initial_state(position_m=(0, 0, 1), q=(1, 0, 0, 0))
    with pytest.raises(ValueError, match="AdaptiveState"):
        c.track(None, position_m=(0, 0, 1), q=(1, 0, 0, 0), nu=(0.0,) * 6,
                position_ref=s.position_ref, attitude_ref=s.attitude_ref)


def test_a_new_target_acts_in_the_period_it_arrives(rov):
    _, model, allocator = rov
    c = Controller(model, ControllerSettings(dt_s=0.01), allocator)
    s0 = c.initial_state(position_m=(0, 0, 2), q=(1, 0, 0, 0))
    kw = dict(position_m=(0, 0, 2), q=(1, 0, 0, 0), nu=(0.0,) * 6)
    _, hold = c.update(s0, setpoint=Setpoint(PositionTarget((0, 0, 2)), AttitudeTarget((1, 0, 0, 0))), **kw)
    s1, move = c.update(s0, setpoint=Setpoint(PositionTarget((5, 0, 2)), AttitudeTarget((1, 0, 0, 0))), **kw)
    assert move.thrust_n != hold.thrust_n
    assert s1.position_ref.x_d[0] > 0.0  # the reference the law used already stepped toward the target


def test_with_a_lag_compensator_the_command_leads_the_allocated_thrust_and_a_clamp_freezes_adaptation(rov):
    from uuv_autopilot.gnc.actuator import RotorLagCompensator

    vehicle, model, allocator = rov
    lag = RotorLagCompensator(time_constants_s=[t.time_constant_s for t in vehicle.thrusters], dt_s=0.01,
                              horizon_periods=3.0, max_forward_n=[t.max_forward_n for t in vehicle.thrusters],
                              max_reverse_n=[t.max_reverse_n for t in vehicle.thrusters])
    settings = ControllerSettings(dt_s=0.01, adaptation=AdaptationSettings(groups=(ParameterGroup.INERTIA,),
                                                                            theta0=[model.M[i][i] for i in range(6)]))
    c = Controller(model, settings, allocator, lag)
    state = c.initial_state(position_m=(0.0, 0.0, 2.0), q=(1.0, 0.0, 0.0, 0.0))
    small = Setpoint(PositionTarget((0.02, 0.0, 2.0)), AttitudeTarget((1.0, 0.0, 0.0, 0.0)))
    nxt, out = c.update(state, position_m=(0.0, 0.0, 2.0), q=(1.0, 0.0, 0.0, 0.0), nu=(0.0,) * 6, setpoint=small)
    # from rest the demand jumps ahead of the allocation (it reaches it after the horizon), and F^ moves toward it
    assert not out.lag_limited and not out.adaptation_frozen
    assert max(abs(d) for d in out.command_n) > 3.0 * max(abs(f) for f in out.thrust_n) > 0.0
    assert nxt.rotor != state.rotor
    # a reference 5 m ahead: a thrust the thrusters make, but not from rest within the horizon
    ahead = dataclasses.replace(state, position_ref=dataclasses.replace(state.position_ref, x_d=(5.0, 0.0, 2.0)))
    _, out = c.track(ahead.adaptive, position_m=(0.0, 0.0, 2.0), q=(1.0, 0.0, 0.0, 0.0), nu=(0.0,) * 6,
                     position_ref=ahead.position_ref, attitude_ref=ahead.attitude_ref, rotor=ahead.rotor)[1:]
    # then the demand is clamped, and theta^ learns nothing from that period
    assert not any(out.saturated_axes) and out.lag_limited and out.adaptation_frozen
    with pytest.raises(ValueError, match="rotor lag"):
        c.track(state.adaptive, position_m=(0, 0, 2), q=(1, 0, 0, 0), nu=(0.0,) * 6,
                position_ref=state.position_ref, attitude_ref=state.attitude_ref)


def test_a_compensator_of_another_period_is_refused(rov):
    from uuv_autopilot.gnc.actuator import RotorLagCompensator

    vehicle, model, allocator = rov
    lag = RotorLagCompensator(time_constants_s=[0.1] * 8, dt_s=0.02, horizon_periods=1.0,
                              max_forward_n=[50.0] * 8, max_reverse_n=[40.0] * 8)
    with pytest.raises(ValueError, match="period"):
        Controller(model, ControllerSettings(dt_s=0.01), allocator, lag)
