"""``uuv-sim --count N``: N vehicles on one host, each a whole stack of its own, supervised together.

Each vehicle is a :class:`tools.stack.Stack` (its own uuv-plant and
uuv-autopilot processes, its own CAN bus, sim link and monitor link, files in
``LOG_DIR/vehicle-K/``) built from the single stack's configuration by
tools.instances. The :class:`Fleet` starts them one after the other, waits
until every one is healthy, watches all of them, and stops them all.

A process that dies is named with its vehicle (instance and system id), its
exit and its last stderr lines, and the other process of that vehicle is
stopped; then every other vehicle is stopped too, or, with ``--keep-going``,
the others keep running and uuv-sim ends when the last one has. A plant that
ends its ``--duration`` finishes its vehicle, which is not a failure.

Before any process starts, each vehicle's CAN bus is listened to for a moment:
a bus that already carries DroneCAN traffic (another ``uuv-sim -I K``, a lone
``uuv-autopilot`` on python-can's default port) is refused, naming the nodes
heard, since two vehicles on one bus would command each other's thrusters.

The status line, once a second, has one field per vehicle: its system id,
simulated time and speed (each vehicle has a clock of its own in lockstep),
mode, armed state, health, position and tracking error.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

from protocols.canbus import BusConfig, open_bus
from protocols.errors import ConfigError, LinkError
from tools.instances import InstancePlan
from tools.stack import BusChoice, ProcessExit, Stack, StackConfig, StackError, StackStatus

STATUS_PERIOD_S = 1.0
HEALTH_TIMEOUT_S = 60.0
HEALTH_TIMEOUT_PER_VEHICLE_S = 20.0  # N vehicles start N times the processes on the same cores
BUS_LISTEN_S = 0.5  # longer than the ESC nodes' status period (20 Hz) and ten control periods
POLL_PERIOD_S = 0.02


class FleetError(StackError):
    """A vehicle of the fleet did not start, or a bus was taken; the message names the vehicle."""


@dataclass
class Vehicle:
    """One instance of the fleet: its stack and how it ended (state running, finished or dead)."""

    instance: int
    stack: Stack
    state: str = "running"
    end: ProcessExit | None = None

    @property
    def system_id(self) -> int | None:
        """The system id of the autopilot's heartbeats on the monitor link (None before the first)."""
        monitor = self.stack.monitor
        tel = monitor.telemetry() if monitor is not None else None
        if tel is None or tel.heartbeat is None:
            return None
        return monitor.target[0]

    def label(self) -> str:
        sysid = self.system_id
        return f"vehicle {self.instance}" + (f" (system {sysid})" if sysid is not None else "")


@dataclass(frozen=True)
class VehicleEnd:
    """A vehicle that stopped running: the process that ended first; finished when that was its plant's duration."""

    vehicle: Vehicle
    exit: ProcessExit
    finished: bool
    others: tuple[ProcessExit, ...] = ()  # the vehicle's other process, stopped then

    def describe(self) -> str:
        if self.finished:
            return f"{self.vehicle.label()}: the plant finished its {self.vehicle.stack.config.duration_s:g} s"
        return f"{self.vehicle.label()}: {self.exit.describe()}"


def taken_buses(buses: Sequence[tuple[int, BusChoice]], listen_s: float = BUS_LISTEN_S) -> list[str]:
    """For each bus that already carries traffic: which instance's it is and which DroneCAN nodes were heard."""
    opened = []
    try:
        for k, bus in buses:
            try:
                opened.append((k, bus, open_bus(BusConfig(bus.interface, bus.channel, port=bus.port,
                                                          origin=f"instance {k}"))))
            except LinkError as ex:
                raise FleetError(f"vehicle {k}: cannot open its CAN bus {bus.describe()}: {ex}") from ex
        heard: dict[int, set[int]] = {k: set() for k, _, _ in opened}
        end = time.monotonic() + listen_s
        while time.monotonic() < end:
            for k, _, ob in opened:
                while (msg := ob.bus.recv(timeout=0.0)) is not None:
                    heard[k].add(msg.arbitration_id & 0x7F if msg.is_extended_id else -1)
            time.sleep(0.005)
        out = []
        for k, bus, _ in opened:
            if heard[k]:
                nodes = ", ".join("an 11-bit frame" if n < 0 else f"node {n}" for n in sorted(heard[k]))
                out.append(f"vehicle {k}'s CAN bus {bus.describe()} already carries traffic ({nodes}): another "
                           f"uuv-sim -I {k}, or a uuv-autopilot on it? choose other instances with -I, or "
                           "--bus udp_multicast for a private bus")
        return out
    finally:
        for _, _, ob in opened:
            ob.close()


class Fleet:
    """Several stacks run as one (module docstring). Call :meth:`stop` in a ``finally``."""

    def __init__(self, configs: Sequence[tuple[int, StackConfig]]) -> None:
        if not configs:
            raise ValueError("a fleet needs at least one vehicle")
        self.vehicles = [Vehicle(k, Stack(config)) for k, config in configs]

    def running(self) -> list[Vehicle]:
        return [v for v in self.vehicles if v.state == "running"]

    def start(self) -> None:
        """Refuse buses already in use, then start every vehicle; FleetError (all stopped) if one cannot start."""
        taken = taken_buses([(v.instance, bus) for v in self.vehicles if (bus := v.stack.config.bus) is not None])
        if taken:
            raise FleetError("; ".join(taken))
        for v in self.vehicles:
            try:
                v.stack.start()
            except StackError as ex:
                self.stop()
                raise FleetError(f"vehicle {v.instance}: {ex}") from ex

    def poll(self, timeout_s: float = POLL_PERIOD_S) -> None:
        """Take in what every running vehicle's monitor link received, then wait timeout_s."""
        for v in self.running():
            v.stack.poll_monitor(0.0)
        time.sleep(timeout_s)

    def check(self) -> list[VehicleEnd]:
        """The vehicles that stopped running since the last call; the other process of each is stopped."""
        ends = []
        for v in self.running():
            first = v.stack.check()
            if first is None:
                continue
            finished = (first.name == "uuv-plant" and first.returncode == 0
                        and v.stack.config.duration_s is not None)
            others = tuple(e for e in v.stack.stop() if e.name != first.name)
            v.state = "finished" if finished else "dead"
            v.end = first
            ends.append(VehicleEnd(v, first, finished, others))
        return ends

    def not_healthy(self) -> list[Vehicle]:
        return [v for v in self.running() if not v.stack.healthy()]

    def wait_healthy(self, timeout_s: float, stop: threading.Event | None = None) -> bool:
        """Block until every vehicle is healthy (True) or stop is set (False); FleetError when one dies or
        timeout_s (wall) passes first, naming the vehicle and why."""
        deadline = time.monotonic() + timeout_s
        while self.not_healthy():
            for end in self.check():
                raise FleetError(f"{end.describe()} before every vehicle was healthy")
            if stop is not None and stop.is_set():
                return False
            if time.monotonic() > deadline:
                reasons = [f"vehicle {v.instance}: {v.stack.not_healthy_reason(timeout_s)}"
                           for v in self.not_healthy()]
                raise FleetError("; ".join(reasons))
            self.poll()
        return True

    def status_line(self) -> str:
        """One line with a field per vehicle (module docstring)."""
        fields = [f"vehicles {len(self.running())}/{len(self.vehicles)} running"]
        for v in self.vehicles:
            if v.state != "running":
                fields.append(f"{v.instance}: {v.state}")
            else:
                fields.append(f"{v.instance}: {vehicle_field(v.system_id, v.stack.status())}")
        return " | ".join(fields)

    def stop(self) -> list[tuple[Vehicle, ProcessExit]]:
        """Stop every vehicle still running (autopilot first, then plant, as Stack.stop); idempotent."""
        exits = []
        try:
            for v in self.running():
                exits += [(v, e) for e in v.stack.stop()]
                v.state = "stopped"
        finally:
            for v in self.vehicles:
                v.stack.stop()  # closes what a failed start left open; a no-op for a stopped stack
        return exits


def vehicle_field(sysid: int | None, s: StackStatus) -> str:
    """One vehicle's part of the status line."""

    def num(x, fmt):
        return "-" if x is None or not math.isfinite(x) else fmt.format(x)

    pos = "-" if s.position_ned_m is None else ",".join(f"{x:.2f}" for x in s.position_ned_m)
    return (f"sys {sysid if sysid is not None else '-'} t={num(s.sim_time_s, '{:.1f}')}s "
            f"({num(s.real_time_factor, '{:.1f}')}x) {s.mode or '-'} {'ARMED' if s.armed else 'disarmed'}"
            f"{'' if s.healthy else ' UNHEALTHY'} pos={pos} m trk={num(s.tracking_error_m, '{:.3f}')} m")


# -- uuv-sim --count N ----------------------------------------------------------------------------------------------


def banner(fleet: Fleet, plan: InstancePlan, gcs_port: int) -> str:
    c = fleet.vehicles[0].stack.config
    lines = [f"uuv-sim: ready: {len(fleet.vehicles)} vehicles ({c.vehicle}, {c.clock} clock at {c.rate_hz:g} Hz)"]
    ports = {plan.gcs_port(gcs_port, v.instance) for v in fleet.vehicles}
    for v in fleet.vehicles:
        lines.append(f"uuv-sim: vehicle {v.instance} is system {v.system_id}, sending to UDP "
                     f"127.0.0.1:{plan.gcs_port(gcs_port, v.instance)}")
    if len(ports) == 1:
        lines.append(f"uuv-sim: every vehicle sends to UDP 127.0.0.1:{gcs_port}: one QGroundControl there shows "
                     "them all, one per system id")
    if len({v.system_id for v in fleet.vehicles}) < len(fleet.vehicles) and len(ports) == 1:
        lines.append("uuv-sim: note: several vehicles share a system id (as ArduPilot without --auto-sysid): "
                     "a ground station on one port cannot tell them apart; add --auto-sysid")
    lines.append("uuv-sim: Ctrl-C stops every vehicle")
    return "\n".join(lines)


def _say(line: str, *, error: bool = False) -> None:
    print(f"uuv-sim: {line}", file=sys.stderr if error else sys.stdout, flush=True)


def run(args: argparse.Namespace, plan: InstancePlan, base: StackConfig,
        check_bus=lambda bus: None) -> int:
    """uuv-sim with --count (tools.sim dispatches here): start, supervise and stop the fleet; the exit status."""
    configs = [(k, plan.config(base, k, args.gcs_port)) for k in plan.instances]
    for _, config in configs:
        check_bus(config.bus)
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    fleet = Fleet(configs)
    status = 0
    try:
        fleet.start()
        for (k, config), v in zip(configs, fleet.vehicles):
            pids = {c.name: c.pid for c in v.stack.children()}
            bus = config.bus.describe() if config.bus is not None else "auto"
            _say(f"starting vehicle {k}: uuv-plant (pid {pids['uuv-plant']}) and uuv-autopilot (pid "
                 f"{pids['uuv-autopilot']}), CAN {bus}, home {config.home.flag()}, logs in {v.stack.log_dir}/")
        timeout = HEALTH_TIMEOUT_S + HEALTH_TIMEOUT_PER_VEHICLE_S * (len(configs) - 1)
        if not fleet.wait_healthy(timeout, stop):
            return 0
        print(banner(fleet, plan, args.gcs_port), flush=True)
        status = _supervise(fleet, plan, stop)
    except (StackError, ConfigError) as ex:
        _say(f"error: {ex}", error=True)
        status = 1
    finally:
        for v, e in fleet.stop():
            clean = e.returncode == 0
            _say(f"vehicle {v.instance}: {e.name} (pid {e.pid}) {'stopped' if clean else e.describe()}",
                 error=not clean)
    _say(f"logs in {base.log_dir}/")
    return status


def _supervise(fleet: Fleet, plan: InstancePlan, stop: threading.Event) -> int:
    """The status line every second, and the end of each vehicle as it comes; until stop or no vehicle runs."""
    status = 0
    next_status = time.monotonic()
    while not stop.is_set() and fleet.running():
        fleet.poll()
        for end in fleet.check():
            _say(end.describe(), error=not end.finished)
            for e in end.others:
                _say(f"vehicle {end.vehicle.instance}: {e.name} (pid {e.pid}) "
                     f"{'stopped' if e.returncode == 0 else e.describe()}")
            if end.finished:
                continue
            status = 1
            others = fleet.running()
            if others and not plan.keep_going:
                _say("stopping every other vehicle (--keep-going keeps them running)", error=True)
                return status
            if others:
                _say(f"vehicles {', '.join(str(v.instance) for v in others)} keep running (--keep-going)")
        now = time.monotonic()
        if now >= next_status and fleet.running():
            print(fleet.status_line(), flush=True)
            next_status = max(next_status + STATUS_PERIOD_S, now)
    return status
