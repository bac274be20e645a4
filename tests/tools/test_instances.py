"""uuv-sim -I K / --count N: what instance K is (tools.instances), the fleet's bus check and status line (tools.fleet).

Command lines are read off real (unstarted) Stacks; the bus check listens on real
python-can udp_multicast buses.
"""

from __future__ import annotations

import math
import threading
import time

import can
import pytest

from protocols.canbus import MULTICAST_GROUP, MULTICAST_HOP_LIMIT
from protocols.errors import ConfigError
from protocols.home import DEFAULT_HOME
from tools import instances
from tools.fleet import taken_buses, vehicle_field
from tools.instances import CAN_BASE_PORT, OffsetLine, plan_from_args
from tools.sim import build_parser, config_from_args
from tools.stack import BusChoice, Stack, StackStatus, free_multicast_port
from uuv_autopilot.gnc.geo import GlobalOrigin, global_to_local


@pytest.fixture(autouse=True)
def no_vcan(monkeypatch):
    monkeypatch.setattr(instances, "vcan_present", lambda channel="vcan0": False)


def stacks(tmp_path, *argv: str) -> list[Stack]:
    """The Stacks uuv-sim would start for argv (not started)."""
    args = build_parser().parse_args(["--log-dir", str(tmp_path), *argv])
    plan = plan_from_args(args)
    base = config_from_args(args, plan)
    return [Stack(plan.config(base, k, args.gcs_port)) for k in plan.instances]


def flag(argv: list[str], name: str) -> str | None:
    return argv[argv.index(name) + 1] if name in argv else None


def test_instance_k_owns_dronecan_multicast_bus_k_and_both_processes_use_it(tmp_path):
    for k, s in zip(range(3, 6), stacks(tmp_path, "-I", "3", "--count", "3")):
        assert s.config.bus == BusChoice("dronecan_mcast", str(k))
        assert flag(s.plant_argv(1), "--can-channel") == flag(s.autopilot_argv(), "--can-channel") == str(k)
        assert flag(s.plant_argv(1), "--can-interface") == "dronecan_mcast"


def test_instance_k_owns_the_udp_multicast_port_shifted_by_ten_k_and_both_processes_use_it(tmp_path):
    for k, s in zip(range(3, 6), stacks(tmp_path, "-I", "3", "--count", "3", "--bus", "udp_multicast")):
        assert s.config.bus == BusChoice("udp_multicast", MULTICAST_GROUP, CAN_BASE_PORT + 10 * k)
        assert flag(s.plant_argv(1), "--can-port") == flag(s.autopilot_argv(), "--can-port") == str(43113 + 10 * k)


def test_a_can_port_given_for_one_instance_is_not_shifted(tmp_path):
    (s,) = stacks(tmp_path, "-I", "4", "--can-port", "50001")
    assert s.config.bus.port == 50001


def test_auto_and_vcan_buses_give_instance_k_its_own_vcan_k(tmp_path, monkeypatch):
    from tools import sim

    present = lambda channel="vcan0": channel in ("vcan0", "vcan1", "vcan5", "vcan6")  # noqa: E731
    monkeypatch.setattr(instances, "vcan_present", present)
    monkeypatch.setattr(sim, "vcan_present", present)
    assert [s.config.bus for s in stacks(tmp_path, "--count", "2")] == [
        BusChoice("socketcan", "vcan0"), BusChoice("socketcan", "vcan1")]
    # where vcan<K> is missing, auto falls back to DroneCAN multicast bus K
    assert stacks(tmp_path, "-I", "2")[0].config.bus == BusChoice("dronecan_mcast", "2")
    assert [s.config.bus.channel for s in stacks(tmp_path, "-I", "5", "--count", "2", "--bus", "vcan")] == [
        "vcan5", "vcan6"]


def test_auto_sysid_makes_instance_k_system_k_plus_1_and_without_it_the_parameter_file_decides(tmp_path):
    assert [flag(s.autopilot_argv(), "--sysid") for s in stacks(tmp_path, "--count", "3", "--auto-sysid")] == [
        "1", "2", "3"]
    assert [flag(s.autopilot_argv(), "--sysid") for s in stacks(tmp_path, "--count", "2")] == [None, None]
    # an explicit --sysid comes later on the command line, so argparse keeps it
    (s,) = stacks(tmp_path, "-I", "2", "--auto-sysid", "--autopilot-arg=--sysid", "--autopilot-arg=9")
    argv = s.autopilot_argv()
    assert argv[len(argv) - 1 - argv[::-1].index("--sysid") + 1] == "9"


def test_every_instance_sends_to_the_gcs_port_unless_each_gets_its_own(tmp_path):
    def gcs_ports(*argv):
        return [[a for a in s.config.gcs_links] for s in stacks(tmp_path, *argv)]

    assert gcs_ports("--count", "3") == [["udpout:127.0.0.1:14550"]] * 3
    assert gcs_ports("--count", "3", "--gcs-port", "20000", "--gcs-per-instance") == [
        ["udpout:127.0.0.1:20000"], ["udpout:127.0.0.1:20010"], ["udpout:127.0.0.1:20020"]]


def test_instance_k_keeps_its_logs_parameters_and_mission_in_vehicle_k(tmp_path):
    for k, s in enumerate(stacks(tmp_path, "--count", "2")):
        folder = (tmp_path / f"vehicle-{k}").resolve()
        assert s.log_dir == folder
        for path in (s.params_path, s.mission_path, s.controller_log_path, s.tlog_path, s.truth_log_path(1)):
            assert path.parent == folder
        assert flag(s.autopilot_argv(), "--params") == str(folder / "params.parm")


def test_the_sim_links_of_the_instances_are_ports_of_their_own(tmp_path):
    ports = [s.config.sim_port for s in stacks(tmp_path, "--count", "3")]
    assert len(set(ports)) == 3


def test_instance_k_starts_k_times_the_offset_along_the_bearing_with_the_heading_of_home(tmp_path):
    origin = GlobalOrigin(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m)
    for argv, bearing, spacing in ((["--count", "3"], 90.0, 5.0),
                                   (["--count", "3", "--auto-offset-line", "30,12.5"], 30.0, 12.5)):
        for k, s in enumerate(stacks(tmp_path, *argv)):
            home = s.config.home
            n, e, d = global_to_local(origin, home.lat_deg, home.lon_deg, home.alt_m)
            assert math.hypot(n, e) == pytest.approx(k * spacing, abs=1e-6)
            if k:
                assert math.degrees(math.atan2(e, n)) == pytest.approx(bearing, abs=1e-6)
            assert (d, home.heading_deg) == (0.0, DEFAULT_HOME.heading_deg)
            assert flag(s.plant_argv(1), "--home") == flag(s.autopilot_argv(), "--home") == home.flag()
    assert {s.config.home for s in stacks(tmp_path, "--count", "3", "--auto-offset-line", "0,0")} == {DEFAULT_HOME}


def test_instance_k_draws_its_plant_from_seed_plus_k(tmp_path):
    assert [flag(s.plant_argv(1), "--seed") for s in stacks(tmp_path, "--count", "3", "--seed", "7")] == [
        "7", "8", "9"]


@pytest.mark.parametrize(("argv", "says"), [
    (["--can-port", "50000"], "every vehicle needs a bus of its own"),
    (["--sim-port", "50000"], "sim link needs a port of its own"),
    (["--params", "p.parm"], "keeps its own parameter file in LOG_DIR/vehicle-K/"),
    (["--mission", "m.txt"], "keeps its own mission file"),
    (["--scenario", "steps"], "a scenario flies one vehicle"),
    (["--bus", "socketcan:can0"], "--bus vcan gives instance K vcan<K>"),
    (["--bus", "vcan3"], "every vehicle needs a bus of its own"),
])
def test_what_one_vehicle_may_have_but_several_cannot_share_is_refused_saying_why(argv, says):
    args = build_parser().parse_args(["--count", "2", *argv])
    with pytest.raises(ConfigError, match=r"with --count 2: .*" + says.replace("<", ".").replace(">", ".")):
        plan_from_args(args)


def test_one_instance_may_keep_its_files_and_bus(tmp_path):
    (s,) = stacks(tmp_path, "-I", "1", "--params", str(tmp_path / "p.parm"), "--bus", "udp_multicast",
                  "--sim-port", "50007")
    assert (s.params_path, s.config.sim_port) == (tmp_path / "p.parm", 50007)


@pytest.mark.parametrize(("argv", "says"), [
    (["--auto-sysid"], "--auto-sysid applies to several vehicles: add -I K or --count N"),
    (["--keep-going", "--gcs-per-instance"], "--gcs-per-instance, --keep-going applies to several vehicles"),
    (["--count", "0"], "run at least one vehicle"),
    (["-I", "-1"], "an instance number is 0 or more"),
    (["-I", "255", "--auto-sysid"], "instance 255 would be system 256"),
    (["--count", "2", "--auto-offset-line", "90"], "expected BEARING,DISTANCE"),
    (["--count", "2", "--auto-offset-line", "90,-5"], "distance a finite number of metres >= 0"),
])
def test_bad_instance_flags_say_what_would_be_right(argv, says):
    with pytest.raises(ConfigError, match=says.replace("(", r"\(")):
        plan_from_args(build_parser().parse_args(argv))


def test_no_instance_flags_leave_the_single_stack_as_it_was():
    assert plan_from_args(build_parser().parse_args([])) is None


def test_the_offset_line_is_relative_to_any_home():
    home = DEFAULT_HOME.__class__(-33.0, 151.0, 2.0, 45.0)
    moved = OffsetLine(0.0, 10.0).home_of(home, 2)
    n, e, _ = global_to_local(GlobalOrigin(-33.0, 151.0, 2.0), moved.lat_deg, moved.lon_deg, moved.alt_m)
    assert (n, e) == (pytest.approx(20.0, abs=1e-6), pytest.approx(0.0, abs=1e-9))
    assert (moved.alt_m, moved.heading_deg) == (2.0, 45.0)


def _bus(port: int) -> can.BusABC:
    return can.Bus(interface="udp_multicast", channel=MULTICAST_GROUP, port=port, hop_limit=MULTICAST_HOP_LIMIT)


def test_a_bus_that_carries_traffic_is_named_with_its_nodes_and_an_idle_one_is_not():
    busy_port, idle_port = free_multicast_port(), free_multicast_port()
    talker = _bus(busy_port)
    done = threading.Event()

    def talk():
        while not done.is_set():
            talker.send(can.Message(arbitration_id=0x1040_1E0A, data=b"\x00\xc0", is_extended_id=True))
            time.sleep(0.01)

    thread = threading.Thread(target=talk, daemon=True)
    thread.start()
    try:
        taken = taken_buses([(0, BusChoice("udp_multicast", MULTICAST_GROUP, idle_port)),
                             (1, BusChoice("udp_multicast", MULTICAST_GROUP, busy_port))])
    finally:
        done.set()
        thread.join(2.0)
        talker.shutdown()
    assert len(taken) == 1
    assert taken[0].startswith(f"vehicle 1's CAN bus udp_multicast {MULTICAST_GROUP} port {busy_port} already "
                               "carries traffic (node 10)")


def test_a_vehicles_status_field_shows_its_system_clock_mode_and_position():
    s = StackStatus(wall_s=3.0, sim_time_s=12.34, real_time_factor=4.0, mode="GUIDED", armed=True, healthy=True,
                    position_ned_m=(2.0, -1.0, 3.0), euler_deg=(0.0, 0.0, 90.0), tracking_error_m=0.0123,
                    attitude_error_deg=0.5, loop_hz=100.0)
    assert vehicle_field(3, s) == "sys 3 t=12.3s (4.0x) GUIDED ARMED pos=2.00,-1.00,3.00 m trk=0.012 m"
    unknown = StackStatus(0.0, None, None, None, None, False, None, None, None, None, None)
    assert vehicle_field(None, unknown) == "sys - t=-s (-x) - disarmed UNHEALTHY pos=- m trk=- m"


def test_a_missing_vcan_k_is_named_before_any_vehicle_starts(monkeypatch, capsys, tmp_path):
    from tools import sim

    monkeypatch.setattr(sim, "vcan_present", lambda channel="vcan0": channel == "vcan0")
    assert sim.main(["--count", "2", "--bus", "vcan", "--log-dir", str(tmp_path)]) == 2
    assert "no CAN interface vcan1 (sudo tools/vcan_setup.sh vcan1 makes it)" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
