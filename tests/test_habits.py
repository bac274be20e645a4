"""The habits the suite holds (CONTRIBUTING.md): ruff is clean, and mypy finds nothing beyond its baseline.

The baseline (mypy-baseline.txt) lists the findings the tree had when the type checker came in, each as
"path: [code] message" with how often it occurs, without line numbers so that an edit elsewhere in a
file does not move it. The check fails on a finding that is not there, and on an entry that no longer
occurs, so the file only shrinks: after fixing some, rewrite it with

    python tests/test_habits.py --update-baseline
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "mypy-baseline.txt"
FINDING = re.compile(r"^(?P<path>[^:\s]+\.py):\d+(?::\d+)?: error: (?P<message>.*?)\s+\[(?P<code>[a-z-]+)\]$")
TIMEOUT_S = 600


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=TIMEOUT_S, check=False)


def mypy_findings() -> Counter[str]:
    result = run("mypy", "--no-error-summary", "--no-pretty", "--show-error-codes")
    if result.returncode not in (0, 1) or result.stderr.strip():
        raise RuntimeError(f"mypy did not run (exit {result.returncode}): {result.stderr or result.stdout}")
    findings: Counter[str] = Counter()
    for line in result.stdout.splitlines():
        match = FINDING.match(line)
        if match:
            findings[f"{match['path']}: [{match['code']}] {match['message']}"] += 1
    return findings


def read_baseline() -> Counter[str]:
    counts: Counter[str] = Counter()
    for number, line in enumerate(BASELINE.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        count, _, key = line.partition(" ")
        if not count.isdigit() or not key:
            raise ValueError(f"{BASELINE.name}:{number}: expected '<count> <path>: [code] message', got {line!r}")
        counts[key] = int(count)
    return counts


def write_baseline(findings: Counter[str]) -> None:
    header = "# mypy findings not fixed yet (tests/test_habits.py): count, then path: [code] message\n"
    BASELINE.write_text(header + "".join(f"{n} {key}\n" for key, n in sorted(findings.items())), encoding="utf-8")


def test_ruff_finds_nothing() -> None:
    result = run("ruff", "check", "--no-cache", "--output-format", "concise", ".")
    assert result.returncode == 0, f"ruff check found problems (fix them, or `ruff check --fix`):\n{result.stdout}"


def test_mypy_finds_nothing_beyond_its_baseline() -> None:
    found = mypy_findings()
    baseline = read_baseline()
    new = found - baseline
    fixed = baseline - found
    assert not new, "mypy findings not in mypy-baseline.txt (fix them; the baseline never grows):\n" + "\n".join(
        f"  {n} x {key}" for key, n in sorted(new.items()))
    assert not fixed, ("mypy-baseline.txt lists findings that are gone: run "
                       "`python tests/test_habits.py --update-baseline`:\n"
                       + "\n".join(f"  {n} x {key}" for key, n in sorted(fixed.items())))


if __name__ == "__main__":
    if sys.argv[1:] != ["--update-baseline"]:
        sys.exit("usage: python tests/test_habits.py --update-baseline")
    current = mypy_findings()
    added = current - read_baseline() if BASELINE.exists() else Counter()
    if added:
        sys.exit("not rewriting the baseline: these findings are new, fix them first:\n"
                 + "\n".join(f"  {n} x {key}" for key, n in sorted(added.items())))
    write_baseline(current)
    print(f"wrote {BASELINE}: {sum(current.values())} findings")
