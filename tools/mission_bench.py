"""uuv-bench's mission section: how long a mission upload takes, with the clients users run.

The whole stack (tools.stack) as ``uuv-sim`` starts it: real time, BlueROV2
Heavy, disarmed, logs on; at 100 Hz control (the default) and at 400 Hz
(ArduSub's SCHED_LOOP_RATE). Two more ground-station links:
one for a pymavlink script (tools.mission_clients.pymavlink_upload: the
protocol loop as a script runs it, timed from MISSION_COUNT to MISSION_ACK),
one for MAVProxy, into whose console ``wp load FILE`` is typed (timed from
the command to the "Got MISSION_ACK ... ACCEPTED" line it prints, so its
reading of the file counts, as a user waits for it). Each mission is home
plus N NAV_WAYPOINTs (a lawnmower of 5 m legs at 2 m depth), written as a
QGC WPL 110 file; each figure is the median of several uploads.

The vehicle asks for each item in turn and asks for the next one in the
pass that stored the last, but reads the answer in its next pass: an upload
takes about N + 1 control periods (10 ms at 100 Hz, 2.5 ms at 400 Hz).
"""

from __future__ import annotations

import os
import statistics
import tempfile
from pathlib import Path
from typing import Any

from protocols.home import DEFAULT_HOME
from tools.mission_clients import MavproxyConsole, MissionClientError, drain, pymavlink_upload

GCS_SCRIPT_SYSID = 250  # not SYSID_MYGCS (MAVProxy is 255)
LEG_M = 5.0
DEPTH_M = 2.0


def lawnmower(n: int) -> Any:
    """Home and n NAV_WAYPOINTs in GLOBAL_RELATIVE_ALT, as a MAVWPLoader."""
    from pymavlink import mavutil, mavwp

    m_per_deg = 111_320.0
    lat0, lon0 = DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg
    loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
    loader.add(mavutil.mavlink.MAVLink_mission_item_message(1, 1, 0, 0, 16, 1, 1, 0, 0, 0, 0, lat0, lon0, 0.0))
    for seq in range(1, n + 1):
        row, col = divmod(seq - 1, 10)
        east = (col if row % 2 == 0 else 9 - col) * LEG_M
        lat = lat0 + row * LEG_M / m_per_deg
        lon = lon0 + east / (m_per_deg * 0.446)  # cos(63.45 deg)
        loader.add(mavutil.mavlink.MAVLink_mission_item_message(1, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0, round(lat, 6),
                                                                round(lon, 6), -DEPTH_M))
    return loader


def mission_figures(*, quick: bool) -> list:
    from tools.bench import Figure

    counts, runs, rates = ((20,), 1, (100.0,)) if quick else ((100, 1000), 5, (100.0, 400.0))
    out = []
    for rate in rates:
        for n, client, samples in _uploads(rate, counts, runs):
            median = statistics.median(samples)
            out.append(Figure("mission", f"upload {n} items, {rate:.0f} Hz real time: {client}", median, "s"))
            out.append(Figure("mission", f"  the same per item (median of {len(samples)})", 1e3 * median / (n + 1),
                              "ms"))
    return out


def _uploads(rate_hz: float, counts: tuple[int, ...], runs: int) -> list[tuple[int, str, list[float]]]:
    """(items, client, upload seconds of each run) for each count, in one stack at rate_hz."""
    from pymavlink import mavutil

    from tools.stack import BusChoice, Stack, StackConfig, free_udp_port

    out = []
    with tempfile.TemporaryDirectory(prefix="uuv-bench-mission-") as tmp:
        root = Path(tmp)
        script_port, mavproxy_port = free_udp_port(), free_udp_port()
        stack = Stack(StackConfig(log_dir=root / "run", clock="realtime", rate_hz=rate_hz,
                                  bus=BusChoice.parse("udp_multicast"),
                                  gcs_links=(f"udpout:127.0.0.1:{script_port}", f"udpout:127.0.0.1:{mavproxy_port}")))
        os.environ.setdefault("MAVLINK20", "1")
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{script_port}", source_system=GCS_SCRIPT_SYSID,
                                          source_component=190, dialect="ardupilotmega")
        try:
            stack.start()
            stack.wait_healthy(60.0)
            with MavproxyConsole(f"udpin:127.0.0.1:{mavproxy_port}", root / "mavproxy") as mp:
                mp.wait(r"online system 1", 60.0)
                for n in counts:
                    loader = lawnmower(n)
                    path = root / f"lawnmower-{n}.waypoints"
                    loader.save(str(path))
                    script, console = [], []
                    for _ in range(runs):
                        up = pymavlink_upload(conn, loader, item_timeout_s=10.0)
                        if up.result != 0 or up.requests < loader.count():
                            raise MissionClientError(f"pymavlink upload of {n} items ended {up}")
                        script.append(up.seconds)
                        drain(conn)
                        t0 = mp.command(f"wp load {path}")
                        t1, _ = mp.wait(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 30.0 + 0.1 * n)
                        console.append(t1 - t0)
                    out += [(n, "pymavlink script", script), (n, "MAVProxy wp load", console)]
        finally:
            conn.close()
            stack.stop()
    return out
