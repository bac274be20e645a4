"""Runs per minute per core of the robustness scenario: in one process against the two-process lockstep stack.

    python -m tools.campaign.bench --runs 3

Both fly the same thing: the nominal case of the robustness matrix (tools.robustness,
all five moves, MOVE_S each), one after the other, alternating in-process and stack
runs so that a change in the machine's load hits both. Each run's wall time and CPU
time are measured: this process's for an in-process run, this process's and its
children's (uuv-plant, uuv-autopilot, reaped when the stack stops) for a stack run,
which also pays for starting the two processes, as a campaign through the stack would.
Runs per minute per core = 60 / CPU seconds per run. Medians are printed.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from tools import robustness
from tools.campaign.inprocess import InProcessFlight, StackSetup
from uuv_autopilot.controller_log import read_log


def _cpu_s() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _in_process(folder: Path) -> bool:
    from sitl.main import build_parser, plant_setup
    from uuv_autopilot.vehicles import load_vehicle

    setup = StackSetup(plant=plant_setup(build_parser().parse_args([]), load_vehicle("bluerov2_heavy")))
    with InProcessFlight(setup, folder) as flight:
        starts = robustness.fly_moves(flight)
        truth = flight.truth()
        controller = read_log(flight.stack.controller_log_path)
    return all(r.passed for r in robustness.evaluate("nominal", "bluerov2_heavy", truth, controller, starts))


def _stack(folder: Path) -> bool:
    return all(r.passed for r in robustness.fly_case("bluerov2_heavy", robustness.CASES[0], folder))


def measure(runs: int, say=print) -> dict[str, dict[str, float]]:
    samples: dict[str, list[tuple[float, float, bool]]] = {"in-process": [], "two-process stack": []}
    with tempfile.TemporaryDirectory(prefix="uuv-campaign-bench-") as tmp:
        for i in range(runs):
            for name, fly in (("in-process", _in_process), ("two-process stack", _stack)):
                wall0, cpu0 = time.perf_counter(), _cpu_s()
                ok = fly(Path(tmp) / f"{name.replace(' ', '_')}-{i}")
                wall, cpu = time.perf_counter() - wall0, _cpu_s() - cpu0
                samples[name].append((wall, cpu, ok))
                say(f"  {name} run {i + 1}: {wall:.1f} s wall, {cpu:.1f} s CPU, {'pass' if ok else 'FAIL'}")
    out = {}
    for name, rows in samples.items():
        wall = statistics.median(r[0] for r in rows)
        cpu = statistics.median(r[1] for r in rows)
        out[name] = {"wall_s": wall, "cpu_s": cpu, "runs_per_min_per_core": 60.0 / cpu,
                     "passed": float(all(r[2] for r in rows))}
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.campaign.bench", description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3, help="runs of each (default 3)")
    args = p.parse_args(argv)
    os.environ.setdefault("MAVLINK20", "1")
    print(f"robustness scenario (nominal, {len(robustness.MOVES)} moves of {robustness.MOVE_S:g} s), "
          f"{args.runs} runs each, medians; {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}", flush=True)
    result = measure(args.runs, say=lambda line: print(line, flush=True))
    for name, r in result.items():
        print(f"{name:<18} {r['wall_s']:7.1f} s wall/run {r['cpu_s']:7.1f} s CPU/run "
              f"{r['runs_per_min_per_core']:6.2f} runs/min/core{'' if r['passed'] else '  (a run FAILED)'}")
    ratio = result["two-process stack"]["cpu_s"] / result["in-process"]["cpu_s"]
    print(f"in-process: {ratio:.2f}x the runs per core of the two-process stack", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
