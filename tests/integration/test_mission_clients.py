"""The mission clients ArduPilot users run, as real processes against the whole stack (issue 12).

- pymavlink's mavwp: a QGC WPL 110 file loaded with MAVWPLoader, uploaded and
  read back with the protocol as a pymavlink script does it
  (tools.mission_clients), saved with mavwp and compared with the file.
- MAVProxy (from PyPI) driven through its console, as a user types: ``wp
  load``, ``wp list``, ``wp save``, ``wp set``, ``wp clear``.
- MAVSDK's MissionRaw in a client process of its own (mavsdk_client.py):
  upload, download, set current, AUTO armed with the mission running, clear.
- A second ground station uploading while AUTO flies, as ArduPilot takes it.

What ArduPilot normalises, and this vehicle with it: a download's seq 0 is
the vehicle's home (AP_Mission::read_cmd_from_storage), not the seq 0 that
was uploaded; ``current`` is 1 on the item MISSION_CURRENT names and 0
elsewhere; every other field comes back as it went (params as float32, as
MAVLink carries them). A file saved from a download therefore differs from
the uploaded file in its home line and its current column only.

Each test runs the stack in lockstep (udp_multicast bus, ports of its own)
with one GCS link per client plus a pymavlink observer (system 254, not
SYSID_MYGCS, so it feeds no failsafe) that sees the vehicle side:
HEARTBEAT, MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT. The vehicle
side is also read from the mission file the autopilot persists before its
MISSION_ACK. Each test holds a hard wall-clock limit (SIGALRM) and stops
every process it started.
"""

from __future__ import annotations

import contextlib
import json
import re
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil, mavwp

from protocols.home import DEFAULT_HOME
from protocols.mission import MissionResult, MissionState
from tools.mission_clients import (
    MavproxyConsole,
    drain,
    has_location,
    pymavlink_download,
    pymavlink_upload,
)
from tools.stack import BusChoice, Stack, StackConfig, free_udp_port, last_truth_time_s
from uuv_autopilot.mission.store import MissionStore

pytestmark = pytest.mark.slow

HERE = Path(__file__).resolve().parent
AUTO = 3
ARMED = 128
OBSERVER_SYSID = 254
MAVSDK_SYSID = 245  # MAVSDK's ground-station system id: SYSID_MYGCS is set to it, as ArduPilot users of MAVSDK do

# A user's WPL 110 file, written as mavwp writes (%f): home far from the vehicle's, a waypoint with hold
# time and acceptance radius, a speed change, a yaw condition, a timed loiter, surface (NAV_LAND)
WPL = """QGC WPL 110
0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t63.450000\t10.370000\t12.000000\t1
1\t0\t3\t16\t2.000000\t1.500000\t0.000000\t0.000000\t63.454020\t10.376000\t-2.000000\t1
2\t0\t3\t178\t1.000000\t0.400000\t-1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
3\t0\t3\t115\t90.000000\t10.000000\t1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
4\t0\t3\t19\t5.000000\t0.000000\t0.000000\t0.000000\t63.454040\t10.376040\t-3.000000\t1
5\t0\t3\t21\t0.000000\t0.000000\t0.000000\t0.000000\t63.454000\t10.376000\t0.000000\t1
"""


@contextlib.contextmanager
def hard_limit(seconds: float):
    """Raise TimeoutError in the test after seconds of wall time (the stack's with-blocks still stop it)."""
    def expire(signum, frame):
        raise TimeoutError(f"test exceeded its hard limit of {seconds:g} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


class Observer:
    """A pymavlink listener on a GCS link of its own: a thread keeps every message (so none is lost to a full
    socket while the test does something else), and waits look through them."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=OBSERVER_SYSID,
                                               source_component=190, dialect="ardupilotmega")
        self.messages: list = []
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read, name="observer", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self.messages.append(msg)

    def mark(self) -> int:
        return len(self.messages)

    def wait(self, kind: str, where=lambda m: True, timeout_s: float = 20.0, since: int = 0):
        """The first kind from the vehicle (at or after index since) that satisfies where."""
        deadline = time.monotonic() + timeout_s
        i = since
        while True:
            while i < len(self.messages):
                m = self.messages[i]
                i += 1
                if m.get_type() == kind and m.get_srcComponent() == 1 and where(m):
                    return m
            if time.monotonic() > deadline:
                seen = sorted({m.get_type() for m in self.messages[since:]})
                texts = [m.text for m in self.messages[since:] if m.get_type() == "STATUSTEXT"][-10:]
                raise AssertionError(f"no {kind} as asked within {timeout_s:g} s; saw {seen}; texts {texts}")
            time.sleep(0.05)

    def text(self, fragment: str, since: int = 0, timeout_s: float = 20.0) -> str:
        return self.wait("STATUSTEXT", lambda m: fragment in m.text, timeout_s, since).text

    def close(self) -> None:
        self._stop.set()
        self._reader.join(timeout=5.0)
        self.conn.close()


class ClientStack:
    """The stack in lockstep with GCS links for an observer (the first) and n clients."""

    def __init__(self, tmp_path: Path, clients: int, *, params=(), plant_args=()) -> None:
        self.ports = [free_udp_port() for _ in range(clients + 1)]
        self.stack = Stack(StackConfig(
            log_dir=tmp_path / "run", clock="lockstep", bus=BusChoice.parse("udp_multicast"),
            gcs_links=tuple(f"udpout:127.0.0.1:{p}" for p in self.ports), params=tuple(params),
            plant_args=tuple(plant_args), controller_log=False,
        ))
        self.observer: Observer | None = None

    def client_port(self, i: int) -> int:
        return self.ports[1 + i]

    def stored(self):
        """The mission the autopilot persisted."""
        return MissionStore(self.stack.mission_path).mission

    def sim_time(self) -> float:
        return last_truth_time_s(self.stack.truth_log_path()) or 0.0

    def __enter__(self) -> ClientStack:
        try:
            self.observer = Observer(self.ports[0])
            self.stack.start()
            self.stack.wait_healthy(90.0)
            self.observer.wait("HEARTBEAT", lambda m: m.type == mavutil.mavlink.MAV_TYPE_SUBMARINE)
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        try:
            if self.observer is not None:
                self.observer.close()
        finally:
            self.stack.stop()


def gcs(port: int, sysid: int = 255):
    """A pymavlink script's connection on a GCS link, its target learnt from the vehicle's HEARTBEAT."""
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=sysid, source_component=190,
                                      dialect="ardupilotmega")
    hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=20.0)
    assert hb is not None, f"no HEARTBEAT on the GCS link {port}"
    conn.target_system, conn.target_component = hb.get_srcSystem(), hb.get_srcComponent()
    return conn


def wpl_file(tmp_path: Path) -> Path:
    path = tmp_path / "mission.waypoints"
    path.write_text(WPL)
    return path


def expected_download_lines(path: Path, current_seq: int) -> list[str]:
    """The file's lines as a download saved by mavwp holds them: the vehicle's home at seq 0, current moved."""
    lines = path.read_text().splitlines()
    home = DEFAULT_HOME
    out = [lines[0], f"0\t0\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t{home.lat_deg:f}\t{home.lon_deg:f}\t"
                     f"{home.alt_m:f}\t1"]
    for line in lines[2:]:
        fields = line.split("\t")
        fields[1] = "1" if int(fields[0]) == current_seq else "0"
        out.append("\t".join(fields))
    return out


def assert_stored_is_the_file(stored, path: Path, xy_units: int = 0) -> None:
    """Items 1.. of the persisted mission are the file's (x, y within xy_units of 1e-7 deg: a client's rounding)."""
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    assert stored.count == loader.count(), (stored.count, loader.count())
    for seq in range(1, loader.count()):
        w, it = loader.wp(seq), stored.items[seq]
        scale = 1e7 if has_location(w.command) else 1.0
        assert (it.seq, it.frame, it.command, it.autocontinue) == (w.seq, w.frame, w.command, w.autocontinue), seq
        assert it.params == tuple(f32(p) for p in (w.param1, w.param2, w.param3, w.param4)), seq
        assert abs(it.x - round(w.x * scale)) <= xy_units and abs(it.y - round(w.y * scale)) <= xy_units, seq
        assert it.z == f32(w.z), seq


def test_a_pymavlink_script_uploads_a_wpl_file_and_saves_it_back_as_ardupilot_gives_it(tmp_path):
    path = wpl_file(tmp_path)
    with ClientStack(tmp_path, clients=1) as cs, hard_limit(180):
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(path)) == 6
        conn = gcs(cs.client_port(0))
        try:
            mark = cs.observer.mark()
            up = pymavlink_upload(conn, loader, (conn.target_system, conn.target_component))
            # 6 requests, more if the vehicle re-requested (250 ms without an answer on a loaded machine)
            assert up.result == MissionResult.ACCEPTED and up.requests >= 6, up
            cs.observer.text("Flight plan received", mark)
            assert_stored_is_the_file(cs.stored(), path)
            current = cs.observer.wait("MISSION_CURRENT", lambda m: m.total == 5, since=mark)
            back = pymavlink_download(conn, (conn.target_system, conn.target_component))
        finally:
            conn.close()
    saved = tmp_path / "downloaded.waypoints"
    back.save(str(saved))
    assert current.seq == 1
    assert saved.read_text().splitlines() == expected_download_lines(path, current.seq)


def test_mavproxy_loads_lists_saves_sets_and_clears_through_its_console(tmp_path):
    path = wpl_file(tmp_path)
    saved = tmp_path / "saved.waypoints"
    with ClientStack(tmp_path, clients=1) as cs, \
            MavproxyConsole(f"udpin:127.0.0.1:{cs.client_port(0)}", tmp_path / "mavproxy") as mp, hard_limit(240):
        obs = cs.observer
        mp.wait(r"Detected vehicle 1:1", 60.0)
        mp.wait(r"online system 1", 30.0)

        mark = obs.mark()
        mp.command(f"wp load {path}")
        mp.wait(r"Loaded 6 waypoints from")
        mp.wait(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
        obs.text("Flight plan received", mark)
        obs.wait("MISSION_CURRENT", lambda m: m.total == 5, since=mark)
        assert_stored_is_the_file(cs.stored(), path, xy_units=1)  # MAVProxy truncates x * 1e7 to an int

        mp.command("wp list")
        mp.wait(r"Requesting 6 waypoints")
        mp.wait(r"Saved 6 waypoints to .*way\.txt")
        listed = mp.printed(r"^(\S+> )?\d+ \d+ -?\d+\.\d{10} -?\d+\.\d{10} ")
        assert len(listed) == 6, listed

        mp.command(f"wp save {saved}")
        mp.wait(r"Saved 6 waypoints to " + re.escape(str(saved)))
        assert saved.read_text().splitlines() == expected_download_lines(path, 1)

        mark = obs.mark()
        mp.command("wp set 3")
        mp.wait(r"Got COMMAND_ACK: DO_SET_MISSION_CURRENT: ACCEPTED")
        obs.wait("MISSION_CURRENT", lambda m: m.seq == 3, since=mark)
        mp.wait(r"^(\S+> )?waypoint 3$", anywhere=True)  # MAVProxy's announcement of MISSION_CURRENT

        mark = obs.mark()
        mp.command("wp clear")
        mp.wait(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
        obs.wait("MISSION_CURRENT", lambda m: m.mission_state == MissionState.NO_MISSION and m.total == 0,
                 since=mark)
        assert not cs.stored().present
        mp.command("wp list")
        mp.wait(r"Requesting 0 waypoints")
        # SYS_STATUS says no fence has failed: MAVProxy's fence module stays quiet
        assert not mp.printed("fence breach"), mp.printed("fence")


def plan_items(home_offset_deg: float = 0.01) -> list[dict]:
    """Home (seq 0, deliberately not the vehicle's), four pass-through waypoints 2.2 m apart at 1-2 m depth,
    then a loiter that keeps AUTO running; MISSION_ITEM_INT fields, x/y in 1e-7 deg, z in GLOBAL_RELATIVE_ALT_INT."""
    lat0, lon0 = round(DEFAULT_HOME.lat_deg * 1e7), round(DEFAULT_HOME.lon_deg * 1e7)
    item = dict(frame=6, command=16, current=0, autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                mission_type=0)
    items = [dict(item, seq=0, frame=0, current=1, x=lat0 + round(home_offset_deg * 1e7), y=lon0, z=12.0)]
    for seq in range(1, 5):
        items.append(dict(item, seq=seq, x=lat0 + 200 * seq, y=lon0, z=-1.0 - 0.25 * seq))
    items.append(dict(item, seq=5, command=17, x=lat0 + 1000, y=lon0, z=-2.0))
    return items


def test_mavsdk_mission_raw_uploads_downloads_flies_in_auto_and_clears(tmp_path):
    items = plan_items()
    plan_path = tmp_path / "plan.json"
    plan_path.write_text(json.dumps(items))
    params = (("SYSID_MYGCS", MAVSDK_SYSID),)
    with ClientStack(tmp_path, clients=1, params=params, plant_args=("--initial-depth", "1")) as cs, \
            hard_limit(300):
        obs = cs.observer
        mark = obs.mark()
        client = subprocess.Popen(
            [sys.executable, str(HERE / "mavsdk_client.py"), f"udpin://127.0.0.1:{cs.client_port(0)}", str(plan_path)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        steps: dict[str, dict] = {}

        def until(step: str, timeout_s: float = 60.0) -> dict:
            deadline = time.monotonic() + timeout_s
            while step not in steps:
                assert time.monotonic() < deadline and client.poll() is None, (step, steps, client.poll())
                line = client.stdout.readline()
                if line.startswith("{"):
                    got = json.loads(line)
                    steps[got["step"]] = got
            return steps[step]

        try:
            assert until("connect")["result"] == "SUCCESS"
            assert until("upload")["result"] == "SUCCESS"
            assert until("download")["result"] == "SUCCESS"
            assert until("set_current")["result"] == "SUCCESS"
            obs.wait("MISSION_CURRENT", lambda m: m.seq == 2 and m.total == 5, since=mark)
            mode_ack = until("set_mode_auto")
            assert mode_ack["result"] == "SUCCESS" and mode_ack["ack"]["result"] == 0, mode_ack
            assert until("arm")["result"] == "SUCCESS"
            until("running")
            obs.wait("HEARTBEAT", lambda m: m.custom_mode == AUTO and m.base_mode & ARMED, since=mark)
            reached = obs.wait("MISSION_ITEM_REACHED", lambda m: m.seq == 2, 120.0, since=mark)
            obs.wait("MISSION_CURRENT", lambda m: m.seq >= 3 and m.mission_mode == 1
                     and m.mission_state == MissionState.ACTIVE, 60.0, since=mark)
            obs.wait("MISSION_CURRENT", lambda m: m.seq == 5, 120.0, since=mark)  # the loiter: AUTO still running

            clear_mark = obs.mark()
            client.stdin.write("clear\n")
            client.stdin.flush()
            # MAVSDK clears an ArduPilot mission by uploading home alone (MISSION_COUNT 1, in the tlog), not with
            # MISSION_CLEAR_ALL: an upload, which ArduPilot accepts in AUTO; the loiter running goes on
            assert until("clear_in_auto")["result"] == "SUCCESS"
            obs.text("Flight plan received", clear_mark)
            obs.wait("MISSION_CURRENT", lambda m: m.mission_state == MissionState.NO_MISSION and m.total == 0,
                     since=clear_mark)
            obs.wait("HEARTBEAT", lambda m: m.custom_mode == AUTO and m.base_mode & ARMED, since=obs.mark())
            client.stdin.write("disarm\n")
            client.stdin.flush()
            assert until("disarm")["result"] == "SUCCESS"
            assert until("clear")["result"] == "SUCCESS"
            assert client.wait(timeout=30) == 0
            assert not cs.stored().present
        finally:
            if client.poll() is None:
                client.kill()
                client.wait()
    downloaded = steps["downloaded"]["items"]
    assert len(downloaded) == len(items)
    home = downloaded[0]
    assert (home["x"], home["y"], home["z"]) == (round(DEFAULT_HOME.lat_deg * 1e7), round(DEFAULT_HOME.lon_deg * 1e7),
                                                 DEFAULT_HOME.alt_m), home
    for sent, got in zip(items[1:], downloaded[1:]):
        assert {k: v for k, v in got.items() if k != "current"} == {
            k: f32(v) if isinstance(v, float) else v for k, v in sent.items() if k != "current"}
    assert [it["current"] for it in downloaded] == [0, 1, 0, 0, 0, 0]
    assert reached.seq == 2
    assert "start_mission_disarmed" in steps, steps  # MAVSDK's own answer, whatever it is, was printed


def command(conn, cmd: int, *params: float) -> int:
    drain(conn)
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, 0, *p)
    ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=10.0, condition=f"COMMAND_ACK.command=={cmd}")
    assert ack is not None, f"no COMMAND_ACK for {cmd}"
    return ack.result


def loader_of(items: list[dict]):
    loader = mavwp.MAVWPLoader()
    for it in items:
        scale = 1e-7 if has_location(it["command"]) else 1.0
        loader.add(mavutil.mavlink.MAVLink_mission_item_message(
            1, 1, it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"], it["param1"],
            it["param2"], it["param3"], it["param4"], it["x"] * scale, it["y"] * scale, it["z"]))
    return loader


def test_a_second_ground_station_may_replace_the_mission_while_auto_flies_it_but_not_clear_it(tmp_path):
    """As ArduPilot: an upload in AUTO is accepted and the running command goes on (AP_Mission::replace_cmd:
    "no effect until the command is restarted"), the next ones come from the new mission; one upload at a time
    (DENIED to another system meanwhile, MissionItemProtocol::handle_mission_count); MISSION_CLEAR_ALL of a
    running mission is ERROR (AP_Mission::clear)."""
    first = plan_items()  # ends in LOITER_UNLIM (seq 5): AUTO keeps running it
    second = first[:5] + [dict(first[5], command=19, param1=1.0),  # LOITER_TIME 1 s at the same point
                          dict(first[5], seq=6, x=first[5]["x"] + 200)]  # then LOITER_UNLIM 2.2 m on
    # FS_GCS_ENABLE 0: no heartbeat is needed from these scripts while they wait (failsafes are not the subject)
    params = (("FS_GCS_ENABLE", 0),)
    with ClientStack(tmp_path, clients=2, params=params, plant_args=("--initial-depth", "1")) as cs, \
            hard_limit(300):
        obs = cs.observer
        pilot, other = gcs(cs.client_port(0), 255), gcs(cs.client_port(1), 250)
        try:
            assert pymavlink_upload(pilot, loader_of(first)).result == MissionResult.ACCEPTED
            assert command(pilot, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, AUTO) == 0
            assert command(pilot, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            mark = obs.mark()
            obs.wait("MISSION_CURRENT", lambda m: m.seq == 5 and m.mission_state == MissionState.ACTIVE, 120.0,
                     since=mark)

            # while the other station's upload runs, the pilot's is DENIED
            drain(other)
            other.mav.mission_count_send(1, 1, len(second), 0)
            assert other.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=10.0) is not None
            drain(pilot)
            pilot.mav.mission_count_send(1, 1, 2, 0)
            denied = pilot.recv_match(type="MISSION_ACK", blocking=True, timeout=10.0)
            assert denied is not None and denied.type == MissionResult.DENIED

            mark = obs.mark()
            up = pymavlink_upload(other, loader_of(second))  # starts over: the same system may restart its upload
            assert up.result == MissionResult.ACCEPTED, up
            obs.text("Flight plan received", mark)
            assert cs.stored().count == len(second) and cs.stored().items[5].command == 19
            # the running LOITER_UNLIM goes on: the new seq 5 (1 s) is not started, over 3 simulated seconds
            t0 = cs.sim_time()
            deadline = time.monotonic() + 60.0
            while cs.sim_time() < t0 + 3.0:
                assert time.monotonic() < deadline, "the simulation did not advance 3 s within 60 s"
                time.sleep(0.1)
            now = obs.wait("MISSION_CURRENT", lambda m: m.total == len(second) - 1, since=mark)
            assert (now.seq, now.mission_state, now.mission_mode) == (5, MissionState.ACTIVE, 1), now
            assert not [m for m in obs.messages[mark:] if m.get_type() == "MISSION_ITEM_REACHED"]
            hb = obs.wait("HEARTBEAT", since=obs.mark())
            assert hb.custom_mode == AUTO and hb.base_mode & ARMED

            # restarting the item flies the new mission: LOITER_TIME done, on to seq 6
            mark = obs.mark()
            pilot.mav.mission_set_current_send(1, 1, 5)
            obs.wait("MISSION_ITEM_REACHED", lambda m: m.seq == 5, 120.0, since=mark)
            obs.wait("MISSION_CURRENT", lambda m: m.seq == 6 and m.mission_state == MissionState.ACTIVE, 60.0,
                     since=mark)

            mark = obs.mark()
            drain(other)
            other.mav.mission_clear_all_send(1, 1, 0)
            refused = other.recv_match(type="MISSION_ACK", blocking=True, timeout=10.0)
            assert refused is not None and refused.type == MissionResult.ERROR
            obs.text("Mission clear refused in AUTO", mark)
            assert cs.stored().count == len(second)
        finally:
            pilot.close()
            other.close()
