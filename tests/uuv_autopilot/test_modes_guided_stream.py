"""GUIDED following a streamed trajectory (uuv_autopilot.modes.guided): samples with their derivatives."""

import math

import numpy as np
import pytest

from uuv_autopilot.gnc.attitude import error_angle, error_quaternion, from_axis_angle
from uuv_autopilot.gnc.reference_attitude import AttitudeReference
from uuv_autopilot.gnc.reference_position import PositionReference
from uuv_autopilot.modes import GuidedMode, ModeInput, ModeSettings, Pose
from uuv_autopilot.targets import GuidedAttitudeTarget, GuidedPositionTarget

DT = 0.01
SETTINGS = ModeSettings(max_wrench=(100.0,) * 6, max_depth_m=50.0)
START = Pose((0.0, 0.0, 5.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 6)
AXIS = tuple(np.array([1.0, 1.0, 1.0]) / math.sqrt(3.0))


def position(t):
    """A smooth trajectory with jerk: x = 0.3 t^3 / 6 along north (and its derivatives)."""
    return (0.05 * t ** 3, 0.0, 5.0), (0.15 * t ** 2, 0.0, 0.0), (0.3 * t, 0.0, 0.0)


def angle(t):
    """A rotation about a fixed axis with angular jerk: alpha(t) = 0.2 t^3."""
    return 0.2 * t ** 3, 0.6 * t ** 2, 1.2 * t, 1.2


def position_sample(t, sample_time=None):
    x, v, a = position(t)
    return GuidedPositionTarget(0.0, x, False, v, a, None, None, t if sample_time is None else sample_time)


def attitude_sample(t):
    ang, rate = angle(t)[0:2]
    body_rate = tuple(rate * n for n in AXIS)
    return GuidedAttitudeTarget(0.0, from_axis_angle(AXIS, ang), body_rate, None, t, True)


def streamed(samples, *, rate_hz=10.0, duration_s=2.0, late=lambda k: 0.0):
    """Feed samples at rate_hz (each arriving late(k) s after its time) to a GUIDED mode; its setpoints per tick."""
    mode = GuidedMode(SETTINGS)
    mode.enter(START)
    out, k, t = [], 0, 0.0
    arrivals = sorted((k / rate_hz + late(k), k / rate_hz) for k in range(int(duration_s * rate_hz) + 1))
    for step in range(int(round(duration_s / DT))):
        t = step * DT
        while k < len(arrivals) and arrivals[k][0] <= t + 1e-9:
            for sample in samples(arrivals[k][1]):
                if isinstance(sample, GuidedAttitudeTarget):
                    mode.set_attitude_target(sample)
                else:
                    mode.set_position_target(sample)
            k += 1
        out.append((t, mode.update(ModeInput(DT, START)).setpoint))
    return out


def test_a_position_stream_with_its_derivatives_is_followed_between_samples_to_its_jerk():
    # GIVEN x = 0.05 t^3 sent at 10 Hz with v and a (no jerk on the wire)
    for t, sp in streamed(lambda t: [position_sample(t)])[30:]:
        x, v, a = position(t)
        # THEN between samples the target is the trajectory itself (the jerk from the last samples)
        assert sp.position.follow
        np.testing.assert_allclose(sp.position.x_t, x, atol=1e-9)
        np.testing.assert_allclose(sp.position.v_t, v, atol=1e-9)
        np.testing.assert_allclose(sp.position.a_t, a, atol=1e-9)


def test_the_angular_acceleration_and_jerk_come_from_the_last_three_rate_samples():
    for t, sp in streamed(lambda t: [attitude_sample(t)])[30:]:
        ang, rate, acc, jerk = angle(t)
        assert sp.attitude.follow
        np.testing.assert_allclose(sp.attitude.omega_t_dot, [acc * n for n in AXIS], atol=1e-9)
        np.testing.assert_allclose(sp.attitude.omega_t, [rate * n for n in AXIS], atol=1e-9)
        q = from_axis_angle(AXIS, ang)
        # the rate is quadratic within a step, integrated at its mid-step value: O(dt^3) per step
        assert math.degrees(error_angle(error_quaternion(q, sp.attitude.q_t))) < 1e-4


def test_samples_arriving_late_by_varying_delays_still_join_up():
    # GIVEN samples delayed by 0 to 40 ms (a network and a busy ground station)
    delays = [0.0, 0.03, 0.01, 0.04, 0.0, 0.02] * 5
    ticks = streamed(lambda t: [position_sample(t)], late=lambda k: delays[k % len(delays)])
    # THEN each is moved on by its extra delay: the target is the trajectory at the mode's own time (to what
    # the offset estimate may rise between the least delayed samples, OFFSET_DRIFT: 1 ms per s, 0.6 s here)
    for t, sp in ticks[30:]:
        np.testing.assert_allclose(sp.position.x_t, position(t)[0], atol=position(t)[1][0] * 1e-3 * 0.6 + 1e-9)


def test_a_sender_clock_offset_is_learned_not_taken_as_delay():
    # GIVEN a ground station whose clock is 1000 s ahead of the vehicle's
    ticks = streamed(lambda t: [
        GuidedPositionTarget(0.0, *position(t)[0:1], False, *position(t)[1:], None, None, t + 1000.0)])
    for t, sp in ticks[30:]:
        np.testing.assert_allclose(sp.position.x_t, position(t)[0], atol=1e-9)


def test_targets_without_their_derivatives_still_go_through_the_reference_model():
    mode = GuidedMode(SETTINGS)
    mode.enter(START)
    mode.set_position_target(GuidedPositionTarget(0.0, (3.0, 0.0, 5.0), False, None, None, None, None))
    mode.set_attitude_target(GuidedAttitudeTarget(0.0, from_axis_angle(AXIS, 1.0), (0.0, 0.0, 0.0), None))
    sp = mode.update(ModeInput(DT, START)).setpoint
    assert not sp.position.follow and not sp.attitude.follow


def test_the_reference_models_take_a_close_sample_as_it_is_and_filter_a_far_one():
    pos = PositionReference(bandwidth_rads=0.5, dt_s=DT, max_speed_ms=0.5, max_accel_ms2=0.5)
    att = AttitudeReference(bandwidth_rads=0.5, dt_s=DT, max_rate_rads=0.5, max_accel_rads2=0.5)
    here = pos.initial_state(x0_m=(0.0, 0.0, 5.0))
    near = position_sample(1.0)
    from uuv_autopilot.gnc.reference_position import PositionTarget as Target

    taken = pos.step(here, target=Target(near.position_ned_m, near.velocity_ned_ms, near.accel_ned_mss, True))
    assert (taken.x_d, taken.v_d, taken.a_d) == (near.position_ned_m, near.velocity_ned_ms, near.accel_ned_mss)
    far = pos.step(here, target=Target((5.0, 0.0, 5.0), (0.0,) * 3, (0.0,) * 3, True))
    assert far.x_d[0] < 0.01  # filtered: it starts toward the far sample from where it is
    from uuv_autopilot.gnc.reference_attitude import AttitudeTarget as ATarget

    q0 = att.initial_state(q0=(1.0, 0.0, 0.0, 0.0))
    q_t = tuple(-c for c in from_axis_angle(AXIS, math.radians(3.0)))  # the other sign of the same attitude
    taken = att.step(q0, target=ATarget(q_t, (0.01, 0.0, 0.0), (0.1, 0.0, 0.0), True))
    assert taken.q_d == pytest.approx(tuple(-c for c in q_t)) and taken.omega_d_dot == (0.1, 0.0, 0.0)
    far = att.step(q0, target=ATarget(from_axis_angle(AXIS, 1.0), (0.0,) * 3, (0.0,) * 3, True))
    assert math.degrees(error_angle(far.q_d)) < 0.1
