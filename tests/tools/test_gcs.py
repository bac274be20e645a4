"""The uuv-gcs command line (what it prints, its exit codes) against a fake vehicle on real UDP sockets (the
autopilot's GcsLink, parameter protocol and telemetry encoders around toy kinematics), the real autopilot and
stack, and the no-vehicle error path."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import time

import pytest
from fake_vehicle import FakeVehicle

from protocols.ardusub import FORCE_ARM_MAGIC, AttMask, Cmd, Frame, Mode, ModeFlag, Severity
from tools.gcs import main
from tools.gcs_client import GcsClient
from tools.stack import free_udp_port as free_port

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture
def port() -> int:
    return free_port()


def connect(port: int) -> list[str]:
    return ["--connect", f"udpin:127.0.0.1:{port}", "--wait", "3"]


def test_no_vehicle_exits_3_within_the_wait_with_the_fix_in_the_message(port, capsys):
    start = time.monotonic()
    code = main(["--connect", f"udpin:127.0.0.1:{port}", "--wait", "0.5", "arm"])
    elapsed = time.monotonic() - start
    assert code == 3
    assert 0.45 <= elapsed < 2.0
    err = capsys.readouterr().err
    assert (f"no vehicle heartbeat on udpin:127.0.0.1:{port} within 0.5 s: "
            "is uuv-autopilot running and sending there?") in err


def test_console_script_process_exits_3_without_a_vehicle(port):
    proc = subprocess.run([sys.executable, "-m", "tools.gcs", "--connect", f"udpin:127.0.0.1:{port}", "--wait", "0.3",
                           "param", "get", "UUV_C"], cwd=REPO, capture_output=True, text=True, timeout=20,
                          env={**os.environ, "PYTHONPATH": REPO})
    assert proc.returncode == 3
    assert "no vehicle heartbeat" in proc.stderr


def test_bad_connect_string_and_unknown_mode_are_usage_errors(port):
    with pytest.raises(SystemExit) as ex:
        main(["--connect", "tcp:127.0.0.1:5760", "arm"])
    assert ex.value.code == 2
    with pytest.raises(SystemExit) as ex:
        main(connect(port) + ["mode", "LOITER"])
    assert ex.value.code == 2


def test_arm_refused_prints_result_name_and_statustext_reason_and_exits_1(port, capsys):
    with FakeVehicle(port, refuse_arm="PreArm: sim-link state stale") as fake:
        code = main(connect(port) + ["arm"])
        assert not fake.state.armed
    out = capsys.readouterr().out
    assert code == 1
    assert "MAV_CMD_COMPONENT_ARM_DISARM -> DENIED" in out
    assert "STATUSTEXT CRITICAL: PreArm: sim-link state stale" in out


def test_force_arm_sends_the_magic_and_disarm_force_too(port, capsys):
    with FakeVehicle(port, refuse_arm="PreArm: ESC 2 silent") as fake:
        assert main(connect(port) + ["arm", "--force"]) == 0
        assert fake.state.armed
        assert main(connect(port) + ["disarm", "--force"]) == 0
        assert not fake.state.armed
        params = [c.params for c in fake.state.commands if c.command == Cmd.COMPONENT_ARM_DISARM]
    assert params[0][:2] == (1.0, float(FORCE_ARM_MAGIC)) and params[-1][:2] == (0.0, float(FORCE_ARM_MAGIC))
    out = capsys.readouterr().out
    assert "-> ACCEPTED" in out and "heartbeat: armed" in out and "heartbeat: disarmed" in out


def test_mode_sends_do_set_mode_with_the_ardusub_number_and_waits_for_the_heartbeat(port, capsys):
    with FakeVehicle(port) as fake:
        assert main(connect(port) + ["mode", "guided"]) == 0
        assert fake.state.mode is Mode.GUIDED
        cmd = [c for c in fake.state.commands if c.command == Cmd.DO_SET_MODE][-1]
    assert cmd.params[:2] == (float(ModeFlag.CUSTOM_MODE_ENABLED), 4.0)
    assert "heartbeat: mode GUIDED" in capsys.readouterr().out


def test_param_get_and_set_echo_and_refusal_with_reason(port, capsys):
    with FakeVehicle(port) as fake:
        assert main(connect(port) + ["param", "get", "UUV_C"]) == 0
        assert main(connect(port) + ["param", "set", "UUV_C", "2.5"]) == 0
        assert fake.store.get("UUV_C") == 2.5
        assert main(connect(port) + ["param", "set", "FS_GCS_ENABLE", "3"]) == 0
        assert main(connect(port) + ["param", "set", "UUV_C", "500"]) == 1
        assert fake.store.get("UUV_C") == 2.5
        start = time.monotonic()
        assert main(connect(port) + ["--retries", "1", "--reply-timeout", "0.3", "param", "get", "NO_SUCH_PARAM"]) == 1
        assert time.monotonic() - start < 2.0
    captured = capsys.readouterr()
    assert "UUV_C 1\n" in captured.out and "UUV_C 2.5" in captured.out and "FS_GCS_ENABLE 3" in captured.out
    assert "refused: UUV_C is still 2.5 (asked 500)" in captured.err
    assert "no PARAM_VALUE for NO_SUCH_PARAM" in captured.err


def test_goto_streams_local_ned_on_vehicle_time_until_reached(port, capsys):
    with FakeVehicle(port, speed=4.0, max_speed_ms=1.0) as fake:
        assert main(connect(port) + ["arm"]) == 0
        code = main(connect(port) + ["goto", "3", "0", "2", "--guided", "--rate", "4", "--tolerance", "0.2"])
        targets = [(t, m) for t, m in fake.state.position_targets]
        final = fake.state.position
    assert code == 0
    assert math.dist(final, (3.0, 0.0, 2.0)) <= 0.25
    assert all(m.frame == Frame.LOCAL_NED and tuple(m.position) == (3.0, 0.0, 2.0) for _, m in targets)
    # ~3.6 s of vehicle time at 4 Hz of vehicle time (16 Hz of wall time would give ~4x as many)
    span = targets[-1][0] - targets[0][0]
    assert len(targets) <= 4.0 * span + 3
    out = capsys.readouterr().out
    # where the vehicle is (within the tolerance of the target), and the target beside it
    at = re.search(r"reached: the vehicle is at NED +(\S+) +(\S+) +(\S+) m, (\S+) m from the target NED "
                   r"   3.00    0.00    2.00 m", out)
    assert at, out
    position, distance = tuple(float(v) for v in at.groups()[:3]), float(at.group(4))
    assert distance <= 0.2 and math.dist(position, (3.0, 0.0, 2.0)) == pytest.approx(distance, abs=0.01)


def test_goto_refuses_outside_guided_and_when_disarmed(port, capsys):
    with FakeVehicle(port):
        assert main(connect(port) + ["goto", "1", "0", "2"]) == 1
        assert main(connect(port) + ["mode", "GUIDED"]) == 0
        assert main(connect(port) + ["goto", "1", "0", "2"]) == 1
    err = capsys.readouterr().err
    assert "targets are obeyed in GUIDED only" in err and "run `uuv-gcs arm` first" in err


def test_a_rejected_target_fails_at_once_with_the_vehicles_reason(port, capsys):
    with FakeVehicle(port, speed=1.0) as fake:
        assert main(connect(port) + ["arm"]) == 0
        start = time.monotonic()
        code = main(connect(port) + ["goto", "0", "0", "-3", "--guided", "--timeout", "60"])
        took = time.monotonic() - start
        sent = len(fake.state.position_targets)
    assert code == 1
    # at once: a heartbeat wait, the mode change and a stream period or two, not the 60 s timeout
    assert took < 10.0 and sent <= 4, (took, sent)
    assert "stopped: Target refused: depth -3.0 m above surface 0.0" in capsys.readouterr().err


def test_goto_stops_when_a_failsafe_disarms_the_vehicle_and_says_which(port, capsys):
    with FakeVehicle(port, speed=4.0, max_speed_ms=0.5, failsafe_at=(8.0, "MYGCS 255 heartbeat lost")):
        assert main(connect(port) + ["arm"]) == 0
        code = main(connect(port) + ["goto", "9", "0", "2", "--guided"])
        again = main(connect(port) + ["goto", "9", "0", "2"])
    assert code == 1 and again == 1
    err = capsys.readouterr().err
    assert "stopped: the vehicle disarmed: Disarmed by failsafe: MYGCS 255 heartbeat lost" in err
    # the next command finds it disarmed and asks the vehicle why (it was not listening when it happened)
    assert ("error: the vehicle is disarmed (Disarmed by failsafe: MYGCS 255 heartbeat lost (0 s ago)) and would not "
            "move: run `uuv-gcs arm` first (`uuv-gcs session start` keeps the GCS heartbeat alive between commands)"
            in err)


def test_attitude_upside_down_quaternion_is_streamed_until_reached_then_held(port, capsys):
    with FakeVehicle(port, speed=4.0, max_rate_rads=1.5) as fake:
        assert main(connect(port) + ["arm"]) == 0
        code = main(connect(port) + ["attitude", "--quat", "0", "1", "0", "0", "--guided", "--hold", "1"])
        sent = [m for _, m in fake.state.attitude_targets]
        q = fake.state.q
    assert code == 0
    assert abs(q[1]) > 0.99  # upside down about x
    assert all(tuple(m.q) == (0.0, 1.0, 0.0, 0.0) for m in sent)
    rate_mask = AttMask.BODY_ROLL_RATE_IGNORE | AttMask.BODY_PITCH_RATE_IGNORE | AttMask.BODY_YAW_RATE_IGNORE
    assert all(m.type_mask == int(AttMask.THROTTLE_IGNORE | rate_mask) for m in sent)
    # the time to reach it, then the hold apart (the hold is 1 s of vehicle time)
    done = re.search(r"attitude within 5 deg after (\S+) s, then held (\S+) s", capsys.readouterr().out)
    assert done and float(done.group(2)) == pytest.approx(1.0, abs=0.3) and float(done.group(1)) > 1.5


def test_attitude_from_euler_degrees_with_rate_feed_forward(port):
    with FakeVehicle(port, speed=4.0) as fake:
        with GcsClient(f"udpin:127.0.0.1:{port}") as gcs:
            gcs.wait_heartbeat(3.0)
            assert gcs.arm().accepted and gcs.set_mode(Mode.GUIDED).accepted
        assert main(connect(port) + ["attitude", "0", "0", "90", "--rates", "0", "0", "10", "--timeout", "10"]) == 0
        m = fake.state.attitude_targets[-1][1]
    assert tuple(m.q) == pytest.approx((math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)), abs=1e-6)
    assert m.type_mask == int(AttMask.THROTTLE_IGNORE)
    assert m.body_rates[2] == pytest.approx(math.radians(10.0))


def test_attitude_needs_angles_or_quat_not_both(port):
    with FakeVehicle(port):
        assert main(connect(port) + ["attitude", "10", "0"]) == 2
        assert main(connect(port) + ["attitude", "0", "0", "0", "--quat", "1", "0", "0", "0"]) == 2


def test_watch_prints_the_requested_number_of_lines_and_statustexts(port, capsys):
    with FakeVehicle(port) as fake:
        fake._text(Severity.WARNING, "hello from the fake")
        assert main(connect(port) + ["watch", "--count", "3", "--interval", "0.2"]) == 0
    out = capsys.readouterr().out.splitlines()
    lines = [line for line in out if line.startswith("t ")]
    assert len(lines) == 3 and all("MANUAL" in line and "disarmed" in line and "NED" in line for line in lines)


# -- against the real uuv-autopilot process -----------------------------------------------------------------


@pytest.mark.slow
def test_real_autopilot_alone_answers_params_and_refuses_arm_with_its_prearm_reason(tmp_path, capsys):
    port, sim_port = free_port(), free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "uuv_autopilot.main", "--gcs", f"udpout:127.0.0.1:{port}", "--sim-port", str(sim_port),
         "--clock", "lockstep", "--params", str(tmp_path / "params.parm"), "--can-interface", "virtual",
         "--can-channel", f"gcs-test-{port}"],
        cwd=REPO, env={**os.environ, "PYTHONPATH": REPO}, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        c = ["--connect", f"udpin:127.0.0.1:{port}", "--wait", "15"]
        assert main(c + ["param", "get", "UUV_C"]) == 0
        assert main(c + ["param", "set", "UUV_C", "99"]) == 1
        assert main(c + ["arm"]) == 1
        assert main(c + ["mode", "MANUAL"]) == 0
    finally:
        proc.terminate()
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
    captured = capsys.readouterr()
    assert "vehicle 1/1: MANUAL, disarmed" in captured.out
    # the vehicle's own default (uuv_autopilot.settings: the Heavy's attitude gain), shown as a person reads it
    assert "UUV_C 3.2\n" in captured.out
    assert "refused: UUV_C is still 3.2 (asked 99): UUV_C 99 outside 0.01..20" in captured.err
    assert "MAV_CMD_COMPONENT_ARM_DISARM -> FAILED" in captured.out and "STATUSTEXT CRITICAL: PreArm:" in captured.out


@pytest.mark.slow
def test_real_stack_in_lockstep_arms_and_enters_guided(tmp_path, capsys):
    from tools.stack import Stack, StackConfig

    port = free_port()
    stack = Stack(StackConfig(log_dir=tmp_path / "stack", clock="lockstep", gcs_links=(f"udpout:127.0.0.1:{port}",)))
    try:
        stack.start()
        stack.wait_healthy(60.0)
        c = ["--connect", f"udpin:127.0.0.1:{port}", "--wait", "10"]
        assert main(c + ["param", "get", "FS_GCS_ENABLE"]) == 0
        assert main(c + ["arm"]) == 0
        assert main(c + ["mode", "GUIDED"]) == 0
        assert main(c + ["disarm"]) == 0
    finally:
        stack.stop()
    out = capsys.readouterr().out
    assert "FS_GCS_ENABLE 2" in out
    assert "MAV_CMD_COMPONENT_ARM_DISARM -> ACCEPTED" in out and "heartbeat: armed" in out
    assert "MAV_CMD_DO_SET_MODE -> ACCEPTED" in out and "heartbeat: mode GUIDED" in out
    assert "heartbeat: disarmed" in out


def test_run_lists_scenarios_without_a_vehicle_and_flies_one_from_the_command_line(port, tmp_path, capsys):
    with pytest.raises(SystemExit) as ex:
        main(["run", "--list"])
    assert ex.value.code == 0
    listing = capsys.readouterr().out
    assert all(name in listing for name in ("paper:", "steps:", "roll180:", "lawnmower:"))
    assert "sets on the vehicle first" in listing
    csv_path = tmp_path / "steps.csv"
    with FakeVehicle(port, speed=4.0, follow_feed_forward=True):
        assert main(connect(port) + ["run", "steps", "--option", "step_m=0.5"]
                    + ["--option", "hold_s=0.5", "--csv", str(csv_path)]) == 0
        assert main(connect(port) + ["run", "steps", "--option", "speed=2"]) == 2
    captured = capsys.readouterr()
    assert "steps: completed: " in captured.out and f"log: {csv_path}" in captured.out
    assert "option 'speed=2' is not KEY=VALUE" in captured.err
    assert csv_path.exists()


def test_signed_vehicle_obeys_a_signed_ground_station_and_the_unsigned_one_is_told_why(port, tmp_path, capsys):
    key = bytes(range(32))
    key_file = tmp_path / "key"
    key_file.write_text(key.hex() + "\n")
    with FakeVehicle(port, signing_key=key) as fake:
        assert main(connect(port) + ["--signing-key", str(key_file), "arm"]) == 0
        assert fake.state.armed
        assert main(connect(port) + ["--retries", "0", "--reply-timeout", "0.3", "disarm"]) == 3
        assert fake.state.armed
    err = capsys.readouterr().err
    assert "its packets are signed: it ignores unsigned commands; give its key with --signing-key" in err
