"""Mission items: what may be stored (ArduPilot's upload checks), what AUTO may start (ArduSub's rules), the opaque
id."""

import math

import pytest

from protocols.ardusub import Frame
from protocols.mission import MissionCmd, MissionResult
from uuv_autopilot.gnc.geo import GlobalOrigin, global_to_local, local_to_global
from uuv_autopilot.mission.items import Mission, MissionItem, NavPoint, Skipped, home_item, nav_point, upload_check
from uuv_autopilot.targets import TargetLimits

ORIGIN = GlobalOrigin(47.0, 8.0, 400.0)
LIMITS = TargetLimits(max_depth_m=100.0, max_horizontal_m=500.0)
REL = int(Frame.GLOBAL_RELATIVE_ALT_INT)


def at(north_m, east_m, alt_m, frame=REL, command=MissionCmd.NAV_WAYPOINT, seq=1, **params):
    lat, lon, _ = local_to_global(ORIGIN, north_m, east_m, 0.0)
    return MissionItem(seq, frame, int(command), x=round(lat * 1e7), y=round(lon * 1e7), z=alt_m, **params)


def test_params_and_z_are_kept_as_float32_as_the_wire_carries_them():
    item = MissionItem(1, REL, 16, param1=0.1, z=-2.3)
    assert item.param1 == pytest.approx(0.1, rel=1e-7) and item.param1 != 0.1
    assert MissionItem(1, REL, 16, param1=item.param1) == MissionItem(1, REL, 16, param1=0.1)


@pytest.mark.parametrize("field,value", [("seq", -1), ("seq", 65536), ("frame", 256), ("x", 2**31), ("y", 1.5),
                                         ("command", True)])
def test_fields_outside_their_wire_types_are_refused_naming_the_field(field, value):
    kwargs = dict(seq=1, frame=REL, command=16)
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        MissionItem(**kwargs)


def test_a_float_beyond_float32_is_refused():
    with pytest.raises(ValueError, match="param2"):
        MissionItem(1, REL, 16, param2=1e39)


def test_mission_items_must_be_numbered_from_zero():
    with pytest.raises(ValueError, match="seq"):
        Mission((MissionItem(0, 0, 16), MissionItem(2, REL, 16)))


@pytest.mark.parametrize(
    "item,result",
    [
        (at(1, 1, -2), MissionResult.ACCEPTED),
        (MissionItem(1, REL, 0), MissionResult.INVALID),
        (MissionItem(1, REL, 16, param1=math.nan), MissionResult.INVALID_PARAM1),
        (MissionItem(1, REL, 16, param2=math.inf), MissionResult.INVALID_PARAM2),
        (MissionItem(1, REL, 16, param4=math.nan), MissionResult.ACCEPTED),  # NAV_WAYPOINT yaw may be NaN
        (MissionItem(1, 2, 112, param4=math.nan), MissionResult.INVALID_PARAM4),
        (MissionItem(1, REL, 31000), MissionResult.UNSUPPORTED),
        (MissionItem(1, REL, 22), MissionResult.ACCEPTED),  # NAV_TAKEOFF: stored, skipped in AUTO
        (MissionItem(1, int(Frame.GLOBAL_TERRAIN_ALT_INT), 16), MissionResult.UNSUPPORTED_FRAME),
        (MissionItem(1, int(Frame.BODY_FRD), 16), MissionResult.UNSUPPORTED_FRAME),
        (MissionItem(1, REL, 16, x=900_000_001), MissionResult.INVALID_PARAM5_X),
        (MissionItem(1, REL, 16, y=-1_800_000_001), MissionResult.INVALID_PARAM6_Y),
        (MissionItem(1, REL, 16, z=math.nan), MissionResult.INVALID_PARAM7),
        (MissionItem(1, REL, 16, z=-90_000.0), MissionResult.INVALID_PARAM7),
        (MissionItem(1, int(Frame.LOCAL_NED), 16, x=2_000_000_000), MissionResult.ACCEPTED),  # 200 km: no lat limit
        (MissionItem(1, int(Frame.BODY_FRD), 178, param2=1.0), MissionResult.ACCEPTED),  # no location: frame unused
    ],
)
def test_upload_check_answers_ardupilots_mission_result(item, result):
    assert upload_check(item) == result


def test_a_relative_altitude_is_depth_below_home_at_the_surface():
    p = nav_point(at(30.0, -20.0, -7.5), ORIGIN, LIMITS)
    assert isinstance(p, NavPoint)
    assert (p.north_m, p.east_m, p.depth_m) == pytest.approx((30.0, -20.0, 7.5), abs=1e-2)


@pytest.mark.parametrize("alt_m", [0.5, 12.0])
def test_an_altitude_above_home_is_bad_nav_alt(alt_m):
    p = nav_point(at(1.0, 1.0, alt_m), ORIGIN, LIMITS)
    assert isinstance(p, Skipped) and p.reason.startswith(f"BAD NAV ALT {alt_m:.2f}") and "<= 0" in p.reason


@pytest.mark.parametrize("frame", [Frame.GLOBAL, Frame.GLOBAL_INT, Frame.MISSION])
def test_an_absolute_altitude_frame_is_bad_nav_altframe_as_ardusub(frame):
    p = nav_point(at(1.0, 1.0, -3.0, frame=int(frame)), ORIGIN, LIMITS)
    assert isinstance(p, Skipped) and p.reason.startswith("BAD NAV AltFrame 0") and "RELATIVE_ALT" in p.reason


def test_zero_lat_lon_and_zero_alt_mean_the_current_position_and_depth():
    p = nav_point(MissionItem(1, REL, 16), None, LIMITS)  # no origin needed: nothing global to convert
    assert p == NavPoint(None, None, None)
    assert p.resolved((1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    depth_only = nav_point(MissionItem(1, REL, 16, z=-4.0), None, LIMITS)
    assert depth_only.resolved((1.0, 2.0, 3.0)) == (1.0, 2.0, 4.0)


def test_a_global_point_needs_the_origin():
    p = nav_point(at(1.0, 1.0, -3.0), None, LIMITS)
    assert isinstance(p, Skipped) and "SET_GPS_GLOBAL_ORIGIN" in p.reason


def test_local_ned_items_carry_metres_times_1e4_and_depth():
    p = nav_point(MissionItem(1, int(Frame.LOCAL_NED), 16, x=123_456, y=-50_000, z=6.0), None, LIMITS)
    assert p == NavPoint(12.3456, -5.0, 6.0)
    above = nav_point(MissionItem(1, int(Frame.LOCAL_NED), 16, z=-1.0), None, LIMITS)
    assert isinstance(above, Skipped) and "BAD NAV ALT" in above.reason


@pytest.mark.parametrize("item,words", [
    (at(0.0, 0.0, -150.0), "below max 100"),
    (at(600.0, 0.0, -3.0), "limit 500"),
])
def test_points_beyond_the_target_limits_are_skipped_with_the_limit(item, words):
    p = nav_point(item, ORIGIN, LIMITS)
    assert isinstance(p, Skipped) and words in p.reason


def test_opaque_id_is_zero_without_a_plan_and_never_zero_with_one():
    assert Mission().opaque_id == 0
    assert Mission((MissionItem(0, 0, 16),)).opaque_id == 0  # home alone is no plan
    plan = Mission((MissionItem(0, 0, 16), at(1, 1, -2)))
    assert plan.opaque_id != 0


def test_opaque_id_changes_with_the_plan_but_not_with_home():
    home_a, home_b = MissionItem(0, 0, 16, x=1), MissionItem(0, 0, 16, x=2)
    a = Mission((home_a, at(1, 1, -2), at(2, 2, -2, seq=2)))
    assert Mission((home_b,) + a.items[1:]).opaque_id == a.opaque_id
    moved = Mission((home_a, at(1, 1, -2), at(2, 2, -2.5, seq=2)))
    held = Mission((home_a, at(1, 1, -2, param1=3.0), at(2, 2, -2, seq=2)))
    assert len({a.opaque_id, moved.opaque_id, held.opaque_id}) == 3


def test_home_item_is_home_in_global_amsl_and_zeros_without_an_origin():
    assert home_item(None, (0.0, 0.0, 0.0)) == MissionItem(0, int(Frame.GLOBAL), 16)
    h = home_item(ORIGIN, (10.0, -5.0, 0.0))
    assert h.seq == 0 and h.frame == Frame.GLOBAL and h.z == pytest.approx(400.0)
    north, east, _ = global_to_local(ORIGIN, h.x / 1e7, h.y / 1e7, 400.0)
    assert (north, east) == pytest.approx((10.0, -5.0), abs=0.02)
