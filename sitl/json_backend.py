"""uuv-plant --ardupilot-json: the plant as ArduPilot SITL's JSON physics backend (protocols.ardupilot_json).

``JsonPhysics`` (no I/O) answers one servo packet: the plant of sitl.physics, built from the vehicle file and
uuv-plant's flags as in sitl.main (``plant_setup``: --current, --model-error, --initial-depth, --floor-depth,
--seed...), driven by the PWM through ArduSub's vectored_6dof motor order (``VECTORED_6DOF_CHANNELS``) and the
vehicle's own thruster model (the command is the fraction of full scale, as a DroneCAN RawCommand's).

Stepping: each new frame advances 1/frame_rate as n equal physics steps, n = ceil(physics_rate / frame_rate),
so the step h = 1 / (n frame_rate) is never longer than 1/--physics-rate and a frame is always a whole number of
steps (the plant is built at that rate when the first frame arrives; a later change of frame rate rebuilds it,
carrying the state, the thrust and the failed thrusters). The timestamp is the physics time since the start or
the last restart. accel_body is the specific force at the body origin, from the plant's state derivative under
the wrench of the last step (sitl.sensors: motion_of, imu.ideal_reading); rng_1, with --floor-depth, the vertical
distance from the body origin down to the floor. State noise, sensors, CAN and ESC flags do not apply here.

``JsonServer`` serves one UDP socket: it answers each datagram's sender; what is not a servo packet is
counted and dropped, the first of each kind logged. It has no timeout: SITL re-sends its servos when an answer
is lost, and while nothing comes the server waits (saying so once after SILENCE_REPORT_S of silence).
"""

from __future__ import annotations

import logging
import math
import socket
import time
from collections import Counter
from dataclasses import replace

from protocols.ardupilot_json import (
    VECTORED_6DOF_CHANNELS,
    FrameAction,
    PhysicsState,
    ServoPacket,
    ServoPacketError,
    check_layout,
    classify_frame,
    decode_servo_packet,
    json_line,
    thruster_commands,
)
from protocols.errors import ConfigError, LinkError
from sitl.physics import Failure, Plant
from sitl.sensors.common import motion_of
from sitl.sensors.imu import ideal_reading
from sitl.truth_log import TruthLogWriter
from uuv_autopilot.gnc.attitude import rotate
from uuv_autopilot.gnc.dynamics import make_derivative
from uuv_autopilot.gnc.effectiveness import effectiveness_matrix

log = logging.getLogger("uuv-plant")

#: wall seconds the socket waits at most, so that a stop request is acted on promptly
RECV_TIMEOUT_S = 0.1
#: wall seconds of silence after which the server says (once) that it waits for SITL again
SILENCE_REPORT_S = 5.0


def check_vectored_6dof(vehicle) -> None:
    """ConfigError naming the vehicle file unless its thrusters are ArduSub's vectored_6dof layout."""
    ts = vehicle.thrusters
    if len(ts) != 8:
        problems = [f"it has {len(ts)} thrusters, vectored_6dof has 8"]
    else:
        b = effectiveness_matrix([t.position_m for t in ts], [t.direction for t in ts])
        problems = check_layout([[b[row][i] for row in range(6)] for i in range(len(ts))])
    if problems:
        raise ConfigError(
            f"{vehicle.origin}: vehicle {vehicle.name} does not match ArduSub's vectored_6dof frame (BlueROV2 "
            f"Heavy, AP_Motors6DOF.cpp) that --ardupilot-json drives: {'; '.join(problems)}")


class JsonPhysics:
    """The plant answering SITL's frames (module docstring); ``answer(packet)`` is one lockstep exchange."""

    def __init__(self, vehicle, setup, *, truth: TruthLogWriter | None = None) -> None:
        check_vectored_6dof(vehicle)
        self.vehicle = vehicle
        self.setup = setup
        self.truth = truth
        self._derivative = make_derivative(setup.params.model)
        self._gravity = float(vehicle.gravity_ms2)
        self._floor = setup.config.floor_depth_m
        self.plant: Plant | None = None
        self.frame_rate: int | None = None
        self._n = 1
        self._base_s = 0.0  # physics time at the plant's own t = 0 (a frame-rate change starts a new plant)
        self.last_count: int | None = None
        self.counts: Counter[str] = Counter()  # frames stepped, repeated, restarts, missed, rate changes

    @property
    def time_s(self) -> float:
        return self._base_s + (self.plant.time_s if self.plant is not None else 0.0)

    def _build(self, frame_rate: int, carry: bool) -> None:
        n = max(1, math.ceil(self.setup.config.physics_rate_hz / frame_rate - 1e-9))
        old, t0 = self.plant, self.time_s if carry else 0.0
        # the new plant's t = 0 is t0: the failures still to come, shifted (those past are carried below)
        failures = tuple(Failure(f.index, f.time_s - t0) for f in self.setup.config.failures if f.time_s >= t0)
        config = replace(self.setup.config, physics_rate_hz=n * frame_rate, failures=failures)
        plant = Plant(self.setup.params, self.vehicle.thrusters, config)
        try:
            plant.reset(old.state if carry and old is not None else self.setup.initial_state)
        except ValueError as ex:
            raise ConfigError(f"initial state: {ex}") from None
        if carry and old is not None:
            plant.bank.thrust_n[:] = old.bank.thrust_n
            for i, failed in enumerate(old.bank.failed):
                if failed:
                    plant.bank.fail(i)
        self.plant, self.frame_rate, self._n, self._base_s = plant, frame_rate, n, t0

    def answer(self, packet: ServoPacket) -> tuple[FrameAction, PhysicsState]:
        action = classify_frame(self.last_count, packet.frame_count)
        if action is FrameAction.RESTART:
            self.counts["restarts"] += 1
            self.plant = None
            if self.truth is not None:
                self.truth.restart()
        if action is not FrameAction.REPEAT:
            if self.last_count is not None and packet.frame_count > self.last_count + 1:
                self.counts["missed"] += packet.frame_count - self.last_count - 1
            if self.plant is None or packet.frame_rate != self.frame_rate:
                if self.plant is not None:
                    self.counts["rate_changes"] += 1
                self._build(packet.frame_rate, carry=self.plant is not None)
            self._step(packet)
        else:
            self.counts["repeated"] += 1
        self.last_count = packet.frame_count
        return action, self.state()

    def _step(self, packet: ServoPacket) -> None:
        plant = self.plant
        assert plant is not None
        commands = thruster_commands(packet.pwm, len(self.vehicle.thrusters), VECTORED_6DOF_CHANNELS)
        plant.bank.set_commands(commands)
        plant.advance(self._n)
        self.counts["frames"] += 1
        if self.truth is not None:
            self.truth.write(self.time_s, plant.state, plant.bank.thrust_n, plant.bank.command,
                             self.counts["frames"], False)

    def state(self) -> PhysicsState:
        plant = self.plant
        assert plant is not None
        s = plant.state
        q = (s[3], s[4], s[5], s[6])
        f = ideal_reading(motion_of(plant, self._derivative), self._gravity)
        rng = None if self._floor is None else max(0.0, self._floor - s[2])
        return PhysicsState(
            timestamp_s=self.time_s, gyro_rads=(s[10], s[11], s[12]), accel_body_ms2=(f[0], f[1], f[2]),
            position_ned_m=(s[0], s[1], s[2]), velocity_ned_ms=rotate(q, s[7:10]), quaternion=q,
            rangefinder_m=rng)


class JsonServer:
    """The UDP socket of the JSON backend: servo packets in, state lines out to each packet's sender."""

    def __init__(self, physics: JsonPhysics, port: int, host: str = "127.0.0.1") -> None:
        self.physics = physics
        self.port = port
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as ex:
            self._sock.close()
            raise LinkError(f"cannot listen for ArduPilot SITL on UDP {host}:{port}: {ex.strerror or ex}") from ex
        self._sock.settimeout(RECV_TIMEOUT_S)
        self.host = host
        self.stop_requested = False
        self.dropped: Counter[str] = Counter()
        self.answers = 0
        self.peer: tuple | None = None

    def close(self) -> None:
        self._sock.close()

    def run(self, duration_s: float | None = None) -> None:
        log.info("waiting for ArduPilot SITL servo packets on UDP %s:%d", self.host, self.port)
        last_packet = time.monotonic()
        reported = True  # the line above
        while not self.stop_requested:
            try:
                data, peer = self._sock.recvfrom(2048)
            except TimeoutError:
                if not reported and time.monotonic() - last_packet >= SILENCE_REPORT_S:
                    log.info("no servo packet for %.0f s: waiting for ArduPilot SITL servo packets on UDP %s:%d",
                             SILENCE_REPORT_S, self.host, self.port)
                    reported = True
                continue
            except OSError as ex:
                raise LinkError(f"UDP {self.host}:{self.port}: {ex.strerror or ex}") from ex
            last_packet, reported = time.monotonic(), False
            self.handle(data, peer)
            if duration_s is not None and self.physics.time_s >= duration_s - 1e-12:
                break

    def handle(self, data: bytes, peer) -> None:
        try:
            packet = decode_servo_packet(data)
        except ServoPacketError as ex:
            self.dropped[ex.kind.value] += 1
            if self.dropped[ex.kind.value] == 1:
                log.warning("dropped a datagram from %s:%d: %s (further ones of this kind are only counted)",
                            peer[0], peer[1], ex)
            return
        if peer != self.peer:
            log.info("ArduPilot SITL at %s:%d, %d channels at %d Hz", peer[0], peer[1], len(packet.pwm),
                     packet.frame_rate)
            self.peer = peer
        action, state = self.physics.answer(packet)
        if action is FrameAction.RESTART:
            log.info("frame_count went back to %d: SITL restarted, the plant is back at its initial state",
                     packet.frame_count)
        try:
            line = json_line(state)
        except ValueError as ex:
            raise LinkError(f"cannot answer SITL: {ex}") from None
        try:
            self._sock.sendto(line, peer)
        except OSError as ex:
            log.warning("cannot answer SITL at %s:%d: %s", peer[0], peer[1], ex.strerror or ex)
            return
        self.answers += 1

    def describe(self) -> str:
        c = self.physics.counts
        dropped = sum(self.dropped.values())
        kinds = ", ".join(f"{k} {n}" for k, n in sorted(self.dropped.items()))
        return (f"t = {self.physics.time_s:.3f} s: {c['frames']} frames stepped, {self.answers} answers, "
                f"{c['repeated']} repeated, {c['missed']} missed, {c['restarts']} SITL restarts, "
                f"{c['rate_changes']} frame-rate changes, {dropped} malformed datagrams dropped"
                + (f" ({kinds})" if kinds else ""))
