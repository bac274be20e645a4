"""Properties of the reference models: the third-order position filter, the
paper's angle-axis attitude generator and the general quaternion generator."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tools.square_wave import PAPER_AXIS, paper_angle_target_rad, paper_position_target_m, square_wave
from uuv_autopilot.gnc import attitude as att
from uuv_autopilot.gnc.reference_attitude import (
    AngleAxisReference,
    AttitudeReference,
    AttitudeReferenceState,
    AttitudeTarget,
)
from uuv_autopilot.gnc.reference_position import (
    PositionReference,
    PositionReferenceState,
    PositionTarget,
    ThirdOrderFilter,
)
from uuv_autopilot.gnc.vec import norm3

FAST = settings(deadline=None, max_examples=40)


def run_scalar(f, x_t, steps, x0=0.0, v0=0.0, a0=0.0):
    out = [(x0, v0, a0)]
    for _ in range(steps):
        out.append(f.step(*out[-1], x_t))
    return out


# ---------------------------------------------------------------- position filter

@FAST
@given(
    zeta=st.floats(1.0, 4.0),
    w=st.floats(0.2, 3.0),
    step=st.floats(-10.0, 10.0).filter(lambda s: abs(s) > 1e-3),
)
def test_exact_filter_step_response_has_no_overshoot_for_zeta_at_least_one(zeta, w, step):
    f = ThirdOrderFilter(bandwidth_rads=w, dt_s=0.05, zeta=zeta)
    traj = run_scalar(f, step, int(40.0 * zeta / w / 0.05))
    progress = [x / step for x, _, _ in traj]
    assert max(progress) <= 1.0 + 1e-9
    assert progress[-1] == pytest.approx(1.0, abs=1e-4)


def test_zeta_below_one_overshoots_as_a_second_order_system_would():
    zeta = 0.3
    traj = run_scalar(ThirdOrderFilter(bandwidth_rads=1.0, dt_s=0.01, zeta=zeta), 1.0, 3000)
    overshoot = max(x for x, _, _ in traj) - 1.0
    # the low pass in front softens the mass-spring-damper's exp(-pi zeta / sqrt(1 - zeta^2)) = 0.37
    assert 0.05 < overshoot < math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


@pytest.mark.parametrize(
    "limits", [(None, None), (0.5, 0.2), (0.5, None), (None, 0.2)], ids=["exact", "both", "speed", "accel"]
)
def test_step_response_converges_to_the_target(limits):
    p = PositionReference(bandwidth_rads=1.0, dt_s=0.1, max_speed_ms=limits[0], max_accel_ms2=limits[1])
    s = p.initial_state(x0_m=(1.0, -2.0, 0.5))
    target = PositionTarget((5.0, 3.0, -4.0))
    peak = [-math.inf] * 3
    for _ in range(800):
        s = p.step(s, target=target)
        peak = [max(pk, (x - x0) / (xt - x0)) for pk, x, x0, xt in zip(peak, s.x_d, (1.0, -2.0, 0.5), target.x_t)]
    assert s.x_d == pytest.approx(target.x_t, abs=1e-9)
    assert norm3(s.v_d) < 1e-9 and norm3(s.a_d) < 1e-9
    assert max(peak) < 1.0 + 1e-5


@pytest.mark.parametrize("limited", [False, True])
def test_discrete_steady_state_is_exactly_the_target(limited):
    kw = dict(max_speed_ms=1.0, max_accel_ms2=0.5) if limited else {}
    p = PositionReference(bandwidth_rads=0.8, dt_s=0.1, **kw)
    target = PositionTarget((12.25, -3.5, 7.0))
    s = p.initial_state(x0_m=target.x_t)
    for _ in range(100):
        s = p.step(s, target=target)
    assert s == PositionReferenceState(target.x_t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_exact_filter_velocity_and_acceleration_are_finite_difference_derivatives():
    # central differences err by dt^2/6 times the next derivative: 3e-5 here
    dt = 0.002
    f = ThirdOrderFilter(bandwidth_rads=1.5, dt_s=dt, zeta=0.8)
    traj = run_scalar(f, 3.0, 3000)
    # from k = 2: a stencil around t = 0 would straddle the jerk jump of the step
    for k in range(2, len(traj) - 1):
        (x0, v0, _), (_, v1, a1), (x2, v2, _) = traj[k - 1], traj[k], traj[k + 1]
        assert (x2 - x0) / (2 * dt) == pytest.approx(v1, abs=5e-5)
        assert (v2 - v0) / (2 * dt) == pytest.approx(a1, abs=5e-5)


@FAST
@given(
    targets=st.lists(st.tuples(st.floats(-20.0, 20.0), st.floats(-1.0, 1.0)), min_size=1, max_size=4),
    vmax=st.floats(0.1, 3.0),
    amax=st.floats(0.05, 2.0),
    zeta=st.floats(0.3, 2.0),
    start=st.tuples(st.floats(-0.95, 0.95), st.floats(-1.0, 1.0)),
)
def test_limited_filter_is_a_consistent_piecewise_cubic_within_its_limits(targets, vmax, amax, zeta, start):
    # GIVEN any start inside the limits (accelerating outward too) and moving targets
    dt = 0.1
    f = ThirdOrderFilter(bandwidth_rads=1.0, dt_s=dt, zeta=zeta, max_rate=vmax, max_accel=amax)
    v_start, a_start = start[0] * vmax, start[1] * amax
    if abs(v_start + a_start * dt / 2) > vmax:  # outside the invariant the limits are not promised
        a_start = 0.0
    s = (0.0, v_start, a_start)
    for x_t, v_t in targets:
        for _ in range(40):
            n = f.step(*s, x_t, v_t)
            (x0, v0, a0), (x1, v1, a1) = s, n
            j = (a1 - a0) / dt
            # THEN x is a cubic in the step: the outputs are derivatives of each other exactly
            assert x1 == pytest.approx(x0 + v0 * dt + a0 * dt * dt / 2 + j * dt ** 3 / 6, abs=1e-12)
            assert v1 == pytest.approx(v0 + a0 * dt + j * dt * dt / 2, abs=1e-12)
            # AND the limits hold between the samples too
            for i in range(11):
                tau = dt * i / 10
                assert abs(v0 + a0 * tau + j * tau * tau / 2) <= vmax * (1 + 1e-8)
                assert abs(a0 + j * tau) <= amax * (1 + 1e-8)
            s = n


@pytest.mark.parametrize("limited", [False, True])
def test_constant_velocity_target_with_feed_forward_is_tracked_without_lag(limited):
    dt = 0.1
    kw = dict(max_speed_ms=2.0, max_accel_ms2=1.0) if limited else {}
    p = PositionReference(bandwidth_rads=1.0, dt_s=dt, **kw)
    vel = (0.7, -0.4, 0.1)
    s = p.initial_state(x0_m=(0.0, 0.0, 0.0))
    for k in range(400):
        t = k * dt
        s = p.step(s, target=PositionTarget(tuple(2.0 + vi * t for vi in vel), vel))
    t_end = 400 * dt
    assert s.x_d == pytest.approx(tuple(2.0 + vi * t_end for vi in vel), abs=1e-9)
    assert s.v_d == pytest.approx(vel, abs=1e-9)


def test_constant_acceleration_target_with_feed_forward_is_tracked_without_lag():
    dt = 0.1
    p = PositionReference(bandwidth_rads=1.0, dt_s=dt)
    acc = (0.02, 0.0, -0.01)
    s = p.initial_state(x0_m=(0.0, 0.0, 0.0))
    for k in range(400):
        t = k * dt
        s = p.step(s, target=PositionTarget(tuple(0.5 * ai * t * t for ai in acc), tuple(ai * t for ai in acc), acc))
    t_end = 400 * dt
    assert s.x_d == pytest.approx(tuple(0.5 * ai * t_end ** 2 for ai in acc), abs=1e-9)
    assert s.a_d == pytest.approx(acc, abs=1e-12)


def test_ramp_without_feed_forward_lags_by_a1_over_a0():
    # e_ss of a type-1 loop: v a1 / a0 = v (2 zeta + 1) / w, plus v dt/2 since the target is held over each step
    w, zeta, v, dt = 0.8, 1.0, 0.5, 0.1
    f = ThirdOrderFilter(bandwidth_rads=w, dt_s=dt, zeta=zeta)
    s = (0.0, 0.0, 0.0)
    for k in range(600):
        s = f.step(*s, v * k * dt)
    assert v * 600 * dt - s[0] == pytest.approx(v * (2 * zeta + 1) / w + v * dt / 2, rel=1e-6)


def test_limited_filter_with_inactive_limits_approaches_the_exact_filter_as_dt_shrinks():
    def gap(dt):
        exact = ThirdOrderFilter(bandwidth_rads=1.0, dt_s=dt)
        held = ThirdOrderFilter(bandwidth_rads=1.0, dt_s=dt, max_rate=1e6, max_accel=1e6)
        n = int(round(10.0 / dt))
        return max(abs(a[0] - b[0]) for a, b in zip(run_scalar(exact, 1.0, n), run_scalar(held, 1.0, n)))

    assert gap(0.1) < 0.05
    assert gap(0.01) < gap(0.1) / 5


def test_bad_settings_and_targets_are_rejected_with_specific_errors():
    with pytest.raises(ValueError, match="bandwidth_rads"):
        PositionReference(bandwidth_rads=0.0, dt_s=0.1)
    with pytest.raises(ValueError, match="dt_s <= 1"):
        PositionReference(bandwidth_rads=5.0, dt_s=0.1, max_speed_ms=1.0)
    with pytest.raises(ValueError, match="north, east, down"):
        PositionReference(bandwidth_rads=1.0, dt_s=0.1, max_speed_ms=(1.0, 2.0))
    with pytest.raises(ValueError, match="down axis"):
        PositionReference(bandwidth_rads=1.0, dt_s=0.1, max_speed_ms=(1.0, 1.0, -1.0))
    p = PositionReference(bandwidth_rads=1.0, dt_s=0.1)
    with pytest.raises(ValueError, match="finite"):
        p.step(p.initial_state(x0_m=(0.0, 0.0, 0.0)), target=PositionTarget((math.nan, 0.0, 0.0)))
    # without limits any dt is fine: the discretisation is exact
    PositionReference(bandwidth_rads=5.0, dt_s=1.0)


# ---------------------------------------------------------------- square waves

def test_square_waves_switch_every_half_period_and_repeat():
    assert [square_wave(t, low=0.0, high=5.0, period_s=20.0) for t in (0.0, 9.999, 10.0, 19.999, 20.0)] == [
        5.0, 5.0, 0.0, 0.0, 5.0,
    ]
    assert square_wave(3.0, low=0.0, high=5.0, period_s=20.0, high_first=False) == 0.0
    for t in (-7.5, 1.0, 13.0, 33.3):
        assert paper_position_target_m(t) == paper_position_target_m(t + 40.0)
        assert paper_angle_target_rad(t) == paper_angle_target_rad(t - 20.0)
    assert paper_position_target_m(1.0) == (5.0, 5.0, 5.0)
    assert paper_position_target_m(1.0, direction=(1.0, 0.0, 0.0)) == (5.0, 0.0, 0.0)
    assert paper_angle_target_rad(1.0) == pytest.approx(2.0 * math.pi / 3.0)
    assert paper_angle_target_rad(11.0) == 0.0
    with pytest.raises(ValueError, match="period_s"):
        square_wave(1.0, low=0.0, high=1.0, period_s=0.0)


# ---------------------------------------------------------------- paper attitude generator

def paper_run(dt, duration_s, bandwidth=1.0):
    ref = AngleAxisReference(axis=(1.0, 1.0, 1.0), bandwidth_rads=bandwidth, dt_s=dt)
    s = ref.initial_state()
    out = [ref.attitude(s)]
    for k in range(int(round(duration_s / dt))):
        s = ref.step(s, alpha_t_rad=paper_angle_target_rad(k * dt))
        out.append(ref.attitude(s))
    return out


def test_paper_generator_q_d_derivative_is_half_u_omega_d():
    dt = 0.005
    traj = paper_run(dt, 25.0)
    worst = 0.0
    for prev, cur, nxt in zip(traj, traj[1:], traj[2:]):
        fd = [(b - a) / (2 * dt) for a, b in zip(prev.q_d, nxt.q_d)]
        model = att.quat_derivative(cur.q_d, cur.omega_d)
        worst = max(worst, max(abs(a - b) for a, b in zip(fd, model)))
        fd_w = [(b - a) / (2 * dt) for a, b in zip(prev.omega_d, nxt.omega_d)]
        assert fd_w == pytest.approx(cur.omega_d_dot, abs=2e-3)
    assert worst < 1e-5


def test_paper_generator_rotates_about_the_fixed_axis_and_reaches_both_levels():
    traj = paper_run(0.1, 20.0)
    n = PAPER_AXIS
    for s in traj:
        assert att.quat_norm(s.q_d) == pytest.approx(1.0, abs=1e-15)
        assert s.q_d[1:] == pytest.approx(tuple(s.q_d[1] / n[0] * ni for ni in n), abs=1e-15)
        assert s.omega_d == pytest.approx(tuple(norm3(s.omega_d) * math.copysign(1, s.omega_d[0]) * ni for ni in n))
    # a triple pole at -1 rad/s leaves e^-10 (1 + 10 + 50) = 0.3 % after 10 s
    top = att.to_axis_angle(traj[100].q_d)
    assert top[1] == pytest.approx(2.0 * math.pi / 3.0, rel=4e-3)
    assert att.error_angle(traj[-1].q_d) < 4e-3 * 2.0 * math.pi / 3.0


# ---------------------------------------------------------------- general attitude generator

component = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def unit_quaternions(draw):
    kind = draw(st.sampled_from(["random", "half_turn", "upside_down", "antipodal_sign"]))
    if kind == "half_turn":
        axis = [draw(component) for _ in range(3)]
        if norm3(axis) < 0.1:
            axis = [0.0, 0.0, 1.0]
        return att.from_axis_angle(axis, math.pi)
    if kind == "upside_down":
        return draw(st.sampled_from([(0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), att.from_euler(math.pi, 0.3, -1.0)]))
    raw = [draw(component) for _ in range(4)]
    n = math.sqrt(sum(v * v for v in raw))
    if n < 0.1:
        raw, n = [1.0, 0.0, 0.0, 0.0], 1.0
    q = tuple(v / n for v in raw)
    return tuple(-v for v in q) if kind == "antipodal_sign" else q


def attitude_run(gen, q0, target, steps, omega0=(0.0, 0.0, 0.0)):
    s = gen.initial_state(q0=q0, omega0_rads=omega0)
    out = [s]
    for _ in range(steps):
        s = gen.step(s, target=target)
        out.append(s)
    return out


def angle_between(q1, q2):
    return att.error_angle(att.quat_mul(att.quat_conj(q1), q2))


LIMITED = AttitudeReference(bandwidth_rads=1.0, dt_s=0.1, max_rate_rads=0.6, max_accel_rads2=0.4)
UNLIMITED = AttitudeReference(bandwidth_rads=1.0, dt_s=0.1)


@FAST
@given(q0=unit_quaternions(), qt=unit_quaternions(), limited=st.booleans())
def test_general_generator_converges_to_any_target_and_stays_unit(q0, qt, limited):
    gen = LIMITED if limited else UNLIMITED
    traj = attitude_run(gen, q0, AttitudeTarget(qt), 400)
    for s in traj:
        assert att.quat_norm(s.q_d) == pytest.approx(1.0, abs=1e-14)
        assert all(math.isfinite(v) for v in s.omega_d + s.omega_d_dot)
    assert angle_between(traj[-1].q_d, qt) < 1e-6
    assert norm3(traj[-1].omega_d) < 1e-6


@FAST
@given(
    q0=unit_quaternions(),
    axis=st.tuples(component, component, component).filter(lambda a: norm3(a) > 0.1),
    angle=st.floats(0.01, math.pi),
    limited=st.booleans(),
)
def test_rest_to_rest_steps_up_to_180_degrees_do_not_overshoot(q0, axis, angle, limited):
    n = tuple(a / norm3(axis) for a in axis)
    qt = att.quat_mul(q0, att.from_axis_angle(n, angle))
    traj = attitude_run(LIMITED if limited else UNLIMITED, q0, AttitudeTarget(qt), 400)
    progress = []
    for s in traj:
        rel = att.quat_mul(att.quat_conj(q0), s.q_d)  # rotation done so far, D frame of q0
        progress.append(2.0 * math.atan2(sum(r * ni for r, ni in zip(rel[1:], n)), rel[0]))
    if progress[-1] < 0.0:
        # the other way round is as short only for an exact half turn
        assert angle > math.pi - 1e-12
        progress = [-p for p in progress]
    assert max(progress) <= angle + math.radians(0.01)
    assert min(progress) >= -1e-9


@FAST
@given(
    targets=st.lists(st.tuples(unit_quaternions(), st.booleans()), min_size=1, max_size=4),
    omega0=st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda w: norm3(w) > 1e-3),
    speed=st.floats(0.0, 0.95),
    accel0=st.tuples(*[st.floats(-0.4, 0.4)] * 3),
)
def test_rate_and_acceleration_limits_hold_between_samples(targets, omega0, speed, accel0):
    # GIVEN any start inside the limits (accelerating outward too) and targets with a rate feed-forward
    dt, wmax, amax = LIMITED.dt_s, LIMITED.max_rate_rads, LIMITED.max_accel_rads2
    omega0 = tuple(w * speed * wmax / norm3(omega0) for w in omega0)
    accel0 = tuple(b * min(1.0, amax / norm3(accel0)) for b in accel0) if norm3(accel0) > 0 else accel0
    mid = tuple(w + b * dt / 2 for w, b in zip(omega0, accel0))
    if norm3(mid) > wmax:  # outside the invariant the limits are not promised
        accel0 = (0.0, 0.0, 0.0)
    s = AttitudeReferenceState(targets[0][0], omega0, accel0)
    for qt, moving in targets:
        target = AttitudeTarget(qt, (0.3, -0.5, 0.2) if moving else (0.0, 0.0, 0.0))
        for _ in range(40):
            n = LIMITED.step(s, target=target)
            j = [(b1 - b0) / dt for b0, b1 in zip(s.omega_d_dot, n.omega_d_dot)]
            for i in range(11):
                tau = dt * i / 10
                w = [w0 + b0 * tau + ji * tau * tau / 2 for w0, b0, ji in zip(s.omega_d, s.omega_d_dot, j)]
                b = [b0 + ji * tau for b0, ji in zip(s.omega_d_dot, j)]
                assert norm3(w) <= wmax * (1 + 1e-8)
                assert norm3(b) <= amax * (1 + 1e-8)
            s = n


def rk4_reference_step(q, w0, b0, j, dt, substeps=20):
    """q after dt of q_dot = 1/2 U(q) omega(tau), omega quadratic: a fine RK4 oracle."""
    def omega(t):
        return [w + b * t + ji * t * t / 2 for w, b, ji in zip(w0, b0, j)]

    def f(qq, t):
        return att.quat_derivative(qq, omega(t))

    h = dt / substeps
    for k in range(substeps):
        t = k * h
        k1 = f(q, t)
        k2 = f([a + h / 2 * b for a, b in zip(q, k1)], t + h / 2)
        k3 = f([a + h / 2 * b for a, b in zip(q, k2)], t + h / 2)
        k4 = f([a + h * b for a, b in zip(q, k3)], t + h)
        q = [a + h / 6 * (p + 2 * r + 2 * s + u) for a, p, r, s, u in zip(q, k1, k2, k3, k4)]
    return q


@settings(deadline=None, max_examples=15)
@given(q0=unit_quaternions(), qt=unit_quaternions(), omega0=st.tuples(*[st.floats(-0.3, 0.3)] * 3))
def test_q_d_solves_half_u_omega_d_to_the_integration_accuracy(q0, qt, omega0):
    dt = LIMITED.dt_s
    traj = attitude_run(LIMITED, q0, AttitudeTarget(qt), 80, omega0)
    for s, n in zip(traj, traj[1:]):
        j = [(b1 - b0) / dt for b0, b1 in zip(s.omega_d_dot, n.omega_d_dot)]
        oracle = rk4_reference_step(s.q_d, s.omega_d, s.omega_d_dot, j, dt)
        assert list(n.q_d) == pytest.approx(oracle, abs=1e-7)
        # omega_d_dot is the derivative of omega_d: omega_d is quadratic within the step
        assert list(n.omega_d) == pytest.approx(
            [w + dt / 2 * (b0 + b1) for w, b0, b1 in zip(s.omega_d, s.omega_d_dot, n.omega_d_dot)], abs=1e-13
        )


def test_q_d_finite_difference_equals_half_u_omega_d_at_a_fast_rate():
    # central differences err by dt^2/6 |q_d'''|, about 3e-6 here (the initial jerk is 9 rad/s^3)
    dt = 0.002
    gen = AttitudeReference(bandwidth_rads=2.0, dt_s=dt, max_rate_rads=1.0, max_accel_rads2=1.5)
    traj = attitude_run(gen, att.from_euler(0.3, -0.2, 1.0), AttitudeTarget(att.from_euler(math.pi, 0.5, -2.0)), 5000)
    for prev, cur, nxt in zip(traj, traj[1:], traj[2:]):
        fd = [(b - a) / (2 * dt) for a, b in zip(prev.q_d, nxt.q_d)]
        assert fd == pytest.approx(att.quat_derivative(cur.q_d, cur.omega_d), abs=5e-6)


@FAST
@given(q0=unit_quaternions(), qt=unit_quaternions(), omega0=st.tuples(*[st.floats(-0.4, 0.4)] * 3))
def test_target_sign_does_not_change_the_path(q0, qt, omega0):
    neg = tuple(-v for v in qt)
    a = attitude_run(LIMITED, q0, AttitudeTarget(qt), 120, omega0)
    b = attitude_run(LIMITED, q0, AttitudeTarget(neg), 120, omega0)
    for sa, sb in zip(a, b):
        assert sa.q_d == pytest.approx(sb.q_d, abs=1e-14)
        assert sa.omega_d == pytest.approx(sb.omega_d, abs=1e-14)


def test_exact_half_turn_from_rest_picks_a_deterministic_axis():
    # eta_e is exactly 0: the axis is eps_e with its largest component made positive
    for qt in [(0.0, 1.0, 0.0, 0.0), (0.0, -1.0, 0.0, 0.0), (0.0, 0.0, -0.6, 0.8), (0.0, 0.0, 0.6, -0.8)]:
        s = UNLIMITED.step(UNLIMITED.initial_state(), target=AttitudeTarget(qt))
        big = max(range(3), key=lambda i: abs(qt[1 + i]))
        axis = tuple(v * math.copysign(1.0, qt[1 + big]) for v in qt[1:])
        assert norm3(s.omega_d_dot) > 0.0
        assert tuple(v / norm3(s.omega_d_dot) for v in s.omega_d_dot) == pytest.approx(axis, abs=1e-12)


def test_near_half_turn_keeps_the_turning_direction_under_way():
    # just past 180 degrees the short way reverses; a reference already turning keeps its direction
    qt = att.from_axis_angle((0.0, 0.0, 1.0), math.pi + 1e-4)
    s = UNLIMITED.initial_state(omega0_rads=(0.0, 0.0, 0.05))
    nxt = UNLIMITED.step(s, target=AttitudeTarget(qt))
    assert nxt.omega_d_dot[2] > 0.0
    still = UNLIMITED.step(UNLIMITED.initial_state(), target=AttitudeTarget(qt))
    assert still.omega_d_dot[2] < 0.0


def test_holds_exactly_when_at_the_target():
    qt = att.from_euler(2.0, -0.7, 0.4)
    for gen in (LIMITED, UNLIMITED):
        s = gen.initial_state(q0=qt)
        for _ in range(200):
            s = gen.step(s, target=AttitudeTarget(qt))
        assert s == AttitudeReferenceState(att.normalize(qt), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("gen", [LIMITED, UNLIMITED], ids=["limited", "unlimited"])
def test_constant_rate_target_with_feed_forward_is_tracked_without_lag(gen):
    dt = gen.dt_s
    w_t = (0.1, -0.2, 0.15)  # target body rate, T frame
    q_t = att.from_euler(0.5, 0.2, -1.0)
    s = gen.initial_state()
    for _ in range(500):
        s = gen.step(s, target=AttitudeTarget(q_t, w_t))
        q_t = att.integrate(q_t, w_t, dt)
    assert angle_between(s.q_d, q_t) < 1e-7
    assert s.omega_d == pytest.approx(w_t, abs=1e-7)
    assert norm3(s.omega_d_dot) < 1e-7


def test_small_steps_about_a_fixed_axis_follow_the_scalar_filter():
    # linear region: the general generator is the scalar cascade on the angle
    dt, angle = 0.1, 0.2
    n = (2.0 / 3.0, -1.0 / 3.0, 2.0 / 3.0)
    scalar = ThirdOrderFilter(bandwidth_rads=1.0, dt_s=dt, max_rate=1e9)
    s = UNLIMITED.initial_state()
    a = (0.0, 0.0, 0.0)
    target = AttitudeTarget(att.from_axis_angle(n, angle))
    for _ in range(150):
        s = UNLIMITED.step(s, target=target)
        a = scalar.step(*a, angle)
        assert s.q_d == pytest.approx(att.from_axis_angle(n, a[0]), abs=1e-12)
        assert s.omega_d == pytest.approx(tuple(a[1] * ni for ni in n), abs=1e-12)


@settings(deadline=None, max_examples=25)
@given(targets=st.lists(st.tuples(unit_quaternions(), st.integers(1, 30)), min_size=2, max_size=8))
def test_jumping_targets_never_give_nan_and_respect_limits(targets):
    s = LIMITED.initial_state()
    for qt, hold in targets:
        for _ in range(hold):
            s = LIMITED.step(s, target=AttitudeTarget(qt, (0.3, -0.1, 0.2)))
            assert all(math.isfinite(v) for v in s.q_d + s.omega_d + s.omega_d_dot)
            assert att.quat_norm(s.q_d) == pytest.approx(1.0, abs=1e-14)
            assert norm3(s.omega_d) <= LIMITED.max_rate_rads * (1 + 1e-8)
            assert norm3(s.omega_d_dot) <= LIMITED.max_accel_rads2 * (1 + 1e-8)


def test_bad_attitude_settings_and_targets_are_rejected():
    with pytest.raises(ValueError, match="dt_s <= 1"):
        AttitudeReference(bandwidth_rads=4.0, dt_s=0.1)
    with pytest.raises(ValueError, match="max_rate_rads"):
        AttitudeReference(bandwidth_rads=1.0, dt_s=0.1, max_rate_rads=0.0)
    with pytest.raises(ValueError, match="axis"):
        AngleAxisReference(axis=(0.0, 0.0, 0.0), bandwidth_rads=1.0, dt_s=0.1)
    with pytest.raises(ValueError, match="quaternion"):
        UNLIMITED.step(UNLIMITED.initial_state(), target=AttitudeTarget((0.0, 0.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match="quaternion"):
        UNLIMITED.step(UNLIMITED.initial_state(), target=AttitudeTarget((math.nan, 0.0, 0.0, 1.0)))
    # a non-finite feed-forward would make q_d NaN for good
    zero = (0.0, 0.0, 0.0)
    for rates in (((math.nan, 0.0, 0.0), zero), (zero, (0.0, math.inf, 0.0)), ((math.inf, -math.inf, 0.0), zero)):
        with pytest.raises(ValueError, match="finite"):
            LIMITED.step(LIMITED.initial_state(), target=AttitudeTarget((1.0, 0.0, 0.0, 0.0), *rates))


def test_accelerating_target_rate_with_feed_forward_is_tracked_without_lag():
    dt = UNLIMITED.dt_s
    w_t, dw_t = (0.05, -0.1, 0.0), (0.004, 0.002, -0.003)  # T frame
    q_t = att.from_euler(-0.4, 0.9, 2.5)
    s = UNLIMITED.initial_state()
    for _ in range(500):
        s = UNLIMITED.step(s, target=AttitudeTarget(q_t, w_t, dw_t))
        # the target's own motion over the step, with its rate linear in time (midpoint rate, 2nd order)
        q_t = att.integrate(q_t, [w + 0.5 * dt * b for w, b in zip(w_t, dw_t)], dt)
        w_t = tuple(w + dt * b for w, b in zip(w_t, dw_t))
    assert angle_between(s.q_d, q_t) < 1e-5
    assert s.omega_d == pytest.approx(w_t, abs=1e-6)
    assert s.omega_d_dot == pytest.approx(dw_t, abs=1e-6)


def test_position_state_outside_the_limits_is_brought_back_and_converges():
    p = PositionReference(bandwidth_rads=1.0, dt_s=0.1, max_speed_ms=0.5, max_accel_ms2=0.3)
    s = p.initial_state(x0_m=(0.0, 0.0, 0.0), v0_ms=(2.0, -1.0, 0.0), a0_ms2=(0.0, 0.0, 1.0))
    target = PositionTarget((1.0, 1.0, 1.0))
    for k in range(600):
        s = p.step(s, target=target)
        # braking from 2 m/s to 0.5 m/s at 0.3 m/s^2 takes 5 s
        if k >= 80:
            assert max(abs(v) for v in s.v_d) <= 0.5 * (1 + 1e-8)
            assert max(abs(a) for a in s.a_d) <= 0.3 * (1 + 1e-8)
    assert s.x_d == pytest.approx(target.x_t, abs=1e-9)


def test_attitude_state_outside_the_limits_is_brought_back_and_converges():
    s = LIMITED.initial_state(omega0_rads=(1.5, 0.0, -0.5), omega0_dot_rads2=(0.0, 1.0, 0.0))
    qt = att.from_euler(0.0, 1.0, 0.0)
    for k in range(600):
        s = LIMITED.step(s, target=AttitudeTarget(qt))
        if k >= 30:
            assert norm3(s.omega_d) <= LIMITED.max_rate_rads * (1 + 1e-8)
            assert norm3(s.omega_d_dot) <= LIMITED.max_accel_rads2 * (1 + 1e-8)
    assert angle_between(s.q_d, qt) < 1e-6
