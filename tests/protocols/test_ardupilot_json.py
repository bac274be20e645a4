"""ArduPilot SITL's JSON physics interface (protocols.ardupilot_json): packets, lockstep rules, PWM, state line."""

from __future__ import annotations

import json
import math
import struct

import pytest

from protocols.ardupilot_json import (
    MAGIC_16,
    MAGIC_32,
    VECTORED_6DOF_CHANNELS,
    VECTORED_6DOF_FACTORS,
    FrameAction,
    PhysicsState,
    ProblemKind,
    ServoPacket,
    ServoPacketError,
    check_layout,
    classify_frame,
    decode_servo_packet,
    encode_servo_packet,
    expected_wrench_signs,
    json_line,
    pwm_output,
    thruster_commands,
)
from protocols.errors import ProtocolError


def raw(magic: int, frame_rate: int, frame_count: int, pwm) -> bytes:
    """A servo packet packed here from the readme's layout, not by the module under test."""
    return struct.pack("<HHI", magic, frame_rate, frame_count) + struct.pack(f"<{len(pwm)}H", *pwm)


def test_a_16_channel_packet_decodes_to_its_fields():
    pwm = [1100 + 50 * i for i in range(16)]
    p = decode_servo_packet(raw(MAGIC_16, 1200, 123456, pwm))
    assert p == ServoPacket(1200, 123456, tuple(pwm))
    assert p.dt_s == pytest.approx(1 / 1200)


def test_a_32_channel_packet_decodes_to_its_fields():
    pwm = [1000 + 30 * i for i in range(32)]
    p = decode_servo_packet(raw(MAGIC_32, 400, 2**32 - 1, pwm))
    assert p == ServoPacket(400, 2**32 - 1, tuple(pwm))


def test_encode_is_the_inverse_of_decode():
    for n in (16, 32):
        p = ServoPacket(50, 7, tuple(range(1400, 1400 + n)))
        assert decode_servo_packet(encode_servo_packet(p)) == p
    with pytest.raises(ValueError, match="16 or 32"):
        encode_servo_packet(ServoPacket(50, 7, (1500,) * 8))


@pytest.mark.parametrize(
    "data,kind,words",
    [
        (raw(12345, 400, 1, [1500] * 16), ProblemKind.MAGIC, ["magic 12345", "18458", "29569"]),
        (raw(MAGIC_16, 400, 1, [1500] * 15), ProblemKind.SIZE, ["38 bytes", "40-byte", "18458"]),
        (raw(MAGIC_16, 400, 1, [1500] * 32), ProblemKind.SIZE, ["72 bytes", "40-byte"]),
        (raw(MAGIC_32, 400, 1, [1500] * 16), ProblemKind.SIZE, ["magic 29569 has 40 bytes", "72-byte"]),
        (b"\x1a\x48\x90", ProblemKind.SHORT, ["3 bytes is too short", "40-byte"]),
        (b"", ProblemKind.SHORT, ["0 bytes"]),
        (raw(MAGIC_16, 0, 1, [1500] * 16), ProblemKind.FRAME_RATE, ["frame_rate is 0", "> 0"]),
    ],
)
def test_malformed_packets_are_rejected_saying_what_is_wrong_and_what_is_expected(data, kind, words):
    with pytest.raises(ServoPacketError) as info:
        decode_servo_packet(data)
    assert info.value.kind is kind
    assert isinstance(info.value, ProtocolError)
    for w in words:
        assert w in str(info.value)


def test_frames_step_repeat_and_restart_as_sim_json_numbers_them():
    assert classify_frame(None, 0) is FrameAction.STEP
    assert classify_frame(None, 500) is FrameAction.STEP
    assert classify_frame(4, 5) is FrameAction.STEP
    assert classify_frame(4, 9) is FrameAction.STEP  # frames lost on the way: one step all the same
    assert classify_frame(5, 5) is FrameAction.REPEAT
    assert classify_frame(5, 0) is FrameAction.RESTART
    assert classify_frame(5, 4) is FrameAction.RESTART


def test_pwm_output_is_sim_submarines_with_its_deadband_and_clamp():
    assert pwm_output(1500) == 0.0
    assert pwm_output(1475) == 0.0 and pwm_output(1525) == 0.0
    assert pwm_output(1526) == pytest.approx(26 / 400)
    assert pwm_output(1474) == pytest.approx(-26 / 400)
    assert pwm_output(1700) == pytest.approx(0.5)
    assert pwm_output(1100) == -1.0 and pwm_output(1900) == 1.0
    assert pwm_output(2200) == 1.0 and pwm_output(0) == -1.0


def test_the_factor_table_is_ardusubs_vectored_6dof():
    # AP_Motors6DOF.cpp, SUB_FRAME_VECTORED_6DOF: (roll, pitch, yaw, throttle, forward, lateral) of motors 1..8
    table = [
        (0, 0, 1, 0, -1, 1), (0, 0, -1, 0, -1, -1), (0, 0, -1, 0, 1, 1), (0, 0, 1, 0, 1, -1),
        (1, -1, 0, -1, 0, 0), (-1, -1, 0, -1, 0, 0), (1, 1, 0, -1, 0, 0), (-1, 1, 0, -1, 0, 0),
    ]
    got = [(f.roll, f.pitch, f.yaw, f.throttle, f.forward, f.lateral) for f in VECTORED_6DOF_FACTORS]
    assert got == [tuple(float(x) for x in row) for row in table]
    # SIM_Submarine: linear = (forward, lateral, -throttle): a positive output on a throttle motor pushes down
    for f in VECTORED_6DOF_FACTORS[4:]:
        assert expected_wrench_signs(f)[:3] == (0.0, 0.0, 1.0)


def test_each_channel_drives_one_thruster_and_the_others_are_ignored():
    assert sorted(i for i, _ in VECTORED_6DOF_CHANNELS) == list(range(8))
    for k, (index, sign) in enumerate(VECTORED_6DOF_CHANNELS):
        pwm = [1500] * 16
        pwm[k] = 1700
        c = thruster_commands(pwm, 8)
        assert c[index] == pytest.approx(sign * 0.5)
        assert all(v == 0.0 for i, v in enumerate(c) if i != index)
    extra = [1500] * 8 + [1900] * 8
    assert thruster_commands(extra, 8) == (0.0,) * 8


def _columns(layout):
    """Wrench per newton (X, Y, Z, K, M, N) of (position, direction) pairs, computed here from r x d."""
    out = []
    for r, d in layout:
        m = (r[1] * d[2] - r[2] * d[1], r[2] * d[0] - r[0] * d[2], r[0] * d[1] - r[1] * d[0])
        out.append(tuple(d) + m)
    return out


S = math.sqrt(0.5)
# the BlueROV2 Heavy file's layout (uuv_autopilot/vehicles/bluerov2_heavy.toml), thrusters t1..t8
HEAVY = [
    ((0.156, 0.111, 0.085), (S, -S, 0.0)), ((0.156, -0.111, 0.085), (S, S, 0.0)),
    ((-0.156, 0.111, 0.085), (-S, -S, 0.0)), ((-0.156, -0.111, 0.085), (-S, S, 0.0)),
    ((0.12, 0.218, 0.0), (0.0, 0.0, -1.0)), ((0.12, -0.218, 0.0), (0.0, 0.0, -1.0)),
    ((-0.12, 0.218, 0.0), (0.0, 0.0, -1.0)), ((-0.12, -0.218, 0.0), (0.0, 0.0, -1.0)),
]


def test_the_heavy_layout_matches_the_channel_map():
    assert check_layout(_columns(HEAVY)) == []


def test_a_layout_with_a_swapped_or_flipped_thruster_is_reported():
    swapped = [HEAVY[1], HEAVY[0]] + HEAVY[2:]
    problems = check_layout(_columns(swapped))
    assert any(p.startswith("channel 1 ") for p in problems) and any(p.startswith("channel 2 ") for p in problems)
    flipped = HEAVY[:4] + [(HEAVY[4][0], (0.0, 0.0, 1.0))] + HEAVY[5:]
    problems = check_layout(_columns(flipped))
    assert problems and all(p.startswith("channel 5 ") for p in problems)
    assert "heave Z" in " ".join(problems)
    assert check_layout(_columns(HEAVY[:6])) == ["6 thrusters; ArduSub's frame has 8 motors"]


def test_the_state_line_has_the_readme_fields_units_and_framing():
    s = PhysicsState(timestamp_s=1.25, gyro_rads=(0.1, -0.2, 0.3), accel_body_ms2=(0.0, 0.0, -9.81),
                     position_ned_m=(1.0, 2.0, 3.0), velocity_ned_ms=(0.5, 0.0, -0.1), quaternion=(1.0, 0.0, 0.0, 0.0))
    line = json_line(s)
    assert line.startswith(b"\n{") and line.endswith(b"}\n") and line.count(b"\n") == 2
    assert b": " not in line and b", " not in line  # compact: SIM_JSON skips exactly '":' after a key
    obj = json.loads(line)
    assert obj == {"timestamp": 1.25, "imu": {"gyro": [0.1, -0.2, 0.3], "accel_body": [0.0, 0.0, -9.81]},
                   "position": [1.0, 2.0, 3.0], "velocity": [0.5, 0.0, -0.1], "quaternion": [1.0, 0.0, 0.0, 0.0]}
    with_range = json.loads(json_line(PhysicsState(**{**s.__dict__, "rangefinder_m": 4.5})))
    assert with_range["rng_1"] == 4.5


def test_a_non_finite_state_is_refused():
    s = PhysicsState(0.0, (math.nan, 0.0, 0.0), (0.0, 0.0, -9.81), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                     (1.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="non-finite"):
        json_line(s)
