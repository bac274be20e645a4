"""uuv-sim --count N end to end: vehicles of their own on one host, one ground station port, one CAN bus each.

Three vehicles run in lockstep (``uuv-sim -I K --count 3 --auto-sysid``, K
random so that parallel runs do not meet on instance ports), each held to at
most 3x real time so the test leaves the shared machine some room. The ground
station is plain pymavlink on the one port every vehicle sends to
(fleet_gcs.FleetGcs): it sends every request to every vehicle, addressed by
system id, as QGroundControl does. Each CAN bus has a python-can observer of
its own, whose frames the ``dronecan`` package decodes.

Judged on each vehicle's own clock (its telemetry's time_boot_ms and its
plant's truth log), with wall-clock limits that only catch a stack that stopped.
"""

from __future__ import annotations

import math
import os
import random
import re
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import pytest
from fleet_gcs import MAV_TYPE_SUBMARINE, FleetGcs

from protocols.canbus import MULTICAST_GROUP, MULTICAST_HOP_LIMIT
from protocols.dronecan import AUTOPILOT_NODE_ID
from protocols.home import DEFAULT_HOME
from sitl.truth_log import read_truth_log
from tests.protocols.dronecan_oracle import decode_frames
from tools.instances import CAN_BASE_PORT
from tools.stack import REPO, free_udp_port
from uuv_autopilot.gnc.geo import GlobalOrigin, global_to_local

pytestmark = pytest.mark.slow

COUNT = 3
SPACING_M = 5.0  # the default --auto-offset-line 90,5
TARGETS = ((2.0, 0.0, 2.0), (-1.0, 1.5, 3.0), (0.0, -2.0, 1.0))  # each vehicle's own, 2.5 m or more apart
REACH_TOL_M = 0.1
HOLD_S = 5.0  # vehicle time within REACH_TOL_M at the end
# the robustness matrix's moves of this size reach 0.1 m within 13-16 s; this only catches one that never does
REACH_WITHIN_S = 60.0
READY_TIMEOUT_S = 240.0  # six processes starting on a loaded 2-core machine
MARKER_ID = 0x700  # 11-bit frames: DroneCAN nodes skip them, python-can observers see them


class SimRun:
    """uuv-sim as a child process; its stdout and stderr lines read as they come."""

    def __init__(self, log_dir: Path, *args: str) -> None:
        self.log_dir = log_dir
        env = {**os.environ, "PYTHONPATH": str(REPO), "MAVLINK20": "1"}
        self.proc = subprocess.Popen([sys.executable, "-m", "tools.sim", "--log-dir", str(log_dir), *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                                     cwd=log_dir.parent)
        self.out: list[str] = []
        self.err: list[str] = []
        self.pids: dict[int, dict[str, int]] = {}
        self.can_ports: dict[int, int] = {}

    def read_until(self, predicate, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        streams = {self.proc.stdout: self.out, self.proc.stderr: self.err}
        while time.monotonic() < deadline:
            ready, _, _ = select.select(list(streams), [], [], 0.2)
            for stream in ready:
                line = stream.readline()
                if not line:
                    streams.pop(stream)
                    continue
                line = line.rstrip("\n")
                streams[stream].append(line)
                self._note(line)
                if predicate(line):
                    return line
            if not streams:
                break
        raise AssertionError(f"uuv-sim did not print the expected line within {timeout_s:g} s:\n"
                             + "\n".join(self.out[-15:] + self.err[-15:]))

    def _note(self, line: str) -> None:
        m = re.match(r"uuv-sim: starting vehicle (\d+): uuv-plant \(pid (\d+)\) and uuv-autopilot \(pid (\d+)\), "
                     r"CAN udp_multicast \S+ port (\d+)", line)
        if m:
            k = int(m.group(1))
            self.pids[k] = {"uuv-plant": int(m.group(2)), "uuv-autopilot": int(m.group(3))}
            self.can_ports[k] = int(m.group(4))

    def finish(self, timeout_s: float = 30.0) -> int:
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate(timeout=5.0)
            raise AssertionError(f"uuv-sim did not stop within {timeout_s:g} s") from None
        self.out += out.splitlines()
        self.err += err.splitlines()
        return self.proc.returncode

    def kill_all(self) -> None:
        """Whatever is left (a failed test): uuv-sim and every child it named."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=5.0)
        for pid in (p for pids in self.pids.values() for p in pids.values()):
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _gone(pids, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return not any(_alive(p) for p in pids)


def first_instance(count: int) -> int:
    """A random first instance whose system ids fit: two runs (or another test's random CAN port, 40000-60000)
    meet on a port once in hundreds of draws, and then uuv-sim refuses the bus in use rather than share it."""
    return random.SystemRandom().randrange(30, 250 - count)


class Observer:
    """A python-can udp_multicast bus on one vehicle's port: every frame it receives, from a thread."""

    def __init__(self, index: int, port: int) -> None:
        self.index = index
        self.bus = can.Bus(interface="udp_multicast", channel=MULTICAST_GROUP, port=port,
                           hop_limit=MULTICAST_HOP_LIMIT)
        self.frames: list[can.Message] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(timeout=0.1)
            if msg is not None:
                self.frames.append(msg)

    def send_marker(self) -> None:
        self.bus.send(can.Message(arbitration_id=MARKER_ID + self.index, data=b"fleet" + bytes([self.index]),
                                  is_extended_id=False))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.bus.shutdown()

    def markers(self) -> set[int]:
        return {m.data[5] for m in self.frames if not m.is_extended_id and m.arbitration_id >= MARKER_ID
                and bytes(m.data[:5]) == b"fleet"}

    def decoded(self):
        return decode_frames((m.arbitration_id, bytes(m.data)) for m in self.frames if m.is_extended_id)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Three vehicles in lockstep and a ground station on the port they all send to."""
    tmp = tmp_path_factory.mktemp("fleet")
    k0 = first_instance(COUNT)
    port = free_udp_port()
    gcs = FleetGcs(port)
    run = SimRun(tmp / "run", "-I", str(k0), "--count", str(COUNT), "--auto-sysid", "--clock", "lockstep",
                 "--speed", "3", "--bus", "udp_multicast", "--gcs-port", str(port))
    try:
        run.read_until(lambda ln: ln == "uuv-sim: Ctrl-C stops every vehicle", READY_TIMEOUT_S)
        gcs.wait(lambda: len(gcs.vehicles) == COUNT, 30.0, f"heartbeats of {COUNT} vehicles")
        yield run, gcs, k0
        run.proc.send_signal(signal.SIGINT)
        assert run.finish() == 0, "\n".join(run.err[-20:])
        assert _gone([p for pids in run.pids.values() for p in pids.values()])
    finally:
        gcs.close()
        run.kill_all()


def test_one_ground_station_port_sees_every_vehicle_by_its_own_system_id_and_home(fleet):
    run, gcs, k0 = fleet
    assert sorted(gcs.vehicles) == [k0 + 1 + i for i in range(COUNT)]
    assert len({v.address for v in gcs.vehicles.values()}) == COUNT
    assert all(v.last["HEARTBEAT"].type == MAV_TYPE_SUBMARINE for v in gcs.vehicles.values())
    assert run.can_ports == {k0 + i: CAN_BASE_PORT + 10 * (k0 + i) for i in range(COUNT)}
    gcs.wait(lambda: all("GLOBAL_POSITION_INT" in v.last for v in gcs.vehicles.values()), 20.0,
             "GLOBAL_POSITION_INT from every vehicle")
    origin = GlobalOrigin(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m)
    for i in range(COUNT):
        g = gcs.vehicles[k0 + 1 + i].last["GLOBAL_POSITION_INT"]
        north, east, _ = global_to_local(origin, g.lat * 1e-7, g.lon * 1e-7, 0.0)
        # instance K starts K * 5 m east of --home (it has not moved: disarmed at the surface)
        assert (north, east) == (pytest.approx(0.0, abs=0.05), pytest.approx((k0 + i) * SPACING_M, abs=0.05))


def test_each_vehicle_keeps_its_parameters_in_its_own_file_and_the_auto_sysid_in_none(fleet):
    run, gcs, k0 = fleet
    radius_cm = {i: 100.0 + 10.0 * i for i in range(COUNT)}  # WPNAV_RADIUS: AUTO's acceptance radius, unused here
    for i, value in radius_cm.items():
        assert gcs.param_set(k0 + 1 + i, "WPNAV_RADIUS", value) == value
    files = [run.log_dir / f"vehicle-{k0 + i}" / "params.parm" for i in range(COUNT)]

    def saved():
        rows = []
        for path in files:
            text = path.read_text() if path.exists() else ""
            rows.append(dict(line.split(",", 1) for line in text.splitlines() if "," in line))
        return rows if all("WPNAV_RADIUS" in r for r in rows) else None

    rows = gcs.wait(saved, 20.0, "every vehicle's parameter file with its WPNAV_RADIUS")
    assert [float(r["WPNAV_RADIUS"]) for r in rows] == [radius_cm[i] for i in range(COUNT)]
    assert not any("SYSID_THISMAV" in r for r in rows)  # --auto-sysid is for this run only


def test_no_frame_of_one_vehicle_reaches_another_vehicles_bus(fleet):
    """Observers on the three buses: each sends markers that no other sees, and while only the first vehicle is
    armed and moving, the other two buses carry only its own disarmed vehicle's zero RawCommands."""
    run, gcs, k0 = fleet
    sysids = [k0 + 1 + i for i in range(COUNT)]
    observers = [Observer(i, run.can_ports[k0 + i]) for i in range(COUNT)]
    try:
        gcs.arm_guided(sysids[0])
        gcs.goto(sysids[0], TARGETS[0])
        resend = Resender(gcs, {sysids[0]: TARGETS[0]})
        deadline = time.monotonic() + 60.0
        moving = False
        while time.monotonic() < deadline and not moving:
            for o in observers:
                o.send_marker()
            gcs.poll(0.2)
            resend()
            moving = any(any(t.payload.cmd) for t in observers[0].decoded().of_type(
                "uavcan.equipment.esc.RawCommand"))
        assert moving, "vehicle 0's bus never carried a non-zero RawCommand"
        for _ in range(10):  # two more seconds of traffic, markers included
            for o in observers:
                o.send_marker()
            gcs.poll(0.2)
        assert [gcs.vehicles[s].armed for s in sysids] == [True, False, False]
    finally:
        for o in observers:
            o.close()
    for i, o in enumerate(observers):
        assert o.markers() == {i}, f"bus {i} saw the markers of buses {o.markers()} (its own echo is {i})"
        result = o.decoded()
        commands = [t for t in result.of_type("uavcan.equipment.esc.RawCommand")
                    if t.source_node_id == AUTOPILOT_NODE_ID]
        statuses = {t.source_node_id for t in result.of_type("uavcan.equipment.esc.Status")}
        # a live vehicle bus: its autopilot's commands and its eight ESC nodes' status
        assert len(commands) > 50 and statuses == set(range(20, 28)), (i, len(commands), statuses)
        nonzero = [t.payload.cmd for t in commands if any(t.payload.cmd)]
        if i == 0:
            assert nonzero
        else:
            assert not nonzero, f"bus {i}, whose vehicle is disarmed, carried thrust commands: {nonzero[:3]}"


def test_each_vehicle_reaches_its_own_target_and_no_other(fleet):
    run, gcs, k0 = fleet
    sysids = [k0 + 1 + i for i in range(COUNT)]
    for s in sysids:
        if not gcs.vehicles[s].armed:  # the first one is already, after the CAN test
            gcs.arm_guided(s)
    sent_at = {s: gcs.goto(s, target) for s, target in zip(sysids, TARGETS)}
    resend = Resender(gcs, dict(zip(sysids, TARGETS)))

    def held(s, target):
        v = gcs.vehicles[s]
        if not v.track or v.time_s < sent_at[s] + HOLD_S:
            return False
        recent = [p for t, p in v.track if t >= v.time_s - HOLD_S]
        return len(recent) >= 5 and all(math.dist(p, target) < REACH_TOL_M for p in recent)

    gcs.wait(lambda: resend() and all(held(s, t) for s, t in zip(sysids, TARGETS)), 300.0,
             f"every vehicle within {REACH_TOL_M} m of its own target for {HOLD_S:g} s of its time")
    for s, target in zip(sysids, TARGETS):
        v = gcs.vehicles[s]
        first = next(t for t, p in v.track if t >= sent_at[s] and all(
            math.dist(q, target) < REACH_TOL_M for tt, q in v.track if tt >= t))
        assert first - sent_at[s] < REACH_WITHIN_S
        others = [o for o in TARGETS if o != target]
        assert all(math.dist(v.position, o) > 2.0 for o in others), (s, v.position)
    # the plants agree (ground truth in each vehicle's own frame), and the map has each at its own home + target
    origin = GlobalOrigin(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m)
    for i, (s, target) in enumerate(zip(sysids, TARGETS)):
        truth = read_truth_log(run.log_dir / f"vehicle-{k0 + i}" / "truth.csv")
        assert math.dist(truth.position_ned_m[-1], target) < REACH_TOL_M
        g = gcs.vehicles[s].last["GLOBAL_POSITION_INT"]
        north, east, _ = global_to_local(origin, g.lat * 1e-7, g.lon * 1e-7, 0.0)
        assert math.dist((north, east), (target[0], target[1] + (k0 + i) * SPACING_M)) < 2 * REACH_TOL_M


class Resender:
    """Sends each vehicle its target again once a wall second, as a ground station's goto does: a datagram may be
    lost, and the same target again changes nothing (GUIDED sets the same x_t with zero velocity)."""

    def __init__(self, gcs: FleetGcs, targets: dict[int, tuple[float, float, float]]) -> None:
        self.gcs = gcs
        self.targets = targets
        self.last = time.monotonic()

    def __call__(self) -> bool:
        if time.monotonic() - self.last >= 1.0:
            self.last = time.monotonic()
            for sysid, target in self.targets.items():
                self.gcs.goto(sysid, target)
        return True


def _two_vehicles(tmp_path, *extra: str) -> tuple[SimRun, int]:
    k0 = first_instance(2)
    run = SimRun(tmp_path / "run", "-I", str(k0), "--count", "2", "--auto-sysid", "--clock", "lockstep",
                 "--speed", "1", "--bus", "udp_multicast", "--gcs-port", str(free_udp_port()), *extra)
    run.read_until(lambda ln: ln == "uuv-sim: Ctrl-C stops every vehicle", READY_TIMEOUT_S)
    return run, k0


def test_when_a_vehicles_process_dies_uuv_sim_names_it_and_stops_every_vehicle(tmp_path):
    run, k0 = _two_vehicles(tmp_path)
    try:
        victim = run.pids[k0 + 1]["uuv-plant"]
        os.kill(victim, signal.SIGKILL)
        code = run.finish()
        err = "\n".join(run.err)
        assert code == 1, err
        assert f"vehicle {k0 + 1} (system {k0 + 2}): uuv-plant (pid {victim}) was killed by SIGKILL" in err
        assert "stopping every other vehicle (--keep-going keeps them running)" in err
        assert _gone([p for pids in run.pids.values() for p in pids.values()])
        assert f"vehicle {k0}: uuv-autopilot (pid {run.pids[k0]['uuv-autopilot']}) stopped" in "\n".join(run.out)
    finally:
        run.kill_all()


def test_with_keep_going_the_other_vehicles_run_on_after_one_dies(tmp_path):
    run, k0 = _two_vehicles(tmp_path, "--keep-going")
    try:
        victim = run.pids[k0]["uuv-autopilot"]
        os.kill(victim, signal.SIGKILL)
        run.read_until(lambda ln: ln == f"uuv-sim: vehicles {k0 + 1} keep running (--keep-going)", 30.0)
        said = f"vehicle {k0} (system {k0 + 1}): uuv-autopilot (pid {victim}) was killed by SIGKILL"
        assert said in "\n".join(run.err)
        assert _gone([run.pids[k0]["uuv-plant"]])  # its vehicle's other process is stopped
        lines = [run.read_until(lambda ln: ln.startswith("vehicles 1/2 running"), 30.0) for _ in range(3)]
        times = [float(re.search(rf"\| {k0 + 1}: sys {k0 + 2} t=([0-9.]+)s", ln).group(1)) for ln in lines]
        assert all(f"| {k0}: dead |" in ln for ln in lines)
        assert times[0] < times[1] < times[2], lines  # the other vehicle's clock goes on
        assert _alive(run.pids[k0 + 1]["uuv-plant"]) and _alive(run.pids[k0 + 1]["uuv-autopilot"])
        run.proc.send_signal(signal.SIGINT)
        assert run.finish() == 1  # a vehicle died
        assert _gone([p for pids in run.pids.values() for p in pids.values()])
    finally:
        run.kill_all()


def test_a_second_uuv_sim_of_the_same_instance_is_refused_naming_the_nodes_on_its_bus(tmp_path):
    k = first_instance(1)
    first = SimRun(tmp_path / "first", "-I", str(k), "--clock", "lockstep", "--speed", "1",
                   "--gcs-port", str(free_udp_port()))
    try:
        first.read_until(lambda ln: ln == "uuv-sim: Ctrl-C stops both processes", READY_TIMEOUT_S)
        assert any(f"dronecan_mcast {k}, sim link" in ln for ln in first.out), first.out
        assert (first.log_dir / f"vehicle-{k}" / "truth.csv").exists()
        second = SimRun(tmp_path / "second", "-I", str(k), "--gcs-port", str(free_udp_port()))
        try:
            assert second.finish() == 1
        finally:
            second.kill_all()
        said = "\n".join(second.err)
        assert (f"vehicle {k}'s CAN bus dronecan_mcast {k} already carries traffic (node 10, node 20, node 21"
                in said), said
        assert not (tmp_path / "second").exists()  # refused before anything started
        first.proc.send_signal(signal.SIGINT)
        assert first.finish() == 0
    finally:
        first.kill_all()
