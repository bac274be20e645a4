"""Scenario descriptions (pure: continuity, feed-forward consistency) and the runner against a fake vehicle
whose clock runs faster than the wall clock (pacing on vehicle time)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fake_vehicle import FakeVehicle

from protocols.ardusub import Severity
from tools import scenarios
from tools.gcs_client import GcsClient
from tools.offline import PaperReference
from tools.scenarios import StartPose, TrajectorySample, build, check_depths, read_scenario_log
from tools.square_wave import PAPER_AXIS, paper_angle_target_rad, paper_position_target_m
from tools.stack import free_udp_port as free_port
from uuv_autopilot.gnc.attitude import error_angle, error_quaternion, u_matrix
from uuv_autopilot.gnc.reference_attitude import AngleAxisReference
from uuv_autopilot.gnc.reference_position import PositionReference


def body_rates_from_q(q_prev, q_next, q_mid, dt):
    """omega = 2 U(q)^T q_dot (eq. 7) with a central difference of q."""
    q_dot = [(b - a) / (2 * dt) for a, b in zip(q_prev, q_next)]
    u = np.array(u_matrix(q_mid))
    return 2.0 * u.T @ np.array(q_dot)


def pure_series(scenario, dt=1e-3, t_max=None):
    t = np.arange(0.0, (t_max or scenario.duration_s), dt)
    return t, [scenario.sample(float(x)) for x in t]


# -- paper ---------------------------------------------------------------------------------------------------


def test_paper_setpoints_are_the_offline_study_reference_on_the_grid():
    sc = scenarios.paper(rate_hz=10.0, duration_s=30.0)
    dt = 0.1
    ref = PaperReference(
        position=PositionReference(bandwidth_rads=1.0, dt_s=dt),
        attitude=AngleAxisReference(axis=PAPER_AXIS, bandwidth_rads=1.0, dt_s=dt),
        position_target=lambda t: paper_position_target_m(t, direction=(1.0, 1.0, 1.0)),
        angle_target=paper_angle_target_rad,
    )
    state = ref.initial()
    for _k, t in enumerate(sc.times()):
        pos, att = ref.signals(state)
        sp = sc.sample(t)
        assert sp.position_m == pytest.approx(pos.x_d, abs=1e-12)
        assert sp.velocity_ms == pytest.approx(pos.v_d, abs=1e-12)
        assert tuple(sp.q) == pytest.approx(tuple(att.q_d), abs=1e-12)
        assert sp.body_rates_rads == pytest.approx(att.omega_d, abs=1e-12)
        state = ref.step(state, t)
    assert sc.cycle_s == 20.0


def test_paper_velocity_and_acceleration_are_derivatives_of_the_sent_position():
    sc = scenarios.paper(rate_hz=20.0, duration_s=40.0)
    dt = 1.0 / sc.rate_hz
    sp = [sc.sample(t) for t in sc.times()]
    p = np.array([s.position_m for s in sp])
    v = np.array([s.velocity_ms for s in sp])
    a = np.array([s.accel_ms2 for s in sp])
    t = np.array(sc.times())[1:-1]
    dv_num = (p[2:] - p[:-2]) / (2 * dt)
    da_num = (v[2:] - v[:-2]) / (2 * dt)
    assert np.max(np.abs(dv_num - v[1:-1])) < 0.01 * np.max(np.abs(v))
    # the jerk jumps where the square wave switches (every 10 s): compare away from those instants
    smooth = np.abs((t + 5.0) % 10.0 - 5.0) > 2.5 * dt
    assert np.max(np.abs(da_num - a[1:-1])[smooth]) < 0.01 * np.max(np.abs(a))
    assert np.max(p) == pytest.approx(5.0, abs=0.05) and np.min(p) >= -1e-3


def test_paper_body_rates_are_2_U_transpose_q_dot():
    sc = scenarios.paper(rate_hz=20.0, duration_s=40.0)
    dt = 1.0 / sc.rate_hz
    sp = [sc.sample(t) for t in sc.times()]
    worst = 0.0
    peak = max(math.sqrt(sum(w * w for w in s.body_rates_rads)) for s in sp)
    for k in range(1, len(sp) - 1):
        omega = body_rates_from_q(sp[k - 1].q, sp[k + 1].q, sp[k].q, dt)
        worst = max(worst, float(np.max(np.abs(omega - np.array(sp[k].body_rates_rads)))))
    assert worst < 0.02 * peak


def test_paper_stream_is_continuous_step_to_step():
    sc = scenarios.paper(rate_hz=10.0, duration_s=60.0)
    dt = 1.0 / sc.rate_hz
    sp = [sc.sample(t) for t in sc.times()]
    vmax = max(math.dist(s.velocity_ms, (0, 0, 0)) for s in sp)
    wmax = max(math.dist(s.body_rates_rads, (0, 0, 0)) for s in sp)
    for a, b in zip(sp, sp[1:]):
        assert math.dist(a.position_m, b.position_m) <= 1.05 * vmax * dt + 1e-9
        assert error_angle(error_quaternion(a.q, b.q)) <= 1.05 * wmax * dt + 1e-9


# -- roll180 -------------------------------------------------------------------------------------------------


def test_roll180_goes_upside_down_holds_and_comes_back():
    sc = scenarios.roll180(settle_s=2.0, ramp_s=10.0, hold_s=10.0)
    assert sc.duration_s == 42.0
    assert sc.sample(0.0).q == pytest.approx((1.0, 0.0, 0.0, 0.0))
    upside = sc.sample(17.0).q
    assert abs(upside[1]) == pytest.approx(1.0, abs=1e-12)  # 180 degrees about body x
    assert sc.sample(17.0).body_rates_rads == (0.0, 0.0, 0.0)
    assert sc.sample(42.0).q == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-12)
    assert sc.sample(7.0).body_rates_rads[0] > 0 and sc.sample(27.0).body_rates_rads[0] < 0


def test_roll180_body_rates_are_2_U_transpose_q_dot_and_continuous():
    sc = scenarios.roll180()
    h = 1e-4
    rng = np.random.default_rng(1)
    for t in rng.uniform(0.0, sc.duration_s - 1e-3, 200):
        omega = body_rates_from_q(sc.sample(t - h).q, sc.sample(t + h).q, sc.sample(t).q, h)
        assert omega == pytest.approx(sc.sample(t).body_rates_rads, abs=1e-5)
    t, sp = pure_series(sc, dt=1e-3)
    rates = np.array([s.body_rates_rads[0] for s in sp])
    assert np.max(np.abs(np.diff(rates))) < 1e-3  # no jump in the roll rate anywhere
    steps = [error_angle(error_quaternion(a.q, b.q)) for a, b in zip(sp, sp[1:])]
    assert max(steps) <= np.max(np.abs(rates)) * 1e-3 * 1.01


# -- lawnmower -----------------------------------------------------------------------------------------------


def test_lawnmower_feed_forward_is_the_derivative_of_the_path_and_depth_is_constant():
    sc = scenarios.lawnmower(leg_m=10.0, spacing_m=4.0, legs=3, speed_ms=0.5, ramp_s=4.0)
    h = 1e-4
    rng = np.random.default_rng(2)
    for t in rng.uniform(h, sc.duration_s - h, 300):
        a, b, m = sc.sample(t - h), sc.sample(t + h), sc.sample(t)
        v_num = [(y - x) / (2 * h) for x, y in zip(a.position_m, b.position_m)]
        a_num = [(y - x) / (2 * h) for x, y in zip(a.velocity_ms, b.velocity_ms)]
        assert m.velocity_ms == pytest.approx(v_num, abs=1e-5)
        assert m.accel_ms2 == pytest.approx(a_num, abs=2e-3)
        assert m.position_m[2] == 0.0 and m.velocity_ms[2] == 0.0
        omega = body_rates_from_q(a.q, b.q, m.q, h)
        assert omega == pytest.approx(m.body_rates_rads, abs=1e-5)
        speed = math.hypot(m.velocity_ms[0], m.velocity_ms[1])
        if speed > 1e-3:  # heading along the path
            yaw = 2 * math.atan2(m.q[3], m.q[0])
            assert math.cos(yaw) * m.velocity_ms[0] + math.sin(yaw) * m.velocity_ms[1] == pytest.approx(speed)


def test_lawnmower_covers_the_legs_and_stops_at_the_end():
    sc = scenarios.lawnmower(leg_m=10.0, spacing_m=4.0, legs=3)
    t, sp = pure_series(sc, dt=0.05)
    p = np.array([s.position_m for s in sp])
    assert p[:, 0].min() == pytest.approx(-2.0, abs=0.01)  # the turn after the backward leg
    assert p[:, 0].max() == pytest.approx(12.0, abs=0.01)  # legs of 10 m plus turn radius 2 m
    assert p[:, 1].max() == pytest.approx(8.0, abs=0.01)
    end = sc.sample(sc.duration_s)
    assert end.velocity_ms == (0.0, 0.0, 0.0) and end.position_m == pytest.approx((10.0, 8.0, 0.0))
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert steps.max() <= 0.5 * 0.05 * 1.01


# -- steps ---------------------------------------------------------------------------------------------------


def test_steps_visit_each_axis_out_and_back():
    sc = scenarios.steps(hold_s=5.0, step_m=2.0, step_deg=30.0)
    assert sc.duration_s == 60.0
    assert sc.sample(2.0).position_m == (2.0, 0.0, 0.0)
    assert sc.sample(7.0).position_m == (0.0, 0.0, 0.0)
    assert sc.sample(12.0).position_m == (0.0, 2.0, 0.0)
    assert sc.sample(22.0).position_m == (0.0, 0.0, 2.0)
    for t, axis in ((32.0, 3), (42.0, 1), (52.0, 2)):  # yaw (z), roll (x), pitch (y)
        q = sc.sample(t).q
        assert math.degrees(2 * math.acos(q[0])) == pytest.approx(30.0)
        assert abs(q[axis]) == pytest.approx(math.sin(math.radians(15.0)))
        assert sc.sample(t + 5.0).q == (1.0, 0.0, 0.0, 0.0)


# -- start pose, depth, options ------------------------------------------------------------------------------


def test_start_pose_rotates_the_scenario_frame_by_the_start_heading():
    start = StartPose((10.0, 20.0, 3.0), math.pi / 2)
    sp = TrajectorySample((1.0, 0.0, 0.5), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.1))
    out = start.apply(sp)
    assert out.position_m == pytest.approx((10.0, 21.0, 3.5))
    assert out.velocity_ms == pytest.approx((0.0, 1.0, 0.0))
    assert out.accel_ms2 == pytest.approx((-1.0, 0.0, 0.0))
    assert out.q == pytest.approx((math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)))
    assert out.body_rates_rads == (0.0, 0.0, 0.1)


def test_a_scenario_that_would_surface_is_refused_before_it_starts():
    sc = scenarios.paper(duration_s=20.0, direction=(0.0, 0.0, -1.0))
    with pytest.raises(ValueError, match="must stay below"):
        check_depths(sc, StartPose((0.0, 0.0, 3.0), 0.0))
    check_depths(sc, StartPose((0.0, 0.0, 6.0), 0.0))


def test_build_parses_options_and_names_the_allowed_ones():
    sc = build("paper", 20.0, 40.0, ["bandwidth_rads=0.5", "direction=1,0,0"])
    assert sc.rate_hz == 20.0 and sc.duration_s == 40.0
    assert dict(sc.options)["direction"] == "1.0,0.0,0.0"
    assert build("lawnmower", options=["legs=2"]).options[2] == ("legs", "2")
    with pytest.raises(ValueError, match="KEY one of"):
        build("steps", options=["speed=3"])
    with pytest.raises(ValueError, match="expected 3 comma-separated numbers"):
        build("paper", options=["direction=1,0"])
    with pytest.raises(ValueError, match="unknown scenario 'loop'"):
        build("loop")


# -- runner --------------------------------------------------------------------------------------------------


def test_runner_paces_ticks_on_vehicle_time_and_records_the_csv(tmp_path):
    port = free_port()
    csv_path = str(tmp_path / "steps.csv")
    sc = scenarios.steps(hold_s=1.0, rate_hz=10.0)
    with FakeVehicle(port, speed=4.0, follow_feed_forward=True, start_position=(1.0, 2.0, 0.5)) as fake, \
            GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        lines = []
        result = scenarios.run(gcs, sc, depth_m=3.0, csv_path=csv_path, progress=lines.append)
        assert fake.state.armed
    assert result.completed and result.ticks_sent + result.ticks_skipped == 121
    assert result.ticks_skipped <= 12
    # 12 s of vehicle time at 4x: about 3 s of wall time, never 12; the last tick may land up to one
    # telemetry update late (a loaded machine delays the fake vehicle's 4x clock by a few hundred ms)
    assert result.vehicle_duration_s == pytest.approx(12.0, abs=1.0)
    assert result.wall_duration_s < 8.0
    log = read_scenario_log(csv_path)
    assert log.meta("scenario") == "steps" and float(log.meta("start_d_m")) == 3.0
    t = log["time_s"]
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(12.0)
    # the targets are the scenario's setpoints mapped to the start pose
    row = int(np.argmin(np.abs(t - 0.5)))
    assert (log["tgt_n_m"][row], log["tgt_e_m"][row], log["tgt_d_m"][row]) == pytest.approx((3.0, 2.0, 3.0))
    # the fake follows targets exactly, so the errors are those of sampling only
    assert result.max_position_error_m <= 2.0 + 1e-9
    assert np.median(log["err_pos_m"]) < 0.01
    assert any("to the start pose" in line for line in lines)


def test_paper_run_sets_its_parameters_first_and_records_them(tmp_path):
    port = free_port()
    csv_path = str(tmp_path / "paper.csv")
    with FakeVehicle(port, speed=4.0, follow_feed_forward=True) as fake, \
            GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        result = scenarios.run(gcs, scenarios.paper(duration_s=3.0), csv_path=csv_path)
        for name, value in scenarios.PAPER_PARAMETERS:
            assert fake.store.get(name) == value
        sent = [m for _, m in fake.state.position_targets]
    assert result.completed
    # position, velocity and acceleration all used (type_mask bits 0..8 clear), yaw masked
    assert all(m.type_mask & 0x1FF == 0 and m.type_mask & 0xC00 == 0xC00 for m in sent)
    assert read_scenario_log(csv_path).meta("param WPNAV_SPEED") == "300.0"


def test_runner_stops_when_the_vehicle_disarms_mid_run_and_says_why(tmp_path):
    port = free_port()
    with FakeVehicle(port, speed=4.0, follow_feed_forward=True) as fake, \
            GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)

        def progress(line: str) -> None:
            if "t     2.0" in line:  # two seconds into the run: a failsafe disarms
                fake._text(Severity.CRITICAL, "GCS failsafe: disarming")
                fake.state.armed = False

        result = scenarios.run(gcs, scenarios.steps(hold_s=2.0), csv_path=str(tmp_path / "s.csv"), progress=progress)
    assert not result.completed
    assert "the vehicle left the run: GUIDED, disarmed (CRITICAL: GCS failsafe: disarming)" == result.reason
    assert 2.0 <= result.vehicle_duration_s < 6.0
    assert "stopped early: the vehicle left the run" in scenarios.summary(result)


@pytest.mark.parametrize("skipped, vehicle_s, wall_s, hint", [
    (150, 20.0, 1.0, True),  # 20x real time, most ticks skipped
    (150, 20.0, 19.0, False),  # skipped at 1x: not the speed (a busy machine)
    (3, 20.0, 1.0, False),  # a few ticks only
])
def test_the_summary_hints_at_the_speed_limit_when_a_fast_vehicle_made_ticks_skip(skipped, vehicle_s, wall_s, hint):
    result = scenarios.RunResult("steps", True, 201 - skipped, skipped, vehicle_s, wall_s, 0.1, 0.2, 1.0, 2.0,
                                 StartPose((0.0, 0.0, 3.0), 0.0), None)
    assert ("uuv-sim --speed 1" in scenarios.summary(result)) == hint


def test_runner_refuses_when_disarmed_and_told_not_to_arm():
    port = free_port()
    with FakeVehicle(port), GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        with pytest.raises(scenarios.ScenarioError, match="disarmed"):
            scenarios.run(gcs, scenarios.steps(hold_s=1.0), arm=False)


def test_runner_reports_an_arm_refusal_with_its_reason():
    port = free_port()
    with FakeVehicle(port, refuse_arm="PreArm: ESC 3 silent"), GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
        gcs.wait_heartbeat(3.0)
        with pytest.raises(scenarios.ScenarioError, match="arm refused \\(DENIED\\): PreArm: ESC 3 silent"):
            scenarios.run(gcs, scenarios.steps(hold_s=1.0))

