"""AUTO flown in a closed loop on the BlueROV2 Heavy plant: every item reached in order, the path in a corridor.

The mission: a waypoint 10 m north with a 2 s hold; a speed change to
0.5 m/s; CONDITION_YAW to 90 deg; a waypoint 10 m east and 3 m deeper with a
1 s hold; LOITER_TIME 3 s 10 m west; NAV_LAND (surface where it is). The
acceptance radius is 0.5 m (AutoSettings.wp_radius_m, WPNAV_RADIUS).

The corridor, 0.6 m about each segment, and why. The carrot runs exactly on
the segments, within the WPNAV limits the reference model has too, and the
reference follows it with its velocity and acceleration fed forward, so
across the track only two things move the vehicle off a segment:
(i) where it turns into the next leg: a waypoint is reached within the
acceptance radius, so a leg may start up to r = 0.5 m off its own line, an
offset the carrot then pulls out; and (ii) the tracking law's error about its
reference, which on a straight leg comes from the thrusters' 0.1 s rotor lag
against the carrot's acceleration steps (WPNAV_ACCEL): 0.1 m allows four times
what was measured on the first leg (0.025 m). Along the track the reference
is the carrot itself (AUTO hands it over as a planned trajectory), so the
vehicle is within the tracking error of it, not behind it.
"""

import dataclasses
import math

import pytest

from protocols.ardusub import Frame, Mode
from protocols.mission import MissionCmd, MissionState
from tests.uuv_autopilot.mission_flight import Flight, Track
from uuv_autopilot.gnc.geo import GlobalOrigin, local_to_global
from uuv_autopilot.mission.items import Mission, MissionItem
from uuv_autopilot.modes import AutoMode, MissionPlan, create_mode
from uuv_autopilot.modes.auto import CurrentItem, ItemReached
from uuv_autopilot.settings import auto_settings

ORIGIN = GlobalOrigin(47.0, 8.0, 400.0)
RADIUS_M = 0.5
CORRIDOR_M = RADIUS_M + 0.1
START = (0.0, 0.0, 5.0)
C = MissionCmd


def at(seq, command, north_m, east_m, depth_m, **params):
    lat, lon, _ = local_to_global(ORIGIN, north_m, east_m, 0.0)
    return MissionItem(seq, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(command), x=round(lat * 1e7),
                       y=round(lon * 1e7), z=-depth_m, **params)


MISSION = Mission((
    MissionItem(0, int(Frame.GLOBAL), int(C.NAV_WAYPOINT), x=470000000, y=80000000, z=400.0),
    at(1, C.NAV_WAYPOINT, 10.0, 0.0, 5.0, param1=2.0),
    MissionItem(2, int(Frame.MISSION), int(C.DO_CHANGE_SPEED), param2=0.5),
    MissionItem(3, int(Frame.MISSION), int(C.CONDITION_YAW), param1=90.0, param2=20.0),
    at(4, C.NAV_WAYPOINT, 10.0, 10.0, 8.0, param1=1.0),
    at(5, C.NAV_LOITER_TIME, 0.0, 10.0, 8.0, param1=3.0),
    MissionItem(6, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(C.NAV_LAND)),
))
# the segment each navigation item flies, start and end (NAV_LAND: straight up where it is)
SEGMENTS = {1: (START, (10.0, 0.0, 5.0)), 4: ((10.0, 0.0, 5.0), (10.0, 10.0, 8.0)),
            5: ((10.0, 10.0, 8.0), (0.0, 10.0, 8.0)), 6: ((0.0, 10.0, 8.0), (0.0, 10.0, -0.1))}


def off_segment(p, a, b):
    d = [b[i] - a[i] for i in range(3)]
    t = max(0.0, min(1.0, sum((p[i] - a[i]) * d[i] for i in range(3)) / sum(v * v for v in d)))
    return math.dist(p, [a[i] + t * d[i] for i in range(3)])


@pytest.fixture(scope="module", params=[1, 0], ids=["adaptive", "model-based"])
def flown(request):
    flight = Flight({"UUV_ADAPT": request.param}, start_ned_m=START)
    settings = dataclasses.replace(auto_settings(flight.params), wp_radius_m=RADIUS_M)
    mode = create_mode(Mode.AUTO, flight.mode_settings, MissionPlan(MISSION, ORIGIN, flight.limits, settings=settings))
    assert isinstance(mode, AutoMode)
    mode.enter(flight.pose())
    track, events, flying = Track(), [], []

    def done():
        events.extend(mode.take_events())
        current = [e.seq for e in events if isinstance(e, CurrentItem)]
        flying.append(current[-1])
        return mode.state is MissionState.COMPLETE

    flight.fly(mode, 200.0, track, until=done)
    return mode, track, events, flying


def test_every_item_is_reached_in_order_and_the_mission_completes(flown):
    mode, track, events, _ = flown
    assert [e.seq for e in events if isinstance(e, ItemReached)] == [1, 2, 3, 4, 5, 6]
    assert mode.state is MissionState.COMPLETE and track.time_s[-1] < 120.0


def test_the_path_stays_within_the_corridor_of_each_segment(flown):
    _, track, _, flying = flown
    for seq, (a, b) in SEGMENTS.items():
        worst = max(off_segment(p, a, b) for p, s in zip(track.position_m, flying) if s == seq)
        assert worst < CORRIDOR_M, f"item {seq}: {worst:.2f} m off its segment"


def test_the_speed_change_and_the_heading_of_condition_yaw_hold_on_the_next_leg(flown):
    _, track, _, flying = flown
    leg = [i for i, s in enumerate(flying) if s == 4]
    i, j = leg[len(leg) // 3], leg[len(leg) // 2]  # cruising: after the ramp, before the stop
    carrot = math.dist(track.target_m[j][:2], track.target_m[i][:2]) / (track.time_s[j] - track.time_s[i])
    assert carrot == pytest.approx(0.5, rel=1e-6)  # the new speed, not WPNAV_SPEED's 1 m/s
    vehicle = max(math.dist(track.position_m[k + 1][:2], track.position_m[k][:2]) / 0.01 for k in leg[:-1])
    assert vehicle < 0.65  # the vehicle follows it, catching up the lag of the start
    assert math.degrees(track.heading_rad[leg[-1]]) == pytest.approx(90.0, abs=2.0)


def test_the_vehicle_yaws_along_the_path_on_the_loiter_leg_and_ends_at_the_surface(flown):
    _, track, _, flying = flown
    leg = [i for i, s in enumerate(flying) if s == 5]
    assert abs(math.remainder(track.heading_rad[leg[-1]] - math.pi, 2 * math.pi)) < math.radians(3.0)
    assert track.position_m[-1][2] < 2.0  # within the acceptance radius of the surface target


def test_a_waypoints_hold_is_spent_at_the_waypoint_with_ardusubs_acceptance_radius():
    """WPNAV_RADIUS 200 cm (ArduSub's default) starts the hold up to 2 m out: it is spent at the point only if the
    vehicle keeps up with the carrot. Filtered a second time by the reference model, whose speed limit is the
    carrot's own speed, the vehicle fell 1.1 m behind on the leg and left its 3 s hold 0.5 m short of the point."""
    flight = Flight({}, start_ned_m=START)
    settings = auto_settings(flight.params)
    assert settings.wp_radius_m == 2.0
    mission = Mission(MISSION.items[:1] + (at(1, C.NAV_WAYPOINT, 10.0, 0.0, 5.0, param1=3.0),
                                           at(2, C.NAV_WAYPOINT, 10.0, 3.0, 5.0, param1=1.0)))
    mode = create_mode(Mode.AUTO, flight.mode_settings, MissionPlan(mission, ORIGIN, flight.limits, settings=settings))
    mode.enter(flight.pose())
    track, reached_at = Track(), {}

    def done():
        for e in mode.take_events():
            if isinstance(e, ItemReached):
                reached_at[e.seq] = len(track.time_s) - 1
        return mode.state is MissionState.COMPLETE

    flight.fly(mode, 60.0, track, until=done)
    assert sorted(reached_at) == [1, 2]
    leg = range(reached_at[1])
    assert max(math.dist(track.position_m[k], track.target_m[k]) for k in leg) < 0.05  # measured 0.01
    assert math.dist(track.position_m[reached_at[1]], (10.0, 0.0, 5.0)) < 0.05  # measured 0.001


def test_a_condition_yaw_turn_stops_at_its_heading_without_overshoot():
    """Fed a turn at 15 deg/s that stopped dead at the heading, the filtered attitude reference carried on 18 deg
    past it (its error dynamics (s + 0.5)^3 started with the rate still in them) and came back over 10 s."""
    flight = Flight({}, start_ned_m=START)
    mission = Mission(MISSION.items[:1] + (
        MissionItem(1, int(Frame.MISSION), int(C.CONDITION_YAW), param1=270.0, param2=15.0),
        at(2, C.NAV_WAYPOINT, 0.0, 10.0, 5.0)))  # flown east facing west
    settings = auto_settings(flight.params)
    mode = create_mode(Mode.AUTO, flight.mode_settings, MissionPlan(mission, ORIGIN, flight.limits, settings=settings))
    mode.enter(flight.pose())
    track = Track()
    flight.fly(mode, 30.0, track, until=lambda: mode.state is MissionState.COMPLETE)
    past = [math.degrees(math.remainder(math.radians(-90.0) - h, 2 * math.pi)) for h in track.heading_rad]
    assert max(past) < 1.0  # turning left to -90: beyond it is below -90 (measured 0.06)
    assert abs(past[-1]) < 1.0


def test_after_surfacing_the_vehicle_holds_where_it_stopped_without_winding_up_its_thrust():
    """NAV_LAND's carrot ends at SURFACE_DEPTH; when that was read as 10 cm above z = 0, which the Heavy, heavier
    than water, reaches only partly out of it, holding the carrot at the end of the mission wound the
    disturbance estimate up (the demanded vertical force grew from 21 N to 69 N over 78 s). ArduSub holds the
    stopping point, and reads SURFACE_DEPTH -10 cm as 10 cm deep."""
    flight = Flight({}, start_ned_m=(0.0, 0.0, 3.0))
    mission = Mission(MISSION.items[:1] + (MissionItem(1, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(C.NAV_LAND)),))
    mode = create_mode(Mode.AUTO, flight.mode_settings,
                       MissionPlan(mission, ORIGIN, flight.limits, settings=auto_settings(flight.params)))
    mode.enter(flight.pose())
    track = Track()
    flight.fly(mode, 30.0, track, until=lambda: mode.state is MissionState.COMPLETE)
    done = len(track.time_s)
    flight.fly(mode, 60.0, track)
    assert track.position_m[-1][2] < 0.15  # ArduSub's at_surface: above SURFACE_DEPTH - 5 cm
    assert abs(track.force_down_n[-1]) < 15.0  # measured 8.5 N (a 1 cm residual integrating out)
    assert max(math.dist(p, track.position_m[done]) for p in track.position_m[done:]) < 0.05
