"""uuv-sim's options a new user meets first: --out, --vehicle checked before anything starts, the log rate, size
and cap, and what the status line and the banner say."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from protocols.errors import ConfigError
from tools.sim import banner, build_parser, config_from_args
from tools.stack import AUTOPILOT_LOG_SHARE, BusChoice, Stack, StackConfig, StackStatus

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def parse(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return lambda *argv: config_from_args(build_parser().parse_args(list(argv)))


def test_out_adds_an_autopilot_output_per_flag_as_ardupilot_sitl(parse):
    config = parse("--out", "udp:127.0.0.1:14551", "--out", "udpin:0.0.0.0:14552")
    assert config.gcs_links == ("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14551", "udpin:0.0.0.0:14552")
    assert parse("--out", "udpout:127.0.0.1:14551").gcs_links[1] == "udpout:127.0.0.1:14551"


@pytest.mark.parametrize("argv, says", [
    (("--out", "tcp:127.0.0.1:5760"), "--out tcp:127.0.0.1:5760: expected udp:HOST:PORT"),
    (("--out", "udp:localhost:14551"), "--out udp:localhost:14551: expected udp:HOST:PORT"),
    (("--out", "udp:127.0.0.1:1", "--out", "udp:127.0.0.1:2", "--out", "udp:127.0.0.1:3"), "3 --out given; at most 2"),
    (("--scenario", "steps", "--out", "udp:127.0.0.1:1", "--out", "udp:127.0.0.1:2"),
     "2 --out given; at most 1 with --scenario"),
])
def test_bad_outputs_are_refused_before_anything_starts(parse, argv, says):
    with pytest.raises(ConfigError, match=says.replace("(", r"\(")):
        parse(*argv)


def test_the_banner_lists_every_output_and_the_session_walkthrough(tmp_path):
    stack = Stack(StackConfig(log_dir=tmp_path, bus=BusChoice.parse("udp_multicast"), log_rate_hz=10.0,
                              gcs_links=("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14551")))
    text = banner(stack, 14550, ("udpout:127.0.0.1:14551",))
    assert "The autopilot sends MAVLink to UDP 127.0.0.1:14550, 127.0.0.1:14551;" in text
    assert "uuv-gcs session start" in text and "uuv-gcs mode GUIDED; uuv-gcs arm; uuv-gcs goto 2 0 3" in text
    assert "controller and truth logs 10 rows/s" in text
    other = banner(stack, 14600)
    assert "uuv-gcs --connect udpin:127.0.0.1:14600 arm" in other  # every command of the line names the port


@pytest.mark.parametrize("scenario", [(), ("--scenario", "robustness")])
def test_an_unknown_vehicle_is_one_line_naming_the_shipped_ones_and_nothing_starts(tmp_path, scenario):
    run = subprocess.run([sys.executable, "-m", "tools.sim", "--vehicle", "foo", "--log-dir", str(tmp_path / "r"),
                          *scenario], cwd=REPO, capture_output=True, text=True, timeout=60,
                         env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == [
        "uuv-sim: error: unknown vehicle 'foo'; expected one of the shipped vehicles bluerov2_heavy, paper or a "
        "path to a .toml file"]
    assert not (tmp_path / "r").exists()  # not even the log folder


@pytest.mark.parametrize("program", ["tools.sim", "uuv_autopilot.main", "sitl.main"])
def test_help_lists_the_vehicles_and_an_example(program):
    run = subprocess.run([sys.executable, "-m", program, "--help"], cwd=REPO, capture_output=True, text=True,
                         timeout=60, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    assert run.returncode == 0
    assert "vehicles: bluerov2_heavy, paper, or the path of a .toml vehicle file" in run.stdout
    assert "example:\n  uuv-" in run.stdout and "--vehicle paper" in run.stdout


def test_interactive_runs_log_at_10_hz_scenarios_every_period_and_both_processes_get_the_flags(parse, tmp_path):
    assert parse().log_rate_hz == 10.0
    assert parse("--scenario", "steps").log_rate_hz is None
    assert parse("--log-rate", "0").log_rate_hz is None  # 0: every control period
    assert parse("--scenario", "steps", "--log-rate", "20").log_rate_hz == 20.0
    with pytest.raises(ConfigError, match="--log-rate -1: expected a finite number of Hz >= 0"):
        parse("--log-rate", "-1")
    with pytest.raises(ConfigError, match="--log-max-mb 0: expected a finite number of MB > 0"):
        parse("--log-max-mb", "0")
    stack = Stack(StackConfig(log_dir=tmp_path, bus=BusChoice.parse("udp_multicast"), log_rate_hz=10.0,
                              log_max_mb=100.0))
    plant, ap = stack.plant_argv(1), stack.autopilot_argv()
    assert plant[plant.index("--log-rate") + 1] == ap[ap.index("--log-rate") + 1] == "10.0"
    caps = float(ap[ap.index("--log-max-mb") + 1]) + float(plant[plant.index("--log-max-mb") + 1])
    assert caps == pytest.approx(100.0) and float(ap[ap.index("--log-max-mb") + 1]) == 100.0 * AUTOPILOT_LOG_SHARE


def test_the_status_line_shows_the_log_size_and_the_last_failsafe():
    s = StackStatus(5.0, 61.25, 1.0, "GUIDED", False, True, (1.0, 2.0, 3.0), (0.0, 0.0, 90.0), 0.012, 1.5, 99.6,
                    log_bytes=12_345_678, last_failsafe=(58.4, "GCS lost, disarming"))
    assert s.line().endswith("loop=100 Hz log=12.3 MB last failsafe (t=58s): GCS lost, disarming")


def test_the_folder_size_counts_its_files(tmp_path):
    stack = Stack(StackConfig(log_dir=tmp_path, bus=BusChoice.parse("udp_multicast")))
    (tmp_path / "a.csv").write_bytes(b"x" * 1000)
    (tmp_path / "b.tlog").write_bytes(b"x" * 234)
    assert stack.log_bytes() == 1234
