"""uuv-campaign: a seeded Monte Carlo campaign of whole closed loops, each in one process, on Dask.

    uuv-campaign campaigns/robustness.toml                 # on a LocalCluster of this machine's cores
    uuv-campaign SPEC.toml --workers 2 --out runs/c1       # two local workers, results in runs/c1
    uuv-campaign SPEC.toml --dask tcp://10.0.0.5:8786      # on a running Dask scheduler's cluster
    uuv-campaign SPEC.toml --resume --out runs/c1          # the runs a stopped campaign had left
    uuv-campaign SPEC.toml --replay 17                     # run 17 alone, here, with its full logs

The spec format is in tools/campaign/spec.py. Results (tools/campaign/report.py) go to
--out (default runs/campaign-SPEC): results.jsonl as runs finish, results.csv and the
printed summary at the end, or at Ctrl-C, which stops cleanly and keeps what finished.
Exit status: 0 when every run passed, 1 when some failed, 2 for a bad spec or option,
130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from protocols.errors import ConfigError
from tools.campaign import engine
from tools.campaign.report import ResultsFile, latest, summary, write_csv
from tools.campaign.runs import RunRecord, run_one
from tools.campaign.spec import CampaignSpec, load_spec

PROGRESS_PERIOD_S = 10.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uuv-campaign", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n".join(__doc__.splitlines()[2:]))
    p.add_argument("spec", help="the campaign spec (TOML)")
    p.add_argument("--out", metavar="DIR", help="results folder (default runs/campaign-SPEC)")
    p.add_argument("--dask", default=engine.LOCAL, metavar="ADDRESS",
                   help="a Dask scheduler's address (tcp://HOST:PORT), or local (default): a LocalCluster here")
    p.add_argument("--workers", type=int, metavar="N", help="LocalCluster workers (default: one per core)")
    p.add_argument("--serial", action="store_true", help="no Dask: every run in this process, one after another")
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
    """Counts, failures so far and an ETA, to stderr every PROGRESS_PERIOD_S and at the end."""

    def __init__(self, total: int, already: int) -> None:
        self.total, self.done, self.failed = total, already, 0
        self._fresh = 0
        self._start = time.monotonic()
        self._last = -float("inf")

    def __call__(self, record: RunRecord) -> None:
        self.done += 1
        self._fresh += 1
        self.failed += not record.passed
        now = time.monotonic()
        if now - self._last >= PROGRESS_PERIOD_S or self.done == self.total:
            self._last = now
            rate = self._fresh / max(now - self._start, 1e-9)
            eta = (self.total - self.done) / rate if rate > 0 else float("inf")
            _say(f"{self.done}/{self.total} runs done, {self.failed} failed so far, "
                 f"{60.0 * rate:.1f} runs/min, ETA {eta / 60.0:.1f} min")


def run(args: argparse.Namespace) -> int:
    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else Path("runs") / f"campaign-{spec.name}"
    if args.replay is not None:
        if not 0 <= args.replay < spec.runs:
            raise ConfigError(f"--replay {args.replay}: {spec.path} has runs 0..{spec.runs - 1}")
        return replay(spec, args.replay, out)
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
    done = {r.index for r in previous if r.status != "lost"}
    todo = [k for k in range(spec.runs) if k not in done]
    _say(f"{spec.path}: {spec.runs} runs of {spec.scenario} on {spec.vehicle} (seed {spec.seed}), {len(todo)} to go, "
         f"results in {out}" + ("" if args.serial else f", Dask {args.dask}"))
    progress = Progress(spec.runs, len(done))

    def on_result(record: RunRecord) -> None:
        results.append(record)
        progress(record)

    interrupted = False
    try:
        if args.serial:
            engine.run_serial(spec, todo, on_result)
        else:
            engine.run_dask(spec, todo, on_result, address=args.dask, workers=args.workers)
    except KeyboardInterrupt:
        interrupted = True
    records = latest(results.read())
    write_csv(out / "results.csv", records)
    print(summary(spec.path, records, spec.runs), flush=True)
    _say(f"results: {out / 'results.csv'}")
    if interrupted:
        _say(f"stopped: {len(records)} of {spec.runs} runs kept; uuv-campaign {spec.path} --out {out} --resume "
             "runs the rest")
        return 130
    return 0 if all(r.passed for r in records) and len(records) == spec.runs else 1


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    os.environ.setdefault("MAVLINK20", "1")
    if args.workers is not None and args.workers < 1:
        print("uuv-campaign: error: --workers must be at least 1", file=sys.stderr)
        return 2
    try:
        return run(args)
    except ConfigError as ex:
        print(f"uuv-campaign: error: {ex}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
