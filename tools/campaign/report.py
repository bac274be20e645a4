"""A campaign's results: the records as they come (JSON lines), the tables (Parquet, CSV), the printed summary.

``results.jsonl`` gets one line per finished run, written and flushed as it
arrives, so a stopped campaign keeps every run it finished and ``--resume``
knows which are left. ``results.parquet`` (and ``results.csv`` on request) is
the table, one row per run in index order: its index, seed, status, pass,
wall and simulation time, its drawn dispersions, its metrics
(tools.campaign.runs), the failsafes and the error. ``series.parquet`` holds
every run's error over time (index, time_s at the bin's start,
position_error_m, angle_error_deg), for the percentile bands of uuv-plot.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from protocols.errors import ConfigError
from tools.campaign.runs import RunRecord

PERCENTILES = (5, 50, 95)


class ResultsFile:
    """results.jsonl of a campaign folder: read back what is there, append what arrives."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def read(self) -> list[RunRecord]:
        if not self.path.exists():
            return []
        records = []
        lines = self.path.read_text(encoding="utf-8").splitlines()
        for number, line in enumerate(lines, start=1):
            if line.strip():
                try:
                    d = json.loads(line)
                except json.JSONDecodeError:
                    if number == len(lines):  # a process killed while it wrote: that run is flown again
                        break
                    raise ConfigError(f"{self.path}:{number}: not a run record (JSON): {line[:60]!r}") from None
                d["draws"] = tuple(tuple(x) for x in d["draws"])
                d["metrics"] = tuple(tuple(x) for x in d["metrics"])
                for key in ("phases", "series_position_m", "series_angle_deg"):
                    d[key] = tuple(d.get(key, ()))
                records.append(RunRecord(**d))
        return records

    def append(self, record: RunRecord) -> None:
        with self.path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(asdict(record)) + "\n")  # one write: a Ctrl-C lands before or after it


def latest(records: Sequence[RunRecord]) -> list[RunRecord]:
    """One record per index (the last written), in index order."""
    by_index = {r.index: r for r in records}
    return [by_index[k] for k in sorted(by_index)]


def _columns(rows: Sequence[dict[str, object]]) -> list[str]:
    names: list[str] = []
    for row in rows:
        names += [k for k in row if k not in names]
    return names


TEXT_COLUMNS = ("status", "failsafes", "failure", "error")
INT_COLUMNS = ("index", "seed")


def write_parquet(path: Path, records: Sequence[RunRecord]) -> None:
    """The table as Parquet: index and seed int64, passed bool, text columns string, every other column
    float64 (a run without that draw or metric, one that raised, has null there)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [r.row() for r in records]
    columns = {}
    for name in _columns(rows):
        values = [row.get(name) for row in rows]
        if name in INT_COLUMNS:
            columns[name] = pa.array(values, pa.int64())
        elif name == "passed":
            columns[name] = pa.array([None if v is None else bool(v) for v in values], pa.bool_())
        elif name in TEXT_COLUMNS:
            columns[name] = pa.array(values, pa.string())
        else:
            columns[name] = pa.array(values, pa.float64())
    pq.write_table(pa.table(columns), path)


def write_series(path: Path, records: Sequence[RunRecord]) -> None:
    """Every flown run's error over time, one row per run and bin (long format)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    index: list[int] = []
    time_s: list[float] = []
    pos: list[float] = []
    ang: list[float] = []
    for r in records:
        n = len(r.series_position_m)
        index += [r.index] * n
        time_s += [i * r.series_bin_s for i in range(n)]
        pos += list(r.series_position_m)
        ang += list(r.series_angle_deg)
    pq.write_table(pa.table({"index": pa.array(index, pa.int64()), "time_s": pa.array(time_s, pa.float64()),
                             "position_error_m": pa.array(pos, pa.float64()),
                             "angle_error_deg": pa.array(ang, pa.float64())}), path)


def write_csv(path: Path, records: Sequence[RunRecord]) -> None:
    rows = [r.row() for r in records]
    names = _columns(rows)
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=names)
        w.writeheader()
        for row in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})


def summary(spec_path: str, records: Sequence[RunRecord], total: int, worst: int = 5) -> str:
    """Pass rate, percentiles of every metric over the flown runs, the failures and worst runs with replays."""
    flown = [r for r in records if r.status == "ok"]
    passed = sum(r.passed for r in flown)
    lines = [f"campaign {spec_path}: {len(records)} of {total} runs finished, {len(flown)} flown, "
             f"{passed} passed ({100.0 * passed / max(len(records), 1):.1f} %), "
             f"{sum(r.status == 'error' for r in records)} raised, {sum(r.status == 'lost' for r in records)} lost"]
    if flown:
        phases = flown[0].phases
        if phases:
            lines.append("  phases: " + ", ".join(f"p{i} = {p}" for i, p in enumerate(phases, start=1)))
        names = [k for k, _ in flown[0].metrics if not k.endswith(".passed")] + ["wall_s", "sim_s"]
        width = max(len(n) for n in names)
        head = " ".join(f"{'p' + str(p):>10}" for p in PERCENTILES)
        lines.append(f"  {'metric':<{width}} {head} {'max':>10}")
        for name in names:
            x = np.array([_value(r, name) for r in flown], dtype=float)
            x = x[np.isfinite(x)]
            if not len(x):
                lines.append(f"  {name:<{width}} {'(none finite)':>10}")
                continue
            cells = " ".join(f"{v:10.4g}" for v in np.percentile(x, PERCENTILES))
            never = len(flown) - len(x)
            lines.append(f"  {name:<{width}} {cells} {x.max():10.4g}" + (f"  ({never} never)" if never else ""))
        hit: dict[str, int] = {}
        for r in flown:
            for f in filter(None, r.failsafes.split("|")):
                hit[f] = hit.get(f, 0) + 1
        if hit:
            lines.append("  failsafes hit: " + ", ".join(f"{k} in {v} runs" for k, v in sorted(hit.items())))
    failed = [r for r in records if not r.passed]
    if failed:
        lines.append(f"  failed runs ({len(failed)}), each replayed alone with its logs by the command shown:")
        for r in failed[:50]:
            why = r.error.strip().splitlines()[-1] if r.error.strip() else r.failure
            lines.append(f"    run {r.index} ({r.status}): {why}  ->  uuv-campaign {spec_path} --replay {r.index}")
        if len(failed) > 50:
            lines.append(f"    ... and {len(failed) - 50} more (results.csv)")
    ranked = sorted((r for r in flown if math.isfinite(_worst_rms(r))), key=_worst_rms, reverse=True)[:worst]
    if ranked:
        what = "hold position error" if "p1.hold_position_m" in dict(ranked[0].metrics) else "RMS position error"
        lines.append(f"  the {len(ranked)} worst runs by {what} (of their worst phase), each replayed "
                     "alone with its logs by the command shown:")
        for r in ranked:
            lines.append(f"    run {r.index}: {_worst_rms(r):.4g} m{'' if r.passed else ' (failed)'}  ->  "
                         f"uuv-campaign {spec_path} --replay {r.index}")
    return "\n".join(lines)


def _value(r: RunRecord, name: str) -> float:
    if name in ("wall_s", "sim_s"):
        return getattr(r, name)
    return dict(r.metrics).get(name, math.nan)


def _worst_rms(r: RunRecord) -> float:
    """The worst phase's position error: robustness moves, their hold error (the transit's RMS is the move's
    size); other scenarios, their RMS error."""
    m = dict(r.metrics)
    values = [v for k, v in m.items() if k.startswith("p") and k.endswith(".hold_position_m")]
    values = values or [v for k, v in m.items() if k.startswith("p") and k.endswith(".rms_position_m")]
    if not values and "rms_position_m" in m:  # a streamed scenario without complete cycles: the whole run
        values = [m["rms_position_m"]]
    return max(values) if values else math.nan
