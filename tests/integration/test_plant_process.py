"""uuv-plant as a process: lockstep repeatability, stall safety, ESC timeout, SIGTERM, bad inputs.

Every test starts the plant with hard timeouts and stops it in ``finally``. The
CAN bus is udp_multicast on the interface-local group with a port of the test's
own, so tests running side by side never share a bus.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time

import numpy as np
import pytest
from fake_autopilot import REPO, FakeAutopilot, can_port, plant_command, start_plant, stop

from sitl.truth_log import read_truth_log
from tools.stack import free_udp_port

pytestmark = pytest.mark.slow


def bus_args(port: int) -> list[str]:
    return ["--can-interface", "udp_multicast", "--can-port", str(port)]


def run_lockstep(tmp_path, name: str, *extra: str, duration_s: float = 2.0, duplicate_first: bool = False) -> bytes:
    """One lockstep run to duration_s answered by the fake autopilot; the log without its command line."""
    sim, can = free_udp_port(), can_port()
    path = tmp_path / f"{name}.csv"
    ap = FakeAutopilot(sim, can)
    ap.duplicate_first = duplicate_first
    proc = start_plant("--clock", "lockstep", "--sim-port", str(sim), *bus_args(can), "--log", str(path),
                       "--duration", str(duration_s), *extra)
    try:
        ap.run_until(duration_s, proc, wall_timeout_s=60.0)
        proc.wait(timeout=20)
        assert proc.returncode == 0, stop(proc)[1]
    finally:
        stop(proc)
        ap.close()
    text = path.read_bytes()
    return b"\n".join(line for line in text.split(b"\n") if not line.startswith(b"# command:"))


def test_lockstep_run_repeated_with_the_same_seed_gives_an_identical_log(tmp_path):
    faults = ("--seed", "11", "--model-error", "0.3", "--state-noise", "0.01", "--can-drop", "0.1",
              "--current", "0.1", "0.05", "0.0", "--initial-depth", "1.0")
    a = run_lockstep(tmp_path, "a", *faults)
    b = run_lockstep(tmp_path, "b", *faults)
    assert a == b
    log = read_truth_log(tmp_path / "a.csv")
    assert log.time_s[-1] == pytest.approx(2.0) and len(log.time_s) == 201
    assert np.all(np.diff(log.time_s) > 0.0)
    # the run was driven: commands arrived and moved the vehicle
    assert log.rawcommands[-1] == 200 and np.abs(log.thrust_n).max() > 1.0
    other = run_lockstep(tmp_path, "c", *("--seed", "12") + faults[2:])
    assert other != a


def test_a_duplicate_first_answer_does_not_shift_the_lockstep_pairing(tmp_path):
    run_lockstep(tmp_path, "single", "--initial-depth", "1.0")
    run_lockstep(tmp_path, "double", "--initial-depth", "1.0", duplicate_first=True)
    single, double = read_truth_log(tmp_path / "single.csv"), read_truth_log(tmp_path / "double.csv")
    assert np.array_equal(double.rawcommands[1:], single.rawcommands[1:] + 1)
    for field in ("time_s", "position_ned_m", "q", "velocity_body_ms", "thrust_n", "commands"):
        assert np.array_equal(getattr(double, field), getattr(single, field)), field


def test_a_speed_limit_slows_lockstep_down_and_changes_nothing_in_the_run(tmp_path):
    t0 = time.monotonic()
    paced = run_lockstep(tmp_path, "paced", "--initial-depth", "1.0", "--max-speed", "2", duration_s=4.0)
    wall_s = time.monotonic() - t0
    free = run_lockstep(tmp_path, "free", "--initial-depth", "1.0", duration_s=4.0)
    assert paced == free
    assert wall_s >= 0.95 * 4.0 / 2  # 4 s simulated at no more than 2x real time (unpaced: well under 1 s)


def test_silent_autopilot_in_lockstep_is_reported_and_thrust_goes_to_zero_until_it_resumes(tmp_path):
    sim, can = free_udp_port(), can_port()
    path = tmp_path / "stall.csv"
    ap = FakeAutopilot(sim, can, surge=0.5)
    proc = start_plant("--clock", "lockstep", "--sim-port", str(sim), *bus_args(can), "--log", str(path),
                       "--initial-depth", "2.0", "--esc-timeout", "0.3")
    try:
        ap.run_until(1.0, proc, wall_timeout_s=30.0)
        ap.silent = True
        t_silent = time.monotonic()
        while time.monotonic() - t_silent < 2.0:  # 0.3 s to notice, then ~1.7 s of real time at zero thrust
            ap.answer_one(timeout_s=0.2)
        ap.silent = False
        last = ap.run_until(ap.states[-1].time_s + 0.5, proc, wall_timeout_s=30.0)
        assert last is not None
    finally:
        _, err = stop(proc)
        ap.close()
    assert proc.returncode == 0
    assert "no RawCommand answered ODOMETRY" in err and "back to lockstep" in err
    log = read_truth_log(path)
    stalled = np.flatnonzero(log.stalled)
    assert len(stalled) > 50  # real time went on for over half a second of sim time
    assert np.all(log.commands[stalled] == 0.0)
    # the rotor lag (T200: 0.1 s order) has brought thrust to rest by the end of the stall
    assert np.abs(log.thrust_n[stalled[-1]]).max() < 0.05 * np.abs(log.thrust_n[stalled[0] - 1]).max()
    after = np.flatnonzero(~log.stalled & (np.arange(len(log.stalled)) > stalled[-1]))
    assert len(after) > 10 and np.abs(log.commands[after[-1]]).max() > 0.0


def test_esc_command_timeout_brings_thrust_to_zero_in_real_time(tmp_path):
    sim, can = free_udp_port(), can_port()
    path = tmp_path / "timeout.csv"
    ap = FakeAutopilot(sim, can, surge=0.6)
    proc = start_plant("--clock", "realtime", "--sim-port", str(sim), *bus_args(can), "--log", str(path),
                       "--initial-depth", "2.0", "--esc-timeout", "0.5")
    try:
        ap.run_until(1.0, proc, wall_timeout_s=30.0)
        ap.silent = True
        t_last = ap.states[-1].time_s
        ap.run_until(t_last + 2.0, proc, wall_timeout_s=30.0)
    finally:
        stop(proc)
        ap.close()
    log = read_truth_log(path)
    before = log.time_s < t_last - 0.1
    assert np.abs(log.thrust_n[before]).max() > 1.0
    late = log.time_s > t_last + 0.5 + 0.5  # timeout plus five rotor time constants
    assert late.sum() > 20
    assert np.all(log.commands[late] == 0.0)
    assert np.abs(log.thrust_n[late]).max() < 0.01 * np.abs(log.thrust_n[before]).max()


def test_sigterm_stops_the_plant_within_a_second_and_flushes_the_log(tmp_path):
    sim, can = free_udp_port(), can_port()
    path = tmp_path / "term.csv"
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", sim))
    rx.settimeout(15.0)
    proc = start_plant("--clock", "realtime", "--sim-port", str(sim), *bus_args(can), "--log", str(path))
    try:
        rx.recvfrom(4096)  # it is up and simulating
        time.sleep(0.5)
        t0 = time.monotonic()
        proc.terminate()
        proc.wait(timeout=5.0)
        elapsed = time.monotonic() - t0
    finally:
        _, err = stop(proc)
        rx.close()
    assert elapsed < 1.0, err
    assert proc.returncode == 0, err
    log = read_truth_log(path)
    assert log.time_s[-1] > 0.3 and "stopped at t" in err


@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
def test_lockstep_waiting_for_the_autopilot_still_stops_promptly(signal_name):
    import signal as sig

    sim, can = free_udp_port(), can_port()
    proc = start_plant("--clock", "lockstep", "--sim-port", str(sim), *bus_args(can))
    try:
        time.sleep(1.5)
        t0 = time.monotonic()
        proc.send_signal(getattr(sig, signal_name))
        proc.wait(timeout=5.0)
        elapsed = time.monotonic() - t0
    finally:
        stop(proc)
    assert elapsed < 1.0 and proc.returncode == 0


def run_to_exit(*args: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(plant_command(*args), cwd=REPO, capture_output=True, text=True, timeout=timeout_s,
                          env={**os.environ, "PYTHONPATH": REPO})


def test_bad_vehicle_file_gives_one_clear_error_line_and_a_nonzero_exit(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nname = 'x'\n[mass\n")
    result = run_to_exit("--vehicle", str(bad), *bus_args(can_port()))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uuv-plant: error:") and "bad.toml" in lines[0]
    missing = run_to_exit("--vehicle", str(tmp_path / "nope.toml"), *bus_args(can_port()))
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1


def test_sim_link_port_in_use_gives_one_clear_error_line_and_a_nonzero_exit():
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", 0))
    try:
        port = holder.getsockname()[1]
        result = run_to_exit("--sim-bind", f"127.0.0.1:{port}", *bus_args(can_port()))
    finally:
        holder.close()
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "another process uses that port" in lines[0]


@pytest.mark.parametrize(
    "args, message",
    [
        (("--physics-rate", "400", "--odometry-rate", "150"), "whole multiple"),
        (("--fail-thruster", "9@1"), "thrusters 0..7"),
        (("--sim-target", "192.0.2.1:14560"), "not an address of this host"),
        (("--state-noise", "0.1", "0.2"), "1 or 4 values"),
        (("--max-speed", "2"), "applies to --clock lockstep only"),
    ],
)
def test_bad_settings_give_one_clear_error_line(args, message):
    result = run_to_exit(*args, *bus_args(can_port()))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr


def test_esc_status_reports_rpm_and_current_of_the_thruster_model(tmp_path):
    from uuv_autopilot.vehicles import load_vehicle

    sim, can = free_udp_port(), can_port()
    path = tmp_path / "status.csv"
    ap = FakeAutopilot(sim, can, surge=0.4)
    proc = start_plant("--clock", "lockstep", "--sim-port", str(sim), *bus_args(can), "--log", str(path),
                       "--initial-depth", "2.0", "--duration", "4")
    try:
        ap.run_until(4.0, proc, wall_timeout_s=60.0)
        proc.wait(timeout=20)
    finally:
        stop(proc)
        ap.close()
    log = read_truth_log(path)
    thrusters = load_vehicle("bluerov2_heavy").thrusters
    assert sorted(ap.esc_status) == [t.esc_index for t in thrusters]
    for i, t in enumerate(thrusters):
        status = ap.esc_status[t.esc_index]
        thrust = log.thrust_n[-1, i]  # steady by now: surge constant, depth held
        assert status.rpm == pytest.approx(t.rpm_from_thrust(thrust), rel=0.03, abs=30)
        assert status.current_a == pytest.approx(t.current_a_from_thrust(thrust), rel=0.03, abs=0.05)
        assert 0.0 < status.voltage_v <= t.supply_voltage_v
    assert abs(ap.esc_status[0].rpm) > 500


def test_fault_and_start_flags_reach_the_plant(tmp_path):
    sim, can = free_udp_port(), can_port()
    ap = FakeAutopilot(sim, can, depth_m=6.0, surge=0.3)
    proc = start_plant("--clock", "lockstep", "--sim-port", str(sim), *bus_args(can), "--log-dir", str(tmp_path),
                       "--initial-pose", "1", "2", "3", "0", "0", "90", "--floor-depth", "4.0",
                       "--fail-thruster", "t2_front_left_horizontal@1.0", "--duration", "3")
    try:
        first = ap.answer_one(timeout_s=15.0)
        ap.run_until(3.0, proc, wall_timeout_s=60.0)
        proc.wait(timeout=20)
    finally:
        stop(proc)
        ap.close()
    assert first.position_ned_m == pytest.approx((1.0, 2.0, 3.0))
    assert first.q == pytest.approx((2**-0.5, 0.0, 0.0, 2**-0.5), abs=1e-6)
    (path,) = tmp_path.glob("plant-*.csv")
    log = read_truth_log(path)
    after = log.time_s > 1.0
    assert np.all(log.thrust_n[after, 1] == 0.0) and np.abs(log.thrust_n[after, 0]).max() > 1.0
    assert np.abs(log.thrust_n[~after, 1]).max() > 1.0
    # the autopilot drives it down to 6 m; the floor at 4 m stops the hull bottom there
    bottom = 4.0 - 0.5 * 0.254
    assert log.position_ned_m[:, 2].max() == pytest.approx(bottom, abs=1e-12)
