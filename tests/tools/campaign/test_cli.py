"""uuv-campaign as a user runs it: Ctrl-C (SIGINT) or SIGTERM on a real process stops it cleanly, keeping what
finished, and --resume runs the rest; the progress bar.

The process test runs ``python -m tools.campaign.cli`` (what the uuv-campaign
script calls) on a process pool of two workers, in a session of its own that
the test kills whatever happens; its timeouts are generous wall limits for a
loaded 2-core machine, never what is judged.
"""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tools.campaign.cli import Progress
from tools.campaign.report import ResultsFile
from tools.campaign.runs import RunRecord

REPO = str(Path(__file__).resolve().parents[3])
RUNS = 16


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "tools.campaign.cli", *args]


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        out |= {int(c) for c in (task / "children").read_text().split()}
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_stops_a_real_campaign_keeping_what_finished_and_resume_runs_the_rest(paper_spec, tmp_path, sig):
    path = paper_spec(RUNS, duration_s=4.0)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": REPO, "MAVLINK20": "1"}
    proc = subprocess.Popen(_command(str(path), "--workers", "2", "--out", str(out)), cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 300.0
        while len(_lines(out / "results.jsonl")) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no two runs finished within 300 s"
            time.sleep(0.1)
        workers = _children(proc.pid)
        assert len(workers) >= 2, workers
        proc.send_signal(sig)
        printed, err = proc.communicate(timeout=120.0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    kept = _lines(out / "results.jsonl")
    assert 2 <= len(kept) < RUNS, "the campaign was not stopped before its end: nothing was tested"
    assert f"stopped: {len(kept)} of {RUNS} runs kept" in err and "--resume" in err
    assert f"{len(kept)} of {RUNS} runs finished" in printed
    assert pq.read_table(out / "results.parquet").num_rows == len(kept)
    assert not [pid for pid in workers if _alive(pid)], "a worker process outlived the campaign"
    assert "Traceback" not in err, err

    done = subprocess.run(_command(str(path), "--workers", "2", "--out", str(out), "--resume"), cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600.0)
    assert done.returncode in (0, 1), done.stderr
    records = ResultsFile(out / "results.jsonl").read()
    assert sorted(r.index for r in records) == list(range(RUNS)), "each run once: none lost, none flown twice"
    assert _lines(out / "results.jsonl")[:len(kept)] == kept, "what finished before Ctrl-C is kept as it was"
    assert pq.read_table(out / "results.parquet")["index"].to_pylist() == list(range(RUNS))


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _record(index: int, passed: bool) -> RunRecord:
    return RunRecord(index, 1, "ok", passed, 1.0, 10.0)


def test_the_progress_bar_redraws_one_line_on_a_terminal_with_runs_failures_and_eta():
    screen = _Terminal()
    progress = Progress(4, 0, screen)
    for k, passed in enumerate((True, False, True)):
        progress(_record(k, passed))
    progress.close()
    text = screen.getvalue()
    assert text.count("\r\x1b[K") == 3 and text.endswith("\n") and text.count("\n") == 1
    last = text.rsplit("\r\x1b[K", 1)[1]
    assert "3/4 runs, 1 failed so far" in last and "ETA " in last and "ETA unknown" not in last


def test_the_progress_goes_to_a_file_as_periodic_lines_and_the_last_one():
    log = io.StringIO()
    progress = Progress(3, 1, log)
    progress(_record(1, False))
    progress(_record(2, True))
    lines = log.getvalue().splitlines()
    assert len(lines) == 2, "the first run and the last one; those between wait PROGRESS_PERIOD_S"
    assert lines[0].startswith("uuv-campaign: [") and "2/3 runs, 1 failed so far" in lines[0]
    assert "3/3 runs, 1 failed so far" in lines[1] and "ETA 0m00s" in lines[1]
