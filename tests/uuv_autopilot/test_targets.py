"""Target conversion per frame (ArduSub semantics) and every rejection case."""

import math

import pytest

from protocols.ardusub import ACC_IGNORE, POS_IGNORE, VEL_IGNORE, AttMask, Frame, PosMask
from uuv_autopilot.gnc.attitude import from_axis_angle, from_euler
from uuv_autopilot.gnc.geo import GlobalOrigin, local_to_global
from uuv_autopilot.mavlink_messages import (
    CommandInt,
    SetAttitudeTarget,
    SetPositionTargetGlobalInt,
    SetPositionTargetLocalNed,
    Source,
)
from uuv_autopilot.modes.base import Pose
from uuv_autopilot.targets import (
    INT32_MAX,
    GuidedAttitudeTarget,
    GuidedPositionTarget,
    Rejected,
    TargetLimits,
    attitude_target,
    global_position_target,
    local_position_target,
    reposition_changes_mode,
    reposition_target,
)

SRC = Source(0, ("127.0.0.1", 14550), 255, 190, False)
LIMITS = TargetLimits(max_depth_m=100.0, max_horizontal_m=500.0, speed_up_ms=0.5, speed_down_ms=0.4)
POSE = Pose((10.0, 20.0, 5.0), from_euler(0.0, 0.0, math.pi / 2), (0.0,) * 6)  # heading east
ORIGIN = GlobalOrigin(47.3977419, 8.5455938, 10.0)
POS_ONLY = int(VEL_IGNORE | ACC_IGNORE | PosMask.YAW_IGNORE | PosMask.YAW_RATE_IGNORE)
POS_YAW = int(VEL_IGNORE | ACC_IGNORE | PosMask.YAW_RATE_IGNORE)
VEL_ONLY = int(POS_IGNORE | ACC_IGNORE | PosMask.YAW_IGNORE | PosMask.YAW_RATE_IGNORE)


def local(frame=Frame.LOCAL_NED, mask=POS_ONLY, pos=(1.0, 2.0, 3.0), vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0),
          yaw=0.0, yaw_rate=0.0):
    return SetPositionTargetLocalNed(SRC, 7.0, 0, 1, 1, int(frame), mask, pos, vel, acc, yaw, yaw_rate)


def glob(frame=Frame.GLOBAL_RELATIVE_ALT_INT, mask=POS_ONLY, lat=47.3977419, lon=8.5455938, alt=-3.0):
    return SetPositionTargetGlobalInt(SRC, 7.0, 0, 1, 1, int(frame), mask, int(round(lat * 1e7)),
                                      int(round(lon * 1e7)), alt, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)


def att(q=(1.0, 0.0, 0.0, 0.0), mask=int(AttMask.THROTTLE_IGNORE), rates=(0.1, 0.2, 0.3), thrust=0.5):
    return SetAttitudeTarget(SRC, 7.0, 0, 1, 1, mask, q, rates, thrust)


def approx3(v):
    return pytest.approx(v, abs=1e-9)


def test_local_ned_position_is_taken_as_is():
    t = local_position_target(local(), POSE.position_ned_m, POSE.q, LIMITS)
    assert isinstance(t, GuidedPositionTarget)
    assert t.position_ned_m == (1.0, 2.0, 3.0) and t.velocity_ned_ms is None and t.yaw_rad is None
    assert t.time_s == 7.0 and not t.depth_only


def test_local_offset_ned_adds_the_current_position():
    t = local_position_target(local(Frame.LOCAL_OFFSET_NED), POSE.position_ned_m, POSE.q, LIMITS)
    assert t.position_ned_m == approx3((11.0, 22.0, 8.0))


@pytest.mark.parametrize("frame", [Frame.BODY_NED, Frame.BODY_OFFSET_NED, Frame.BODY_FRD])
def test_body_frames_rotate_by_heading_and_add_the_current_position(frame):
    # heading east: body forward 1 m -> east 1 m; body right 2 m -> south 2 m
    t = local_position_target(local(frame), POSE.position_ned_m, POSE.q, LIMITS)
    assert t.position_ned_m == approx3((10.0 - 2.0, 20.0 + 1.0, 5.0 + 3.0))


def test_body_frame_velocity_and_acceleration_rotate_by_heading():
    mask = int(POS_IGNORE | PosMask.YAW_IGNORE | PosMask.YAW_RATE_IGNORE)
    t = local_position_target(local(Frame.BODY_NED, mask, vel=(1.0, 0.0, 0.5), acc=(0.0, 1.0, 0.0)),
                              POSE.position_ned_m, POSE.q, LIMITS)
    assert t.position_ned_m is None
    assert t.velocity_ned_ms == approx3((0.0, 1.0, 0.5))
    assert t.accel_ned_mss == approx3((-1.0, 0.0, 0.0))


def test_body_frames_use_heading_only_even_upside_down():
    pose = Pose((0.0, 0.0, 5.0), from_euler(math.pi, 0.0, 0.0), (0.0,) * 6)  # rolled over, heading north
    t = local_position_target(local(Frame.BODY_NED, pos=(1.0, 0.0, 0.0)), pose.position_ned_m, pose.q, LIMITS)
    assert t.position_ned_m == approx3((1.0, 0.0, 5.0))


def test_yaw_is_absolute_except_in_body_offset_ned():
    absolute = local_position_target(local(Frame.BODY_NED, POS_YAW, yaw=0.5), POSE.position_ned_m, POSE.q, LIMITS)
    relative = local_position_target(local(Frame.BODY_OFFSET_NED, POS_YAW, yaw=0.5),
                                     POSE.position_ned_m, POSE.q, LIMITS)
    assert absolute.yaw_rad == pytest.approx(0.5)
    assert relative.yaw_rad == pytest.approx(math.pi / 2 + 0.5)


def test_relative_yaw_wraps_to_plus_minus_pi():
    pose = Pose((0.0, 0.0, 5.0), from_euler(0.0, 0.0, 3.0), (0.0,) * 6)
    t = local_position_target(local(Frame.BODY_OFFSET_NED, POS_YAW, yaw=1.0), pose.position_ned_m, pose.q, LIMITS)
    assert t.yaw_rad == pytest.approx(4.0 - 2 * math.pi)


def test_velocity_with_yaw_rate_target():
    mask = int(POS_IGNORE | ACC_IGNORE | PosMask.YAW_IGNORE)
    t = local_position_target(local(mask=mask, vel=(0.3, -0.2, 0.1), yaw_rate=0.25),
                              POSE.position_ned_m, POSE.q, LIMITS)
    assert t.velocity_ned_ms == (0.3, -0.2, 0.1) and t.yaw_rate_rads == 0.25 and t.yaw_rad is None


def test_depth_only_target_keeps_the_current_horizontal_position():
    mask = int(PosMask.X_IGNORE | PosMask.Y_IGNORE) | POS_ONLY
    t = local_position_target(local(mask=mask, pos=(math.nan, math.nan, 12.0)), POSE.position_ned_m, POSE.q, LIMITS)
    assert t.depth_only and t.position_ned_m == (10.0, 20.0, 12.0)
    offset = local_position_target(local(Frame.BODY_OFFSET_NED, mask, pos=(math.nan, math.nan, 2.0)),
                                   POSE.position_ned_m, POSE.q, LIMITS)
    assert offset.position_ned_m == (10.0, 20.0, 7.0)


def test_ignored_fields_may_be_nan():
    t = local_position_target(local(vel=(math.nan,) * 3, acc=(math.inf,) * 3, yaw=math.nan),
                              POSE.position_ned_m, POSE.q, LIMITS)
    assert isinstance(t, GuidedPositionTarget)


@pytest.mark.parametrize("msg, words", [
    (local(pos=(math.nan, 0.0, 1.0)), "not finite"),
    (local(pos=(0.0, math.inf, 1.0)), "not finite"),
    (local(mask=VEL_ONLY, vel=(math.nan, 0.0, 0.0)), "vx/vy/vz is not finite"),
    (local(mask=int(POS_IGNORE | PosMask.YAW_IGNORE | PosMask.YAW_RATE_IGNORE), acc=(0.0, math.nan, 0.0)), "afx"),
    (local(mask=POS_YAW, yaw=math.inf), "yaw is not finite"),
    (local(mask=int(POS_IGNORE | ACC_IGNORE | PosMask.YAW_IGNORE), yaw_rate=math.nan), "yaw_rate"),
    (local(pos=(0.0, 0.0, -0.5)), "above surface"),
    (local(pos=(0.0, 0.0, 150.0)), "below max"),
    (local(pos=(400.0, 400.0, 1.0)), "limit 500 m"),
    (local(Frame.LOCAL_ENU), "LOCAL_ENU unsupported"),
    (local(Frame.GLOBAL_INT), "GLOBAL_INT unsupported"),
    (local(frame=99), "frame 99 unsupported"),
    (local(mask=int(PosMask.X_IGNORE)), "type_mask"),
    (local(mask=int(VEL_IGNORE)), "accel needs velocity"),
    (local(mask=0xFFF), "every field"),
])
def test_bad_local_targets_are_rejected_with_a_short_reason(msg, words):
    r = local_position_target(msg, POSE.position_ned_m, POSE.q, LIMITS)
    assert isinstance(r, Rejected), r
    assert words in r.reason and len(r.reason) <= 50


def test_horizontal_limit_is_measured_from_the_limit_center():
    limits = TargetLimits(max_depth_m=100.0, max_horizontal_m=50.0, center_ne_m=(1000.0, 0.0))
    inside = local_position_target(local(pos=(1040.0, 0.0, 1.0)), POSE.position_ned_m, POSE.q, limits)
    outside = local_position_target(local(pos=(0.0, 0.0, 1.0)), POSE.position_ned_m, POSE.q, limits)
    assert isinstance(inside, GuidedPositionTarget)
    assert isinstance(outside, Rejected)


def test_global_relative_alt_target_converts_through_the_origin_and_home():
    lat, lon, _ = local_to_global(ORIGIN, 30.0, -40.0, 0.0)
    t = global_position_target(glob(lat=lat, lon=lon, alt=-3.0), POSE.position_ned_m, LIMITS, ORIGIN,
                               home_alt_m=ORIGIN.alt_m - 1.0)
    assert t.position_ned_m == pytest.approx((30.0, -40.0, 4.0), abs=0.01)  # 1e-7 deg is 1.1 cm


def test_global_amsl_target_uses_the_origin_altitude():
    for frame in (Frame.GLOBAL_INT, Frame.GLOBAL):
        t = global_position_target(glob(frame, alt=ORIGIN.alt_m - 7.5), POSE.position_ned_m, LIMITS, ORIGIN)
        assert t.position_ned_m == pytest.approx((0.0, 0.0, 7.5), abs=1e-3)


def test_global_depth_only_target_ignores_lat_lon():
    mask = int(PosMask.X_IGNORE | PosMask.Y_IGNORE) | POS_ONLY
    t = global_position_target(glob(mask=mask, lat=0.0, lon=0.0, alt=-9.0), POSE.position_ned_m, LIMITS, ORIGIN)
    assert t.depth_only and t.position_ned_m == pytest.approx((10.0, 20.0, 9.0))


@pytest.mark.parametrize("kwargs, origin, words", [
    (dict(frame=Frame.GLOBAL_TERRAIN_ALT_INT), ORIGIN, "Terrain"),
    (dict(frame=Frame.LOCAL_NED), ORIGIN, "LOCAL_NED unsupported"),
    (dict(), None, "No global origin"),
    (dict(lat=95.0), ORIGIN, "lat 95.00"),
    (dict(lon=-200.0), ORIGIN, "lon -200.00"),
    (dict(alt=math.nan), ORIGIN, "alt is not finite"),
    (dict(alt=5.0), ORIGIN, "above surface"),
    (dict(alt=-500.0), ORIGIN, "below max"),
    (dict(lat=47.5), ORIGIN, "limit 500 m"),
    (dict(mask=int(PosMask.Y_IGNORE)), ORIGIN, "type_mask"),
])
def test_bad_global_targets_are_rejected_with_a_short_reason(kwargs, origin, words):
    r = global_position_target(glob(**kwargs), POSE.position_ned_m, LIMITS, origin)
    assert isinstance(r, Rejected), r
    assert words in r.reason and len(r.reason) <= 50


def reposition(frame=Frame.GLOBAL_RELATIVE_ALT_INT, lat=47.3977419, lon=8.5455938, alt=-2.0, yaw=math.nan, flags=1.0):
    return CommandInt(SRC, 3.0, 1, 1, int(frame), 192, (-1.0, flags, 0.0, yaw),
                      INT32_MAX if lat is None else int(round(lat * 1e7)), int(round(lon * 1e7)), alt)


def test_reposition_converts_like_a_global_target_with_yaw_in_degrees():
    lat, lon, _ = local_to_global(ORIGIN, -25.0, 60.0, 0.0)
    t = reposition_target(reposition(lat=lat, lon=lon, alt=-6.0, yaw=90.0), POSE.position_ned_m, LIMITS, ORIGIN)
    assert t.position_ned_m == pytest.approx((-25.0, 60.0, 6.0), abs=0.01)
    assert t.yaw_rad == pytest.approx(math.pi / 2) and t.velocity_ned_ms is None


def test_reposition_keeps_what_is_not_given():
    t = reposition_target(reposition(lat=None, alt=math.nan), POSE.position_ned_m, LIMITS, ORIGIN)
    assert t.position_ned_m == POSE.position_ned_m and t.depth_only and t.yaw_rad is None


def test_reposition_change_mode_flag():
    assert reposition_changes_mode(reposition(flags=1.0))
    assert not reposition_changes_mode(reposition(flags=0.0))
    assert not reposition_changes_mode(reposition(flags=math.nan))


@pytest.mark.parametrize("cmd, origin, words", [
    (reposition(), None, "No global origin"),
    (reposition(frame=Frame.GLOBAL_TERRAIN_ALT_INT), ORIGIN, "Terrain"),
    (reposition(alt=math.inf), ORIGIN, "alt is infinite"),
    (reposition(yaw=math.inf), ORIGIN, "yaw is infinite"),
    (reposition(alt=-200.0), ORIGIN, "below max"),
    (reposition(lat=-91.0), ORIGIN, "lat -91.00"),
])
def test_bad_repositions_are_rejected_with_a_short_reason(cmd, origin, words):
    r = reposition_target(cmd, POSE.position_ned_m, LIMITS, origin)
    assert isinstance(r, Rejected), r
    assert words in r.reason and len(r.reason) <= 50


@pytest.mark.parametrize("q", [
    from_euler(math.pi, 0.0, 0.0),                       # upside down
    from_axis_angle((0.0, 0.0, 1.0), math.pi),           # 180 deg about yaw
    from_axis_angle((1.0, 1.0, 1.0), 2.0 * math.pi / 3), # the paper's axis
    (-1.0, 0.0, 0.0, 0.0),                               # the other cover of identity
    (0.0, 0.0, 1.0, 0.0),                                # pitch 180 deg
])
def test_any_unit_quaternion_is_accepted_unchanged(q):
    t = attitude_target(att(q=q), LIMITS)
    assert isinstance(t, GuidedAttitudeTarget)
    assert t.q_d == pytest.approx(q, abs=1e-12)


def test_slightly_off_quaternion_is_normalised():
    t = attitude_target(att(q=(1.03, 0.0, 0.0, 0.0)), LIMITS)
    assert t.q_d == pytest.approx((1.0, 0.0, 0.0, 0.0))


def test_body_rates_are_feed_forward_unless_masked():
    assert attitude_target(att(), LIMITS).body_rate_ff_rads == (0.1, 0.2, 0.3)
    mask = int(AttMask.THROTTLE_IGNORE | AttMask.BODY_PITCH_RATE_IGNORE | AttMask.BODY_YAW_RATE_IGNORE)
    assert attitude_target(att(mask=mask, rates=(0.1, math.nan, math.nan)), LIMITS).body_rate_ff_rads == (0.1, 0.0, 0.0)


@pytest.mark.parametrize("thrust, rate", [(0.5, 0.0), (1.0, -0.5), (0.75, -0.25), (0.0, 0.4), (0.25, 0.2), (3.0, -0.5)])
def test_thrust_is_ardusubs_climb_command(thrust, rate):
    t = attitude_target(att(mask=0, thrust=thrust), LIMITS)
    assert t.depth_rate_ms == pytest.approx(rate)
    assert attitude_target(att(thrust=thrust), LIMITS).depth_rate_ms is None


@pytest.mark.parametrize("msg, words", [
    (att(q=(math.nan, 0.0, 0.0, 0.0)), "not finite"),
    (att(q=(0.0, 0.0, 0.0, 0.0)), "norm 0"),
    (att(q=(0.8, 0.0, 0.0, 0.0)), "norm 0.8"),
    (att(q=(1.0, 1.0, 0.0, 0.0)), "norm 1.41"),
    (att(rates=(math.inf, 0.0, 0.0)), "body rate"),
    (att(mask=0, thrust=math.nan), "thrust"),
    (att(mask=int(AttMask.ATTITUDE_IGNORE)), "quaternion"),
    (att(mask=int(AttMask.THRUST_BODY_SET)), "THRUST_BODY_SET"),
    (att(mask=0x100), "undefined"),
])
def test_bad_attitude_targets_are_rejected_with_a_short_reason(msg, words):
    r = attitude_target(msg, LIMITS)
    assert isinstance(r, Rejected), r
    assert words in r.reason and len(r.reason) <= 50


def test_edge_validation_modules_stay_free_of_io():
    import ast
    from pathlib import Path

    import uuv_autopilot.gnc.geo
    import uuv_autopilot.mavlink_messages
    import uuv_autopilot.targets
    banned = {"socket", "threading", "time", "pymavlink", "can", "os", "select"}
    for module in (uuv_autopilot.gnc.geo, uuv_autopilot.targets, uuv_autopilot.mavlink_messages):
        tree = ast.parse(Path(module.__file__).read_text())
        names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert not names & banned, (module.__name__, names & banned)
