"""uuv-sim and tools.stack without processes: bus choice, rates, flags, log tails, status line, the paper report's
alignment."""

from __future__ import annotations

import math
import signal
from pathlib import Path

import numpy as np
import pytest

from protocols.canbus import MULTICAST_GROUP
from protocols.errors import ConfigError
from tools import scenarios
from tools.scenarios import StartPose
from tools.sim import build_parser, config_from_args, default_log_dir, plant_fault_args, scenario_time_offset
from tools.stack import (
    BusChoice,
    ProcessExit,
    Stack,
    StackConfig,
    StackStatus,
    last_lines,
    last_truth_time_s,
)


def test_bus_choice_names_map_to_python_can_interface_and_channel():
    assert BusChoice.parse("vcan0") == BusChoice("socketcan", "vcan0")
    assert BusChoice.parse("can1") == BusChoice("socketcan", "can1")
    assert BusChoice.parse("socketcan:can0") == BusChoice("socketcan", "can0")
    assert BusChoice.parse("udp_multicast", port=45000) == BusChoice("udp_multicast", MULTICAST_GROUP, 45000)
    assert BusChoice.parse("socketcan:vcan0").flags() == ["--can-interface", "socketcan", "--can-channel", "vcan0"]


def test_udp_multicast_without_a_port_gets_a_free_one_of_its_own():
    a, b = BusChoice.parse("udp_multicast"), BusChoice.parse("udp_multicast")
    assert a.port is not None and b.port is not None and a.port != b.port
    assert a.flags()[-2:] == ["--can-port", str(a.port)]


def test_auto_bus_is_vcan0_when_present_else_dronecan_multicast_bus_zero(monkeypatch):
    import tools.stack as stack

    monkeypatch.setattr(stack, "vcan_present", lambda: False)
    assert BusChoice.parse("auto") == BusChoice("dronecan_mcast", "0")
    monkeypatch.setattr(stack, "vcan_present", lambda: True)
    assert BusChoice.parse("auto") == BusChoice("socketcan", "vcan0")


@pytest.mark.parametrize("text", ["", "bogus", "socketcan:"])
def test_bad_bus_names_say_what_is_accepted(text):
    with pytest.raises(ConfigError, match="auto, vcan0, udp_multicast|INTERFACE:CHANNEL"):
        BusChoice.parse(text)


def test_a_can_port_is_refused_for_socketcan():
    with pytest.raises(ConfigError, match="applies to udp_multicast and dronecan_mcast only, not to socketcan"):
        BusChoice.parse("vcan0", port=45000)


def test_dronecan_multicast_buses_are_named_by_number_and_keep_a_given_port():
    assert BusChoice.parse("dronecan_mcast:3", port=45000) == BusChoice("dronecan_mcast", "3", 45000)
    assert BusChoice.parse("dronecan_mcast").flags() == ["--can-interface", "dronecan_mcast", "--can-channel", "0"]
    with pytest.raises(ConfigError, match="bus number 0..255"):
        BusChoice.parse("dronecan_mcast:can0")


@pytest.mark.parametrize("rate, physics",
                         [(100.0, 400.0), (400.0, 400.0), (250.0, 500.0), (30.0, 420.0), (1000.0, 1000.0)])
def test_physics_rate_is_the_smallest_whole_multiple_of_the_control_rate_from_400_hz(tmp_path, rate, physics):
    config = StackConfig(log_dir=tmp_path, rate_hz=rate)
    assert config.physics_rate() == physics
    assert config.physics_rate() / rate == round(config.physics_rate() / rate)


def test_command_lines_share_ports_bus_clock_and_rate_and_keep_14550_for_the_user(tmp_path):
    stack = Stack(StackConfig(log_dir=tmp_path, clock="lockstep", rate_hz=50.0, bus=BusChoice.parse("udp_multicast"),
                              plant_args=("--can-drop", "0.2")))
    plant, ap = stack.plant_argv(1), stack.autopilot_argv()
    c = stack.config
    assert plant[plant.index("--sim-port") + 1] == ap[ap.index("--sim-port") + 1] == str(c.sim_port)
    assert plant[plant.index("--can-port") + 1] == ap[ap.index("--can-port") + 1] == str(c.bus.port)
    assert plant[plant.index("--odometry-rate") + 1] == ap[ap.index("--rate") + 1] == "50"
    assert plant[-2:] == ["--can-drop", "0.2"]
    links = [ap[i + 1] for i, a in enumerate(ap) if a == "--gcs"]
    assert links == ["udpout:127.0.0.1:14550", f"udpout:127.0.0.1:{c.monitor_port}"]
    assert c.monitor_port != 14550
    assert stack.plant_argv(2)[stack.plant_argv(2).index("--log") + 1].endswith("truth-2.csv")


def test_uuv_sim_passes_the_plant_faults_through():
    args = build_parser().parse_args(["--model-error", "0.3", "--fail-thruster", "3@20", "--fail-thruster", "t1@5",
                                      "--can-drop", "0.2", "--current", "0.1", "0", "0", "--plant-arg=--esc-timeout",
                                      "--plant-arg=2"])
    assert plant_fault_args(args) == ["--model-error", "0.3", "--can-drop", "0.2", "--fail-thruster", "3@20",
                                      "--fail-thruster", "t1@5", "--current", "0.1", "0", "0", "--esc-timeout", "2"]


def test_uuv_sim_defaults_work_on_a_fresh_machine(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = config_from_args(build_parser().parse_args([]))
    assert (config.vehicle, config.clock, config.rate_hz) == ("bluerov2_heavy", "realtime", 100.0)
    assert config.gcs_links == ("udpout:127.0.0.1:14550",)
    assert config.log_dir.parent == Path("runs")
    paper = config_from_args(build_parser().parse_args(["--scenario", "paper", "--duration", "40"]))
    assert paper.vehicle == "paper" and paper.duration_s is None  # the scenario's duration, not the plant's


def test_a_lockstep_scenario_is_held_to_real_time_unless_a_speed_is_given(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    parse = build_parser().parse_args
    assert config_from_args(parse(["--clock", "lockstep"])).max_speed is None
    assert config_from_args(parse(["--clock", "lockstep", "--scenario", "steps"])).max_speed == 1.0
    assert config_from_args(parse(["--clock", "lockstep", "--scenario", "steps", "--speed", "4"])).max_speed == 4.0
    assert config_from_args(parse(["--scenario", "steps"])).max_speed is None  # real time
    with pytest.raises(ConfigError, match="--speed applies to --clock lockstep only"):
        config_from_args(parse(["--speed", "2"]))
    with pytest.raises(ConfigError, match="--speed -1: expected a finite factor > 0"):
        config_from_args(parse(["--speed", "-1", "--clock", "lockstep"]))
    stack = Stack(StackConfig(log_dir=tmp_path, clock="lockstep", bus=BusChoice.parse("udp_multicast"), max_speed=2.5))
    plant = stack.plant_argv(1)
    assert plant[plant.index("--max-speed") + 1] == "2.5"


@pytest.mark.parametrize("clock, speed, says", [("realtime", 2.0, "lockstep clock only"),
                                                ("lockstep", 0.0, "finite factor > 0"),
                                                ("lockstep", math.inf, "finite factor > 0")])
def test_stack_config_refuses_a_speed_limit_it_cannot_keep(tmp_path, clock, speed, says):
    with pytest.raises(ConfigError, match=says):
        StackConfig(log_dir=tmp_path, clock=clock, max_speed=speed)


def test_a_missing_socketcan_interface_is_named_before_anything_starts(monkeypatch):
    import tools.sim as sim

    monkeypatch.setattr(sim, "vcan_present", lambda channel: False)
    with pytest.raises(ConfigError, match="no CAN interface vcan0.*vcan_setup.sh"):
        config_from_args(build_parser().parse_args(["--bus", "vcan0"]))


def test_default_log_dirs_never_collide(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    first = default_log_dir()
    first.mkdir(parents=True)
    second = default_log_dir()
    assert second != first and second.parent == first.parent


def test_last_truth_time_skips_a_row_cut_short(tmp_path):
    path = tmp_path / "truth.csv"
    assert last_truth_time_s(path) is None
    path.write_text("# format: uuv-plant truth log 1\ntime_s,x_m\n")
    assert last_truth_time_s(path) is None
    path.write_text("# format: uuv-plant truth log 1\ntime_s,x_m\n0.0,1\n0.01,1\n0.02,1\n0.0")
    assert last_truth_time_s(path) == 0.02


def test_last_lines_leave_out_the_autopilot_status_lines(tmp_path):
    path = tmp_path / "autopilot.stderr"
    path.write_text("a\nuuv-autopilot status mode=MANUAL\nb\n\nc\nuuv-autopilot status mode=GUIDED\n")
    assert last_lines(path, 2) == ("b", "c")
    assert last_lines(tmp_path / "missing") == ()


def test_process_exit_says_how_it_ended():
    killed = ProcessExit("uuv-plant", 12, -int(signal.SIGKILL), ("last words",))
    assert killed.describe() == "uuv-plant (pid 12) was killed by SIGKILL; last stderr lines:\n    last words"
    assert ProcessExit("uuv-autopilot", 13, 2, ()).describe() == "uuv-autopilot (pid 13) exited with code 2"


def test_status_line_shows_what_is_known_and_dashes_for_the_rest():
    empty = StackStatus(1.0, None, None, None, None, False, None, None, None, None, None)
    assert empty.line() == ("t=-s (-x) - disarmed UNHEALTHY pos=- m rpy=- deg trk=- m att=- deg loop=- Hz")
    full = StackStatus(5.0, 61.25, 12.5, "GUIDED", True, True, (1.0, 2.0, 3.0), (180.0, 0.0, 90.0), 0.012, 1.5, 99.6)
    assert full.line() == ("t=61.2s (12.5x) GUIDED ARMED pos=1.00,2.00,3.00 m rpy=180,0,90 deg trk=0.012 m "
                           "att=1.5 deg loop=100 Hz")


class _FakeLog:
    def __init__(self, columns: dict[str, np.ndarray]) -> None:
        self.columns = columns
        self.names = tuple(columns)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]


def test_the_paper_report_finds_where_scenario_time_zero_is_in_the_controller_log():
    scenario = scenarios.build("paper", None, 40.0)
    start = StartPose((0.5, -1.0, 3.0), 0.0)
    offset = 37.3  # the controller log's clock at scenario time 0 (approach to the start pose before it)
    t = np.arange(0.0, 80.0, 0.01)
    ref = np.array([start.apply(scenario.sample(max(0.0, x - offset))).position_m for x in t])
    ref[t < offset] = start.position_ned_m
    log = _FakeLog({"time_s": t, "ref_n_m": ref[:, 0], "ref_e_m": ref[:, 1], "ref_d_m": ref[:, 2],
                    "armed": np.ones(len(t))})
    found = scenario_time_offset(log, scenario, start)
    # the log samples the 10 Hz held setpoints at 100 Hz: a crossing is found within one stream period
    assert math.isclose(found, offset, abs_tol=1.0 / scenario.rate_hz + 0.01)
