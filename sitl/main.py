"""uuv-plant: the simulated vehicle as its own process.

Thrusters are DroneCAN ESC nodes on a python-can bus (sitl.esc_node); the body is
the plant of sitl.physics at its own physics rate; after every physics step the
vehicle file's sensors read the motion, each at its own rate (sitl.sensor_link;
``--no-sensors`` turns them off, ``--sensor-fault`` makes one misbehave), and
every sim-link period their readings and then the ground-truth ODOMETRY go to
the autopilot over UDP (protocols.simlink, whose docstring holds the lockstep
rules). Two clocks:

- ``--clock realtime``: one physics step per tick of an absolute-deadline clock;
  ODOMETRY every physics_rate/odometry_rate steps; overruns are reported.
- ``--clock lockstep``: send ODOMETRY(k), wait for the RawCommand answering it,
  apply it, advance one sim-link period, repeat. Until the first answer the
  plant holds t = 0 (re-sending ODOMETRY(0) once a second); after that, no
  answer within ``--esc-timeout`` wall seconds means a stall: it says so,
  zeroes the thrust and simulates in real time until RawCommands resume.
  ``--max-speed FACTOR`` holds each ODOMETRY until the run is no faster than
  FACTOR times real time (a ceiling: after a pause it never runs fast to catch
  up), so a ground station whose telemetry comes on the wall clock keeps up.

ESC timing (Status, NodeStatus, command timeout) runs on simulation time.
``--ardupilot-json [PORT]`` replaces all of this (sim link, CAN bus, ESC nodes, sensors) by ArduPilot SITL's
JSON physics interface on UDP PORT (default 9002): sitl.json_backend, whose docstring says what it serves.
Exit status: 0 after --duration or on SIGINT/SIGTERM, 2 for a bad setting or
vehicle file, 1 when a link (UDP, CAN) fails.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import random
import shlex
import signal
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime

import can

from protocols.ardupilot_json import DEFAULT_PORT as ARDUPILOT_JSON_PORT
from protocols.canbus import add_bus_arguments, bus_configs_from_args, open_bus
from protocols.dronecan import ESC_COMMAND_TIMEOUT_S, ESC_STATUS_RATE_HZ
from protocols.errors import ConfigError, UuvError
from protocols.home import DEFAULT_HOME, home_argument
from protocols.simlink import DEFAULT_SIM_HOST, DEFAULT_SIM_PORT, OdometryEncoder, SimState, batch, time_usec_from_s
from sitl.bus_tap import BusTap, FrameDropFilter
from sitl.clock import LockstepGate, LockstepPhase, RealTimeClock
from sitl.esc_node import EscNodes, ThrusterState
from sitl.json_backend import JsonPhysics, JsonServer
from sitl.physics import (
    Failure,
    NoiseSigmas,
    Plant,
    PlantConfig,
    PlantParameters,
    StateNoise,
    perturb_model,
)
from sitl.sensor_link import SensorStream
from sitl.sensors import FaultKind, SensorFault, SensorId
from sitl.simlink_sender import SimLinkSender, parse_endpoint
from sitl.thrusters import ThrusterReading
from sitl.tick_budget import TickBudget
from sitl.truth_log import TruthLogHeader, TruthLogWriter
from uuv_autopilot.gnc.attitude import from_euler
from uuv_autopilot.vehicles import load_vehicle
from uuv_autopilot.vehicles.loader import vehicles_epilog
from uuv_autopilot.vehicles.sensors import located

log = logging.getLogger("uuv-plant")

#: wall seconds between re-sends of ODOMETRY(0) while lockstep waits for the autopilot to appear
FIRST_ANSWER_RESEND_S = 1.0
#: wall seconds the bus must be heard out after the first answer and after a stall, before lockstep
#: pairs answers with ODOMETRY again: late answers to earlier (re-sent) ODOMETRY land here, not
#: in the next cycle, where they would shift every later pairing by one
RESYNC_QUIET_S = 0.02
#: longest single wait, so that a signal is acted on promptly
MAX_WAIT_S = 0.1
#: lockstep: wall seconds the bus is polled without sleeping once a RawCommand's first frame is in: its
#: next frames are microseconds behind, and a sleep per frame costs a wake-up of this process per frame
#: (the sender pays for it in its send, on the tick's critical path)
ANSWER_SPIN_S = 0.0002
OVERRUN_REPORT_PERIOD_S = 10.0


class EscReadings:
    """The ESC nodes' state provider: readings of the thruster model, computed when a Status is due."""

    def __init__(self, plant: Plant) -> None:
        self._bank = plant.bank
        self._index_of_esc = {t.esc_index: i for i, t in enumerate(plant.thrusters)}
        self._readings: tuple[ThrusterReading, ...] | None = None

    def invalidate(self) -> None:
        """The thrusters moved on: read them afresh at the next request."""
        self._readings = None

    def __call__(self, esc_index: int) -> ThrusterState:
        if self._readings is None:
            # all thrusters at once: they share the supply whose voltage sags with their total current
            self._readings = self._bank.readings()
        r = self._readings[self._index_of_esc[esc_index]]
        return ThrusterState(rpm=r.rpm, voltage_v=r.voltage_v, current_a=r.current_a, temperature_k=math.nan)


class PlantRunner:
    """The process loop: plant + ESC nodes + sim link + truth log, in one of the two clocks."""

    def __init__(
        self,
        *,
        plant: Plant,
        esc: EscNodes,
        readings: EscReadings,
        tap: BusTap,
        gate: LockstepGate,
        sender: SimLinkSender,
        noise: StateNoise,
        truth: TruthLogWriter | None,
        steps_per_period: int,
        lockstep: bool,
        reset_counter: int,
        duration_s: float | None,
        max_speed: float | None = None,
        sensors: SensorStream | None = None,
    ) -> None:
        self.plant = plant
        self.esc = esc
        self.readings = readings
        self.tap = tap
        self.gate = gate
        self.sender = sender
        self.noise = noise
        self.truth = truth
        self.n = steps_per_period
        self.lockstep = lockstep
        self.reset_counter = reset_counter
        self.duration_s = duration_s
        self.max_speed = max_speed
        self.sensors = sensors
        self._sent_readings: list[bytes] = []  # those of the last ODOMETRY, re-sent with it at t = 0
        self.encoder = OdometryEncoder()
        self.stop_requested = False
        self.stalled = False
        self._last_overrun_report = time.monotonic()
        self._reported_overruns = 0
        self._offline = 0
        self.budget = TickBudget(time.perf_counter)

    # -- pieces shared by both clocks

    def _done(self) -> bool:
        return self.stop_requested or (self.duration_s is not None and self.plant.time_s >= self.duration_s - 1e-12)

    def _step(self) -> None:
        """One physics step, then the sensor readings due after it."""
        self.plant.step()
        if self.sensors is not None:
            self.sensors.sample(self.plant)

    def send_odometry(self, *, resend: bool = False) -> None:
        """The period's batch (lockstep rule 1): the sensor readings since the last ODOMETRY (resend: those again),
        then ODOMETRY of the plant's (noisy) state now."""
        if not resend and self.sensors is not None:
            self._sent_readings = self.sensors.take()
        s = self.noise.apply(self.plant.state)
        odometry = self.encoder.encode(
            SimState(time_usec_from_s(self.plant.time_s), s[0:3], s[3:7], s[7:10], s[10:13], self.reset_counter)
        )
        for datagram in batch([*self._sent_readings, odometry]):
            self.sender.send(datagram)

    def _apply_commands(self, zero: bool) -> None:
        bank = self.plant.bank
        if zero:
            bank.set_commands([0.0] * bank.n)
        else:
            bank.set_commands(self.esc.commands(self.plant.time_s))

    def _publish(self) -> None:
        self.readings.invalidate()
        bank = self.plant.bank
        if self._offline < sum(bank.failed):
            # a failed thruster takes its ESC with it: the autopilot sees that ESC go silent
            for i, failed in enumerate(bank.failed):
                if failed:
                    self.esc.take_offline(self.plant.thrusters[i].esc_index)
            self._offline = sum(bank.failed)
        self.esc.publish(self.plant.time_s)

    def _log_row(self) -> None:
        if self.truth is not None:
            p = self.plant
            self.truth.write(p.time_s, p.state, p.bank.thrust_n, p.bank.command, self.tap.raw_commands, self.stalled)

    def advance_period(self) -> None:
        """Apply the ESCs' commands and simulate one sim-link period (lockstep rule 3, up to the next ODOMETRY)."""
        self._apply_commands(zero=False)
        for _ in range(self.n):
            self._step()

    def end_period(self) -> None:
        """After the period's ODOMETRY: the ESCs' Status and NodeStatus due now, one truth-log row."""
        self._publish()
        self._log_row()

    def start(self) -> None:
        """The readings at t = 0 taken, the state published and logged (what both clocks do first)."""
        if self.sensors is not None:
            self.sensors.sample(self.plant)
        self._publish()
        self._log_row()

    # -- the clocks

    def run(self) -> None:
        self.start()
        if self.lockstep:
            self._run_lockstep()
        else:
            self._run_realtime()

    def _run_realtime(self, *, until_answer: bool = False) -> None:
        """Real time at the physics rate; with until_answer, the stalled lockstep (zero thrust)."""
        plant = self.plant
        clock = RealTimeClock(plant.h)
        clock.start()
        if not until_answer:
            self.send_odometry()
        while not self._done():
            self.esc.poll(plant.time_s)
            self._apply_commands(zero=until_answer)
            self._step()
            self._publish()
            if plant.steps % self.n == 0:
                self._log_row()
                if until_answer and self.gate.phase is LockstepPhase.ANSWERED:
                    return
                self.send_odometry()
            left = clock.remaining()
            if left > 0.0:
                time.sleep(left)
            clock.advance()
            self._report_overruns(clock)
        self._report_overruns(clock, final=True)

    def _report_overruns(self, clock: RealTimeClock, final: bool = False) -> None:
        now = time.monotonic()
        due = final or now - self._last_overrun_report >= OVERRUN_REPORT_PERIOD_S
        if clock.overruns > self._reported_overruns and due:
            log.warning(
                "real time: %d late episodes so far (%d of %d ticks started over one period late), "
                "worst %.1f ms late, %d resyncs",
                clock.late_episodes, clock.overruns, clock.ticks, 1e3 * clock.worst_lateness_s, clock.resyncs,
            )
            self._reported_overruns = clock.overruns
            self._last_overrun_report = now

    def _run_lockstep(self) -> None:
        plant, gate, esc, budget = self.plant, self.gate, self.esc, self.budget
        self.send_odometry()
        gate.odometry_sent(time.monotonic())
        first = True
        pacer = None
        waiting_reported = False
        resend_at = time.monotonic() + FIRST_ANSWER_RESEND_S
        while not self._done():
            while gate.phase is LockstepPhase.WAITING and not self.stop_requested:
                now = time.monotonic()
                limit = resend_at - now if first else gate.time_left(now)
                self.esc.wait(min(max(limit, 0.0), MAX_WAIT_S))
                esc.poll(plant.time_s)
                if esc.receiving:
                    spin_end = time.perf_counter() + ANSWER_SPIN_S
                    while gate.phase is LockstepPhase.WAITING and esc.receiving and time.perf_counter() < spin_end:
                        esc.poll(plant.time_s)
                if gate.phase is not LockstepPhase.WAITING:
                    break
                now = time.monotonic()
                if first:
                    if now >= resend_at:
                        if not waiting_reported:
                            log.info("lockstep: waiting for the autopilot to answer ODOMETRY at t = 0")
                            waiting_reported = True
                        self.send_odometry(resend=True)
                        resend_at = now + FIRST_ANSWER_RESEND_S
                elif gate.check(now):
                    self._stall()
                    budget.restart()
            if self._done():
                break
            if first:
                self._hear_out()
                first = False
                pacer = self._pacer()
                budget.restart()
            else:
                budget.mark("wait")
            self.advance_period()
            budget.mark("physics")
            if not self._done():
                if pacer is not None:
                    self._pace(pacer)
                    budget.mark("wait")
                self.send_odometry()
                gate.odometry_sent(time.monotonic())
                budget.mark("send")
            self.end_period()
            budget.mark("publish")
            budget.tick_done()

    def _pacer(self) -> RealTimeClock | None:
        """With max_speed, a clock whose ticks are one sim-link period / max_speed of wall time apart."""
        if self.max_speed is None:
            return None
        # a ceiling, not a schedule: a tick later than one period re-anchors, so a pause is never caught up in a burst
        period = self.n * self.plant.h / self.max_speed
        pacer = RealTimeClock(period, max_lag_s=period)
        pacer.start()
        return pacer

    def _pace(self, pacer: RealTimeClock) -> None:
        """Hold the next ODOMETRY until the speed limit allows it, serving the bus meanwhile."""
        while not self.stop_requested and (left := pacer.remaining()) > 0.0:
            self.esc.wait(left)
            self.esc.poll(self.plant.time_s)
        pacer.advance()

    def _hear_out(self) -> None:
        """Process the bus for RESYNC_QUIET_S wall seconds with simulation time held.

        RawCommands heard now reach the ESCs but answer no ODOMETRY (the gate is ANSWERED).
        """
        end = time.monotonic() + RESYNC_QUIET_S
        while not self.stop_requested and (left := end - time.monotonic()) > 0.0:
            self.esc.wait(left)
            self.esc.poll(self.plant.time_s)

    def _stall(self) -> None:
        log.warning(
            "lockstep: no RawCommand answered ODOMETRY at t = %.3f s within %.2f s (wall); thrust zeroed, "
            "simulating in real time until RawCommands resume",
            self.plant.time_s, self.gate.timeout_s,
        )
        self.stalled = True
        self._run_realtime(until_answer=True)
        self.stalled = False
        if self.gate.phase is LockstepPhase.ANSWERED:
            log.warning("lockstep: RawCommands resumed at t = %.3f s; back to lockstep", self.plant.time_s)
            self._hear_out()
            self.send_odometry()
            self.gate.odometry_sent(time.monotonic())


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (x > 0.0 and math.isfinite(x)):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a finite number > 0")
    return x


def _port(text: str) -> int:
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a UDP port number") from None
    if not 1 <= x <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a UDP port 1..65535")
    return x


def _fraction(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= x < 1.0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a fraction in [0, 1), e.g. 0.3")
    return x


def _failure(text: str) -> tuple[str, float]:
    idx, sep, t = text.partition("@")
    try:
        time_s = float(t)
    except ValueError:
        time_s = math.nan
    if not sep or not idx or not (time_s >= 0.0 and math.isfinite(time_s)):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected THRUSTER@SECONDS, THRUSTER an index (vehicle-file order, from 0) or a name, e.g. 3@20"
        )
    return idx, time_s


def _sensor_fault(text: str) -> SensorFault:
    """SENSOR:KIND@T[-END][=V,...], e.g. dvl:dropout@30-60, imu:bias@10=0,0,0.2,0,0,0 (sitl.sensors.common)."""
    sensors = ", ".join(s.value for s in SensorId)
    kinds = ", ".join(k.value for k in FaultKind)
    usage = (f"{text!r}: expected SENSOR:KIND@T[-END][=V,...], SENSOR one of {sensors}, KIND one of {kinds}, "
             "e.g. dvl:dropout@30-60 or pressure:bias@10=500")
    head, _, values = text.partition("=")
    name, sep, rest = head.partition(":")
    kind, at, times = rest.partition("@")
    start, dash, end = times.partition("-")
    try:
        sensor, fault_kind = SensorId(name.strip().lower()), FaultKind(kind.strip().lower())
        time_s, end_s = float(start), float(end) if dash else math.inf
        value = tuple(float(v) for v in values.split(",")) if values else ()
        if not (sep and at):
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(usage) from None
    try:
        return SensorFault(sensor, fault_kind, time_s, end_s, value)
    except ValueError as ex:
        raise argparse.ArgumentTypeError(f"{text!r}: {ex}") from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uuv-plant",
        description="The simulated UUV: 6-DOF physics, DroneCAN ESC nodes, ODOMETRY sim link.",
        epilog=vehicles_epilog("uuv-plant", "--vehicle paper --clock lockstep --sim-port 14560 --log truth.csv"),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--vehicle", default="bluerov2_heavy",
                   help="shipped vehicle name or a .toml path (default %(default)s; the names are below)")
    p.add_argument("--physics-rate", type=_positive, default=400.0, metavar="HZ", help="physics rate (default 400)")
    p.add_argument("--ardupilot-json", type=_port, nargs="?", const=ARDUPILOT_JSON_PORT, metavar="PORT",
                   help=f"serve ArduPilot SITL's JSON physics interface on UDP PORT (default {ARDUPILOT_JSON_PORT}) "
                   "instead of the sim link and CAN bus: sim_vehicle.py -v ArduSub --model JSON:127.0.0.1; the "
                   "vehicle must have ArduSub's vectored_6dof layout (sitl.json_backend)")
    p.add_argument("--ardupilot-json-host", default="127.0.0.1", metavar="HOST",
                   help="address the --ardupilot-json socket listens on (default %(default)s)")
    p.add_argument("--odometry-rate", type=_positive, default=100.0, metavar="HZ",
                   help="ODOMETRY (sim-link) rate, divides the physics rate (default 100); "
                   "in lockstep also the control rate")
    p.add_argument("--sim-target", metavar="HOST:PORT",
                   help=f"where ODOMETRY goes (default {DEFAULT_SIM_HOST}:{DEFAULT_SIM_PORT})")
    p.add_argument("--sim-port", type=int, metavar="PORT", help="shorthand for --sim-target 127.0.0.1:PORT")
    p.add_argument("--sim-bind", metavar="HOST:PORT",
                   help="local address of the sim-link socket (default: any free port)")
    p.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime", help="time base (default realtime)")
    p.add_argument("--max-speed", type=_positive, metavar="FACTOR",
                   help="lockstep: run at most FACTOR times real time (default: as fast as the autopilot answers)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of model error, state noise, CAN loss and sensor noise (default 0)")
    p.add_argument("--model-error", type=_fraction, default=0.0, metavar="FRACTION",
                   help="scale plant parameters by seeded random factors within +-FRACTION (e.g. 0.3)")
    p.add_argument("--current", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("N", "E", "D"),
                   help="constant water current, NED, m/s")
    p.add_argument("--state-noise", type=float, nargs="+", metavar="SIGMA",
                   help="noise on the reported state: one sigma for all, or POS_M ATT_RAD VEL_MS RATE_RADS")
    p.add_argument("--fail-thruster", type=_failure, action="append", default=[], metavar="IDX@T",
                   help="thruster IDX (index or name) fails at simulation time T s; repeatable")
    p.add_argument("--can-drop", type=_fraction, default=0.0, metavar="RATE",
                   help="fraction of received CAN frames the ESCs lose (seeded)")
    p.add_argument("--no-sensors", action="store_true",
                   help="send ODOMETRY only, no sensor readings (the vehicle file's [sensors] are off)")
    p.add_argument("--sensor-fault", type=_sensor_fault, action="append", default=[], metavar="SENSOR:KIND@T",
                   help="a sensor misbehaves from T (to END) s: SENSOR:KIND@T[-END][=V,...], SENSOR imu, magnetometer, "
                   "pressure, dvl or gps, KIND dropout, frozen, stuck=V,... or bias=V,... (its reading vector: "
                   "imu f_xyz,w_xyz; magnetometer uT xyz; pressure Pa; dvl v_xyz,altitude; gps x_ned,v_ned); "
                   "repeatable")
    p.add_argument("--floor-depth", type=float, metavar="M", help="sea-floor depth (m, down); default: none")
    p.add_argument("--initial-depth", type=float, default=0.0, metavar="M",
                   help="start depth of the body origin (default 0)")
    p.add_argument("--home", type=home_argument, default=DEFAULT_HOME, metavar="LAT,LON,ALT[,HDG]",
                   help="where the vehicle starts, as ArduPilot SITL's --home: its heading is the start heading "
                   f"(default {DEFAULT_HOME.flag()})")
    p.add_argument("--initial-pose", type=float, nargs=6, metavar=("N", "E", "D", "ROLL", "PITCH", "YAW"),
                   help="start position (m) and attitude (degrees); overrides --initial-depth")
    p.add_argument("--log", metavar="FILE", help="ground-truth log file (CSV, see sitl.truth_log)")
    p.add_argument("--log-dir", metavar="DIR", help="write the log to DIR/plant-YYYYmmdd-HHMMSS.csv")
    p.add_argument("--log-rate", type=_positive, default=None, metavar="HZ",
                   help="truth log rows per simulated second (default: every sim-link period)")
    p.add_argument("--log-max-mb", type=_positive, default=None, metavar="MB",
                   help="the truth log stops growing at MB (default: no cap)")
    p.add_argument("--esc-timeout", type=_positive, default=ESC_COMMAND_TIMEOUT_S, metavar="S",
                   help="ESC command timeout (sim time) and lockstep answer timeout (wall time), default 0.5")
    p.add_argument("--esc-status-rate", type=_positive, default=ESC_STATUS_RATE_HZ, metavar="HZ",
                   help="esc.Status rate per ESC (default 20)")
    p.add_argument("--duration", type=_positive, metavar="S",
                   help="stop after S simulated seconds (default: run until stopped)")
    p.add_argument("--reset-counter", type=int, metavar="N",
                   help="ODOMETRY reset_counter at start, 0..255 (default: from the wall clock)")
    p.add_argument("-v", "--verbose", action="store_true", help="log more")
    add_bus_arguments(p)
    return p


def _thruster_index(vehicle, key: str) -> int:
    names = [t.name for t in vehicle.thrusters]
    if key in names:
        return names.index(key)
    try:
        i = int(key)
    except ValueError:
        i = -1
    if not 0 <= i < len(names):
        raise ConfigError(
            f"--fail-thruster {key}: vehicle {vehicle.name} has thrusters 0..{len(names) - 1} ({', '.join(names)})"
        )
    return i


def _noise(values: list[float] | None) -> NoiseSigmas:
    if not values:
        return NoiseSigmas()
    if len(values) == 1:
        values = values * 4
    if len(values) != 4:
        raise ConfigError(f"--state-noise takes 1 or 4 values (POS_M ATT_RAD VEL_MS RATE_RADS), got {len(values)}")
    try:
        return NoiseSigmas(*values)
    except ValueError as ex:
        raise ConfigError(f"--state-noise: {ex}") from None


def _local_target(text: str | None, port: int | None) -> tuple[str, int]:
    if text is not None and port is not None:
        raise ConfigError("give --sim-target or --sim-port, not both")
    try:
        if text is not None:
            host, p = parse_endpoint(text)
        else:
            host, p = DEFAULT_SIM_HOST, DEFAULT_SIM_PORT if port is None else port
    except ValueError as ex:
        raise ConfigError(f"--sim-target: {ex}") from None
    if not 1 <= p <= 65535:
        raise ConfigError(f"sim-link port {p} is outside 1..65535")
    # only this host: binding to an address succeeds exactly when it is one of ours
    try:
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        with socket.socket(family, socket.SOCK_DGRAM) as probe:
            probe.bind((host, 0))
    except OSError:
        raise ConfigError(f"sim-link target {host} is not an address of this host; use 127.0.0.1 or ::1") from None
    return host, p


def _describe_sensors(vehicle, args) -> str:
    if args.no_sensors:
        return "no sensors (ODOMETRY only)"
    s = vehicle.sensors
    floor = ("no floor: the DVL has no bottom lock" if args.floor_depth is None
             else f"floor at {args.floor_depth:g} m")
    faults = "".join(f", {f.sensor.value} {f.kind.value} from {f.time_s:g} s" for f in args.sensor_fault)
    return (f"sensors: IMU {s.imu.rate_hz:g} Hz, magnetometer {s.magnetometer.rate_hz:g} Hz, pressure "
            f"{s.pressure.rate_hz:g} Hz, DVL {s.dvl.rate_hz:g} Hz ({floor}), GPS {s.gps.rate_hz:g} Hz{faults}")


def _log_path(args) -> str | None:
    if args.log and args.log_dir:
        raise ConfigError("give --log FILE or --log-dir DIR, not both")
    if args.log:
        return args.log
    if args.log_dir:
        os.makedirs(args.log_dir, exist_ok=True)
        return os.path.join(args.log_dir, datetime.now().strftime("plant-%Y%m%d-%H%M%S.csv"))
    return None


def _initial_state(args) -> tuple[float, ...]:
    if args.initial_pose is not None:
        n, e, d, roll, pitch, yaw = args.initial_pose
        q = from_euler(math.radians(roll), math.radians(pitch), math.radians(yaw))
        return (n, e, d) + tuple(q) + (0.0,) * 6
    q = from_euler(0.0, 0.0, math.radians(args.home.heading_deg))
    return (0.0, 0.0, args.initial_depth) + tuple(q) + (0.0,) * 6


@dataclass(frozen=True)
class PlantSetup:
    """The simulated vehicle of one run: its (perturbed) parameters, faults, state noise, CAN loss, start state.

    uuv-plant builds it from its flags (:func:`plant_setup`); a campaign draws one per run (tools.campaign).
    noise and drop carry their seeded generators, so a setup flies once. sensor_seed None: no sensors
    (ODOMETRY only, ``--no-sensors``).
    """

    params: PlantParameters
    config: PlantConfig
    noise: StateNoise
    drop: FrameDropFilter | None
    initial_state: tuple[float, ...]
    sensor_seed: int | None = None
    sensor_faults: tuple[SensorFault, ...] = ()


def plant_setup(args: argparse.Namespace, vehicle) -> PlantSetup:
    """The setup uuv-plant's flags describe; ConfigError naming the flag that is wrong."""
    failures = tuple(Failure(_thruster_index(vehicle, k), t) for k, t in args.fail_thruster)
    try:
        config = PlantConfig(
            physics_rate_hz=args.physics_rate,
            current_ned_ms=tuple(args.current),
            floor_depth_m=args.floor_depth,
            failures=failures,
        )
    except ValueError as ex:
        raise ConfigError(str(ex)) from None
    # one generator per purpose, so that e.g. turning noise on leaves the model error unchanged
    params = perturb_model(PlantParameters.from_vehicle(vehicle), args.model_error,
                           random.Random(f"{args.seed}:model-error"))
    noise = StateNoise(_noise(args.state_noise), random.Random(f"{args.seed}:state-noise"))
    drop = FrameDropFilter(args.can_drop, random.Random(f"{args.seed}:can-drop")) if args.can_drop else None
    if args.no_sensors and args.sensor_fault:
        raise ConfigError("--sensor-fault needs the sensors: drop --no-sensors")
    return PlantSetup(params, config, noise, drop, _initial_state(args),
                      sensor_seed=None if args.no_sensors else args.seed, sensor_faults=tuple(args.sensor_fault))


def plant_runner(vehicle, setup: PlantSetup, bus: can.BusABC, sender, *, steps_per_period: int, lockstep: bool,
                 reset_counter: int, esc_status_rate_hz: float = ESC_STATUS_RATE_HZ,
                 esc_timeout_s: float = ESC_COMMAND_TIMEOUT_S, truth: TruthLogWriter | None = None,
                 recorder: can.Listener | None = None, duration_s: float | None = None,
                 max_speed: float | None = None) -> PlantRunner:
    """The plant, its ESC nodes on bus, the sim link to sender (anything with send(bytes)): uuv-plant's loop."""
    plant = Plant(setup.params, vehicle.thrusters, setup.config)
    try:
        plant.reset(setup.initial_state)
    except ValueError as ex:
        raise ConfigError(f"initial state: {ex}") from None
    gate = LockstepGate(esc_timeout_s)
    tap = BusTap(gate.command_received, setup.drop)
    readings = EscReadings(plant)
    esc = EscNodes(
        bus,
        esc_indices=[t.esc_index for t in vehicle.thrusters],
        state_provider=readings,
        status_rate_hz=esc_status_rate_hz,
        command_timeout_s=esc_timeout_s,
        recorder=recorder,
        admit=tap,
    )
    sensors = None
    if setup.sensor_seed is not None:
        try:
            sensors = SensorStream(vehicle, plant, seed=setup.sensor_seed, faults=setup.sensor_faults)
        except ValueError as ex:  # a fault's values that do not fit its sensor's reading vector
            raise ConfigError(f"--sensor-fault: {ex}") from None
    return PlantRunner(
        plant=plant, esc=esc, readings=readings, tap=tap, gate=gate, sender=sender, noise=setup.noise, truth=truth,
        steps_per_period=steps_per_period, lockstep=lockstep, reset_counter=reset_counter,
        duration_s=duration_s, max_speed=max_speed, sensors=sensors,
    )


def _truth_writer(args, argv: Sequence[str], vehicle, log_path: str) -> TruthLogWriter:
    try:
        return TruthLogWriter(
            log_path,
            TruthLogHeader(
                vehicle=vehicle.name, thrusters=tuple(t.name for t in vehicle.thrusters),
                esc_indices=tuple(t.esc_index for t in vehicle.thrusters), physics_rate_hz=args.physics_rate,
                odometry_rate_hz=args.odometry_rate, clock="ardupilot-json" if args.ardupilot_json else args.clock,
                seed=args.seed, model_error=args.model_error, command=shlex.join(["uuv-plant", *argv]),
            ),
            min_period_s=1.0 / args.log_rate if args.log_rate else 0.0,
            max_bytes=None if args.log_max_mb is None else int(args.log_max_mb * 1e6),
        )
    except OSError as ex:
        raise ConfigError(f"cannot write the truth log {log_path}: {ex.strerror or ex}") from ex


def run_ardupilot_json(args: argparse.Namespace, argv: Sequence[str], vehicle) -> int:
    """--ardupilot-json: the plant behind ArduPilot SITL's JSON interface (sitl.json_backend)."""
    for flag, given in (("--state-noise", args.state_noise), ("--can-drop", args.can_drop),
                        ("--sensor-fault", args.sensor_fault), ("--max-speed", args.max_speed)):
        if given:
            raise ConfigError(f"{flag} does not apply to --ardupilot-json (SITL simulates its own sensors and links)")
    setup = plant_setup(args, vehicle)
    log_path = _log_path(args)
    truth = _truth_writer(args, argv, vehicle, log_path) if log_path is not None else None
    server = None
    try:
        physics = JsonPhysics(vehicle, setup, truth=truth)
        server = JsonServer(physics, args.ardupilot_json, args.ardupilot_json_host)

        def stop(signum, frame):
            server.stop_requested = True

        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
        log.info("vehicle %s (%d thrusters) as ArduSub's vectored_6dof, physics up to %g Hz, seed %d%s%s",
                 vehicle.name, len(vehicle.thrusters), args.physics_rate, args.seed,
                 "" if args.floor_depth is None else f", floor at {args.floor_depth:g} m (rng_1)",
                 f", log {log_path}" if log_path else "")
        server.run(args.duration)
        log.info("stopped: %s", server.describe())
    finally:
        if server is not None:
            server.close()
        if truth is not None:
            truth.close()
    return 0


def run(args: argparse.Namespace, argv: Sequence[str]) -> int:
    home = args.home
    # the sensor site is home, as the autopilot's: GPS fixes and its global origin share one local frame
    vehicle = located(load_vehicle(args.vehicle), latitude_deg=home.lat_deg, longitude_deg=home.lon_deg,
                      altitude_m=home.alt_m)
    if args.ardupilot_json is not None:
        return run_ardupilot_json(args, argv, vehicle)
    ratio = args.physics_rate / args.odometry_rate
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9:
        raise ConfigError(
            f"--physics-rate {args.physics_rate:g} must be a whole multiple of --odometry-rate {args.odometry_rate:g}"
        )
    if args.max_speed is not None and args.clock != "lockstep":
        raise ConfigError("--max-speed applies to --clock lockstep only (real time runs at 1x)")
    if args.reset_counter is not None and not 0 <= args.reset_counter <= 255:
        raise ConfigError(f"--reset-counter must be 0..255, got {args.reset_counter}")
    target = _local_target(args.sim_target, args.sim_port)
    try:
        bind = parse_endpoint(args.sim_bind) if args.sim_bind else None
    except ValueError as ex:
        raise ConfigError(f"--sim-bind: {ex}") from None
    setup = plant_setup(args, vehicle)
    reset_counter = args.reset_counter if args.reset_counter is not None else (time.time_ns() // 1_000_000) & 0xFF
    log_path = _log_path(args)

    sender = SimLinkSender(target, bind=bind)
    opened = None
    truth = None
    try:
        opened = open_bus(bus_configs_from_args(args))
        if log_path is not None:
            truth = _truth_writer(args, argv, vehicle, log_path)
        runner = plant_runner(
            vehicle, setup, opened.bus, sender, steps_per_period=n, lockstep=args.clock == "lockstep",
            reset_counter=reset_counter, esc_status_rate_hz=args.esc_status_rate, esc_timeout_s=args.esc_timeout,
            truth=truth, recorder=opened.recorder, duration_s=args.duration, max_speed=args.max_speed,
        )

        def stop(signum, frame):
            runner.stop_requested = True

        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
        log.info(
            "vehicle %s (%d thrusters), physics %g Hz, ODOMETRY %g Hz to %s:%d, CAN %s, clock %s, seed %d, %s%s",
            vehicle.name, len(vehicle.thrusters), args.physics_rate, args.odometry_rate, target[0], target[1],
            opened.config.describe(), args.clock, args.seed, _describe_sensors(vehicle, args),
            f", log {log_path}" if log_path else "",
        )
        wall0 = time.monotonic()
        runner.run()
        wall = time.monotonic() - wall0
        log.info(
            "stopped at t = %.3f s after %.2f s wall (%.1fx real time): %d RawCommands, %d lockstep stalls%s%s",
            runner.plant.time_s, wall, runner.plant.time_s / wall if wall > 0 else math.inf, runner.tap.raw_commands,
            runner.gate.stalls, f", {setup.drop.dropped} CAN frames dropped" if setup.drop else "",
            f", {runner.tap.protocol_errors} malformed RawCommands (last: {runner.tap.last_protocol_error})"
            if runner.tap.protocol_errors else "",
        )
        if runner.sensors is not None:
            log.info("%s", runner.sensors.describe())
        if runner.lockstep:
            log.info("%s", runner.budget.report())
    finally:
        if truth is not None:
            truth.close()
        if opened is not None:
            opened.close()
        sender.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="uuv-plant: %(message)s",
        stream=sys.stderr,
    )
    # the start and stop lines are always shown; the error line of a failure says it all
    log.setLevel(logging.INFO)
    if not args.verbose:
        logging.getLogger("protocols.canbus").setLevel(logging.ERROR)
        logging.getLogger("can").setLevel(logging.ERROR)
    try:
        return run(args, argv)
    except KeyboardInterrupt:  # stopped while starting, before the clean-stop handler was in place
        print("uuv-plant: interrupted while starting", file=sys.stderr)
        return 130
    except ConfigError as ex:
        print(f"uuv-plant: error: {' '.join(str(ex).split())}", file=sys.stderr)
        return 2
    except UuvError as ex:  # LinkError and the rest: exit 1
        print(f"uuv-plant: error: {' '.join(str(ex).split())}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
