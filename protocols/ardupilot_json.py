"""ArduPilot SITL's JSON physics interface, the physics side: servo packets in, one JSON state line out.

Sources (ArduPilot/ardupilot): libraries/SITL/examples/JSON/readme.md (the format), libraries/SITL/SIM_JSON.cpp
(SITL's side: what it sends, how it parses the answer), libraries/AP_Motors/AP_Motors6DOF.cpp (ArduSub's motor
factor tables), libraries/SITL/SIM_Submarine.cpp and .h (ArduSub's own physics: how a PWM becomes thrust and in
which direction a factor row pushes). Facts only; nothing here is their code.

SITL -> physics, one UDP datagram per frame, little endian (:func:`decode_servo_packet`):

    uint16 magic = 18458, uint16 frame_rate (Hz), uint32 frame_count, uint16 pwm[16]   (40 bytes)
    uint16 magic = 29569, ...                                          uint16 pwm[32]   (72 bytes, SERVO_32_ENABLE)

Lockstep (:func:`classify_frame`): each new frame_count advances the physics by 1/frame_rate and is answered by
one state line; a repeated frame_count (SITL re-sends its servos when no answer came) is answered again without
stepping; a frame_count that goes backwards means SITL restarted: the physics goes back to its initial state.

Physics -> SITL (:func:`json_line`): one JSON object, preceded and ended by "\\n" as the readme asks (SIM_JSON
parses the text between the last two newlines of its buffer, so the leading one makes every datagram whole on
its own), compact (``"key":value``: SIM_JSON's parser skips exactly the two characters ``":`` after a key):

    timestamp        physics time, s (absolute, not the step)
    imu.gyro         [p, q, r] rad/s, body FRD
    imu.accel_body   [x, y, z] m/s^2, specific force in body FRD (at rest level: [0, 0, -g])
    position         [n, e, d] m, NED
    velocity         [vn, ve, vd] m/s, NED
    quaternion       [w, x, y, z], body -> NED
    rng_1            optional: rangefinder distance, m

PWM -> thruster command (:func:`thruster_commands`): as ArduSub's SIM_Submarine, output = (pwm - 1500) / 400
clamped to [-1, 1], 0 inside the deadband 1475..1525 us; channel k (from 0) is ArduSub's motor k + 1. A
positive output on motor k pushes the vehicle along SIM_Submarine's ``linear = (forward, lateral, -throttle)``
(body FRD) and turns it about ``rotational = (roll, pitch, yaw)`` of that motor's factor row
(:data:`VECTORED_6DOF_FACTORS`, :func:`expected_wrench_signs`). Pure: stdlib only, no sockets.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

from protocols.errors import ProtocolError

DEFAULT_PORT = 9002
MAGIC_16 = 18458
MAGIC_32 = 29569
_HEADER = struct.Struct("<HHI")
#: datagram size of each magic: header + uint16 per channel
PACKET_SIZES = {MAGIC_16: _HEADER.size + 2 * 16, MAGIC_32: _HEADER.size + 2 * 32}

PWM_NEUTRAL_US = 1500
PWM_RANGE_US = 400.0
#: SIM_Submarine's thruster deadband (us): outputs between these are zero
DEADBAND_US = (1475, 1525)


class ProblemKind(Enum):
    """Why a datagram was not a servo packet (each is logged once, all are counted)."""

    SHORT = "short"
    SIZE = "size"
    MAGIC = "magic"
    FRAME_RATE = "frame_rate"


class ServoPacketError(ProtocolError):
    """A datagram that is not a servo packet; ``kind`` says which rule it broke."""

    def __init__(self, kind: ProblemKind, message: str) -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class ServoPacket:
    """One SITL frame: its rate (Hz), its number, its PWM values (us), 16 or 32 of them."""

    frame_rate: int
    frame_count: int
    pwm: tuple[int, ...]

    @property
    def dt_s(self) -> float:
        return 1.0 / self.frame_rate


def decode_servo_packet(data: bytes) -> ServoPacket:
    """The servo packet in data; ServoPacketError saying what is wrong and what was expected."""
    expected = (f"expected a {PACKET_SIZES[MAGIC_16]}-byte packet with magic {MAGIC_16} (16 channels) or a "
                f"{PACKET_SIZES[MAGIC_32]}-byte one with magic {MAGIC_32} (32 channels)")
    if len(data) < _HEADER.size:
        raise ServoPacketError(ProblemKind.SHORT, f"servo packet of {len(data)} bytes is too short; {expected}")
    magic, frame_rate, frame_count = _HEADER.unpack_from(data)
    if magic not in PACKET_SIZES:
        raise ServoPacketError(ProblemKind.MAGIC, f"servo packet magic {magic} is not ArduPilot SITL's; {expected}")
    if len(data) != PACKET_SIZES[magic]:
        raise ServoPacketError(
            ProblemKind.SIZE, f"servo packet with magic {magic} has {len(data)} bytes; {expected}")
    if frame_rate == 0:
        raise ServoPacketError(
            ProblemKind.FRAME_RATE, "servo packet frame_rate is 0 Hz; expected SITL's frame rate (SIM_RATE_HZ) > 0")
    n = (len(data) - _HEADER.size) // 2
    pwm = struct.unpack_from(f"<{n}H", data, _HEADER.size)
    return ServoPacket(frame_rate, frame_count, tuple(pwm))


def encode_servo_packet(packet: ServoPacket) -> bytes:
    """The datagram SITL sends for packet (16 or 32 channels); for tests and clients."""
    n = len(packet.pwm)
    magic = {16: MAGIC_16, 32: MAGIC_32}.get(n)
    if magic is None:
        raise ValueError(f"a servo packet has 16 or 32 PWM channels, got {n}")
    return _HEADER.pack(magic, packet.frame_rate, packet.frame_count) + struct.pack(f"<{n}H", *packet.pwm)


class FrameAction(Enum):
    STEP = "step"        # a new frame: advance 1/frame_rate, answer
    REPEAT = "repeat"    # the frame answered last, re-sent: answer again, do not step
    RESTART = "restart"  # SITL restarted: back to the initial state, then step and answer


def classify_frame(last_count: int | None, frame_count: int) -> FrameAction:
    """What to do with frame_count after last_count (None: no frame yet)."""
    if last_count is None or frame_count > last_count:
        return FrameAction.STEP
    if frame_count == last_count:
        return FrameAction.REPEAT
    return FrameAction.RESTART


def pwm_output(pwm_us: int) -> float:
    """SIM_Submarine's normalised thruster output of one PWM value: -1..1, 0 inside the deadband."""
    if DEADBAND_US[0] <= pwm_us <= DEADBAND_US[1]:
        return 0.0
    return max(-1.0, min(1.0, (pwm_us - PWM_NEUTRAL_US) / PWM_RANGE_US))


@dataclass(frozen=True)
class MotorFactors:
    """One row of an AP_Motors6DOF frame table: the motor's share of each pilot/attitude axis."""

    roll: float
    pitch: float
    yaw: float
    throttle: float
    forward: float
    lateral: float


#: ArduSub's SUB_FRAME_VECTORED_6DOF (BlueROV2 Heavy), motors 1..8 = channels 1..8, the factor values of
#: AP_Motors6DOF::setup_motors (libraries/AP_Motors/AP_Motors6DOF.cpp): motors 1-4 horizontal, 5-8 vertical.
VECTORED_6DOF_FACTORS: tuple[MotorFactors, ...] = (
    MotorFactors(roll=0.0, pitch=0.0, yaw=1.0, throttle=0.0, forward=-1.0, lateral=1.0),
    MotorFactors(roll=0.0, pitch=0.0, yaw=-1.0, throttle=0.0, forward=-1.0, lateral=-1.0),
    MotorFactors(roll=0.0, pitch=0.0, yaw=-1.0, throttle=0.0, forward=1.0, lateral=1.0),
    MotorFactors(roll=0.0, pitch=0.0, yaw=1.0, throttle=0.0, forward=1.0, lateral=-1.0),
    MotorFactors(roll=1.0, pitch=-1.0, yaw=0.0, throttle=-1.0, forward=0.0, lateral=0.0),
    MotorFactors(roll=-1.0, pitch=-1.0, yaw=0.0, throttle=-1.0, forward=0.0, lateral=0.0),
    MotorFactors(roll=1.0, pitch=1.0, yaw=0.0, throttle=-1.0, forward=0.0, lateral=0.0),
    MotorFactors(roll=-1.0, pitch=1.0, yaw=0.0, throttle=-1.0, forward=0.0, lateral=0.0),
)

#: Channel k (ArduSub motor k + 1) -> (index of the thruster in our vehicle file, sign of its command).
#: Derived by comparing the BlueROV2 Heavy file (uuv_autopilot/vehicles/bluerov2_heavy.toml, after von Benzon
#: et al. 2022) with VECTORED_6DOF_FACTORS: the file numbers its thrusters in ArduSub's motor order (t1 front
#: right horizontal ... t8 rear left vertical), but each thruster's positive command pushes the opposite way of
#: ArduSub's positive output: t1 pushes forward-left and yaws left where motor 1 (forward -1, lateral +1, yaw +1)
#: pushes back-right and yaws right; t5..t8 push up where motors 5..8 (throttle -1) push down. So every channel
#: drives its thruster with the sign reversed. check_layout() verifies this against a vehicle's geometry.
VECTORED_6DOF_CHANNELS: tuple[tuple[int, float], ...] = tuple((k, -1.0) for k in range(8))


def expected_wrench_signs(f: MotorFactors) -> tuple[float, ...]:
    """Signs of (X, Y, Z, K, M, N), body FRD force and moment, of a positive output on a motor with factors f
    (SIM_Submarine's Thruster: linear = (forward, lateral, -throttle), rotational = (roll, pitch, yaw))."""
    return (f.forward, f.lateral, -f.throttle, f.roll, f.pitch, f.yaw)


def check_layout(columns: Sequence[Sequence[float]],
                 channels: Sequence[tuple[int, float]] = VECTORED_6DOF_CHANNELS,
                 factors: Sequence[MotorFactors] = VECTORED_6DOF_FACTORS) -> list[str]:
    """What does not match: columns[i] is the wrench (X, Y, Z, K, M, N per newton) of thruster i's positive
    command. Channel k's signed column must have the sign of every non-zero factor of motor k + 1, and no
    force along an axis where that motor has none (moments from small offsets, e.g. a horizontal thruster
    below the centre, are allowed: ArduSub's table ignores them)."""
    if len(columns) != len(factors):
        return [f"{len(columns)} thrusters; ArduSub's frame has {len(factors)} motors"]
    axes = ("surge X", "sway Y", "heave Z", "roll K", "pitch M", "yaw N")
    problems = []
    for k, ((index, sign), f) in enumerate(zip(channels, factors)):
        w = [sign * c for c in columns[index]]
        scale = max(abs(c) for c in w[:3]) or 1.0
        for axis, (want, got) in enumerate(zip(expected_wrench_signs(f), w)):
            if want != 0.0 and not (got * want > 1e-6 * scale):
                problems.append(f"channel {k + 1} (thruster {index}, sign {sign:+g}): {axes[axis]} is {got:+.3g}, "
                                f"ArduSub's motor {k + 1} pushes {'+' if want > 0 else '-'}")
            elif want == 0.0 and axis < 3 and abs(got) > 0.1 * scale:
                problems.append(f"channel {k + 1} (thruster {index}): {axes[axis]} is {got:+.3g}, "
                                f"ArduSub's motor {k + 1} has none")
    return problems


def thruster_commands(pwm: Sequence[int], n_thrusters: int,
                      channels: Sequence[tuple[int, float]] = VECTORED_6DOF_CHANNELS) -> tuple[float, ...]:
    """Each thruster's command (-1..1, the fraction of full scale) from the PWM channels; others are ignored."""
    out = [0.0] * n_thrusters
    for k, (index, sign) in enumerate(channels):
        if k < len(pwm):
            out[index] = sign * pwm_output(pwm[k])
    return tuple(out)


@dataclass(frozen=True)
class PhysicsState:
    """One answer to SITL (units and frames: the module docstring)."""

    timestamp_s: float
    gyro_rads: tuple[float, float, float]
    accel_body_ms2: tuple[float, float, float]
    position_ned_m: tuple[float, float, float]
    velocity_ned_ms: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    rangefinder_m: float | None = None


def json_line(s: PhysicsState) -> bytes:
    """The datagram answering SITL: "\\n" + compact JSON + "\\n"; ValueError for a non-finite value."""
    values = (s.timestamp_s, *s.gyro_rads, *s.accel_body_ms2, *s.position_ned_m, *s.velocity_ned_ms, *s.quaternion)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"physics state has a non-finite value: {s}")
    obj: dict[str, object] = {
        "timestamp": s.timestamp_s,
        "imu": {"gyro": list(s.gyro_rads), "accel_body": list(s.accel_body_ms2)},
        "position": list(s.position_ned_m),
        "velocity": list(s.velocity_ned_ms),
        "quaternion": list(s.quaternion),
    }
    if s.rangefinder_m is not None:
        obj["rng_1"] = s.rangefinder_m
    return ("\n" + json.dumps(obj, separators=(",", ":")) + "\n").encode("ascii")
