"""Campaign speed: runs per second on the engines, and a run in process against the two-process lockstep stack.

    uuv-bench --only campaign                       # these figures in uuv-bench's table
    python -m tools.campaign.bench                  # the same, printed alone
    python -m tools.campaign.bench --robustness 3   # and the robustness matrix's nominal case, 3 of each

Throughput: the paper scenario (campaigns/paper.toml: its model error, cut to
PAPER_DURATION_S, one cycle of the square wave) as a campaign of whole runs on
1 and 2 workers of the process pool and on a 2-worker Dask LocalCluster,
timed from the engine's start (starting its workers included) to its last
record; runs per second = runs / that time, median of REPEATS. Scaling
efficiency = rate on 2 / (2 x rate on 1 pool worker): 100 % when the second
core is free and the runs share nothing.

Time per run: the same scenario without dispersions, in one process
(tools.campaign.runs) and through the two-process stack in lockstep
(uuv-plant + uuv-autopilot, tools.flight) at 1x real time, as ``uuv-sim
--scenario`` flies a streamed scenario (the ground station needs every
target tick); alternately, so a change of the machine's load hits both.
CPU time is this process's for an in-process run, this process's and its
children's (the stack's two processes, reaped when it stops) for a stack run,
which also pays for starting them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from tools import robustness, scenarios
from tools.campaign import engine
from tools.campaign.runs import RunRecord, run_one
from tools.campaign.spec import CampaignSpec, load_spec

PAPER_SPEC = Path(__file__).resolve().parents[2] / "campaigns" / "paper.toml"
PAPER_DURATION_S = 20.0
REPEATS = 3


def _cpu_s() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def paper_spec(duration_s: float = PAPER_DURATION_S) -> CampaignSpec:
    spec = load_spec(PAPER_SPEC)
    return dataclasses.replace(spec, settings=dataclasses.replace(spec.settings, duration_s=duration_s))


def runs_per_s(spec: CampaignSpec, runs: int, *, workers: int, dask: bool) -> float:
    """One campaign of runs (indices 0..runs-1) on the pool or a LocalCluster: runs / wall seconds."""
    got: list[RunRecord] = []
    t0 = time.perf_counter()
    if dask:
        engine.run_dask(spec, range(runs), got.append, workers=workers)
    else:
        engine.run_pool(spec, range(runs), got.append, workers=workers)
    wall = time.perf_counter() - t0
    bad = [r for r in got if r.status != "ok"]
    if len(got) != runs or bad:
        raise RuntimeError(f"the bench's campaign did not fly: {bad[0].error if bad else len(got)}")
    return runs / wall


def throughput(spec: CampaignSpec, runs_per_worker: int, repeats: int, say: Callable[[str], None]
               ) -> dict[str, float]:
    out = {}
    for name, workers, dask in (("pool 1", 1, False), ("pool 2", 2, False), ("LocalCluster 2", 2, True)):
        rates = []
        for _ in range(repeats):
            rates.append(runs_per_s(spec, runs_per_worker * workers, workers=workers, dask=dask))
            say(f"  {name}: {rates[-1]:.3f} runs/s")
        out[name] = statistics.median(rates)
    return out


def _stack_paper(spec: CampaignSpec, folder: Path) -> bool:
    from tools.flight import Flight

    scenario = spec.build_scenario()
    with Flight(folder, vehicle=spec.vehicle, params=scenario.parameters, max_speed=1.0) as flight:
        result = scenarios.run(flight.gcs, scenario, depth_m=spec.settings.depth_m)
    return result.completed


def per_run(repeats: int, say: Callable[[str], None], *, in_process: Callable[[Path], bool],
            stack: Callable[[Path], bool]) -> dict[str, dict[str, float]]:
    """Median wall and CPU seconds per run of each, alternating."""
    samples: dict[str, list[tuple[float, float, bool]]] = {"in process": [], "two-process stack": []}
    with tempfile.TemporaryDirectory(prefix="uuv-campaign-bench-") as tmp:
        for i in range(repeats):
            for name, fly in (("in process", in_process), ("two-process stack", stack)):
                wall0, cpu0 = time.perf_counter(), _cpu_s()
                ok = fly(Path(tmp) / f"{name.replace(' ', '_')}-{i}")
                wall, cpu = time.perf_counter() - wall0, _cpu_s() - cpu0
                samples[name].append((wall, cpu, ok))
                say(f"  {name} run {i + 1}: {wall:.1f} s wall, {cpu:.1f} s CPU, {'ok' if ok else 'FAILED'}")
    return {name: {"wall_s": statistics.median(r[0] for r in rows), "cpu_s": statistics.median(r[1] for r in rows),
                   "ok": float(all(r[2] for r in rows))} for name, rows in samples.items()}


def paper_per_run(spec: CampaignSpec, repeats: int, say: Callable[[str], None]) -> dict[str, dict[str, float]]:
    nominal = dataclasses.replace(spec, dispersions=())
    return per_run(repeats, say, in_process=lambda folder: run_one(nominal, 0, folder).status == "ok",
                   stack=lambda folder: _stack_paper(nominal, folder))


def robustness_per_run(repeats: int, say: Callable[[str], None]) -> dict[str, dict[str, float]]:
    """The robustness matrix's nominal case (all five moves), in process and through the stack."""
    from sitl.main import build_parser, plant_setup
    from tools.campaign.inprocess import InProcessFlight, StackSetup
    from uuv_autopilot.controller_log import read_log
    from uuv_autopilot.vehicles import load_vehicle

    def in_process(folder: Path) -> bool:
        setup = StackSetup(plant=plant_setup(build_parser().parse_args([]), load_vehicle("bluerov2_heavy")))
        with InProcessFlight(setup, folder) as flight:
            starts = robustness.fly_moves(flight)
            truth = flight.truth()
            controller = read_log(flight.stack.controller_log_path)
        return all(r.passed for r in robustness.evaluate("nominal", "bluerov2_heavy", truth, controller, starts))

    def stack(folder: Path) -> bool:
        return all(r.passed for r in robustness.fly_case("bluerov2_heavy", robustness.CASES[0], folder))

    return per_run(repeats, say, in_process=in_process, stack=stack)


def figures(*, quick: bool = False, say: Callable[[str], None] = lambda line: None) -> list:
    """uuv-bench's campaign section (module docstring); quick: a smoke run, the figures rough."""
    from tools.bench import Figure

    duration = 2.0 if quick else PAPER_DURATION_S
    spec = paper_spec(duration)
    what = f"paper scenario, {duration:g} s"
    rates = throughput(spec, 1 if quick else 6, 1 if quick else REPEATS, say)
    one = rates["pool 1"]
    out = [
        Figure("campaign", f"campaign runs per second, {what} + model error, 1 pool worker", one, "runs/s"),
        Figure("campaign", "campaign runs per second, the same, 2 pool workers", rates["pool 2"], "runs/s"),
        Figure("campaign", "campaign runs per second, the same, 2-worker Dask LocalCluster",
               rates["LocalCluster 2"], "runs/s"),
        Figure("campaign", "campaign scaling efficiency, 2 pool workers / (2 x 1 worker)",
               100.0 * rates["pool 2"] / (2.0 * one), "%"),
        Figure("campaign", "campaign scaling efficiency, 2-worker LocalCluster / (2 x 1 pool worker)",
               100.0 * rates["LocalCluster 2"] / (2.0 * one), "%"),
    ]
    per = paper_per_run(spec, 1 if quick else REPEATS, say)
    mine, stack = per["in process"], per["two-process stack"]
    if not (mine["ok"] and stack["ok"]):
        raise RuntimeError(f"a run of the per-run comparison did not complete: {per}")
    out += [
        Figure("campaign", f"one run, {what} nominal, in process: CPU", mine["cpu_s"], "s"),
        Figure("campaign", f"one run, {what} nominal, in process: wall", mine["wall_s"], "s"),
        Figure("campaign", "the same through the two-process lockstep stack at 1x: CPU (both processes)",
               stack["cpu_s"], "s"),
        Figure("campaign", "the same through the two-process lockstep stack at 1x: wall", stack["wall_s"], "s"),
        Figure("campaign", "runs per core, in process / two-process stack (CPU per run of the stack / in process)",
               stack["cpu_s"] / mine["cpu_s"], "x"),
    ]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.campaign.bench", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a smoke run: one repetition, a 2 s scenario")
    p.add_argument("--robustness", type=int, metavar="N", default=0,
                   help="also time N runs of the robustness matrix's nominal case each way")
    args = p.parse_args(argv)
    os.environ.setdefault("MAVLINK20", "1")
    print(f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}", flush=True)

    def say(line: str) -> None:
        print(line, flush=True)

    for f in figures(quick=args.quick, say=say):
        print(f"{f.name:<90} {f.value:9.3f} {f.unit:<7} {f.target}", flush=True)
    if args.robustness:
        r = robustness_per_run(args.robustness, say)
        for name, v in r.items():
            print(f"robustness nominal, {name}: {v['wall_s']:.1f} s wall/run, {v['cpu_s']:.1f} s CPU/run, "
                  f"{60.0 / v['cpu_s']:.2f} runs/min/core{'' if v['ok'] else ' (a run FAILED)'}", flush=True)
    print(f"load {os.getloadavg()[0]:.1f} at the end", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
