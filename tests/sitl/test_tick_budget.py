"""The plant's lockstep tick budget: phases summed on an injected clock, reported per tick."""

import pytest

from sitl.tick_budget import TickBudget


class SteppedClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_each_mark_closes_the_phase_that_ran_since_the_last_one():
    clock = SteppedClock()
    budget = TickBudget(clock)
    for _ in range(4):
        for phase, seconds in (("wait", 300e-6), ("physics", 200e-6), ("send", 50e-6), ("publish", 25e-6)):
            clock.t += seconds
            budget.mark(phase)
        budget.tick_done()
    assert budget.report() == ("lockstep tick budget over 4 ticks (us per tick): wait=300 physics=200 send=50 "
                               "publish=25 total=575")


def test_time_before_a_restart_belongs_to_no_phase():
    clock = SteppedClock()
    budget = TickBudget(clock)
    clock.t = 5.0  # the first answer, a stall
    budget.restart()
    clock.t += 1e-3
    budget.mark("physics")
    budget.tick_done()
    assert budget.seconds["physics"] == pytest.approx(1e-3) and budget.seconds["wait"] == 0.0
