"""The ArduSub vocabulary against pymavlink's own tables and ArduSub's rules."""

import ast
import math
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols import ardusub
from protocols.ardusub import (
    ACC_IGNORE,
    POS_IGNORE,
    VEL_IGNORE,
    AttMask,
    Frame,
    Mode,
    ModeFlag,
    MsgId,
    PosMask,
    StreamGroup,
    base_mode,
    decode_attitude_mask,
    decode_position_mask,
    local_frame_position,
    local_frame_vector,
    local_frame_yaw,
    position_mask,
    system_status,
)


def test_mode_numbers_match_pymavlink_sub_mapping():
    mapping = mavutil.mode_mapping_bynumber(mavlink.MAV_TYPE_SUBMARINE)
    for mode in Mode:
        assert mapping[mode.value] == mode.name


def test_mavutil_names_our_heartbeat_mode_as_sub():
    mav = mavlink.MAVLink(None, 1, 1)
    for mode in Mode:
        hb = mav.heartbeat_encode(ardusub.MAV_TYPE_SUBMARINE, ardusub.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                  base_mode(True, mode), mode.value, 4, 3)
        assert mavutil.mode_string_v10(hb) == mode.name


@pytest.mark.parametrize("mode", list(Mode))
@pytest.mark.parametrize("armed", [False, True])
def test_base_mode_follows_ardusub(mode, armed):
    flags = ModeFlag(base_mode(armed, mode))
    assert ModeFlag.CUSTOM_MODE_ENABLED in flags
    assert ModeFlag.STABILIZE_ENABLED in flags and ModeFlag.MANUAL_INPUT_ENABLED in flags
    assert (ModeFlag.SAFETY_ARMED in flags) == armed
    assert (ModeFlag.GUIDED_ENABLED in flags) == (mode in (Mode.AUTO, Mode.GUIDED, Mode.CIRCLE, Mode.POSHOLD))
    assert ModeFlag.AUTO_ENABLED not in flags


def test_system_status_is_critical_on_failsafe_else_active_when_armed():
    assert system_status(False, False) == mavlink.MAV_STATE_STANDBY
    assert system_status(True, False) == mavlink.MAV_STATE_ACTIVE
    assert system_status(True, True) == mavlink.MAV_STATE_CRITICAL
    assert system_status(False, True) == mavlink.MAV_STATE_CRITICAL


def test_message_ids_match_the_dialect():
    for m in MsgId:
        assert getattr(mavlink, f"MAVLINK_MSG_ID_{m.name}") == m.value


def test_enum_values_match_the_dialect():
    for f in ardusub.Frame:
        assert getattr(mavlink, f"MAV_FRAME_{f.name}") == f.value
    for b in PosMask:
        assert getattr(mavlink, f"POSITION_TARGET_TYPEMASK_{b.name}") == b.value
    for b in AttMask:
        if b is not AttMask.THRUST_BODY_SET:  # newer than pymavlink 2.4.50's common.xml
            assert getattr(mavlink, f"ATTITUDE_TARGET_TYPEMASK_{b.name}") == b.value
    for c in ardusub.Cmd:
        assert getattr(mavlink, f"MAV_CMD_{c.name}") == c.value
    for r in ardusub.Result:
        assert getattr(mavlink, f"MAV_RESULT_{r.name}") == r.value
    for s in ardusub.Severity:
        assert getattr(mavlink, f"MAV_SEVERITY_{s.name}") == s.value
    for c in ardusub.Capability:
        assert getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{c.name}") == c.value
    names = {"GYRO_3D": "SENSOR_3D_GYRO", "ACCEL_3D": "SENSOR_3D_ACCEL", "AHRS": "AHRS", "GEOFENCE": "GEOFENCE"}
    for s in ardusub.Sensor:
        assert getattr(mavlink, "MAV_SYS_STATUS_" + names.get(s.name, "SENSOR_" + s.name)) == s.value
    streams = {"EXT_STAT": "EXTENDED_STATUS", "RAW_SENS": "RAW_SENSORS", "RC_CHAN": "RC_CHANNELS",
               "RAW_CTRL": "RAW_CONTROLLER"}
    for g in StreamGroup:
        if g.data_stream_id is not None:
            assert getattr(mavlink, "MAV_DATA_STREAM_" + streams.get(g.name, g.name)) == g.data_stream_id


def test_stream_defaults_are_ardusubs():
    assert {g.suffix: g.default_hz for g in StreamGroup} == {
        "RAW_SENS": 2, "EXT_STAT": 2, "RC_CHAN": 2, "RAW_CTRL": 0, "POSITION": 3,
        "EXTRA1": 10, "EXTRA2": 10, "EXTRA3": 3, "PARAMS": 0, "ADSB": 0,
    }
    assert StreamGroup.EXTRA1.param_name(1) == "SR1_EXTRA1"


@pytest.mark.parametrize("mask, expect", [
    (int(ACC_IGNORE | PosMask.YAW_RATE_IGNORE | VEL_IGNORE), (True, False, False, False, True, False)),
    (int(POS_IGNORE | ACC_IGNORE | PosMask.YAW_IGNORE), (False, False, True, False, False, True)),
    (int(ACC_IGNORE), (True, False, True, False, True, True)),
    (0, (True, False, True, True, True, True)),
    (int(POS_IGNORE), (False, False, True, True, True, True)),
    (int(PosMask.X_IGNORE | PosMask.Y_IGNORE | VEL_IGNORE | ACC_IGNORE), (True, True, False, False, True, True)),
    (int(POS_IGNORE | VEL_IGNORE | ACC_IGNORE | PosMask.YAW_RATE_IGNORE), (False, False, False, False, True, False)),
    (int(ACC_IGNORE | VEL_IGNORE | PosMask.FORCE_SET | PosMask.YAW_IGNORE | PosMask.YAW_RATE_IGNORE),
     (True, False, False, False, False, False)),
])
def test_position_mask_honours_the_supported_combinations(mask, expect):
    fields = decode_position_mask(mask)
    assert (fields.position, fields.depth_only, fields.velocity, fields.acceleration, fields.yaw,
            fields.yaw_rate) == expect
    assert decode_position_mask(position_mask(fields)) == fields


@pytest.mark.parametrize("mask, words", [
    (int(PosMask.X_IGNORE), "x,y,z together"),
    (int(PosMask.VY_IGNORE), "vx,vy,vz"),
    (int(PosMask.AZ_IGNORE), "ax,ay,az"),
    (int(VEL_IGNORE), "accel needs velocity"),
    (int(PosMask.X_IGNORE | PosMask.Y_IGNORE | ACC_IGNORE), "depth-only"),
    (0xFFF & ~int(PosMask.FORCE_SET), "every field"),
    (0x1000, "undefined"),
])
def test_position_mask_refuses_unsupported_combinations_with_reason(mask, words):
    reason = decode_position_mask(mask)
    assert isinstance(reason, str) and words in reason and len(reason) <= 50


def test_attitude_mask_decodes_rates_and_thrust_and_refuses_the_rest():
    f = decode_attitude_mask(int(AttMask.BODY_ROLL_RATE_IGNORE | AttMask.THROTTLE_IGNORE))
    assert (f.attitude, f.roll_rate, f.pitch_rate, f.yaw_rate, f.thrust) == (True, False, True, True, False)
    assert "quaternion" in decode_attitude_mask(int(AttMask.ATTITUDE_IGNORE))
    assert "THRUST_BODY" in decode_attitude_mask(int(AttMask.THRUST_BODY_SET))
    assert "undefined" in decode_attitude_mask(8)


def test_protocols_module_uses_only_the_standard_library():
    tree = ast.parse(Path(ardusub.__file__).read_text())
    imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert imported <= {"__future__", "enum", "math", "dataclasses"}


def test_requested_mode_needs_custom_mode_flag_and_a_known_number():
    assert ardusub.requested_mode(1, 4) is Mode.GUIDED
    assert ardusub.requested_mode(217, 19.0) is Mode.MANUAL
    for base, custom, words in [(0, 4, "CUSTOM_MODE_ENABLED"), (float("nan"), 4, "CUSTOM_MODE_ENABLED"),
                                (1, 5, "Mode 5 unknown"), (1, 2.5, "not an integer"), (1, float("inf"), "integer")]:
        reason = ardusub.requested_mode(base, custom)
        assert isinstance(reason, str) and words in reason and len(reason) <= 50


# -- local frames ------------------------------------------------------------------------------------------

HERE, HEADING = (1.0, 2.0, 3.0), math.pi / 2  # facing east


def test_local_frames_follow_ardusub_semantics():
    assert local_frame_position(Frame.LOCAL_NED, (5, 6, 7), HERE, HEADING) == (5.0, 6.0, 7.0)
    assert local_frame_yaw(Frame.LOCAL_NED, 0.5, HEADING) == 0.5
    assert local_frame_position(Frame.BODY_NED, (1, 0, 1), HERE, HEADING) == pytest.approx((1.0, 3.0, 4.0))
    assert local_frame_yaw(Frame.BODY_NED, 0.5, HEADING) == 0.5
    assert local_frame_yaw(Frame.BODY_OFFSET_NED, 0.5, HEADING) == pytest.approx(HEADING + 0.5)


def test_local_offset_ned_adds_the_current_position_unrotated():
    assert local_frame_position(Frame.LOCAL_OFFSET_NED, (1, 0, 1), HERE, HEADING) == (2.0, 2.0, 4.0)
    assert local_frame_vector(Frame.LOCAL_OFFSET_NED, (1, 0, 1), HEADING) == (1.0, 0.0, 1.0)


@pytest.mark.parametrize("frame", [Frame.BODY_NED, Frame.BODY_OFFSET_NED, Frame.BODY_FRD])
def test_body_frames_rotate_position_velocity_and_acceleration_by_the_heading_only(frame):
    assert local_frame_position(frame, (1, 0, 1), HERE, HEADING) == pytest.approx((1.0, 3.0, 4.0))
    assert local_frame_vector(frame, (1, 0, 0.5), HEADING) == pytest.approx((0.0, 1.0, 0.5))  # down stays down


def test_a_depth_only_target_is_offset_in_the_offset_frames_only():
    assert local_frame_position(Frame.LOCAL_NED, (0, 0, 2), HERE, HEADING)[2] == 2.0
    for frame in (Frame.LOCAL_OFFSET_NED, Frame.BODY_NED, Frame.BODY_OFFSET_NED, Frame.BODY_FRD):
        assert local_frame_position(frame, (0, 0, 2), HERE, HEADING)[2] == 5.0


@pytest.mark.parametrize("frame", [Frame.GLOBAL_INT, Frame.LOCAL_ENU, Frame.MISSION])
def test_a_frame_that_is_not_local_is_refused_with_the_local_ones_named(frame):
    for resolve in (lambda: local_frame_position(frame, (0, 0, 0), HERE, HEADING),
                    lambda: local_frame_vector(frame, (0, 0, 0), HEADING),
                    lambda: local_frame_yaw(frame, 0.0, HEADING)):
        with pytest.raises(ValueError, match=f"{frame.name} is not a local frame: LOCAL_NED, LOCAL_OFFSET_NED"):
            resolve()
