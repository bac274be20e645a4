"""AUTO: the mission logic stepped in time (the vehicle follows the carrot exactly), and ArduSub's rules."""

import math

import pytest

from protocols.ardusub import Frame, Mode, Severity
from protocols.mission import MissionCmd, MissionState
from uuv_autopilot.gnc.attitude import from_euler
from uuv_autopilot.gnc.geo import GlobalOrigin, local_to_global
from uuv_autopilot.mission.items import Mission, MissionItem
from uuv_autopilot.mission.tasks import AutoSettings
from uuv_autopilot.modes import AutoMode, MissionPlan, ModeInput, ModeSettings, Pose, Refusal, create_mode
from uuv_autopilot.modes.auto import CurrentItem, HomeSet, ItemReached, MissionFinished, MissionText
from uuv_autopilot.modes.base import heading
from uuv_autopilot.targets import TargetLimits

DT = 0.05
SETTINGS = ModeSettings(max_wrench=(100.0,) * 6, horizontal_speed_ms=1.0, surface_depth_m=-0.1,
                        surface_speed_ms=0.5, yaw_rate_rads=math.radians(30.0))
LIMITS = TargetLimits(max_depth_m=100.0, max_horizontal_m=500.0)
ORIGIN = GlobalOrigin(47.0, 8.0, 400.0)
AUTO_SETTINGS = AutoSettings(wp_radius_m=1.0, speed_down_ms=0.5, accel_mss=0.5, accel_z_mss=0.5)
START = Pose((0.0, 0.0, 5.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 6)
LOCAL = int(Frame.LOCAL_NED)
C = MissionCmd


def local(seq, command, n=0.0, e=0.0, d=0.0, **params):
    return MissionItem(seq, LOCAL, int(command), x=round(n * 1e4), y=round(e * 1e4), z=d, **params)


def other(seq, command, **params):
    return MissionItem(seq, int(Frame.MISSION), int(command), **params)


def plan(*items, **kw):
    return MissionPlan(Mission((MissionItem(0, 0, 16),) + tuple(items)), ORIGIN, LIMITS, settings=AUTO_SETTINGS, **kw)


class Ideal:
    """A vehicle that is wherever the last setpoint put the target, at its heading."""

    def __init__(self, mode, pose=START):
        self.mode, self.pose, self.events = mode, pose, []
        mode.enter(pose)

    def fly(self, seconds, follow=True):
        for _ in range(round(seconds / DT)):
            command = self.mode.update(ModeInput(DT, self.pose))
            self.events.extend(self.mode.take_events())
            sp = command.setpoint
            if follow:
                self.pose = Pose(tuple(sp.position.x_t), tuple(sp.attitude.q_t), (0.0,) * 6)
            self.setpoint = sp
        return self

    def of(self, kind):
        return [e for e in self.events if isinstance(e, kind)]

    def texts(self):
        return [e.text for e in self.of(MissionText)]

    def reached(self):
        return [e.seq for e in self.of(ItemReached)]

    def current(self):
        return [e.seq for e in self.of(CurrentItem)]


def auto(*items, **kw):
    mode = create_mode(Mode.AUTO, SETTINGS, plan(*items, **kw))
    assert isinstance(mode, AutoMode), mode
    return mode


def test_auto_without_a_mission_is_refused_saying_so():
    for p in (None, MissionPlan(Mission((MissionItem(0, 0, 16),)), ORIGIN, LIMITS)):
        why = create_mode(Mode.AUTO, SETTINGS, p)
        assert isinstance(why, Refusal) and "no mission" in why.reason


def test_a_mission_with_no_valid_item_refuses_auto_with_the_reason():
    bad_alt = MissionItem(1, int(Frame.GLOBAL_RELATIVE_ALT_INT), 16, z=5.0)
    why = create_mode(Mode.AUTO, SETTINGS, plan(bad_alt, other(2, 22)))
    assert isinstance(why, Refusal) and "#1" in why.reason and "BAD NAV ALT 5.00" in why.reason


def test_waypoints_are_flown_in_order_with_their_hold_then_the_vehicle_holds_at_the_end():
    v = Ideal(auto(local(1, C.NAV_WAYPOINT, 10.0, 0.0, 5.0, param1=3.0), local(2, C.NAV_WAYPOINT, 10.0, 5.0, 5.0)))
    v.fly(13.0)
    assert v.current() == [1] and v.reached() == []  # 10 m at 1 m/s with 0.5 m/s^2 ramps: 12 s, then the hold
    v.fly(3.0)
    assert v.reached() == [1] and v.current() == [1, 2]
    v.fly(10.0)
    assert v.reached() == [1, 2] and v.mode.state is MissionState.COMPLETE
    assert v.of(MissionFinished) == [MissionFinished(2)]
    assert "Mission complete, holding position" in v.texts() and "Reached command #2" in v.texts()
    held = v.setpoint.position  # the stopping point of this vehicle, which is one period behind the carrot
    assert held.x_t == pytest.approx((10.0, 5.0, 5.0), abs=1e-3) and held.v_t == (0.0, 0.0, 0.0)


def test_a_waypoint_without_hold_or_radius_is_passed_when_the_carrot_arrives_not_waiting_for_the_vehicle():
    fast = Ideal(auto(local(1, C.NAV_WAYPOINT, 4.0, 0.0, 5.0), local(2, C.NAV_LOITER_UNLIM, 4.0, 4.0, 5.0)))
    fast.fly(10.0, follow=False)  # the vehicle stays at the start
    assert fast.reached() == [1]
    careful = Ideal(auto(local(1, C.NAV_WAYPOINT, 4.0, 0.0, 5.0, param2=0.5), local(2, C.NAV_LOITER_UNLIM)))
    careful.fly(20.0, follow=False)
    assert careful.reached() == []  # an acceptance radius waits for the vehicle


def test_the_acceptance_radius_of_param2_is_honoured():
    v = Ideal(auto(local(1, C.NAV_WAYPOINT, 6.0, 0.0, 5.0, param1=1.0, param2=7.0), local(2, C.NAV_LOITER_UNLIM)))
    v.fly(12.0, follow=False)  # 6 m away, radius 7 m: reached once the carrot is there
    assert v.reached() == [1]


def test_unknown_commands_are_skipped_with_a_statustext_and_the_mission_goes_on():
    v = Ideal(auto(other(1, 22), other(2, 183, param1=9.0), local(3, C.NAV_WAYPOINT, 1.0, 0.0, 5.0)))
    v.fly(1.0)
    assert "Skipping invalid cmd #22" in v.texts() and "Skipping invalid cmd #183" in v.texts()
    assert v.current() == [3] and 2 in v.reached()


def test_an_item_with_a_bad_altitude_is_skipped_with_ardusubs_reason():
    lat, lon, _ = local_to_global(ORIGIN, 3.0, 0.0, 0.0)
    above = MissionItem(1, int(Frame.GLOBAL_RELATIVE_ALT_INT), 16, x=round(lat * 1e7), y=round(lon * 1e7), z=2.0)
    amsl = MissionItem(2, int(Frame.GLOBAL_INT), 16, x=round(lat * 1e7), y=round(lon * 1e7), z=395.0)
    good = MissionItem(3, int(Frame.GLOBAL_RELATIVE_ALT_INT), 16, x=round(lat * 1e7), y=round(lon * 1e7), z=-6.0)
    v = Ideal(auto(above, amsl, good))
    v.fly(8.0)
    texts = v.texts()
    assert any(t.startswith("BAD NAV ALT 2.00") for t in texts)
    assert any(t.startswith("BAD NAV AltFrame 0") for t in texts)
    assert v.current() == [3] and v.reached() == [3]
    assert v.pose.position_ned_m == pytest.approx((3.0, 0.0, 6.0), abs=0.02)


def test_do_jump_repeats_the_loop_then_goes_on():
    v = Ideal(auto(local(1, C.NAV_WAYPOINT, 1.0, 0.0, 5.0), local(2, C.NAV_WAYPOINT, 0.0, 0.0, 5.0),
                   other(3, C.DO_JUMP, param1=1.0, param2=2.0), local(4, C.NAV_WAYPOINT, 0.0, 1.0, 5.0)))
    v.fly(40.0)
    assert v.current() == [1, 2, 1, 2, 1, 2, 4]
    assert v.mode.state is MissionState.COMPLETE


def test_do_commands_run_during_the_next_navigation_command_each_after_the_previous_is_done():
    v = Ideal(auto(other(1, C.CONDITION_DELAY, param1=2.0), other(2, C.DO_CHANGE_SPEED, param2=0.5),
                   local(3, C.NAV_WAYPOINT, 30.0, 0.0, 5.0)))
    v.fly(1.0)
    assert v.current() == [3] and v.reached() == []
    v.fly(1.5)
    assert v.reached() == [1, 2]  # the speed change waited for the delay
    v.fly(10.0)
    speed = v.setpoint.position.v_t[0]
    assert speed == pytest.approx(0.5)


def test_condition_yaw_turns_to_the_heading_and_holds_it_until_the_next_navigation_command():
    v = Ideal(auto(other(1, C.CONDITION_YAW, param1=90.0, param2=10.0), local(2, C.NAV_WAYPOINT, 20.0, 0.0, 5.0),
                   local(3, C.NAV_WAYPOINT, 20.0, -20.0, 5.0)))
    v.fly(5.0)
    ramp_s = 10.0 / 30.0  # up to 10 deg/s at the default 30 deg/s^2 (UUV_REF_ATT_ACC)
    assert heading(v.pose.q) == pytest.approx(math.radians(10.0 * (5.0 - ramp_s / 2)), abs=math.radians(0.1))
    assert v.setpoint.attitude.omega_t[2] == pytest.approx(math.radians(10.0))
    v.fly(5.0)
    assert 1 in v.reached()
    v.fly(12.0)
    assert heading(v.pose.q) == pytest.approx(math.radians(90.0))  # held while flying north to item 2
    v.fly(10.0)
    assert v.current() == [2, 3] and heading(v.pose.q) == pytest.approx(-math.pi / 2)  # then along the path west


def test_condition_yaw_starts_and_stops_its_turn_at_the_acceleration_limit_and_never_passes_the_heading():
    """A turn whose rate stops at once makes a filtered reference overshoot (18 deg in closed loop,
    test_auto_flight): the target is a rest-to-rest turn within UUV_REF_ATT_ACC, followed as given."""
    v = Ideal(auto(other(1, C.CONDITION_YAW, param1=90.0, param2=20.0), local(2, C.NAV_LOITER_UNLIM)))
    a = SETTINGS.yaw_accel_rads2
    headings, rates, accels = [], [], []
    for _ in range(round(8.0 / DT)):
        v.fly(DT)
        att = v.setpoint.attitude
        headings.append(heading(att.q_t))
        rates.append(att.omega_t[2])
        accels.append(att.omega_t_dot[2])
        assert att.follow  # a consistent trajectory: the reference takes it as given
    assert max(headings) <= math.radians(90.0) + 1e-12 and headings[-1] == pytest.approx(math.radians(90.0))
    assert max(abs(r1 - r0) for r0, r1 in zip(rates, rates[1:])) <= a * DT + 1e-12
    assert max(rates) == pytest.approx(math.radians(20.0)) and rates[-1] == 0.0
    assert max(accels) == pytest.approx(a) and min(accels) == pytest.approx(-a)
    assert v.reached() == [1]


def test_condition_yaw_turns_from_where_the_vehicle_points_not_from_a_path_heading_it_has_not_turned_to():
    mode = auto(local(1, C.NAV_WAYPOINT, 0.0, 10.0, 5.0, param1=1.0), other(2, C.DO_CHANGE_SPEED, param2=1.0),
                other(3, C.CONDITION_YAW, param1=90.0), local(4, C.NAV_WAYPOINT, 0.0, 0.0, 5.0))
    mode.enter(START)
    pose, psi_t = START, []
    while len(psi_t) < 10:  # the vehicle follows the carrot but never turns: it still points north
        command = mode.update(ModeInput(DT, pose))
        pose = Pose(tuple(command.setpoint.position.x_t), START.q, (0.0,) * 6)
        if any(isinstance(e, ItemReached) and e.seq == 2 for e in mode.take_events()) or psi_t:
            psi_t.append(heading(command.setpoint.attitude.q_t))
    # leg 4 runs west (path heading -90); the turn to 90 starts from north and goes right, not from -90
    assert psi_t[-1] > 0.0 and all(b >= a for a, b in zip(psi_t[2:], psi_t[3:]))


def test_a_relative_condition_yaw_to_the_left_subtracts_from_the_heading():
    pose = Pose((0.0, 0.0, 5.0), from_euler(0.0, 0.0, math.radians(30.0)), (0.0,) * 6)
    v = Ideal(auto(other(1, C.CONDITION_YAW, param1=45.0, param3=-1.0, param4=1.0), local(2, C.NAV_LOITER_UNLIM)),
              pose)
    v.fly(5.0)
    assert heading(v.pose.q) == pytest.approx(math.radians(-15.0)) and v.reached() == [1]


def test_the_vehicle_yaws_along_the_path():
    v = Ideal(auto(local(1, C.NAV_WAYPOINT, -5.0, -5.0, 5.0), local(2, C.NAV_LOITER_UNLIM)))
    v.fly(1.0)
    assert heading(v.pose.q) == pytest.approx(math.radians(-135.0))


def test_loiter_turns_rounds_the_point_at_the_radius_the_given_turns_then_goes_on():
    v = Ideal(auto(local(1, C.NAV_LOITER_TURNS, 0.0, 0.0, 5.0, param1=1.0, param3=-3.0),
                   local(2, C.NAV_LOITER_UNLIM)))
    on_edge = []
    while not v.reached():
        v.fly(DT)
        n, e, d = v.pose.position_ned_m
        if math.hypot(n, e) > 3.0 - 1e-7:  # out to the edge from the centre, then round
            on_edge.append((math.hypot(n, e), math.atan2(e, n), d))
    v.fly(DT)
    assert v.reached() == [1] and v.current() == [1, 2]
    assert all(r == pytest.approx(3.0, abs=1e-6) and d == 5.0 for r, _, d in on_edge)
    angles = [a for _, a, _ in on_edge]
    turned = sum(math.remainder(b - a, 2 * math.pi) for a, b in zip(angles, angles[1:]))
    assert turned == pytest.approx(-2 * math.pi, abs=0.05)  # counter-clockwise: param3 < 0


def test_loiter_time_holds_for_its_time_and_loiter_unlimited_never_ends():
    timed = Ideal(auto(local(1, C.NAV_LOITER_TIME, 2.0, 0.0, 5.0, param1=4.0), local(2, C.NAV_LOITER_UNLIM)))
    timed.fly(6.0)
    assert timed.reached() == []
    timed.fly(3.0)
    assert timed.reached() == [1]
    timed.fly(100.0)
    assert timed.reached() == [1] and timed.mode.state is MissionState.ACTIVE


def test_nav_land_goes_to_the_point_at_its_depth_then_surfaces_at_wpnav_speed_up():
    v = Ideal(auto(local(1, C.NAV_LAND, 3.0, 0.0)))
    path = []
    while not v.reached() and len(path) < 1000:
        v.fly(DT)
        path.append((v.pose.position_ned_m, v.setpoint.position.v_t))
    assert all(p[2] == 5.0 for p, _ in path if p[0] < 3.0)  # across first, at the same depth
    assert all(p[:2] == pytest.approx((3.0, 0.0)) for p, _ in path if p[2] < 5.0)  # then straight up
    assert min(v_t[2] for _, v_t in path) == pytest.approx(-0.5)
    assert v.pose.position_ned_m[2] == pytest.approx(-0.1, abs=0.01) and v.reached() == [1]


def test_rtl_goes_straight_to_home_at_the_surface_and_do_set_home_moves_home():
    v = Ideal(auto(local(1, C.NAV_WAYPOINT, 4.0, 0.0, 5.0), other(2, C.DO_SET_HOME, param1=1.0),
                   local(3, C.NAV_WAYPOINT, 4.0, 4.0, 6.0), other(4, C.NAV_RETURN_TO_LAUNCH)))
    v.fly(60.0)
    assert v.of(HomeSet) == [HomeSet((4.0, 0.0, 0.0))]
    assert v.reached() == [1, 2, 3, 4]
    assert v.pose.position_ned_m == pytest.approx((4.0, 0.0, -0.1), abs=5e-3)  # held where it stopped


def test_nav_delay_holds_for_its_time():
    v = Ideal(auto(other(1, C.NAV_DELAY, param1=3.0), local(2, C.NAV_WAYPOINT, 1.0, 0.0, 5.0)))
    v.fly(2.9)
    assert v.reached() == [] and v.pose.position_ned_m == START.position_ned_m
    v.fly(0.2)
    assert v.reached() == [1] and v.current() == [1, 2]


def test_condition_distance_waits_until_near_the_navigation_target():
    v = Ideal(auto(other(1, C.CONDITION_DISTANCE, param1=2.0), local(2, C.NAV_WAYPOINT, 10.0, 0.0, 5.0)))
    v.fly(8.0)
    assert v.reached() == []
    v.fly(3.0)
    assert v.reached() == [1]


def test_spline_waypoints_pass_through_every_point_without_stopping():
    v = Ideal(auto(local(1, C.NAV_SPLINE_WAYPOINT, 10.0, 0.0, 5.0), local(2, C.NAV_SPLINE_WAYPOINT, 10.0, 10.0, 5.0),
                   local(3, C.NAV_SPLINE_WAYPOINT, 0.0, 10.0, 5.0)))
    speeds = []
    while v.mode.state is MissionState.ACTIVE:
        v.fly(DT)
        if v.current() == [1, 2]:
            speeds.append(math.hypot(*v.setpoint.position.v_t))
    assert v.reached() == [1, 2, 3]
    assert min(speeds[1:-1]) > 0.1  # item 2 is passed at speed


def test_set_current_starts_that_item_now_and_zero_restarts():
    v = Ideal(auto(local(1, C.NAV_WAYPOINT, 2.0, 0.0, 5.0), local(2, C.NAV_WAYPOINT, 2.0, 2.0, 5.0),
                   local(3, C.NAV_LOITER_UNLIM, 0.0, 2.0, 5.0)))
    v.fly(1.0)
    assert v.mode.set_current(3) and v.mode.current_seq == 3
    assert not v.mode.set_current(4)
    assert v.mode.set_current(0) and v.mode.current_seq == 1
    v.events.extend(v.mode.take_events())
    assert v.current() == [1, 3, 1]


def test_set_current_before_the_mode_is_entered_starts_it_there():
    mode = auto(local(1, C.NAV_WAYPOINT, 2.0, 0.0, 5.0), local(2, C.NAV_LOITER_UNLIM, 0.0, 2.0, 5.0))
    assert mode.current_seq == 1 and mode.state is MissionState.NOT_STARTED
    assert mode.set_current(2)
    assert Ideal(mode).fly(0.1).current() == [2]


def test_a_mission_uploaded_in_flight_takes_over_after_the_running_command():
    mode = auto(local(1, C.NAV_WAYPOINT, 3.0, 0.0, 5.0), local(2, C.NAV_WAYPOINT, 0.0, 0.0, 5.0))
    v = Ideal(mode)
    v.fly(1.0)
    mode.replace_mission(Mission((MissionItem(0, 0, 16), local(1, C.NAV_WAYPOINT, 3.0, 0.0, 5.0),
                                  local(2, C.NAV_WAYPOINT, 3.0, 3.0, 5.0))))
    v.fly(30.0)
    assert v.current() == [1, 2] and v.pose.position_ned_m == pytest.approx((3.0, 3.0, 5.0), abs=1e-3)


def test_auto_starts_from_start_seq_when_resuming():
    v = Ideal(auto(local(1, C.NAV_WAYPOINT, 9.0, 0.0, 5.0), local(2, C.NAV_LOITER_UNLIM, 0.0, 1.0, 5.0),
                   start_seq=2))
    v.fly(0.1)
    assert v.current() == [2]


def test_every_started_item_is_announced_as_ardupilot_does():
    v = Ideal(auto(other(1, C.DO_CHANGE_SPEED, param2=0.8), local(2, C.NAV_LOITER_UNLIM)))
    v.fly(0.1)
    assert v.texts()[:2] == ["Mission: 1 ChangeSpeed", "Mission: 2 LoitUnlim"]
    assert all(e.severity in (Severity.INFO, Severity.WARNING) for e in v.of(MissionText))


def test_at_the_end_the_vehicle_holds_where_it_stops_at_the_acceleration_limit_not_above_surface_depth():
    """ArduSub's auto_loiter_start: the stopping point of the vehicle, not the target it may not reach."""
    moving = Pose((0.0, 0.0, 0.5), (1.0, 0.0, 0.0, 0.0), (1.0, 0.0, -2.0, 0.0, 0.0, 0.0))  # 1 m/s north, 2 m/s up
    mode = auto(other(1, C.DO_CHANGE_SPEED, param2=0.8))  # no navigation item: the mission ends at entry
    mode.enter(moving)
    assert mode.state is MissionState.COMPLETE
    held = mode.update(ModeInput(DT, moving)).setpoint.position.x_t
    a, a_z = AUTO_SETTINGS.accel_mss, AUTO_SETTINGS.accel_z_mss
    assert held == pytest.approx((1.0 / (2 * a), 0.0, -0.1)) and 0.5 - 4.0 / (2 * a_z) < -0.1  # clamped
