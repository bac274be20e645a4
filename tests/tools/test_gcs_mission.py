"""``uuv-gcs mission`` and ``uuv-gcs run mission`` as a user runs them: each a process of its own, against the whole
stack in lockstep (tools.stack), one after another in the order a user would (the stack is shared by the module).

Downloads are compared with what was uploaded item for item after home (seq 0 comes back as the vehicle's home,
and one item carries the ``current`` flag), whichever format they were written in. The GCS failsafe is off
(FS_GCS_ENABLE 0): each command is a process of its own, and ArduSub's default would disarm the vehicle in the
gaps between them (tests/integration/test_stack_faults.py holds that failsafe).
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import pytest

from protocols.ardusub import Frame
from protocols.home import DEFAULT_HOME
from protocols.mission import MissionCmd
from tools.mission_files import read_mission, write_mission
from tools.stack import BusChoice, Stack, StackConfig, free_udp_port
from uuv_autopilot.gnc.geo import GlobalOrigin, local_to_global
from uuv_autopilot.mission.items import Mission, MissionItem

pytestmark = pytest.mark.slow

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ORIGIN = GlobalOrigin(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m)
HOME = MissionItem(0, int(Frame.GLOBAL), 16, x=round(ORIGIN.lat_deg * 1e7), y=round(ORIGIN.lon_deg * 1e7))
C = MissionCmd


def at(seq, command, north_m, east_m, depth_m, **params):
    lat, lon, _ = local_to_global(ORIGIN, north_m, east_m, 0.0)
    return MissionItem(seq, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(command), x=round(lat * 1e7), y=round(lon * 1e7),
                       z=-depth_m, **params)


SURVEY = Mission((HOME, at(1, C.NAV_WAYPOINT, 0.0, 0.0, 2.0, param1=1.0), at(2, C.NAV_WAYPOINT, 3.0, 0.0, 2.0),
                  MissionItem(3, int(Frame.MISSION), int(C.DO_CHANGE_SPEED), param1=1.0, param2=0.3),
                  at(4, C.NAV_LOITER_TIME, 3.0, 3.0, 2.0, param1=2.0),
                  MissionItem(5, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(C.NAV_LAND))))
SHORT = Mission((HOME, at(1, C.NAV_WAYPOINT, 0.0, 0.0, 1.0, param1=1.0),
                 MissionItem(2, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(C.NAV_LAND))))


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    port = free_udp_port()
    s = Stack(StackConfig(log_dir=tmp_path_factory.mktemp("gcs-mission") / "run", clock="lockstep",
                          bus=BusChoice.parse("udp_multicast"), gcs_links=(f"udpout:127.0.0.1:{port}",),
                          params=(("FS_GCS_ENABLE", 0.0),)))
    try:
        s.start()
        s.wait_healthy(60.0)
        yield port
    finally:
        s.stop()


def gcs(port: int, *args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tools.gcs", "--connect", f"udpin:127.0.0.1:{port}", "--wait", "10",
                           *args], cwd=REPO, capture_output=True, text=True, timeout=timeout_s,
                          env={**os.environ, "PYTHONPATH": REPO})


def after_home(mission: Mission) -> list[MissionItem]:
    return [dataclasses.replace(it, current=0) for it in mission.items[1:]]


def test_a_bad_file_is_a_usage_error_naming_it_before_any_vehicle_is_looked_for(tmp_path):
    bad = tmp_path / "notes.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t63.4\t10.3\n")
    proc = gcs(free_udp_port(), "mission", "upload", str(bad), timeout_s=30.0)
    assert proc.returncode == 2
    assert f"{bad}:2: expected 12 values" in proc.stderr and "no vehicle heartbeat" not in proc.stderr


def test_a_plan_uploads_and_downloads_back_as_a_plan_item_for_item(stack, tmp_path):
    plan, back = tmp_path / "survey.plan", tmp_path / "back.plan"
    write_mission(plan, SURVEY)
    up = gcs(stack, "mission", "upload", str(plan))
    assert up.returncode == 0, up.stderr
    assert "uploaded 6 items (home + 5) in " in up.stdout and "STATUSTEXT INFO: Flight plan received" in up.stdout
    down = gcs(stack, "mission", "download", str(back))
    assert down.returncode == 0, down.stderr
    assert "downloaded 6 items (home + 5)" in down.stdout and f"wrote {back} (QGroundControl plan)" in down.stdout
    assert "LOITER_TIME" in down.stdout and "(home)" in down.stdout
    assert after_home(read_mission(back)) == after_home(SURVEY)


def test_a_qgc_wpl_file_uploads_and_downloads_back_as_one(stack, tmp_path):
    wpl, back = tmp_path / "short.waypoints", tmp_path / "back.txt"
    write_mission(wpl, SHORT)
    assert gcs(stack, "mission", "upload", str(wpl)).returncode == 0
    down = gcs(stack, "mission", "download", str(back))
    assert down.returncode == 0 and f"wrote {back} (QGC WPL 110)" in down.stdout
    assert back.read_text().startswith("QGC WPL 110\n")
    assert after_home(read_mission(back)) == after_home(SHORT)


def test_an_item_the_vehicle_refuses_names_its_mav_mission_result_and_the_mission_stays(stack, tmp_path):
    bad = tmp_path / "bad.plan"
    write_mission(bad, Mission(SHORT.items[:1] + (at(1, C.NAV_WAYPOINT, 0.0, 0.0, 1.0, param1=float("inf")),)))
    proc = gcs(stack, "mission", "upload", str(bad))
    assert proc.returncode == 1
    assert "mission upload refused: MAV_MISSION_INVALID_PARAM1 at item 1: MAV_CMD_NAV_WAYPOINT" in proc.stderr
    back = tmp_path / "still.plan"
    assert gcs(stack, "mission", "download", str(back)).returncode == 0
    assert after_home(read_mission(back)) == after_home(SHORT)


def test_clear_empties_the_mission(stack, tmp_path):
    proc = gcs(stack, "mission", "clear")
    assert proc.returncode == 0 and "cleared the mission in " in proc.stdout
    down = gcs(stack, "mission", "download", str(tmp_path / "empty.waypoints"))
    assert down.returncode == 0 and "downloaded no items" in down.stdout


def test_start_arms_sends_mission_start_and_follows_each_item_to_the_end(stack, tmp_path):
    wpl = tmp_path / "short.waypoints"
    write_mission(wpl, SHORT)
    assert gcs(stack, "mission", "upload", str(wpl)).returncode == 0
    proc = gcs(stack, "mission", "start", "--follow", "--timeout", "300", timeout_s=600.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert "arm: MAV_CMD_COMPONENT_ARM_DISARM -> ACCEPTED" in out
    assert "MISSION_START from item 0: MAV_CMD_MISSION_START -> ACCEPTED" in out
    assert "mission running: AUTO, armed (started with MISSION_START)" in out
    assert out.index("MISSION_ITEM_REACHED 1: t ") < out.index("MISSION_ITEM_REACHED 2: t ")
    assert "STATUSTEXT INFO: Mission complete, holding position" in out
    assert "mission complete: 2 items reached in " in out


def test_clear_is_refused_while_auto_flies_the_mission_with_the_vehicles_reason(stack, tmp_path):
    plan = tmp_path / "survey.plan"
    write_mission(plan, SURVEY)
    assert gcs(stack, "mission", "upload", str(plan)).returncode == 0
    start = gcs(stack, "mission", "start")  # still in AUTO from the last test: started again with set current
    assert start.returncode == 0 and "started with MISSION_SET_CURRENT (already in AUTO)" in start.stdout
    proc = gcs(stack, "mission", "clear")
    assert proc.returncode == 1
    assert "mission clear refused: MAV_MISSION_ERROR at MISSION_CLEAR_ALL: Mission clear refused in AUTO" in proc.stderr


def test_run_mission_flies_the_demo_mission_and_reports_where_each_item_was_reached(stack):
    assert gcs(stack, "mode", "GUIDED").returncode == 0  # out of the mission the last test left running
    proc = gcs(stack, "run", "mission", "--depth", "2", "--option", "leg_m=3", "--option", "hold_s=1",
               "--option", "loiter_s=1", timeout_s=600.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "mission: completed: 7 MISSION_ITEM_REACHED of 7 items" in proc.stdout
    lines = [line for line in proc.stdout.splitlines() if " reached at t " in line]
    assert [int(line.split()[1]) for line in lines[-7:]] == [1, 2, 3, 4, 5, 6, 7]
    assert "m from its point" in lines[-7] and "NAV_LAND" in lines[-1]
