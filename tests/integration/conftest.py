"""Process helpers for the autopilot tests: start/stop uuv-autopilot, a pymavlink ground station,
a scripted plant (ODOMETRY + ESC nodes from the test process), all on ports of the test's own."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fake_autopilot import REPO, can_port, multicast_bus

from tools.stack import free_udp_port

STATUS_RE = re.compile(r"uuv-autopilot status (.*)$")


def autopilot_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "uuv_autopilot.main", *args]


class AutopilotProcess:
    """One uuv-autopilot child; stderr goes to a file so the status lines can be read while it runs."""

    def __init__(self, tmp_path: Path, *args: str, name: str = "autopilot") -> None:
        self.err_path = tmp_path / f"{name}-{time.monotonic_ns()}.err"
        self._err = open(self.err_path, "w")
        self.proc = subprocess.Popen(
            autopilot_command(*args), cwd=REPO, stdout=subprocess.DEVNULL, stderr=self._err,
            env={**os.environ, "PYTHONPATH": REPO},
        )

    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")

    def status(self) -> dict[str, str] | None:
        """The last status line as key=value pairs."""
        lines = [m.group(1) for m in map(STATUS_RE.search, self.stderr().splitlines()) if m]
        if not lines:
            return None
        return dict(item.split("=", 1) for item in lines[-1].split())

    def wait_status(self, predicate, timeout_s: float = 20.0) -> dict[str, str]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            s = self.status()
            if s is not None and predicate(s):
                return s
            if self.proc.poll() is not None:
                raise AssertionError(f"autopilot exited {self.proc.returncode}:\n{self.stderr()[-3000:]}")
            time.sleep(0.1)
        raise AssertionError(f"status never matched; last {self.status()}\n{self.stderr()[-3000:]}")

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout_s)
        self._err.close()
        return self.proc.returncode


class Gcs:
    """A pymavlink ground station listening where the autopilot sends (udpout to our port)."""

    def __init__(self, port: int, *, heartbeats: bool = True, source_system: int = 255) -> None:
        from pymavlink import mavutil

        self.mavutil = mavutil
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=source_system,
                                            source_component=190, dialect="ardupilotmega")
        self.heartbeats = heartbeats
        self._last_hb = 0.0
        self.texts: list[str] = []
        self.seen: list = []

    @property
    def mav(self):
        return self.m.mav

    @property
    def autopilot_address(self) -> tuple[str, int]:
        """Where the autopilot's GCS socket is (we learn it from its first packet)."""
        return next(iter(self.m.clients))

    def _pump(self, timeout_s: float):
        now = time.monotonic()
        if self.heartbeats and now - self._last_hb >= 0.5 and self.m.clients:
            self.m.mav.heartbeat_send(6, 8, 0, 0, 0)
            self._last_hb = now
        msg = self.m.recv_match(blocking=True, timeout=timeout_s)
        if msg is not None:
            if msg.get_type() == "STATUSTEXT":
                self.texts.append(msg.text)
            self.seen.append(msg)
        return msg

    def wait(self, type_name: str, predicate=lambda m: True, timeout_s: float = 10.0):
        """The next message of type_name that satisfies predicate (AssertionError on timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self._pump(min(0.2, max(0.0, deadline - time.monotonic())))
            if msg is not None and msg.get_type() == type_name and predicate(msg):
                return msg
        raise AssertionError(f"no {type_name} within {timeout_s} s; texts {self.texts[-10:]}")

    def wait_text(self, fragment: str, timeout_s: float = 10.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for t in self.texts:
                if fragment in t:
                    self.texts.remove(t)
                    return t
            self._pump(0.1)
        raise AssertionError(f"no STATUSTEXT with {fragment!r} within {timeout_s} s; got {self.texts[-15:]}")

    def pump(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self._pump(0.05)

    def connect(self, timeout_s: float = 20.0):
        hb = self.wait("HEARTBEAT", lambda m: m.type == 12, timeout_s)
        self.m.target_system, self.m.target_component = hb.get_srcSystem(), hb.get_srcComponent()
        return hb

    def reconnect(self, timeout_s: float = 20.0):
        """connect() to a restarted autopilot: what the stopped one left in the socket is dropped and its address
        forgotten, so neither its last heartbeat nor our next request goes to the dead process."""
        while self.m.recv_match(blocking=False) is not None:
            pass
        self.m.clients.clear()
        self.m.clients_last_alive.clear()
        return self.connect(timeout_s)

    def command(self, command: int, *params: float, timeout_s: float = 5.0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(self.m.target_system, self.m.target_component, command, 0, *p)
        return self.wait("COMMAND_ACK", lambda a: a.command == command, timeout_s).result

    def command_int(
        self, command: int, frame: int, params=(0, 0, 0, 0), x=0, y=0, z=0.0, timeout_s: float = 5.0
    ) -> int:
        self.m.mav.command_int_send(self.m.target_system, self.m.target_component, frame, command, 0, 0,
                                    *params, x, y, z)
        return self.wait("COMMAND_ACK", lambda a: a.command == command, timeout_s).result

    def set_mode(self, number: int) -> int:
        return self.command(176, 1, number)

    def _until_answered(self, send, predicate, timeout_s: float = 10.0):
        """send() once a second until a PARAM_VALUE satisfies predicate, as ground stations retry on UDP."""
        deadline = time.monotonic() + timeout_s
        while True:
            send()
            try:
                return self.wait("PARAM_VALUE", predicate, min(1.0, max(0.0, deadline - time.monotonic())))
            except AssertionError:
                if time.monotonic() >= deadline:
                    raise

    def param_read(self, name: str):
        """PARAM_REQUEST_READ by name; the PARAM_VALUE that answers it."""
        return self._until_answered(
            lambda: self.m.mav.param_request_read_send(self.m.target_system, 1, name.encode(), -1),
            lambda m: m.param_id == name)

    def param_set(self, name: str, value: float, param_type: int):
        """PARAM_SET; the PARAM_VALUE that answers it (the old value when refused)."""
        return self._until_answered(
            lambda: self.m.mav.param_set_send(self.m.target_system, 1, name.encode(), value, param_type),
            lambda m: m.param_id == name)

    def named(self, name: str, timeout_s: float = 10.0) -> float:
        return self.wait("NAMED_VALUE_FLOAT", lambda m: m.name == name, timeout_s).value

    def close(self) -> None:
        self.m.close()


class Stack:
    """uuv-plant + uuv-autopilot on a udp_multicast bus, sim link and GCS link of their own."""

    def __init__(self, tmp_path: Path, *, clock: str = "lockstep", plant_args=(), autopilot_args=(),
                 plant: bool = True, gcs_heartbeats: bool = True) -> None:
        self.tmp_path = tmp_path
        self.clock = clock
        self.sim_port, self.gcs_port, self.can = free_udp_port(), free_udp_port(), can_port()
        self.params_path = tmp_path / f"params-{self.gcs_port}.parm"
        self.plant_args = tuple(plant_args)
        self.plant: subprocess.Popen | None = None
        self.autopilot = AutopilotProcess(
            tmp_path, "--sim-port", str(self.sim_port), "--gcs", f"udpout:127.0.0.1:{self.gcs_port}",
            "--clock", clock, "--params", str(self.params_path), *self.bus_args(), *autopilot_args,
        )
        self.gcs = Gcs(self.gcs_port, heartbeats=gcs_heartbeats)
        if plant:
            self.start_plant()

    def bus_args(self) -> list[str]:
        return ["--can-interface", "udp_multicast", "--can-port", str(self.can)]

    def start_plant(self, *extra: str) -> None:
        self.plant_err = open(self.tmp_path / f"plant-{time.monotonic_ns()}.err", "w")
        self.plant = subprocess.Popen(
            [sys.executable, "-m", "sitl.main", "--sim-port", str(self.sim_port), "--clock", self.clock,
             *self.bus_args(), *self.plant_args, *extra],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=self.plant_err, env={**os.environ, "PYTHONPATH": REPO},
        )

    def kill_plant(self) -> None:
        if self.plant is not None and self.plant.poll() is None:
            self.plant.kill()
            self.plant.wait(timeout=5)
        if self.plant is not None:
            self.plant_err.close()
        self.plant = None

    def close(self) -> None:
        try:
            self.gcs.close()
        finally:
            try:
                self.autopilot.stop()
            finally:
                self.kill_plant()


@pytest.fixture
def stack_factory(tmp_path):
    made: list[Stack] = []

    def make(**kwargs) -> Stack:
        s = Stack(tmp_path, **kwargs)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


class ScriptedPlant:
    """The plant's two wires, driven from the test: ODOMETRY on the sim link, ESC nodes on the bus.

    Each :meth:`step` sends one ODOMETRY (a vehicle at rest unless told otherwise), publishes the
    Status of the ESCs in ``alive`` (one EscNodes per ESC, so any of them can go silent) and waits for
    the RawCommand that answers it (lockstep rule). ESC 0 hears the commands and must stay alive.
    """

    def __init__(self, sim_port: int, can: int, n_escs: int = 8) -> None:
        from protocols.simlink import OdometryEncoder
        from sitl.esc_node import EscNodes, ThrusterState
        from sitl.simlink_sender import SimLinkSender

        self.bus = multicast_bus(can)
        self.sender = SimLinkSender(("127.0.0.1", sim_port))
        self.encoder = OdometryEncoder()
        state = ThrusterState(rpm=0.0, voltage_v=16.0, current_a=0.0, temperature_k=300.0)
        self.nodes = [EscNodes(self.bus, esc_indices=(i,), state_provider=lambda i: state) for i in range(n_escs)]
        self.alive = set(range(n_escs))
        self.t_usec = 0
        self.commands: list[tuple[int, ...]] = []

    def step(self, position=(0.0, 0.0, 2.0), timeout_s: float = 20.0) -> tuple[int, ...] | None:
        from protocols.simlink import SimState

        listener = self.nodes[0]
        count = listener.raw_command_count
        q, zero = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        datagram = self.encoder.encode(SimState(self.t_usec, position, q, zero, zero, 5))
        self.t_usec += 10_000
        deadline = time.monotonic() + timeout_s
        resend_at = 0.0
        while time.monotonic() < deadline:
            now = time.monotonic()
            if now >= resend_at:  # the autopilot may not listen yet (as the plant does at start)
                self.sender.send(datagram)
                resend_at = now + 1.0
            listener.poll(now)
            for i in sorted(self.alive):
                self.nodes[i].publish(now)
            if listener.raw_command_count > count:
                values = tuple(listener.last_raw_command.values)
                self.commands.append(values)
                return values
            time.sleep(0.0005)
        return None

    def close(self) -> None:
        self.sender.close()
        self.bus.shutdown()
