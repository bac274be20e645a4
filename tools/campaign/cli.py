"""uuv-campaign: a seeded Monte Carlo campaign of whole closed loops, each in one process.

    uuv-campaign campaigns/robustness.toml                 # a process pool over this machine's cores
    uuv-campaign SPEC.toml --workers 2 --out runs/c1       # two worker processes, results in runs/c1
    uuv-campaign SPEC.toml --dask tcp://10.0.0.5:8786      # on a running Dask scheduler's cluster
    uuv-campaign SPEC.toml --dask local --workers 4        # on a Dask LocalCluster started here
    uuv-campaign SPEC.toml --runs 50                       # the campaign's first 50 runs only
    uuv-campaign SPEC.toml --resume --out runs/c1          # the runs a stopped campaign had left
    uuv-campaign SPEC.toml --replay 17                     # run 17 alone, here, with its full logs
    uuv-plot runs/c1                                       # the campaign's figures

The spec format is in tools/campaign/spec.py. Results (tools/campaign/report.py) go to
--out (default runs/campaign-SPEC): results.jsonl as runs finish, then results.parquet
(one row per run), series.parquet (each run's error over time), results.csv with --csv,
and the printed summary, at the end or at Ctrl-C (or SIGTERM), which stops cleanly and
keeps what finished. Exit status: 0 when every run passed, 1 when some failed, 2 for a bad spec or
option, 130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TextIO

from protocols.errors import ConfigError
from tools.campaign import engine
from tools.campaign.report import ResultsFile, latest, summary, write_csv, write_parquet, write_series
from tools.campaign.runs import RunRecord, run_one
from tools.campaign.spec import CampaignSpec, load_spec

PROGRESS_PERIOD_S = 10.0  # not a terminal: a progress line this often (and at the end)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uuv-campaign", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n".join(__doc__.splitlines()[2:]))
    p.add_argument("spec", help="the campaign spec (TOML)")
    p.add_argument("--out", metavar="DIR", help="results folder (default runs/campaign-SPEC)")
    engines = p.add_mutually_exclusive_group()
    engines.add_argument("--dask", metavar="ADDRESS",
                         help="run on Dask: a scheduler's address (tcp://HOST:PORT), or local for a LocalCluster here "
                              "(default: a process pool here)")
    engines.add_argument("--serial", action="store_true", help="every run in this process, one after another")
    p.add_argument("--workers", type=int, metavar="N",
                   help=f"worker processes of the pool or the LocalCluster (default: one per core, {engine.cores()})")
    p.add_argument("--runs", type=int, metavar="N",
                   help="only the first N runs (0..N-1: the same runs as in the whole campaign, whose run k "
                        "depends on the seed and k alone)")
    p.add_argument("--csv", action="store_true", help="also write the table as results.csv")
    p.add_argument("--resume", action="store_true", help="run only what the results folder does not have yet")
    p.add_argument("--replay", type=int, metavar="K", help="run K alone in this process, its full logs kept")
    return p


def _say(text: str) -> None:
    print(f"uuv-campaign: {text}", file=sys.stderr, flush=True)


def replay(spec: CampaignSpec, index: int, out: Path) -> int:
    folder = out / f"replay-{index}"
    record = run_one(spec, index, folder)
    (folder / "record.json").write_text(json.dumps(asdict(record), indent=1) + "\n", encoding="utf-8")
    print(summary(spec.path, [record], 1), flush=True)
    print(f"run {index}: logs in {folder} (truth.csv, controller.csv; uuv-plot FILE draws them)", flush=True)
    return 0 if record.passed else 1


class Progress:
    """Runs done, failures so far and an ETA: on a terminal one line redrawn at every run, otherwise a line
    every PROGRESS_PERIOD_S and at the end."""

    def __init__(self, total: int, already: int, stream: TextIO | None = None) -> None:
        self.total, self.done, self.failed = total, already, 0
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self._fresh = 0
        self._start = time.monotonic()
        self._last = -float("inf")

    def __call__(self, record: RunRecord) -> None:
        self.done += 1
        self._fresh += 1
        self.failed += not record.passed
        now = time.monotonic()
        if self.tty or now - self._last >= PROGRESS_PERIOD_S or self.done == self.total:
            self._last = now
            self._show(now)

    def line(self, now: float) -> str:
        rate = self._fresh / max(now - self._start, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        filled = round(24 * self.done / max(self.total, 1))
        return (f"[{'#' * filled}{'.' * (24 - filled)}] {self.done}/{self.total} runs, {self.failed} failed so far, "
                f"{60.0 * rate:.1f} runs/min, ETA {_duration(eta)}")

    def _show(self, now: float) -> None:
        if self.tty:
            self.stream.write(f"\r\x1b[K{self.line(now)}")
        else:
            self.stream.write(f"uuv-campaign: {self.line(now)}\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _stop(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _duration(seconds: float) -> str:
    if seconds == float("inf"):
        return "unknown"
    minutes, s = divmod(int(round(seconds)), 60)
    hours, m = divmod(minutes, 60)
    return f"{hours}h{m:02d}m" if hours else f"{m}m{s:02d}s"


def run(args: argparse.Namespace) -> int:
    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else Path("runs") / f"campaign-{spec.name}"
    if args.replay is not None:
        if not 0 <= args.replay < spec.runs:
            raise ConfigError(f"--replay {args.replay}: {spec.path} has runs 0..{spec.runs - 1}")
        return replay(spec, args.replay, out)
    total = spec.runs if args.runs is None else args.runs
    if not 1 <= total <= spec.runs:
        raise ConfigError(f"--runs {total}: {spec.path} has {spec.runs} runs; give 1..{spec.runs}")
    out.mkdir(parents=True, exist_ok=True)
    results = ResultsFile(out / "results.jsonl")
    previous = results.read()
    spec_copy = out / "spec.toml"
    text = Path(spec.path).read_text(encoding="utf-8")
    if previous and not args.resume:
        raise ConfigError(f"{out} already holds {len(previous)} results: give --resume to continue that campaign, "
                          "or another --out")
    if previous and spec_copy.exists() and spec_copy.read_text(encoding="utf-8") != text:
        raise ConfigError(f"--resume: {spec.path} differs from the spec {out} was started with ({spec_copy})")
    spec_copy.write_text(text, encoding="utf-8")
    done = {r.index for r in previous if r.status != "lost" and r.index < total}
    todo = [k for k in range(total) if k not in done]
    workers = args.workers or engine.cores()
    where = ("in this process" if args.serial else f"on Dask {args.dask}" if args.dask
             else f"on {min(workers, max(len(todo), 1))} worker processes")
    _say(f"{spec.path}: {total} of its {spec.runs} runs of {spec.scenario} on {spec.vehicle} (seed {spec.seed}), "
         f"{len(todo)} to go {where}, results in {out}")
    progress = Progress(total, len(done))

    def on_result(record: RunRecord) -> None:
        results.append(record)
        progress(record)

    interrupted = False
    previous_term = signal.signal(signal.SIGTERM, _stop)  # kill PID stops cleanly too (a background job's
    try:                                                   # SIGINT is ignored by its shell)
        if args.serial:
            engine.run_serial(spec, todo, on_result)
        elif args.dask:
            engine.run_dask(spec, todo, on_result, address=args.dask, workers=args.workers)
        else:
            engine.run_pool(spec, todo, on_result, workers=workers)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        signal.signal(signal.SIGTERM, previous_term)
        progress.close()
    records = [r for r in latest(results.read()) if r.index < total]
    write_parquet(out / "results.parquet", records)
    write_series(out / "series.parquet", records)
    tables = [out / "results.parquet", out / "series.parquet"]
    if args.csv:
        write_csv(out / "results.csv", records)
        tables.append(out / "results.csv")
    print(summary(spec.path, records, total), flush=True)
    _say(f"results: {', '.join(map(str, tables))}; figures: uuv-plot {out}")
    if interrupted:
        _say(f"stopped: {len(records)} of {total} runs kept; uuv-campaign {spec.path} --out {out} --resume "
             f"{'' if total == spec.runs else f'--runs {total} '}runs the rest")
        return 130
    return 0 if all(r.passed for r in records) and len(records) == total else 1


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    os.environ.setdefault("MAVLINK20", "1")
    if args.workers is not None and args.workers < 1:
        print("uuv-campaign: error: --workers must be at least 1", file=sys.stderr)
        return 2
    if args.workers is not None and args.dask not in (None, engine.LOCAL):
        print("uuv-campaign: error: --workers sizes the process pool or --dask local; a running cluster has its own "
              "workers", file=sys.stderr)
        return 2
    if args.workers is not None and args.serial:
        print("uuv-campaign: error: --workers is for the process pool or --dask local, not --serial", file=sys.stderr)
        return 2
    try:
        return run(args)
    except ConfigError as ex:
        print(f"uuv-campaign: error: {ex}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
