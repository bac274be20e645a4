"""uuv-bench's ``vehicles`` section: what one vehicle costs at 100 Hz real time, with 1, 2 and 3 on the host.

The vehicles are the ones ``uuv-sim --count N`` runs (tools.fleet: each a
whole stack, instance K's own CAN bus), each armed in GUIDED holding a pose
at 2 m with a ground station of its own (tools.gcs_client), as uuv-bench's
stack sections fly one. Over each window:

- CPU per vehicle: the CPU time (utime + stime, /proc/PID/stat) of every
  uuv-plant and uuv-autopilot process per vehicle and second: core-seconds
  per simulated second while the vehicles keep real time, which the next two
  figures show (the truth logs, flushed once a second, would count simulated
  time too coarsely over a window of seconds);
- the slowest vehicle's control rate (the autopilot's own LOOP_HZ) and the
  worst vehicle's share of control periods taken more than one period late
  (its OVERRUNS): 100 Hz and 0 % while the machine holds every vehicle;
- the launcher side: this process's CPU per vehicle (each vehicle's monitor
  link and ground station, what uuv-sim's supervisor does with the monitors).

From the CPU per vehicle with the most vehicles: how many vehicles this
machine's cores could hold by CPU alone (cores / CPU per vehicle, rounded
down): an upper bound, since the launcher side, the rest of the machine's
load and the scheduling of twice as many processes as vehicles are not in it.

``python -m tools.fleet_bench N ...`` measures other counts (e.g. as many as
that bound says, to see whether the slowest vehicle still keeps 1.00).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from tools import bench
from tools.bench import Figure
from tools.fleet import Fleet
from tools.gcs_client import GcsClient
from tools.instances import InstancePlan
from tools.stack import StackConfig, free_udp_port

FIRST_INSTANCE = 50  # CAN ports 43613 and up: clear of a user's uuv-sim --count from instance 0
RATE_HZ = 100.0


COUNTS = (1, 2, 3)


def _counts() -> tuple[int, ...]:
    return COUNTS[:2] if bench.QUICK else COUNTS


def _measure(n: int) -> dict[str, float]:
    """Medians over the windows of n vehicles flying (module docstring)."""
    windows, window_s = (2, 1.0) if bench.QUICK else (4, 3.0)
    with tempfile.TemporaryDirectory(prefix="uuv-bench-vehicles-") as tmp:
        plan = InstancePlan(first=FIRST_INSTANCE, count=n, auto_sysid=True, bus_text="udp_multicast")
        base = StackConfig(log_dir=Path(tmp), clock="realtime", rate_hz=RATE_HZ, plant_args=("--initial-depth", "2"))
        clients: list[GcsClient] = []
        fleet = None
        try:
            for _ in plan.instances:  # bound before the stacks draw their free ports
                clients.append(GcsClient(f"udpin:127.0.0.1:{free_udp_port()}"))
            fleet = Fleet([(k, replace(plan.config(base, k, 0),
                                       gcs_links=(f"udpout:127.0.0.1:{gcs.local_address[1]}",)))
                           for k, gcs in zip(plan.instances, clients)])
            fleet.start()
            fleet.wait_healthy(60.0 + 20.0 * (n - 1))
            for gcs in clients:
                gcs.wait_heartbeat(10.0)
                for ack in (gcs.set_mode("GUIDED"), gcs.arm()):
                    if not ack.accepted:
                        raise RuntimeError(f"bench vehicle refused {ack.command_name}: {ack.reason}")
                gcs.send_position_target((0.0, 0.0, 2.0), yaw_rad=0.0)

            def serve(seconds: float) -> None:
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    for gcs in clients:
                        gcs.poll(0.0)
                    fleet.poll()

            def named(key: str) -> list[float]:
                values = [dict(gcs.telemetry().named_values).get(key) for gcs in clients]
                known = [v for v in values if v is not None]
                if len(known) < len(values):
                    raise RuntimeError(f"a bench vehicle sends no {key}")
                return known

            serve(2.0)
            pids = [c.pid for v in fleet.vehicles for c in v.stack.children()]
            rows: dict[str, list[float]] = {"cpu": [], "loop_hz": [], "late": [], "launcher": []}
            for _ in range(windows):
                c0, l0, w0, o0 = sum(bench._cpu_s(p) for p in pids), time.process_time(), time.monotonic(), \
                    named("OVERRUNS")
                serve(window_s)
                c1, l1, w1, o1 = sum(bench._cpu_s(p) for p in pids), time.process_time(), time.monotonic(), \
                    named("OVERRUNS")
                if fleet.running() != fleet.vehicles:
                    raise RuntimeError("a bench vehicle stopped")
                per_vehicle_s = n * (w1 - w0)
                rows["cpu"].append((c1 - c0) / per_vehicle_s)
                rows["launcher"].append((l1 - l0) / per_vehicle_s)
                rows["loop_hz"].append(min(named("LOOP_HZ")))
                rows["late"].append(100.0 * max(b - a for a, b in zip(o0, o1)) / ((w1 - w0) * RATE_HZ))
        finally:
            for gcs in clients:
                gcs.close()
            if fleet is not None:
                fleet.stop()
    return {k: statistics.median(v) for k, v in rows.items()}


def vehicles_figures() -> list[Figure]:
    out = []
    cost = math.nan
    for n in _counts():
        m = _measure(n)
        label = f"{n} vehicle{'s' if n > 1 else ''}, {RATE_HZ:.0f} Hz real time"
        out.append(Figure("vehicles", f"{label}: CPU per vehicle (plant + autopilot)", m["cpu"], "core-s/sim s"))
        out.append(Figure("vehicles", f"{label}: the slowest vehicle's control rate", m["loop_hz"], "Hz",
                          f"{RATE_HZ:.0f}"))
        out.append(Figure("vehicles", f"{label}: periods over one period late, worst vehicle", m["late"], "%", "0"))
        out.append(Figure("vehicles", f"{label}: launcher side per vehicle (monitor + GCS)", m["launcher"],
                          "core-s/sim s"))
        cost = m["cpu"]
    cores = os.cpu_count() or 1
    out.append(Figure("vehicles", f"vehicles {cores} cores could hold by CPU alone, an upper bound (cores / CPU with "
                      f"{_counts()[-1]})", float(int(cores / cost)), "vehicles"))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.fleet_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("counts", type=int, nargs="+", metavar="N", help="numbers of vehicles to measure")
    args = p.parse_args(argv)
    if min(args.counts) < 1:
        p.error("a count is 1 or more")
    global COUNTS
    COUNTS = tuple(args.counts)
    print(f"machine: {bench.machine()}; reference loop {bench.reference_ms():.1f} ms", flush=True)
    for f in vehicles_figures():
        print(f"{f.name:72s}  {f.value:8.3f}  {f.unit}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
