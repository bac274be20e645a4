"""uuv-plot on a campaign folder (uuv-campaign --out DIR): its summary and its figures.

    uuv-plot runs/campaign-robustness                # figures into that folder
    uuv-plot runs/campaign-robustness --out figs --json stats.json

Read from the folder's results.jsonl and spec.toml (what uuv-campaign wrote),
over the flown runs (status ok):

- ``campaign_distributions.png``: a histogram of each headline metric, failed
  runs stacked on the passed ones: the RMS and max position and attitude
  errors of a run's worst phase (a robustness move, a cycle, else the run),
  robustness moves' time to reach and hold errors, the share of saturated
  periods, the range of the inertia estimates;
- ``campaign_scatter_position.png``, ``campaign_scatter_attitude.png``: the
  worst phase's position (attitude) error against each drawn dispersion that
  varies, failed runs in red, with Spearman's rank correlation (which
  dispersions the error follows): the RMS error, or for robustness moves the
  hold error (a move's RMS error is mostly its transit);
- ``campaign_bands.png``: percentile bands (5-95, 25-75) and the median of the
  position and attitude error over time across runs, from each run's error
  series (tools.campaign.runs: the largest error of each bin), robustness
  moves marked.

``--json FILE`` writes the pass rate and the percentiles of every metric.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from protocols.errors import ConfigError
from tools.campaign.report import PERCENTILES, ResultsFile, latest, summary
from tools.campaign.runs import RunRecord
from tools.campaign.spec import load_spec
from tools.plot import _pyplot, _save

STEM = "campaign"


def is_campaign(path: str | os.PathLike) -> bool:
    return os.path.isdir(path)


def _worst(prefix_suffix: str) -> Callable[[RunRecord], float]:
    """A run's worst phase value of a per-phase metric (pN.NAME), or its whole-run NAME without phases."""

    def value(r: RunRecord) -> float:
        m = dict(r.metrics)
        per_phase = [v for k, v in m.items() if k.startswith("p") and k.split(".", 1)[-1] == prefix_suffix
                     and k.split(".", 1)[0][1:].isdigit()]
        values = per_phase or ([m[prefix_suffix]] if prefix_suffix in m else [])
        finite = [v for v in values if math.isfinite(v)]
        return max(finite) if finite else math.nan

    return value


def _metric(name: str) -> Callable[[RunRecord], float]:
    return lambda r: dict(r.metrics).get(name, math.nan)


HEADLINES: tuple[tuple[str, Callable[[RunRecord], float]], ...] = (
    ("RMS position error, worst phase (m)", _worst("rms_position_m")),
    ("max position error, worst phase (m)", _worst("max_position_m")),
    ("RMS attitude error, worst phase (deg)", _worst("rms_angle_deg")),
    ("max attitude error, worst phase (deg)", _worst("max_angle_deg")),
    ("time to reach, slowest move (s)", _worst("reached_s")),
    ("hold position error, worst move (m)", _worst("hold_position_m")),
    ("hold attitude error, worst move (deg)", _worst("hold_angle_deg")),
    ("share of saturated control periods", _metric("saturated_share")),
    ("inertia estimate / start, min", _metric("theta_ratio_min")),
    ("inertia estimate / start, max", _metric("theta_ratio_max")),
)


def read_campaign(folder: str | os.PathLike):
    """(spec, records of the folder, latest per run, in index order); ConfigError when it holds no campaign."""
    folder = Path(folder)
    results, spec_path = folder / "results.jsonl", folder / "spec.toml"
    if not results.exists() or not spec_path.exists():
        raise ConfigError(f"{folder} is not a campaign folder: uuv-campaign --out writes results.jsonl and "
                          "spec.toml there (give uuv-plot a log file, or a campaign's folder)")
    records = latest(ResultsFile(results).read())
    if not records:
        raise ConfigError(f"{results} holds no finished run yet")
    return load_spec(spec_path), records


def _grid(plt, n: int, columns: int, size: tuple[float, float]):
    rows = max(1, math.ceil(n / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(size[0] * columns, size[1] * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat)


def _distributions(plt, flown: Sequence[RunRecord], out_dir: str, title: str) -> str | None:
    panels = []
    for label, value in HEADLINES:
        x = np.array([value(r) for r in flown])
        ok = np.array([r.passed for r in flown])
        if np.any(np.isfinite(x)):
            panels.append((label, x, ok))
    if not panels:
        return None
    fig, axes = _grid(plt, len(panels), 5, (3.2, 2.6))
    for ax, (label, x, ok) in zip(axes, panels):
        finite = np.isfinite(x)
        bins = np.histogram_bin_edges(x[finite], bins=min(30, max(5, int(np.sqrt(finite.sum())))))
        ax.hist([x[finite & ok], x[finite & ~ok]], bins=bins, stacked=True, color=["tab:blue", "tab:red"],
                label=["passed", "failed"])
        never = int((~finite).sum())
        ax.set_xlabel(label + (f"; {never} never" if never else ""), fontsize=8)
        ax.set_ylabel("runs")
    axes[0].legend(fontsize=8)
    return _save(plt, fig, out_dir, STEM, "distributions", f"{title}: error distributions over {len(flown)} runs")


def _varying_draws(flown: Sequence[RunRecord]) -> list[tuple[str, np.ndarray]]:
    names: list[str] = []
    for r in flown:
        names += [k for k, _ in r.draws if k not in names]
    out = []
    for name in names:
        x = np.array([dict(r.draws).get(name, math.nan) for r in flown])
        if np.sum(np.isfinite(x)) > 1 and np.nanmax(x) > np.nanmin(x):
            out.append((name, x))
    return out


def _scatter(plt, flown: Sequence[RunRecord], out_dir: str, title: str, label: str, name: str,
             value: Callable[[RunRecord], float]) -> str | None:
    from scipy.stats import spearmanr

    y = np.array([value(r) for r in flown])
    draws = _varying_draws(flown)
    if not draws or not np.any(np.isfinite(y)):
        return None
    ok = np.array([r.passed for r in flown])
    fig, axes = _grid(plt, len(draws), 6, (2.6, 2.2))
    for ax, (dname, x) in zip(axes, draws):
        both = np.isfinite(x) & np.isfinite(y)
        ax.scatter(x[both & ok], y[both & ok], s=6, color="tab:blue")
        ax.scatter(x[both & ~ok], y[both & ~ok], s=6, color="tab:red")
        rho = spearmanr(x[both], y[both]).statistic if both.sum() > 2 else math.nan
        ax.set_title(f"{dname}\nrho = {rho:+.2f}", fontsize=7)
        ax.tick_params(labelsize=6)
    return _save(plt, fig, out_dir, STEM, f"scatter_{name}", f"{title}: {label} against each dispersion "
                                                             "(red: failed runs; rho: Spearman)")


def _bands(plt, spec, flown: Sequence[RunRecord], out_dir: str, title: str) -> str | None:
    series = [r for r in flown if r.series_position_m]
    if not series:
        return None
    n = max(len(r.series_position_m) for r in series)
    bin_s = series[0].series_bin_s
    t = (np.arange(n) + 0.5) * bin_s

    def stack(attr: str) -> np.ndarray:
        out = np.full((len(series), n), math.nan)
        for i, r in enumerate(series):
            row = getattr(r, attr)
            out[i, :len(row)] = row
        return out

    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for ax, attr, label in ((axes[0], "series_position_m", "position error (m)"),
                            (axes[1], "series_angle_deg", "attitude error (deg)")):
        data = stack(attr)
        has = np.sum(np.isfinite(data), axis=0) > 0
        p = np.full((5, n), math.nan)
        p[:, has] = np.nanpercentile(data[:, has], (5, 25, 50, 75, 95), axis=0)
        ax.fill_between(t, p[0], p[4], color="tab:blue", alpha=0.2, label="5-95 %")
        ax.fill_between(t, p[1], p[3], color="tab:blue", alpha=0.4, label="25-75 %")
        ax.plot(t, p[2], color="tab:blue", label="median")
        ax.set_ylabel(label)
        if spec.scenario == "robustness":
            for k in range(1, len(spec.settings.moves)):
                ax.axvline(k * spec.settings.timing.move_s, color="grey", lw=0.8, ls="--")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[1].set_xlabel("time (s): " + ("the moves end to end, each against its target" if spec.scenario ==
                                       "robustness" else "from the scenario's start"))
    return _save(plt, fig, out_dir, STEM, "bands", f"{title}: the error over time across {len(series)} runs "
                                                   f"(largest of each {bin_s:g} s)")


def figures(folder: str | os.PathLike, out_dir: str | None = None) -> tuple[str, ...]:
    """Write the campaign's figures (module docstring); returns their paths."""
    spec, records = read_campaign(folder)
    flown = [r for r in records if r.status == "ok"]
    if not flown:
        raise ConfigError(f"{folder}: none of its {len(records)} runs flew (see results.jsonl's errors)")
    out_dir = out_dir or os.fspath(folder)
    os.makedirs(out_dir, exist_ok=True)
    plt = _pyplot()
    title = f"{spec.scenario} campaign (seed {spec.seed})"
    # robustness: the hold errors (a move's RMS error is mostly its transit, the size of the move)
    kind = "hold" if spec.scenario == "robustness" else "RMS"
    position = _worst("hold_position_m" if kind == "hold" else "rms_position_m")
    attitude = _worst("hold_angle_deg" if kind == "hold" else "rms_angle_deg")
    written = [_distributions(plt, flown, out_dir, title),
               _scatter(plt, flown, out_dir, title, f"{kind} position error of the worst phase", "position",
                        position),
               _scatter(plt, flown, out_dir, title, f"{kind} attitude error of the worst phase", "attitude",
                        attitude),
               _bands(plt, spec, flown, out_dir, title)]
    return tuple(p for p in written if p)


def statistics(records: Sequence[RunRecord]) -> dict[str, object]:
    flown = [r for r in records if r.status == "ok"]
    names: list[str] = []
    for r in flown:
        names += [k for k, _ in r.metrics if k not in names and not k.endswith(".passed")]
    metrics = {}
    for name in names:
        x = np.array([dict(r.metrics).get(name, math.nan) for r in flown], dtype=float)
        x = x[np.isfinite(x)]
        if len(x):
            metrics[name] = {f"p{p}": float(v) for p, v in zip(PERCENTILES, np.percentile(x, PERCENTILES))}
            metrics[name]["max"] = float(x.max())
    return {"runs": len(records), "flown": len(flown), "passed": sum(r.passed for r in records),
            "metrics": metrics}


def main(folder: str, out_dir: str | None, no_figures: bool, json_path: str | None) -> int:
    """uuv-plot's campaign branch: 0, or 1 with the reason on stderr."""
    try:
        spec, records = read_campaign(folder)
        written = () if no_figures else figures(folder, out_dir)
    except (ConfigError, OSError) as ex:
        print(f"error: {ex}", file=sys.stderr)
        return 1
    print(summary(spec.path, records, spec.runs))
    for path in written:
        print(f"  figure: {path}")
    if json_path:
        with open(json_path, "w", encoding="utf-8") as f:
            json.dump(statistics(records), f, indent=2)
    return 0
