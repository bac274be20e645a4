"""What the autopilot says of its estimator: the pre-arm check, EKF_STATUS_REPORT's flags and its encoding."""

import dataclasses

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import ArmingCheck, EkfFlag
from uuv_autopilot.commands import ArmingInputs, prearm_failure
from uuv_autopilot.gnc.estimator import Aid, AidStats, EkfHealth, EkfStatus
from uuv_autopilot.status import ekf_report
from uuv_autopilot.telemetry import encode_ekf_status_report

GOOD = ArmingInputs(state_age_s=0.01, state_timeout_s=0.5, esc_alive=(True,) * 8, params_problem=None,
                    arming_check=int(ArmingCheck.ALL))
AIDS = tuple(AidStats(a, 10, 0, 1.0, 0.1) for a in Aid)
HEALTHY = EkfStatus(5.0, EkfHealth.HEALTHY, frozenset(), 0.3, 0.0, 0.2, 0.1, 1.0, 0.01, 0.005, 0.002, 0.01, AIDS)


def test_the_ekf_pre_arm_check_comes_first_and_goes_with_the_state_estimate_bit():
    bad = dataclasses.replace(GOOD, ekf_problem="PreArm: EKF not ready (aligning, hold still)", state_age_s=None)
    assert prearm_failure(bad) == "PreArm: EKF not ready (aligning, hold still)"
    assert prearm_failure(GOOD) is None
    assert prearm_failure(dataclasses.replace(bad, arming_check=int(ArmingCheck.PARAMETERS))) is None


def test_a_healthy_filter_reports_attitude_velocity_and_position_with_its_test_ratios():
    r = ekf_report(HEALTHY)
    want = (EkfFlag.ATTITUDE | EkfFlag.VELOCITY_HORIZ | EkfFlag.VELOCITY_VERT | EkfFlag.POS_HORIZ_REL
            | EkfFlag.POS_HORIZ_ABS | EkfFlag.POS_VERT_ABS | EkfFlag.PRED_POS_HORIZ_REL | EkfFlag.PRED_POS_HORIZ_ABS)
    assert r.flags == int(want)
    assert (r.velocity_variance, r.pos_horiz_variance, r.pos_vert_variance, r.compass_variance) == (0.3, 0.0, 0.2, 0.1)


def test_a_lost_dvl_takes_the_velocity_flags_and_a_lost_depth_the_vertical_position():
    r = ekf_report(dataclasses.replace(HEALTHY, health=EkfHealth.DEGRADED, missing=frozenset({Aid.DVL, Aid.DEPTH})))
    assert r.flags & EkfFlag.ATTITUDE and r.flags & EkfFlag.POS_HORIZ_REL
    assert not r.flags & (EkfFlag.VELOCITY_HORIZ | EkfFlag.VELOCITY_VERT | EkfFlag.POS_VERT_ABS)


def test_an_aligning_filter_is_uninitialised_and_an_unusable_one_reports_nothing_good():
    assert ekf_report(dataclasses.replace(HEALTHY, health=EkfHealth.INITIALISING)).flags == EkfFlag.UNINITIALIZED
    assert ekf_report(dataclasses.replace(HEALTHY, health=EkfHealth.UNUSABLE)).flags == 0


def test_ekf_status_report_round_trips_through_pymavlink():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = encode_ekf_status_report(mav, ekf_report(HEALTHY))
    back = mavlink.MAVLink(None).parse_buffer(msg.pack(mav))[0]
    assert back.get_type() == "EKF_STATUS_REPORT" and back.flags == ekf_report(HEALTHY).flags
    assert abs(back.velocity_variance - 0.3) < 1e-6 and back.terrain_alt_variance == 0.0
