"""The plant behind ArduPilot SITL's JSON interface (sitl.json_backend.JsonPhysics), without sockets."""

from __future__ import annotations

import dataclasses
import math

import pytest

from protocols.ardupilot_json import VECTORED_6DOF_FACTORS, FrameAction, ServoPacket, expected_wrench_signs
from protocols.errors import ConfigError
from sitl.json_backend import JsonPhysics
from sitl.main import build_parser, plant_setup
from sitl.truth_log import read_truth_log
from uuv_autopilot.vehicles import load_vehicle

HEAVY = load_vehicle("bluerov2_heavy")
NEUTRAL = (1500,) * 16


def physics(*flags: str, vehicle=HEAVY, **kw) -> JsonPhysics:
    args = build_parser().parse_args(["--ardupilot-json", *flags])
    return JsonPhysics(vehicle, plant_setup(args, vehicle), **kw)


def run(ph: JsonPhysics, pwm, frames: int, rate: int = 400, start: int = 0):
    s = None
    for k in range(start, start + frames):
        _, s = ph.answer(ServoPacket(rate, k, tuple(pwm)))
    return s


@pytest.mark.parametrize("channel", range(8))
def test_each_channel_above_1500_pushes_the_way_ardusubs_factor_row_says(channel):
    ph = physics("--initial-depth", "3")
    pwm = [1500] * 16
    pwm[channel] = 1700
    run(ph, pwm, 100)  # 0.25 s: the rotor is well spun up, the body barely moved
    tau = ph.plant.tau
    signs = expected_wrench_signs(VECTORED_6DOF_FACTORS[channel])
    force = max(abs(t) for t in tau[:3])
    assert force > 5.0
    for axis, want in enumerate(signs):
        if want:
            assert tau[axis] * want > 0.0, (axis, tau)
        elif axis < 3:
            assert abs(tau[axis]) < 1e-9 * force, (axis, tau)


def test_the_throttle_channels_together_push_straight_down_and_up():
    for pwm_us, sign in ((1700, 1.0), (1300, -1.0)):
        ph = physics("--initial-depth", "3")
        pwm = [1500] * 16
        for k, f in enumerate(VECTORED_6DOF_FACTORS):
            if f.throttle:
                pwm[k] = pwm_us
        run(ph, pwm, 100)
        x, y, z, k_, m, n = ph.plant.tau
        assert sign * z > 10.0
        assert abs(x) < 1e-9 and abs(y) < 1e-9 and abs(k_) < 1e-6 and abs(n) < 1e-9
        assert abs(m) < 1e-6 * abs(z)  # the heavy's vertical thrusters are symmetric about the CG


def test_a_frame_is_whole_physics_steps_of_exactly_one_frame_time():
    for rate, n in ((400, 1), (1200, 1), (300, 2), (50, 8), (1000, 1)):
        ph = physics()
        s = run(ph, NEUTRAL, 7, rate=rate)
        assert ph._n == n and ph.plant.h == pytest.approx(1.0 / (n * rate), rel=1e-15)
        assert s.timestamp_s == pytest.approx(7.0 / rate, rel=1e-12)


def test_a_repeated_frame_is_answered_without_stepping_and_a_restart_resets():
    ph = physics("--initial-depth", "2")
    first = run(ph, NEUTRAL, 1)
    s = run(ph, [1500] * 4 + [1300] * 4 + [1500] * 8, 200, start=1)
    action, again = ph.answer(ServoPacket(400, 200, NEUTRAL))
    assert action is FrameAction.REPEAT and again == s
    assert s.position_ned_m[2] < 2.0 - 0.05  # the vertical channels below 1500 lifted it
    action, restarted = ph.answer(ServoPacket(400, 0, NEUTRAL))
    assert action is FrameAction.RESTART
    assert restarted == first  # back to the start: the same first answer, thrusters at rest again
    assert ph.counts["restarts"] == 1 and ph.counts["repeated"] == 1


def test_missed_frames_are_counted_and_stepped_once():
    ph = physics()
    run(ph, NEUTRAL, 3)
    _, s = ph.answer(ServoPacket(400, 10, NEUTRAL))
    assert s.timestamp_s == pytest.approx(4 / 400) and ph.counts["missed"] == 7


def test_a_frame_rate_change_keeps_the_motion_going():
    ph = physics("--initial-depth", "2")
    pwm = [1500] * 4 + [1300] * 4 + [1500] * 8
    s1 = run(ph, pwm, 200)
    thrust = list(ph.plant.bank.thrust_n)
    _, s2 = ph.answer(ServoPacket(1200, 200, tuple(pwm)))
    assert ph.counts["rate_changes"] == 1
    assert s2.timestamp_s == pytest.approx(s1.timestamp_s + 1 / 1200)
    assert s2.position_ned_m[2] == pytest.approx(s1.position_ned_m[2], abs=1e-3)
    assert s2.velocity_ned_ms[2] == pytest.approx(s1.velocity_ned_ms[2], abs=1e-3)
    assert ph.plant.bank.thrust_n == pytest.approx(thrust, rel=0.05)


def test_at_rest_level_the_accelerometer_reads_minus_g_and_the_quaternion_is_unit():
    neutral = dataclasses.replace(HEAVY, buoyancy_n=HEAVY.weight_n)
    s = run(physics("--initial-depth", "3", vehicle=neutral), NEUTRAL, 40)
    assert s.accel_body_ms2 == pytest.approx((0.0, 0.0, -HEAVY.gravity_ms2), abs=1e-9)
    assert math.fsum(q * q for q in s.quaternion) == pytest.approx(1.0, abs=1e-12)
    assert s.rangefinder_m is None


def test_pitched_at_rest_the_specific_force_is_gravity_in_the_body_frame():
    neutral = dataclasses.replace(HEAVY, buoyancy_n=HEAVY.weight_n, r_b_m=(0.0, 0.0, 0.0))
    s = run(physics("--initial-pose", "0", "0", "3", "0", "30", "0", vehicle=neutral), NEUTRAL, 1)
    g = HEAVY.gravity_ms2
    assert s.accel_body_ms2 == pytest.approx((g * math.sin(math.radians(30)), 0.0, -g * math.cos(math.radians(30))),
                                             abs=1e-6)


def test_with_a_floor_rng_1_is_the_vertical_distance_down_to_it():
    s = run(physics("--initial-depth", "2", "--floor-depth", "10"), NEUTRAL, 4)
    assert s.rangefinder_m == pytest.approx(10.0 - s.position_ned_m[2])


def test_the_current_and_model_error_flags_reach_the_plant():
    still = run(physics("--initial-depth", "3"), NEUTRAL, 400)
    drift = run(physics("--initial-depth", "3", "--current", "0.3", "0", "0"), NEUTRAL, 400)
    assert drift.velocity_ned_ms[0] > 0.05 and abs(still.velocity_ned_ms[0]) < 1e-9
    a = run(physics("--initial-depth", "3", "--model-error", "0.3", "--seed", "1"), NEUTRAL, 400)
    b = run(physics("--initial-depth", "3", "--model-error", "0.3", "--seed", "2"), NEUTRAL, 400)
    assert a.position_ned_m[2] != b.position_ned_m[2]


def test_a_vehicle_not_in_the_vectored_6dof_layout_is_refused_naming_its_file():
    six = dataclasses.replace(HEAVY, thrusters=HEAVY.thrusters[:6], origin="/tmp/six.toml")
    with pytest.raises(ConfigError, match=r"^/tmp/six.toml: .*6 thrusters"):
        physics(vehicle=six)
    t = HEAVY.thrusters
    swapped = dataclasses.replace(HEAVY, thrusters=(t[1], t[0]) + t[2:], origin="/tmp/swapped.toml")
    with pytest.raises(ConfigError, match=r"^/tmp/swapped.toml: .*vectored_6dof.*channel 1 "):
        physics(vehicle=swapped)
    physics(vehicle=load_vehicle("paper"))  # the paper's vehicle has the same layout, larger


def test_the_truth_log_gets_one_row_per_frame_and_starts_again_after_a_restart(tmp_path):
    from sitl.main import _truth_writer

    args = build_parser().parse_args(["--ardupilot-json", "--log", str(tmp_path / "t.csv")])
    truth = _truth_writer(args, ["--ardupilot-json"], HEAVY, str(tmp_path / "t.csv"))
    ph = JsonPhysics(HEAVY, plant_setup(args, HEAVY), truth=truth)
    run(ph, NEUTRAL, 5)
    run(ph, NEUTRAL, 3)  # frame counts 0..2 again: SITL restarted
    truth.close()
    log = read_truth_log(tmp_path / "t.csv")
    assert log.header.clock == "ardupilot-json"
    assert log.time_s.tolist() == pytest.approx([k / 400 for k in (1, 2, 3, 4, 5, 1, 2, 3)])
