"""A mission flown through the whole stack in lockstep: uploaded from a .plan file with the ground station's
mission client (tools.gcs_client.mission, what ``uuv-gcs mission`` runs), started with MISSION_START, followed
to its end; judged on the plant's ground-truth log in simulation time.

The mission (north, east, depth in metres from home, GLOBAL_RELATIVE_ALT_INT; the autopilot's defaults,
WPNAV_RADIUS 2 m and WPNAV_SPEED 0.54 m/s on the BlueROV2 Heavy included)::

    1 NAV_WAYPOINT     0  0 3, hold 2 s       down from where the vehicle is
    2 NAV_WAYPOINT    10  0 3, hold 3 s       north at WPNAV_SPEED
    3 DO_CHANGE_SPEED 0.25 m/s                 from here on
    4 CONDITION_YAW   270 deg at 15 deg/s      the next leg flown facing west, not along it (east)
    5 NAV_WAYPOINT    10 10 5, hold 2 s       east and down
    6 NAV_LOITER_TIME  0 10 5, 5 s            south, heading along the path again
    7 NAV_LAND                                 surface where it is

The corridor, and why. The carrot runs on the straight segments between the points (a leg starts where the
carrot stopped: every waypoint here has a hold, so there is no corner to cut), and AUTO hands it to the
position reference as a planned trajectory, so the reference is the carrot itself (uuv_autopilot.modes.auto).
What is left is the tracking law's error about its reference: the thrusters' 0.1 s rotor lag (compensated
open loop) against the carrot's acceleration steps of WPNAV_ACCEL (0.5 m/s^2), and the turns of the heading
target (a 90 degree turn at each corner) coupling into the position loop. In process (test_auto_flight's
mission, both laws) that error measured 0.014 m at most; the corridor is CORRIDOR_M = 0.05 m about the
segments, over three times that, for the stack's sampled sim link and CAN (measured here: 0.008 m at most).
The ascent of NAV_LAND is judged horizontally and to the surface only: near the surface the hull leaves the
water and its buoyancy falls off, so "surfaced" is ArduSub's at_surface, SURFACED_DEPTH_M.

Times. Each MISSION_ITEM_REACHED is stamped with the vehicle time the ground station last heard (its
LOCAL_POSITION_NED at 50 Hz wall): in lockstep at up to 20x that is within 0.4 s of simulation time of the
event. Positions at an item are therefore judged where the vehicle is still: at the end of a hold.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from stack_harness import Flight  # noqa: E402

from protocols.ardusub import Frame, Mode, MsgId  # noqa: E402
from protocols.home import DEFAULT_HOME  # noqa: E402
from protocols.mission import MissionCmd, MissionState  # noqa: E402
from tools.gcs_client import mission as gm  # noqa: E402
from tools.mission_files import read_mission, write_mission  # noqa: E402
from uuv_autopilot.gnc.attitude import to_euler  # noqa: E402
from uuv_autopilot.gnc.geo import GlobalOrigin, local_to_global  # noqa: E402
from uuv_autopilot.mission.items import Mission, MissionItem  # noqa: E402

pytestmark = pytest.mark.slow

ORIGIN = GlobalOrigin(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m)
CORRIDOR_M = 0.05
AT_POINT_M = 0.05  # at the end of a hold: the tracking error about a still carrot and 1e-7 deg of lat/lon (1 cm)
SURFACED_DEPTH_M = 0.15  # ArduSub's at_surface: shallower than SURFACE_DEPTH's 10 cm + 5 cm
HOLD_DRIFT_M = 0.05  # holding at the surface: the position loop's error about a still carrot
THRUST_GROWTH_N = 2.0  # of all thrusters together over 10 s: the adaptation integrating a centimetre out
YAW_TOL_DEG = 3.0  # the attitude loop about a heading followed as given (measured: within 0.01 deg once turned)
SPEED_REL_TOL = 0.05  # the median speed of a leg's middle half: the carrot's cruise, tracked to a few mm/s
WPNAV_SPEED_MS = 0.54  # the Heavy's WPNAV_SPEED default (README parameter table)
NEW_SPEED_MS = 0.25
C = MissionCmd

POINTS = {1: (0.0, 0.0, 3.0), 2: (10.0, 0.0, 3.0), 5: (10.0, 10.0, 5.0), 6: (0.0, 10.0, 5.0)}


def at(seq, command, north_m, east_m, depth_m, **params):
    lat, lon, _ = local_to_global(ORIGIN, north_m, east_m, 0.0)
    return MissionItem(seq, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(command), x=round(lat * 1e7), y=round(lon * 1e7),
                       z=-depth_m, **params)


MISSION = Mission((
    MissionItem(0, int(Frame.GLOBAL), int(C.NAV_WAYPOINT), x=round(ORIGIN.lat_deg * 1e7),
                y=round(ORIGIN.lon_deg * 1e7), z=ORIGIN.alt_m),
    at(1, C.NAV_WAYPOINT, *POINTS[1], param1=2.0),
    at(2, C.NAV_WAYPOINT, *POINTS[2], param1=3.0),
    MissionItem(3, int(Frame.MISSION), int(C.DO_CHANGE_SPEED), param1=1.0, param2=NEW_SPEED_MS),
    MissionItem(4, int(Frame.MISSION), int(C.CONDITION_YAW), param1=270.0, param2=15.0),
    at(5, C.NAV_WAYPOINT, *POINTS[5], param1=2.0),
    at(6, C.NAV_LOITER_TIME, *POINTS[6], param1=5.0),
    MissionItem(7, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(C.NAV_LAND)),
))


def off_segment(p: np.ndarray, a, b) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    s = np.clip(((p - a) @ d) / (d @ d), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * d), axis=1)


def headings_deg(q: np.ndarray) -> np.ndarray:
    return np.array([math.degrees(to_euler(tuple(row))[2]) for row in q])


def horizontal_speed(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1) / np.diff(t)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mission")
    plan = tmp / "mission.plan"
    write_mission(plan, MISSION)
    with Flight(tmp) as f:
        gcs = f.gcs
        for msg_id in (MsgId.LOCAL_POSITION_NED, MsgId.ATTITUDE_QUATERNION):
            assert gcs.set_message_interval(int(msg_id), 50.0).accepted
        upload = gm.upload(gcs, read_mission(plan))
        started = gm.start(gcs)
        t_start = started.vehicle_time_s  # lockstep: the autopilot's time_boot_ms is simulation time
        flight = gm.follow(gcs, after=started, timeout_s=600.0, wall_timeout_s=900.0)
        t_done = f.sim_time()
        f.run_for(15.0, wall_timeout_s=300.0)  # the end state: surfaced and holding
        end = gcs.telemetry()
        stored, _ = gm.download(gcs)
        log = f.truth()
    return {"upload": upload, "started": started, "flight": flight, "t_start": t_start, "t_done": t_done,
            "end": end, "stored": stored, "log": log}


def reached_times(flown) -> dict[int, float]:
    return {e.seq: e.vehicle_time_s for e in flown["flight"].reached}


def test_the_plan_uploads_item_by_item_and_the_mission_starts_in_auto_armed(flown):
    upload, started = flown["upload"], flown["started"]
    assert upload.items == MISSION.count and "Flight plan received" in [s.text for s in upload.statustexts]
    assert started.how == "MISSION_START" and started.accepted and started.running
    assert [it.command for it in flown["stored"].items[1:]] == [it.command for it in MISSION.items[1:]]


def test_every_item_is_reached_in_order_and_mission_current_follows_the_navigation_items(flown):
    flight = flown["flight"]
    assert flight.completed, flight.reason
    assert [e.seq for e in flight.reached] == [1, 2, 3, 4, 5, 6, 7]
    active = [c.seq for c in flight.currents if c.state == MissionState.ACTIVE]
    assert active == sorted(active) and [s for s in active if s != 1] == [2, 5, 6, 7]  # 1 may precede follow
    last = flight.currents[-1]
    assert (last.seq, last.state) == (7, MissionState.COMPLETE)


def test_each_hold_ends_at_its_point(flown, record_property):
    log, times = flown["log"], reached_times(flown)
    for seq, point in POINTS.items():
        i = np.searchsorted(log.time_s, times[seq])
        miss = math.dist(log.position_ned_m[i], point)
        record_property(f"item_{seq}_miss_m", round(miss, 4))
        print(f"item {seq}: {miss:.3f} m from its point at the end of its hold")
        assert miss < AT_POINT_M, f"item {seq}: {miss:.3f} m from its point when reached"


def test_the_path_stays_within_the_corridor_of_each_leg(flown, record_property):
    log, times = flown["log"], reached_times(flown)
    t, p = log.time_s, log.position_ned_m
    start = p[np.searchsorted(t, flown["t_start"])]
    legs = {1: (start, POINTS[1], flown["t_start"]), 2: (POINTS[1], POINTS[2], times[1]),
            5: (POINTS[2], POINTS[5], times[2]), 6: (POINTS[5], POINTS[6], times[5])}
    for seq, (a, b, since) in legs.items():
        sel = (t >= since) & (t <= times[seq])
        worst = float(off_segment(p[sel], a, b).max())
        record_property(f"leg_{seq}_max_cross_track_m", round(worst, 4))
        record_property(f"leg_{seq}_time_s", round(times[seq] - since, 1))
        print(f"leg to item {seq}: {times[seq] - since:.1f} s, max cross-track {worst:.3f} m")
        assert worst < CORRIDOR_M, f"leg to item {seq}: {worst:.3f} m off its segment"
    # NAV_LAND: straight up where it is, horizontally within the corridor
    sel = t >= times[6]
    worst = float(np.max(np.linalg.norm(p[sel, :2] - np.array(POINTS[6][:2]), axis=1)))
    record_property("leg_7_max_cross_track_m", round(worst, 4))
    print(f"leg to item 7 (up): {times[7] - times[6]:.1f} s, max cross-track {worst:.3f} m")
    assert worst < CORRIDOR_M


def test_condition_yaw_holds_its_heading_on_the_next_leg_and_the_path_heading_returns_after(flown):
    log, times = flown["log"], reached_times(flown)
    t, heading = log.time_s, headings_deg(log.q)
    on_leg_5 = (t >= times[4] + 1.0) & (t <= times[5])  # after the turn (1 s: the event's stamp may lag it)
    assert np.all(np.abs((heading[on_leg_5] - 270.0 + 180.0) % 360.0 - 180.0) < YAW_TOL_DEG)
    # the path heading of leg 5 (east, 90) was not taken: the vehicle flew it facing west
    late_leg_6 = (t >= times[6] - 10.0) & (t <= times[6])
    assert np.all(np.abs((heading[late_leg_6] - 180.0 + 180.0) % 360.0 - 180.0) < YAW_TOL_DEG)


def test_the_speed_change_shows_in_the_speed_of_the_next_legs(flown, record_property):
    log, times = flown["log"], reached_times(flown)
    t, p = log.time_s, log.position_ned_m
    speed = horizontal_speed(t, p)

    def cruise(since, until):  # the middle half of a leg: after the speed-up, before the slow-down
        a, b = since + 0.25 * (until - since), since + 0.75 * (until - since)
        return float(np.median(speed[(t[1:] >= a) & (t[1:] <= b)]))

    # each leg from the item before it was reached to the end of its own hold
    before, after, loiter = cruise(times[1], times[2] - 3.0), cruise(times[2], times[5] - 2.0), \
        cruise(times[5], times[6] - 5.0)
    record_property("leg_2_speed_ms", round(before, 3))
    record_property("leg_5_speed_ms", round(after, 3))
    print(f"cruise speeds: leg 2 {before:.3f}, leg 5 {after:.3f}, leg 6 {loiter:.3f} m/s")
    assert before == pytest.approx(WPNAV_SPEED_MS, rel=SPEED_REL_TOL)
    assert after == pytest.approx(NEW_SPEED_MS, rel=SPEED_REL_TOL)
    assert loiter == pytest.approx(NEW_SPEED_MS, rel=SPEED_REL_TOL)


def test_at_the_end_the_vehicle_is_surfaced_holding_in_auto_and_says_so(flown):
    log, flight, end = flown["log"], flown["flight"], flown["end"]
    t, p = log.time_s, log.position_ned_m
    last = t >= t[-1] - 10.0
    assert float(np.max(p[last, 2])) < SURFACED_DEPTH_M
    assert float(np.max(np.linalg.norm(p[last, :2] - p[last][-1, :2], axis=1))) < HOLD_DRIFT_M
    # and it holds there at a steady thrust (held 10 cm above the water line, once, it grew 0.75 N/s)
    total = np.sum(np.abs(log.thrust_n), axis=1)
    growth = float(total[-1] - total[np.argmax(last)])
    assert abs(growth) < THRUST_GROWTH_N, f"thrust grew {growth:.2f} N over the last 10 s of the hold"
    assert end.heartbeat.mode == Mode.AUTO and end.heartbeat.armed
    texts = [s.text for s in flight.statustexts]
    assert "Mission complete, holding position" in texts
    assert all(f"Reached command #{seq}" in texts for seq in (1, 2, 5))  # ArduSub's words for a waypoint
    print(f"end: depth {p[-1, 2]:.3f} m, drift over the last 10 s "
          f"{np.max(np.linalg.norm(p[last, :2] - p[last][-1, :2], axis=1)):.4f} m, thrust {growth:+.2f} N")
