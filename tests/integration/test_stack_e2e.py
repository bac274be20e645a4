"""The whole stack end to end: uuv-plant + uuv-autopilot in lockstep over udp_multicast, flown by a ground station.

Each flight is a :class:`stack_harness.Flight` (own bus port, own UDP ports,
hard wall-clock limits, children stopped in all cases). Settling is judged on
the plant's ground-truth log in simulation time against the bounds derived in
stack_harness (reference model (s + 0.5)^3 plus four tracking time constants
1/lambda = 1/c = 1 s), measured from the simulation time just before the
target was sent, so link latency counts against the vehicle.

The ArduSub face is checked with a plain pymavlink client (mavutil), not
with our own ground station: what QGroundControl or MAVProxy would see.
"""

from __future__ import annotations

import math
import os
import re
import time

import numpy as np
import pytest
from pymavlink import mavutil  # noqa: E402
from stack_harness import (  # noqa: E402
    REF_ATT_BW_RADS,
    REF_POS_BW_RADS,
    Flight,
    attitude_errors_deg,
    linear_peak_speed,
    settle_bound_s,
)

from protocols.ardusub import Mode, ModeFlag, Result  # noqa: E402
from uuv_autopilot.gnc.attitude import error_angle, error_quaternion, from_euler  # noqa: E402
from uuv_autopilot.params import PARAM_DEFS  # noqa: E402

pytestmark = pytest.mark.slow

POSITION_TOL_M = 0.1
POSITION_FINAL_TOL_M = 0.03
ATTITUDE_TOL_DEG = 5.0
ATTITUDE_FINAL_TOL_DEG = 2.0
HOLD_TOL_M = 0.1  # position held while the attitude steps
UPSIDE_DOWN = (0.0, 1.0, 0.0, 0.0)  # 180 deg about body x
LEVEL_YAW_90 = tuple(from_euler(0.0, 0.0, math.pi / 2))
MAV_TYPE_SUBMARINE = 12
MAV_AUTOPILOT_ARDUPILOTMEGA = 3


def last_time_outside(t: np.ndarray, err: np.ndarray, tol: float, since: float) -> float:
    """Time (after since) of the last sample with err > tol; since itself when none is."""
    bad = np.nonzero((t >= since) & (err > tol))[0]
    return float(t[bad[-1]]) if len(bad) else since


def fly_position_step(f: Flight, target, wait_s: float) -> dict:
    start = f.truth().position_ned_m[-1]
    step = float(np.linalg.norm(np.asarray(target) - start))
    # the bound holds in the reference model's linear range: speed and acceleration limits not reached
    assert linear_peak_speed(step, REF_POS_BW_RADS) < 0.5, "choose a smaller step: WPNAV_SPEED_UP/DN would clip it"
    t0 = f.send_position(target)
    f.run_until(t0 + wait_s)
    log = f.truth()
    err = np.linalg.norm(log.position_ned_m - np.asarray(target), axis=1)
    sel = log.time_s >= t0
    return {"t0": t0, "step": step, "bound": settle_bound_s(step, POSITION_TOL_M, REF_POS_BW_RADS),
            "settled": last_time_outside(log.time_s, err, POSITION_TOL_M, t0) - t0,
            "final": float(err[sel][-1]), "peak": float(err[sel].max())}


def fly_attitude_step(f: Flight, q_target, hold_position, wait_s: float) -> dict:
    start = f.truth().q[-1]
    step_deg = math.degrees(error_angle(error_quaternion(tuple(q_target), tuple(start))))
    # rate limit UUV_REF_ATT_RATE 30 deg/s: the linear reference must stay below it
    assert math.degrees(linear_peak_speed(math.radians(step_deg), REF_ATT_BW_RADS)) < 30.0
    t0 = f.send_attitude(q_target)
    f.run_until(t0 + wait_s)
    log = f.truth()
    sel = log.time_s >= t0
    err = attitude_errors_deg(q_target, log.q)
    pos_err = np.linalg.norm(log.position_ned_m - np.asarray(hold_position), axis=1)
    return {"t0": t0, "step": step_deg, "bound": settle_bound_s(step_deg, ATTITUDE_TOL_DEG, REF_ATT_BW_RADS),
            "settled": last_time_outside(log.time_s, err, ATTITUDE_TOL_DEG, t0) - t0,
            "final": float(err[sel][-1]), "position_drift": float(pos_err[sel].max())}


@pytest.mark.parametrize("vehicle", ["paper", "bluerov2_heavy"])
def test_position_and_attitude_steps_settle_within_the_derived_bounds(tmp_path, vehicle, record_property):
    target = (2.0, 0.0, 3.0)
    with Flight(tmp_path, vehicle=vehicle) as f:
        f.arm_guided()
        f.run_for(1.0)
        pos = fly_position_step(f, target, wait_s=35.0)
        att1 = fly_attitude_step(f, UPSIDE_DOWN, target, wait_s=35.0)
        att2 = fly_attitude_step(f, LEVEL_YAW_90, target, wait_s=35.0)
        hb = f.gcs.telemetry().heartbeat
        texts = f.texts()
    report = f"{vehicle}: position {pos}; upside down {att1}; level yaw 90 {att2}; texts {texts}"
    record_property("measured", report)
    assert hb.armed and hb.mode == Mode.GUIDED, report
    assert pos["settled"] <= pos["bound"], report
    assert pos["final"] <= POSITION_FINAL_TOL_M, report
    for att in (att1, att2):
        assert att["settled"] <= att["bound"], report
        assert att["final"] <= ATTITUDE_FINAL_TOL_DEG, report
        assert att["position_drift"] <= HOLD_TOL_M, report
    assert not any(t.startswith("Failsafe: sim-link") or "ESC" in t for t in texts), report


class Inbox:
    """Every message a pymavlink connection received, so one that came before the one awaited is not lost."""

    def __init__(self, conn) -> None:
        self.conn = conn
        self.messages: list = []
        self._taken = 0

    def wait(self, kind: str, timeout_s: float = 5.0, where=None, *, since_start: bool = False):
        """The first kind (matching where) after the last one returned (or since the start)."""
        start = 0 if since_start else self._taken
        deadline = time.monotonic() + timeout_s
        i = start
        while True:
            while i < len(self.messages):
                msg = self.messages[i]
                i += 1
                if msg.get_type() == kind and (where is None or where(msg)):
                    self._taken = i
                    return msg
            if time.monotonic() > deadline:
                raise AssertionError(f"no {kind} within {timeout_s:g} s")
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self.messages.append(msg)


def test_a_pymavlink_ground_station_sees_an_ardusub_vehicle(tmp_path):
    with Flight(tmp_path) as f:
        # a second, plain pymavlink ground station on the flight's GCS link instead of tools.gcs_client
        f.gcs.close()
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{f.gcs_port}", source_system=255, source_component=190)
        try:
            inbox = Inbox(conn)
            hb = inbox.wait("HEARTBEAT", where=lambda m: m.get_srcComponent() == 1)
            sysid = hb.get_srcSystem()
            conn.target_system, conn.target_component = sysid, 1
            assert (hb.type, hb.autopilot, hb.custom_mode) == (MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                              int(Mode.MANUAL))
            assert hb.base_mode & ModeFlag.CUSTOM_MODE_ENABLED and not hb.base_mode & ModeFlag.SAFETY_ARMED

            def beat():
                conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4)

            def command(cmd, *params):
                beat()
                conn.mav.command_long_send(sysid, 1, cmd, 0, *(list(params) + [0.0] * (7 - len(params))))
                return inbox.wait("COMMAND_ACK", where=lambda m: m.command == cmd)

            def heartbeat_where(pred):
                return inbox.wait("HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == sysid and pred(m))

            ack = command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, float(ModeFlag.CUSTOM_MODE_ENABLED), float(Mode.GUIDED))
            assert ack.result == Result.ACCEPTED
            hb = heartbeat_where(lambda m: m.custom_mode == int(Mode.GUIDED))
            assert hb.base_mode & ModeFlag.GUIDED_ENABLED

            # SET_MODE (the message MAVProxy's "mode" sends) is answered by COMMAND_ACK with its message id
            beat()
            conn.mav.set_mode_send(sysid, int(ModeFlag.CUSTOM_MODE_ENABLED), int(Mode.STABILIZE))
            ack = inbox.wait("COMMAND_ACK", where=lambda m: m.command == mavutil.mavlink.MAVLINK_MSG_ID_SET_MODE)
            assert ack.result == Result.ACCEPTED
            hb = heartbeat_where(lambda m: m.custom_mode == int(Mode.STABILIZE))
            # ArduSub sets GUIDED_ENABLED in AUTO, GUIDED, CIRCLE and POSHOLD only; STABILIZE_ENABLED always
            assert not hb.base_mode & ModeFlag.GUIDED_ENABLED and hb.base_mode & ModeFlag.STABILIZE_ENABLED

            # a mode that is not built is refused, with a reason
            mark = len(inbox.messages)
            ack = command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, float(ModeFlag.CUSTOM_MODE_ENABLED), float(Mode.AUTO))
            assert ack.result != Result.ACCEPTED
            time.sleep(0.2)
            inbox.wait("HEARTBEAT")  # take in what came with the ACK
            reasons = [m.text for m in inbox.messages[mark:] if m.get_type() == "STATUSTEXT"]
            assert any("AUTO" in r.upper() for r in reasons), reasons

            command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, float(ModeFlag.CUSTOM_MODE_ENABLED), float(Mode.GUIDED))
            assert command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result == Result.ACCEPTED
            hb = heartbeat_where(lambda m: m.base_mode & ModeFlag.SAFETY_ARMED)
            assert hb.custom_mode == int(Mode.GUIDED)
            assert command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0).result == Result.ACCEPTED
            heartbeat_where(lambda m: not m.base_mode & ModeFlag.SAFETY_ARMED)

            assert command(31000).result == Result.UNSUPPORTED  # MAV_CMD_USER_1: not ours
            ack = command(mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE,
                          float(mavutil.mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
            assert ack.result == Result.ACCEPTED
            version = inbox.wait("AUTOPILOT_VERSION", since_start=True)
            assert version.capabilities & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2

            conn.mav.param_request_read_send(sysid, 1, b"FS_GCS_ENABLE", -1)
            pv = inbox.wait("PARAM_VALUE", where=lambda m: m.param_id == "FS_GCS_ENABLE")
            assert pv.param_count == len(PARAM_DEFS)
        finally:
            conn.close()


class SimProcess:
    """uuv-sim as a child process, its stdout read line by line with timeouts."""

    def __init__(self, tmp_path, *args: str) -> None:
        import subprocess
        import sys

        from tools.stack import REPO

        self.log_dir = tmp_path / "sim-run"
        env = {**os.environ, "PYTHONPATH": str(REPO), "MAVLINK20": "1"}
        self.proc = subprocess.Popen([sys.executable, "-m", "tools.sim", "--log-dir", str(self.log_dir), *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
        self.lines: list[str] = []

    def read_until(self, predicate, timeout_s: float) -> str:
        import select

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if ready:
                line = self.proc.stdout.readline()
                if not line:
                    break
                self.lines.append(line.rstrip("\n"))
                if predicate(self.lines[-1]):
                    return self.lines[-1]
        raise AssertionError(f"uuv-sim did not print the expected line within {timeout_s:g} s: {self.lines[-20:]}")

    def pids(self) -> dict[str, int]:
        import re

        line = next(ln for ln in self.lines if ln.startswith("uuv-sim: starting"))
        return {name: int(pid) for name, pid in re.findall(r"(uuv-plant|uuv-autopilot) \(pid (\d+)\)", line)}

    def finish(self, timeout_s: float = 15.0) -> tuple[int, str, str]:
        import subprocess

        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate(timeout=5.0)
            raise AssertionError(f"uuv-sim did not stop within {timeout_s:g} s") from None
        return self.proc.returncode, "\n".join(self.lines) + "\n" + out, err


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _wait_gone(pids, timeout_s: float = 5.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


def test_uuv_sim_serves_the_users_gcs_port_streams_status_and_stops_both_on_ctrl_c(tmp_path):
    import signal

    from tools.gcs_client import GcsClient
    from tools.stack import free_udp_port

    port = free_udp_port()
    sim = SimProcess(tmp_path, "--clock", "lockstep", "--gcs-port", str(port))  # uuv-sim's default bus
    pids = {}
    try:
        with GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
            sim.read_until(lambda ln: ln.startswith("uuv-sim: starting"), 30.0)
            pids = sim.pids()
            sim.read_until(lambda ln: "mavproxy.py --master=udpin:127.0.0.1:" in ln, 60.0)
            hb = gcs.wait_heartbeat(10.0)  # the user's port gets the vehicle, the launcher's monitor is elsewhere
            assert hb.type == MAV_TYPE_SUBMARINE
            status = [sim.read_until(lambda ln: ln.startswith("t="), 10.0) for _ in range(2)]
        assert all(" MANUAL disarmed " in s and "loop=" in s and "pos=" in s for s in status), status
        sim.proc.send_signal(signal.SIGINT)
        code, out, err = sim.finish()
    finally:
        if sim.proc.poll() is None:
            sim.proc.kill()
        for pid in pids.values():
            if _alive(pid):
                os.kill(pid, 9)
    assert code == 0, err
    assert f"uuv-autopilot (pid {pids['uuv-autopilot']}) stopped" in out
    assert f"uuv-plant (pid {pids['uuv-plant']}) stopped" in out
    assert not _wait_gone(pids.values())
    for name in ("truth.csv", "autopilot.tlog", "plant.stderr", "autopilot.stderr"):
        assert (sim.log_dir / name).exists(), name


def test_uuv_sim_says_which_process_died_and_stops_the_other(tmp_path):
    from tools.stack import free_udp_port

    sim = SimProcess(tmp_path, "--clock", "lockstep", "--gcs-port", str(free_udp_port()), "--bus", "udp_multicast")
    pids = {}
    try:
        sim.read_until(lambda ln: ln.startswith("uuv-sim: starting"), 30.0)
        pids = sim.pids()
        sim.read_until(lambda ln: ln.startswith("t="), 60.0)
        os.kill(pids["uuv-plant"], 9)
        code, out, err = sim.finish()
    finally:
        if sim.proc.poll() is None:
            sim.proc.kill()
        for pid in pids.values():
            if _alive(pid):
                os.kill(pid, 9)
    assert code == 1, (out, err)
    assert f"uuv-plant (pid {pids['uuv-plant']}) was killed by SIGKILL" in err, err
    assert "uuv-plant: vehicle bluerov2_heavy" in err  # its last stderr lines come with it
    assert not _wait_gone([pids["uuv-autopilot"]])


def test_uuv_sim_paper_scenario_reports_stack_and_offline_cycles_with_a_figure(tmp_path):
    import json

    from tools.stack import free_udp_port

    # lockstep held to real time (the default with a scenario, whose ground station streams on the vehicle's
    # clock): one 20 s cycle of the section-4 study, every target tick sent, whatever the machine's pauses
    sim = SimProcess(tmp_path, "--scenario", "paper", "--duration", "20", "--gcs-port", str(free_udp_port()),
                     "--bus", "udp_multicast", "--clock", "lockstep")
    pids = {}
    try:
        sim.read_until(lambda ln: ln.startswith("uuv-sim: starting"), 30.0)
        pids = sim.pids()
        code, out, err = sim.finish(timeout_s=150.0)
    finally:
        if sim.proc.poll() is None:
            sim.proc.kill()
        for pid in pids.values():
            if _alive(pid):
                os.kill(pid, 9)
    assert code == 0, (out[-3000:], err[-3000:])
    assert "paper study, stack vs offline" in out
    sent = re.search(r"paper: completed: (\d+) targets sent, (\d+) ticks skipped", out)
    assert sent is not None and int(sent.group(1)) >= 190 and int(sent.group(2)) <= 5, out[-3000:]
    doc = json.loads((sim.log_dir / "paper_metrics.json").read_text())
    stack, offline = doc["cycles"]["stack"], doc["cycles"]["offline"]
    assert len(stack) == len(offline) == 1
    # loose: a real-time run on a shared machine; offline, from theta^ = 0, cycle 1 is 0.55 m RMS
    assert 0.0 < stack[0]["rms_position_error_m"] < 0.5, stack
    assert 0.0 < stack[0]["max_attitude_error_deg"] < 45.0, stack
    assert (sim.log_dir / "paper_stack.png").stat().st_size > 10_000
    assert (sim.log_dir / "scenario-paper.csv").exists() and (sim.log_dir / "controller.csv").exists()
