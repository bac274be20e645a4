"""A process that records when this machine stalls, so a benchmark can tell a machine pause from its own tail.

This project's CI machine is a shared VM that stops every process for
10-200 ms a few times a second. A latency sample that spans such a stop says
nothing about the software. :class:`StallProbe` runs a small child process that
sleeps 1 ms at a time and records each wake-up that came more than
``threshold_s`` late as an interval of CLOCK_MONOTONIC (shared by the processes
of one host). The probe sees the stalls of the core it runs on; a stall of only
the other core is missed, so filtering by it errs towards keeping samples.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass

_PROBE = """
import signal, sys, time
stop = False
def _stop(*_):
    global stop
    stop = True
signal.signal(signal.SIGTERM, _stop)
threshold, tick, end = float(sys.argv[1]), 0.001, time.monotonic() + float(sys.argv[2])
stalls = []
while not stop and time.monotonic() < end:
    t = time.monotonic()
    time.sleep(tick)
    late = time.monotonic() - t - tick
    if late > threshold:
        stalls.append((t, t + tick + late))
sys.stdout.write("".join(f"{a!r} {b!r}\\n" for a, b in stalls))
"""


@dataclass(frozen=True)
class Stall:
    """The probe overslept from start_s to end_s (CLOCK_MONOTONIC)."""

    start_s: float
    end_s: float

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def parse_stalls(text: str) -> tuple[Stall, ...]:
    """The probe's output: one ``start end`` line per stall."""
    out = []
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if len(fields) != 2:
            raise ValueError(f"stall probe line {number}: expected 'start end', got {line!r}")
        start, end = float(fields[0]), float(fields[1])
        if not end >= start:
            raise ValueError(f"stall probe line {number}: end {end!r} before start {start!r}")
        out.append(Stall(start, end))
    return tuple(out)


def overlaps(stalls: Iterable[Stall], start_s: float, end_s: float) -> bool:
    """True if any stall overlaps the interval [start_s, end_s]."""
    return any(s.start_s <= end_s and s.end_s >= start_s for s in stalls)


class StallProbe:
    """``with StallProbe() as probe: ...``, then ``probe.stalls``; the child never outlives ``max_s``."""

    def __init__(self, *, threshold_s: float = 0.001, max_s: float = 600.0) -> None:
        if not threshold_s > 0.0:
            raise ValueError(f"stall threshold must be > 0 s, got {threshold_s!r}")
        self.threshold_s = threshold_s
        self.max_s = max_s
        self.stalls: tuple[Stall, ...] = ()
        self._proc: subprocess.Popen | None = None

    def __enter__(self) -> StallProbe:
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _PROBE, repr(self.threshold_s), repr(self.max_s)],
            stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
        )
        return self

    def __exit__(self, *exc) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        proc.terminate()
        try:
            out, _ = proc.communicate(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            raise RuntimeError("the stall probe did not stop within 5 s of SIGTERM") from None
        self.stalls = parse_stalls(out)
