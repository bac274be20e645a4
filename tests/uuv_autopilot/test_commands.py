"""Command decisions: results, refusal texts and actions (pure)."""

import dataclasses
import math

import pytest

from protocols.ardusub import FORCE_ARM_MAGIC, ArmingCheck, Cmd, Mode, MsgId, Result
from uuv_autopilot.commands import (
    ArmAction,
    ArmingInputs,
    CommandContext,
    DisarmAction,
    IntervalAction,
    ModeAction,
    RepositionAction,
    SendMessageAction,
    handle_command,
    handle_set_mode,
    prearm_failure,
)
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.mavlink_messages import CommandInt, CommandLong, SetMode, Source
from uuv_autopilot.modes.base import Pose
from uuv_autopilot.targets import TargetLimits

SRC = Source(0, ("127.0.0.1", 14550), 255, 190, False)
GOOD = ArmingInputs(state_age_s=0.01, state_timeout_s=0.5, esc_alive=(True,) * 8, params_problem=None,
                    arming_check=int(ArmingCheck.ALL))
CTX = CommandContext(
    armed=False, mode=Mode.MANUAL, arming=GOOD, pose=Pose((0.0, 0.0, 2.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 6),
    limits=TargetLimits(max_depth_m=100.0, max_horizontal_m=500.0), origin=GlobalOrigin(47.0, 8.0, 400.0),
    home_alt_m=None,
)


def long(command, *p):
    params = tuple(p) + (0.0,) * (7 - len(p))
    return CommandLong(SRC, 0.0, 1, 1, command, 0, params)


def ctx(**changes):
    return dataclasses.replace(CTX, **changes)


def test_arm_with_all_checks_passing_is_accepted():
    out = handle_command(long(Cmd.COMPONENT_ARM_DISARM, 1.0), CTX)
    assert out.result == Result.ACCEPTED and out.action == ArmAction(False)


@pytest.mark.parametrize(
    "arming,words",
    [
        (dataclasses.replace(GOOD, state_age_s=None), "no sim-link state"),
        (dataclasses.replace(GOOD, state_age_s=2.0), "stale"),
        (dataclasses.replace(GOOD, esc_alive=(True, False, True, False)), "ESC 1,3 not alive"),
        (dataclasses.replace(GOOD, params_problem="UUV_W 9 unavailable"), "UUV_W 9 unavailable"),
    ],
)
def test_arm_refusal_names_the_failed_check(arming, words):
    out = handle_command(long(Cmd.COMPONENT_ARM_DISARM, 1.0), ctx(arming=arming))
    assert out.result == Result.FAILED and out.action is None
    (severity, text), = out.texts
    assert text.startswith("PreArm: ") and words in text


def test_arm_refusal_with_the_gcs_failsafe_due_names_the_awaited_system_id():
    lost = dataclasses.replace(GOOD, gcs_sysid=255, gcs_heartbeat_age_s=12.0, gcs_timeout_s=5.0)
    out = handle_command(long(Cmd.COMPONENT_ARM_DISARM, 1.0), ctx(arming=lost))
    assert out.result == Result.FAILED and out.texts[0][1] == "PreArm: MYGCS 255 heartbeat lost (SYSID_MYGCS)"
    for fine in (dataclasses.replace(lost, gcs_heartbeat_age_s=1.0),  # heard within FS_GCS_TIMEOUT
                 dataclasses.replace(lost, gcs_heartbeat_age_s=None),  # never heard: no GCS failsafe (ArduSub)
                 dataclasses.replace(lost, gcs_timeout_s=None),  # FS_GCS_ENABLE 0
                 dataclasses.replace(lost, arming_check=int(ArmingCheck.INS))):  # the RC (GCS) check is off
        assert prearm_failure(fine) is None
    assert "MYGCS 255" in prearm_failure(dataclasses.replace(lost, arming_check=int(ArmingCheck.RC)))


def test_arming_check_bits_select_the_checks():
    no_escs = dataclasses.replace(GOOD, esc_alive=(False,), arming_check=int(ArmingCheck.INS))
    assert prearm_failure(no_escs) is None
    assert "ESC" in prearm_failure(dataclasses.replace(no_escs, arming_check=int(ArmingCheck.SYSTEM)))
    assert prearm_failure(dataclasses.replace(no_escs, state_age_s=None, arming_check=0)) is None


def test_force_arm_skips_checks_but_not_the_need_for_state():
    bad = dataclasses.replace(GOOD, esc_alive=(False,) * 8)
    forced = handle_command(long(Cmd.COMPONENT_ARM_DISARM, 1.0, FORCE_ARM_MAGIC), ctx(arming=bad))
    assert forced.result == Result.ACCEPTED and forced.action == ArmAction(True)
    blind = handle_command(long(Cmd.COMPONENT_ARM_DISARM, 1.0, FORCE_ARM_MAGIC), ctx(pose=None))
    assert blind.result == Result.FAILED


def test_disarm_and_repeated_arm_are_accepted():
    assert handle_command(long(Cmd.COMPONENT_ARM_DISARM, 0.0), ctx(armed=True)).action == DisarmAction(False)
    assert handle_command(long(Cmd.COMPONENT_ARM_DISARM, 1.0), ctx(armed=True)).action is None
    assert handle_command(long(Cmd.COMPONENT_ARM_DISARM, 2.0), CTX).result == Result.DENIED


def test_do_set_mode_accepts_built_modes_and_refuses_others_with_reason():
    ok = handle_command(long(Cmd.DO_SET_MODE, 1.0, 4.0), CTX)
    assert ok.result == Result.ACCEPTED and ok.action == ModeAction(Mode.GUIDED)
    # AUTO is built: whether its mission can be flown is judged when the mode is made (test_modes_auto)
    auto = handle_command(long(Cmd.DO_SET_MODE, 1.0, 3.0), CTX)
    assert auto.result == Result.ACCEPTED and auto.action == ModeAction(Mode.AUTO)
    for number in (1, 7):
        out = handle_command(long(Cmd.DO_SET_MODE, 1.0, float(number)), CTX)
        assert out.result == Result.UNSUPPORTED and Mode(number).name in out.texts[0][1]
    unknown = handle_command(long(Cmd.DO_SET_MODE, 1.0, 42.0), CTX)
    assert unknown.result == Result.DENIED and "42" in unknown.texts[0][1]
    assert handle_command(long(Cmd.DO_SET_MODE, 0.0, 4.0), CTX).result == Result.DENIED


def test_state_holding_modes_need_fresh_state():
    out = handle_command(long(Cmd.DO_SET_MODE, 1.0, 4.0), ctx(pose=None))
    assert out.result == Result.TEMPORARILY_REJECTED and "GUIDED" in out.texts[0][1]
    manual = handle_command(long(Cmd.DO_SET_MODE, 1.0, 19.0), ctx(pose=None))
    assert manual.result == Result.ACCEPTED
    auto = handle_command(long(Cmd.DO_SET_MODE, 1.0, 3.0), ctx(pose=None))
    assert auto.result == Result.TEMPORARILY_REJECTED and "AUTO" in auto.texts[0][1]


def test_set_mode_message_is_acknowledged_with_its_message_id():
    out = handle_set_mode(SetMode(SRC, 0.0, 1, 1, 16), CTX)
    assert out.command == MsgId.SET_MODE and out.action == ModeAction(Mode.POSHOLD)
    assert handle_set_mode(SetMode(SRC, 0.0, 1, 0, 16), CTX).result == Result.DENIED


def test_message_interval_and_request_message():
    out = handle_command(long(Cmd.SET_MESSAGE_INTERVAL, 30.0, 20000.0), CTX)
    assert out.action == IntervalAction(30, 20000.0)
    assert handle_command(long(Cmd.SET_MESSAGE_INTERVAL, 30.0, -5.0), CTX).result == Result.DENIED
    assert handle_command(long(Cmd.SET_MESSAGE_INTERVAL, math.nan), CTX).result == Result.DENIED
    req = handle_command(long(Cmd.REQUEST_MESSAGE, float(MsgId.AUTOPILOT_VERSION)), CTX)
    assert req.action == SendMessageAction(MsgId.AUTOPILOT_VERSION)
    assert handle_command(long(Cmd.REQUEST_MESSAGE, -3.0), CTX).result == Result.DENIED
    caps = handle_command(long(Cmd.REQUEST_AUTOPILOT_CAPABILITIES, 1.0), CTX)
    assert caps.action == SendMessageAction(MsgId.AUTOPILOT_VERSION)


def test_unknown_commands_are_unsupported():
    assert handle_command(long(12345), CTX).result == Result.UNSUPPORTED
    assert handle_command(long(Cmd.NAV_LAND), CTX).result == Result.UNSUPPORTED


def reposition(x, y, z, flags=0.0, yaw=math.nan, frame=6):
    return CommandInt(SRC, 0.0, 1, 1, frame, Cmd.DO_REPOSITION, (-1.0, flags, 0.0, yaw), x, y, z)


def test_reposition_is_command_int_only_and_needs_guided_or_the_flag():
    assert handle_command(long(Cmd.DO_REPOSITION), CTX).result == Result.COMMAND_INT_ONLY
    denied = handle_command(reposition(470000000, 80000000, -3.0), CTX)
    assert denied.result == Result.DENIED
    out = handle_command(reposition(470000100, 80000000, -3.0, flags=1.0), CTX)
    assert out.result == Result.ACCEPTED and isinstance(out.action, RepositionAction) and out.action.switch_to_guided
    assert out.action.target.position_ned_m[2] == pytest.approx(3.0)
    assert out.action.target.position_ned_m[0] == pytest.approx(1.11, abs=0.01)


def test_bad_reposition_is_denied_with_the_reason():
    out = handle_command(reposition(470000000, 80000000, 5.0), ctx(mode=Mode.GUIDED))
    assert out.result == Result.DENIED and "above surface" in out.texts[0][1]
    no_origin = handle_command(reposition(470000000, 80000000, -1.0), ctx(mode=Mode.GUIDED, origin=None))
    assert "origin" in no_origin.texts[0][1]
