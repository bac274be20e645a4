import os
import signal
import time

import pytest

from tools.stall_probe import Stall, StallProbe, overlaps, parse_stalls


def test_parse_stalls_reads_the_probe_lines():
    assert parse_stalls("1.0 1.5\n2.25 2.5\n") == (Stall(1.0, 1.5), Stall(2.25, 2.5))
    assert parse_stalls("") == ()


@pytest.mark.parametrize("text, says", [("1.0\n", "expected 'start end'"), ("2.0 1.0\n", "before start")])
def test_parse_stalls_says_which_line_is_wrong(text, says):
    with pytest.raises(ValueError, match=says):
        parse_stalls(text)


def test_overlaps_counts_touching_intervals_and_nothing_else():
    stalls = (Stall(1.0, 1.1), Stall(2.0, 2.05))
    assert overlaps(stalls, 1.05, 1.2)
    assert overlaps(stalls, 0.9, 1.0)
    assert overlaps(stalls, 1.9, 2.1)
    assert not overlaps(stalls, 1.11, 1.99)
    assert not overlaps((), 0.0, 10.0)


def test_probe_records_a_stop_of_its_process_as_a_stall_and_stops_on_exit():
    with StallProbe(threshold_s=0.002) as probe:
        time.sleep(0.3)  # the child starts Python first
        proc = probe._proc
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(0.08)
        os.kill(proc.pid, signal.SIGCONT)
        t1 = time.monotonic()
        time.sleep(0.05)
    assert proc.poll() is not None
    assert any(s.duration_s >= 0.07 and overlaps((s,), t0, t1) for s in probe.stalls)


def test_probe_refuses_a_threshold_that_is_not_positive():
    with pytest.raises(ValueError, match="must be > 0"):
        StallProbe(threshold_s=0.0)
