"""The mission vocabulary against pymavlink's own tables."""



import pytest  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from protocols.mission import (  # noqa: E402
    CAPABILITY_MISSION_INT,
    LOCATION_COMMANDS,
    STORABLE_COMMANDS,
    MissionCmd,
    MissionMsgId,
    MissionResult,
    MissionState,
    MissionType,
    is_nav_command,
)


@pytest.mark.parametrize("enum_type,table,prefix", [
    (MissionResult, "MAV_MISSION_RESULT", "MAV_MISSION_"),
    (MissionType, "MAV_MISSION_TYPE", "MAV_MISSION_TYPE_"),
    (MissionState, "MISSION_STATE", "MISSION_STATE_"),
    (MissionCmd, "MAV_CMD", "MAV_CMD_"),
])
def test_every_value_is_pymavlinks_under_the_same_name(enum_type, table, prefix):
    names = {v: e.name for v, e in mavlink.enums[table].items()}
    for member in enum_type:
        assert names[int(member)] == prefix + member.name


def test_message_ids_are_pymavlinks():
    for member in MissionMsgId:
        assert getattr(mavlink, f"MAVLINK_MSG_ID_{member.name}") == member


def test_the_capability_bit_is_mission_int():
    assert CAPABILITY_MISSION_INT == mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT


def test_every_storable_command_is_a_mav_cmd_and_locations_are_storable():
    assert STORABLE_COMMANDS <= set(mavlink.enums["MAV_CMD"]) and LOCATION_COMMANDS <= STORABLE_COMMANDS


def test_navigation_commands_are_those_up_to_nav_last_and_set_yaw_speed():
    assert is_nav_command(MissionCmd.NAV_DELAY) and is_nav_command(mavlink.MAV_CMD_NAV_SET_YAW_SPEED)
    assert not is_nav_command(MissionCmd.CONDITION_DELAY) and not is_nav_command(MissionCmd.DO_JUMP)
    assert mavlink.MAV_CMD_NAV_LAST == 95
