"""One campaign run: draw it, fly it in process, measure it; a small record whatever happens.

:func:`run_one` is what a worker executes. It never raises for a run that
went wrong: an exception inside the run becomes a record with status
``error``, its traceback and its seed (the campaign goes on, the run can be
replayed). The logs go to a temporary folder that is removed afterwards,
unless a folder is given (``uuv-campaign --replay K`` keeps them).

Metrics (all from the plant's ground truth and the autopilot's controller log
of the run, the same files uuv-plot reads):

- per phase (a robustness move, or a cycle of a periodic scenario, else the
  whole run): RMS and max position error (m) and attitude error (deg);
  robustness moves also the time to reach the target (s, NaN: never) and the
  worst error of their hold window;
- ``saturated_share``: the fraction of control periods the allocator saturated;
- ``theta_ratio_min`` / ``theta_ratio_max``: the range of the inertia estimates
  over their start values (how far the adaptation went);
- ``failsafes``: the autopilot's failsafes that triggered (names, ``|``-joined);
- the error over time, for percentile bands across runs (uuv-plot on a
  campaign): the largest position (m) and attitude (deg) error of each of
  SERIES_BINS equal bins (fewer when its samples are sparser) of the scenario's span (robustness: the moves
  end to end, each against its own target; streamed: the scenario's
  duration, the ground station's errors), NaN where a run has no sample;
- ``passed``: robustness: every move passed (tools.robustness: reached within
  tolerance by reach_s and held, no saturation while holding, theta^ inside
  its bounds); a streamed scenario: it completed (armed in GUIDED to the
  end) with RMS errors within the spec's limits, by default the scenario's
  own tolerances (uuv-gcs run --list).
"""

from __future__ import annotations

import logging
import math
import shutil
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tools import robustness, scenarios
from tools.campaign.draws import RunDraws, draw, stack_setup
from tools.campaign.inprocess import InProcessFlight
from tools.campaign.spec import CampaignSpec
from tools.cycle_metrics import per_cycle
from uuv_autopilot.controller_log import read_log

TAIL_S = 0.3  # simulation time run on after a streamed scenario's last target, as uuv-sim does
SERIES_BINS = 100  # a run's error-over-time series: small enough for every record, fine enough for bands


@dataclass(frozen=True)
class RunRecord:
    """One row of the results table."""

    index: int
    seed: int
    status: str  # ok (flown, passed or not) or error (the run raised: see error)
    passed: bool
    wall_s: float
    sim_s: float
    draws: tuple[tuple[str, float], ...] = ()
    metrics: tuple[tuple[str, float], ...] = ()
    failsafes: str = ""
    error: str = ""
    failure: str = ""  # a flown run that did not pass: why
    phases: tuple[str, ...] = field(default=())  # the phase names, in order (p1 = phases[0], ...)
    series_bin_s: float = 0.0  # the error series' bin width (bin i spans i * series_bin_s ..)
    series_position_m: tuple[float, ...] = ()
    series_angle_deg: tuple[float, ...] = ()

    def row(self) -> dict[str, object]:
        out: dict[str, object] = {"index": self.index, "seed": self.seed, "status": self.status,
                                  "passed": int(self.passed), "wall_s": self.wall_s, "sim_s": self.sim_s}
        out.update(dict(self.draws))
        out.update(dict(self.metrics))
        out["failsafes"] = self.failsafes
        out["failure"] = self.failure
        out["error"] = self.error
        return out


def run_one(spec: CampaignSpec, index: int, log_dir: str | Path | None = None) -> RunRecord:
    """Run index of spec (module docstring); its logs in log_dir when given, else removed."""
    # failsafes are in the record; the levels are put back, for a caller in the same process (tests, --serial)
    loggers = [logging.getLogger(name) for name in ("uuv-autopilot", "uuv_autopilot", "sitl", "protocols")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    wall0 = time.perf_counter()
    folder = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix=f"uuv-campaign-{index}-"))
    d: RunDraws | None = None
    sim_s = 0.0
    try:
        d = draw(spec, index)
        with InProcessFlight(stack_setup(spec, d), folder) as flight:
            try:
                if spec.scenario == "robustness":
                    metrics, failure, phases, series = _robustness(spec, flight)
                else:
                    metrics, failure, phases, series = _streamed(spec, flight, folder)
            finally:
                sim_s = flight.sim_time()
            failsafes = "|".join(flight.failsafes())
        return RunRecord(index, spec.seed, "ok", not failure, time.perf_counter() - wall0, sim_s, d.values,
                         tuple(metrics), failsafes, failure=failure, phases=phases, series_bin_s=series[0],
                         series_position_m=series[1], series_angle_deg=series[2])
    except Exception:
        return RunRecord(index, spec.seed, "error", False, time.perf_counter() - wall0, sim_s,
                         d.values if d is not None else (), error=traceback.format_exc(limit=8))
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)
        if log_dir is None:
            shutil.rmtree(folder, ignore_errors=True)


Series = tuple[float, tuple[float, ...], tuple[float, ...]]


def error_series(t: np.ndarray, e_pos: np.ndarray, e_ang: np.ndarray, span_s: float, sample_s: float) -> Series:
    """(bin width, largest position error per bin, largest attitude error per bin) over 0..span_s: SERIES_BINS
    bins, fewer when the samples (sample_s apart) are too sparse for that many."""
    bin_s = max(span_s / SERIES_BINS, sample_s)
    n = max(1, math.ceil(span_s / bin_s - 1e-9))
    inside = (t >= 0.0) & (t <= span_s + 1e-9)
    k = np.minimum(np.floor(t[inside] / bin_s + 1e-9).astype(int), n - 1)  # a sample at a bin's start is in it
    out = []
    for e in (e_pos, e_ang):
        peak = np.full(n, math.nan)
        np.fmax.at(peak, k, e[inside])
        out.append(tuple(float(x) for x in peak))
    return bin_s, out[0], out[1]


def _common(flight, controller, t0: float, names: tuple[str, ...]) -> list[tuple[str, float]]:
    """saturated_share and the theta^ ratio range over the controller log's rows from t0."""
    sel = controller["time_s"] >= t0
    inertia = [n for n in names if n.startswith("m_") and not n.startswith("m_dist_")]
    theta = np.column_stack([controller[f"theta_{n}"] for n in inertia])[sel]
    ratio = theta / theta[0] if len(theta) else np.full((1, 1), math.nan)
    sat = controller["saturated"][sel]
    return [("saturated_share", float(np.mean(sat != 0)) if len(sat) else math.nan),
            ("theta_ratio_min", float(np.nanmin(ratio))), ("theta_ratio_max", float(np.nanmax(ratio)))]


Outcome = tuple[list[tuple[str, float]], str, tuple[str, ...], Series]  # metrics, failure ("": passed), phases


def _robustness(spec: CampaignSpec, flight) -> Outcome:
    moves, timing = spec.settings.moves, spec.settings.timing
    starts = robustness.fly_moves(flight, moves, timing)
    flight.stack.flush()
    truth = flight.truth()
    controller = read_log(flight.stack.controller_log_path)
    results = robustness.evaluate(spec.name, spec.vehicle, truth, controller, starts, moves, timing)
    metrics: list[tuple[str, float]] = []
    for i, r in enumerate(results, start=1):
        metrics += [(f"p{i}.rms_position_m", r.rms_position_m), (f"p{i}.max_position_m", r.max_position_m),
                    (f"p{i}.rms_angle_deg", r.rms_angle_deg), (f"p{i}.max_angle_deg", r.max_angle_deg),
                    (f"p{i}.reached_s", math.nan if r.reached_s is None else r.reached_s),
                    (f"p{i}.hold_position_m", r.hold_position_m), (f"p{i}.hold_angle_deg", r.hold_angle_deg),
                    (f"p{i}.passed", float(r.passed))]
    names, _, _ = robustness.theta_bounds(spec.vehicle)
    metrics += _common(flight, controller, starts[0], names)
    parts = robustness.move_errors(truth, starts, moves, timing)
    t = np.concatenate([t_move + i * timing.move_s for i, (t_move, _, _) in enumerate(parts)])
    e_pos = np.concatenate([p[1] for p in parts])
    e_ang = np.concatenate([p[2] for p in parts])
    series = error_series(t, e_pos, e_ang, len(moves) * timing.move_s, 1.0 / spec.rate_hz)
    failed = [m.name for m, r in zip(moves, results) if not r.passed]
    return metrics, ("failed: " + ", ".join(failed)) if failed else "", tuple(m.name for m in moves), series


def _streamed(spec: CampaignSpec, flight, folder: Path) -> Outcome:
    scenario = spec.build_scenario()
    csv_path = folder / f"scenario-{scenario.name}.csv"
    result = scenarios.run(flight.gcs, scenario, depth_m=spec.settings.depth_m, csv_path=str(csv_path))
    flight.run_for(TAIL_S)
    flight.stack.flush()
    log = scenarios.read_scenario_log(csv_path)
    t, e_pos, e_ang = log["time_s"], log["err_pos_m"], log["err_angle_deg"]
    if scenario.cycle_s:
        cycles = per_cycle(t, e_pos, e_ang, scenario.cycle_s, origin_s=0.0)
        phases = tuple(f"cycle {c.cycle}" for c in cycles)
        rows = [(c.rms_position_error_m, c.max_position_error_m, c.rms_attitude_error_deg, c.max_attitude_error_deg)
                for c in cycles]
    else:
        phases = ("run",)
        rows = [(result.rms_position_error_m, result.max_position_error_m, result.rms_attitude_error_deg,
                 result.max_attitude_error_deg)]
    metrics: list[tuple[str, float]] = []
    for i, (rp, mp, ra, ma) in enumerate(rows, start=1):
        metrics += [(f"p{i}.rms_position_m", rp), (f"p{i}.max_position_m", mp), (f"p{i}.rms_angle_deg", ra),
                    (f"p{i}.max_angle_deg", ma)]
    metrics += [("rms_position_m", result.rms_position_error_m), ("max_position_m", result.max_position_error_m),
                ("rms_angle_deg", result.rms_attitude_error_deg), ("max_angle_deg", result.max_attitude_error_deg),
                ("ticks_skipped", float(result.ticks_skipped))]
    controller = read_log(flight.stack.controller_log_path)
    t0 = float(controller["time_s"][-1]) - result.vehicle_duration_s
    names, _, _ = robustness.theta_bounds(spec.vehicle)
    metrics += _common(flight, controller, t0, names)
    limit_p = spec.settings.max_rms_position_m or scenario.position_tolerance_m
    limit_a = spec.settings.max_rms_attitude_deg or scenario.attitude_tolerance_deg
    failure = "; ".join(
        ([] if result.completed else [result.reason or "did not complete"])
        + ([] if result.rms_position_error_m <= limit_p else
           [f"RMS position error {result.rms_position_error_m:.3g} m > {limit_p:g} m"])
        + ([] if result.rms_attitude_error_deg <= limit_a else
           [f"RMS attitude error {result.rms_attitude_error_deg:.3g} deg > {limit_a:g} deg"]))
    return metrics, failure, phases, error_series(t, e_pos, e_ang, scenario.duration_s, 1.0 / scenario.rate_hz)
