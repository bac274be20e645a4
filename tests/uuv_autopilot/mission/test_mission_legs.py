"""The carrot: exact speed profiles, and legs that stay on their path within the WPNAV limits."""

import math

import pytest

from uuv_autopilot.mission.legs import ArcLeg, HoldLeg, PathLimits, SpeedProfile, SplineLeg, StraightLeg

LIMITS = PathLimits(speed_h_ms=1.0, speed_up_ms=0.5, speed_down_ms=0.25, accel_h_mss=0.5, accel_z_mss=0.2)
DT = 0.01
EPS = 1e-9


def samples(profile, dt=DT):
    t = 0.0
    while t <= profile.duration_s + 2 * dt:
        yield t, profile.at(t)
        t += dt


@pytest.mark.parametrize("length,v0,v1", [(10.0, 0.0, 0.0), (0.5, 0.0, 0.0), (10.0, 0.8, 0.3), (3.0, 1.5, 0.0)])
def test_speed_profile_ends_at_the_length_within_its_limits(length, v0, v1):
    profile = SpeedProfile(length, v0_ms=v0, v1_ms=v1, v_max_ms=1.0, a_max_mss=0.5)
    last_s, last_v = 0.0, v0
    for _, (s, v, a) in samples(profile):
        assert s >= last_s - EPS and 0.0 <= s <= length + EPS
        assert v <= max(1.0, v0) + EPS and abs(a) <= 0.5 + EPS
        assert abs(v - last_v) <= 0.5 * DT + EPS  # speed continuous: no step anywhere
        last_s, last_v = s, v
    assert profile.at(profile.duration_s + 1.0)[:2] == pytest.approx((length, min(v1, 1.0)))


def test_a_short_leg_peaks_below_cruise_at_sqrt_a_l():
    profile = SpeedProfile(0.5, v0_ms=0.0, v1_ms=0.0, v_max_ms=1.0, a_max_mss=0.5)
    peak = max(v for _, (_, v, _) in samples(profile, dt=1e-3))
    assert peak == pytest.approx(math.sqrt(0.5 * 0.5), abs=1e-3)
    assert profile.duration_s == pytest.approx(2.0 * math.sqrt(0.5 / 0.5))


def test_too_fast_to_stop_at_a_max_brakes_harder_once_and_stops_at_the_end():
    profile = SpeedProfile(1.0, v0_ms=2.0, v1_ms=0.0, v_max_ms=1.0, a_max_mss=0.5)
    assert profile.at(profile.duration_s) == pytest.approx((1.0, 0.0, 0.0))
    assert profile.at(0.0)[2] == pytest.approx(-2.0)  # v0^2 / 2L


def test_straight_leg_stays_on_the_segment_and_each_axis_within_its_limit():
    leg = StraightLeg((0.0, 0.0, 10.0), (6.0, 8.0, 4.0), LIMITS)  # 10 m across, 6 m up
    while not leg.done:
        c = leg.carrot()
        p = c.position_m
        along = (p[0] / 6.0, p[1] / 8.0, (10.0 - p[2]) / 6.0)
        assert along == pytest.approx((along[0],) * 3, abs=1e-9)  # on the line
        assert math.hypot(c.velocity_ms[0], c.velocity_ms[1]) <= 1.0 + EPS
        assert -c.velocity_ms[2] <= 0.5 + EPS  # ascent speed
        assert math.hypot(c.accel_mss[0], c.accel_mss[1]) <= 0.5 + EPS and abs(c.accel_mss[2]) <= 0.2 + EPS
        assert c.heading_rad == pytest.approx(math.atan2(8.0, 6.0))
        leg.advance(DT)
    end = leg.carrot()
    assert end.position_m == pytest.approx((6.0, 8.0, 4.0)) and end.velocity_ms == (0.0, 0.0, 0.0)


def test_the_vertical_limit_sets_the_pace_of_a_steep_leg():
    down = StraightLeg((0.0, 0.0, 2.0), (1.0, 0.0, 12.0), LIMITS)
    speed, _ = down.limits_along(LIMITS)
    assert speed * 10.0 / math.sqrt(101.0) == pytest.approx(0.25)  # the descent speed binds, not WPNAV_SPEED


def test_a_vertical_leg_has_no_heading_of_its_own():
    leg = StraightLeg((1.0, 2.0, 5.0), (1.0, 2.0, 0.0), LIMITS)
    leg.advance(1.0)
    assert leg.carrot().heading_rad is None


def test_slowing_down_mid_leg_decelerates_without_a_jump():
    leg = StraightLeg((0.0, 0.0, 5.0), (30.0, 0.0, 5.0), LIMITS)
    leg.advance(10.0)
    before = leg.carrot()
    assert before.velocity_ms[0] == pytest.approx(1.0)
    leg.replan(PathLimits(0.3, 0.5, 0.25, 0.5, 0.2))
    after = leg.carrot()
    assert after.position_m == pytest.approx(before.position_m)
    assert after.velocity_ms == pytest.approx(before.velocity_ms)
    leg.advance(0.5)
    assert leg.carrot().velocity_ms[0] == pytest.approx(0.75)
    leg.advance(10.0)
    assert leg.carrot().velocity_ms[0] == pytest.approx(0.3)


@pytest.mark.parametrize("turns", [1.0, -0.5])
def test_arc_stays_on_the_circle_turning_the_given_way_within_the_acceleration_limit(turns):
    center, r = (5.0, -3.0, 7.0), 4.0
    leg = ArcLeg(center, r, 0.5, 2.0 * math.pi * turns, LIMITS)
    leg.advance(2.0)
    first = leg.carrot()
    angle = math.atan2(first.position_m[1] - center[1], first.position_m[0] - center[0])
    assert (angle - 0.5) * turns > 0.0  # clockwise (seen from above) increases the angle from north
    while not leg.done:
        c = leg.carrot()
        assert math.hypot(c.position_m[0] - center[0], c.position_m[1] - center[1]) == pytest.approx(r)
        assert c.position_m[2] == center[2]
        assert math.hypot(*c.accel_mss) <= 0.5 + EPS
        leg.advance(DT)
    assert leg.turned_rad == pytest.approx(2.0 * math.pi * abs(turns))
    assert leg.carrot().position_m == pytest.approx(leg.end_m)


def test_arc_heading_is_the_tangent_and_its_rate_the_turn_rate():
    leg = ArcLeg((0.0, 0.0, 3.0), 2.0, 0.0, 2.0 * math.pi, LIMITS)
    leg.advance(5.0)
    c = leg.carrot()
    speed = math.hypot(c.velocity_ms[0], c.velocity_ms[1])
    assert c.heading_rad == pytest.approx(math.atan2(c.velocity_ms[1], c.velocity_ms[0]))
    assert c.heading_rate_rads == pytest.approx(speed / 2.0)


def test_consecutive_splines_pass_through_the_points_with_a_continuous_direction():
    a, b, c, d = (0.0, 0.0, 5.0), (10.0, 0.0, 5.0), (10.0, 10.0, 6.0), (0.0, 10.0, 6.0)
    m_b = tuple(0.5 * (c[i] - a[i]) for i in range(3))
    m_c = tuple(0.5 * (d[i] - b[i]) for i in range(3))
    first = SplineLeg(a, b, (0.0, 0.0, 0.0), m_b, LIMITS, 0.0, 1.0)
    second = SplineLeg(b, c, m_b, m_c, LIMITS, 0.0, 0.0)
    assert first.carrot().position_m == pytest.approx(a)
    while not first.done:
        first.advance(DT)
    end = first.carrot()
    second.advance(1e-6)
    start = second.carrot()
    assert end.position_m == pytest.approx(b) and start.position_m == pytest.approx(b, abs=1e-5)
    assert end.heading_rad == pytest.approx(start.heading_rad, abs=1e-4)


def test_spline_speed_keeps_the_curvature_within_the_acceleration_limit():
    leg = SplineLeg((0.0, 0.0, 5.0), (10.0, 10.0, 5.0), (10.0, 0.0, 0.0), (0.0, 10.0, 0.0), LIMITS)
    while not leg.done:
        c = leg.carrot()
        assert math.hypot(c.velocity_ms[0], c.velocity_ms[1]) <= 1.0 + EPS
        assert math.hypot(*c.accel_mss) <= 0.5 + 1e-6
        leg.advance(0.05)
    assert leg.carrot().position_m == pytest.approx((10.0, 10.0, 5.0))


def test_hold_leg_is_done_at_once_and_stays_put():
    hold = HoldLeg((1.0, 2.0, 3.0), LIMITS)
    assert hold.done
    hold.advance(5.0)
    c = hold.carrot()
    assert c.position_m == (1.0, 2.0, 3.0) and c.velocity_ms == (0.0, 0.0, 0.0) and c.heading_rad is None


def test_limits_must_be_positive():
    with pytest.raises(ValueError, match="speed_up_ms"):
        PathLimits(1.0, 0.0, 0.25, 0.5, 0.2)
