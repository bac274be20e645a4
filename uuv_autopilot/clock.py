"""The autopilot's two clocks: wall clock with absolute deadlines, and lockstep on ODOMETRY time.

Real time (:class:`WallClock`): control tick k is due at t0 + k period on the
monotonic clock, computed by multiplication so that nothing drifts. A tick
taken more than one period late is an overrun; after a stall longer than
``max_lag_s`` the grid is re-anchored instead of replaying the backlog in a
burst (counted as a resync). The control time of tick k is exactly k period.

Lockstep (:class:`LockstepClock`): every ODOMETRY drives one control tick at
its time_usec (protocols.simlink rules), so the control rate is the sim-link
rate and a run is deterministic. :meth:`LockstepClock.observe` classifies each
state: a normal TICK (time moved on), a REPEAT (same time again: the plant
re-sent while waiting for us; answer it, do not step the controller) or a
RESTART (reset_counter changed or time went backwards: the plant restarted).

Both report the achieved rate (ticks per wall second over the last window)
and the work time of a tick, measured by the caller with :meth:`work_done`.
The time sources are injected (``now``, ``sleep``: the entry point passes
time.monotonic and time.sleep), so this module reads no clock itself and
tests step it.
"""

from __future__ import annotations

import enum
from collections.abc import Callable

RATE_WINDOW_S = 1.0


class RateMeter:
    """Ticks per wall second over windows of RATE_WINDOW_S, and the work time per tick."""

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now
        self._window_start = now()
        self._count = 0
        self.rate_hz = 0.0
        self._work_sum = 0.0
        self._work_max = 0.0
        self.work_mean_s = 0.0
        self.work_max_s = 0.0

    def tick(self) -> None:
        self._count += 1
        now = self._now()
        span = now - self._window_start
        if span >= RATE_WINDOW_S:
            self.rate_hz = self._count / span
            self.work_mean_s = self._work_sum / self._count if self._count else 0.0
            self.work_max_s = self._work_max
            self._count = 0
            self._work_sum = 0.0
            self._work_max = 0.0
            self._window_start = now

    def work(self, seconds: float) -> None:
        self._work_sum += seconds
        if seconds > self._work_max:
            self._work_max = seconds


class WallClock:
    """Absolute deadlines t0 + k period on a monotonic clock (module docstring)."""

    lockstep = False

    def __init__(
        self,
        rate_hz: float,
        *,
        now: Callable[[], float],
        sleep: Callable[[float], None],
        max_lag_s: float = 0.5,
    ) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"control rate must be > 0 Hz, got {rate_hz!r}")
        self.period_s = 1.0 / rate_hz
        if not max_lag_s >= self.period_s:
            raise ValueError(f"max_lag_s must be at least one period ({self.period_s} s), got {max_lag_s!r}")
        self.max_lag_s = max_lag_s
        self._now = now
        self._sleep = sleep
        self._t0 = now()
        self.ticks = 0
        self.overruns = 0
        self.resyncs = 0
        self.worst_lateness_s = 0.0
        self.meter = RateMeter(now)

    @property
    def time_s(self) -> float:
        """Control time of the current tick (s since start)."""
        return self.ticks * self.period_s

    def remaining(self) -> float:
        """Seconds until the next tick is due (negative when late)."""
        return self._t0 + (self.ticks + 1) * self.period_s - self._now()

    def wait_next(self) -> float:
        """Sleep until the next deadline, take the tick; return how late it was taken (s)."""
        left = self.remaining()
        if left > 0.0:
            self._sleep(left)
        self.ticks += 1
        now = self._now()
        late = now - (self._t0 + self.ticks * self.period_s)
        self.worst_lateness_s = max(self.worst_lateness_s, late)
        if late > self.period_s:
            self.overruns += 1
            if late > self.max_lag_s:
                self._t0 = now - self.ticks * self.period_s
                self.resyncs += 1
        self.meter.tick()
        return late

    def work_done(self, seconds: float) -> None:
        self.meter.work(seconds)

    @property
    def rate_hz(self) -> float:
        return self.meter.rate_hz


class LockstepEvent(enum.Enum):
    TICK = "tick"  # time moved on: one control step
    REPEAT = "repeat"  # the same time again: answer, no control step
    RESTART = "restart"  # reset_counter changed or time went backwards: a new plant
    FIRST = "first"  # the first state ever


class LockstepClock:
    """Control time = the time_usec of the last ODOMETRY (module docstring)."""

    lockstep = True

    def __init__(self, *, now: Callable[[], float]) -> None:
        self._time_usec: int | None = None
        self._reset_counter: int | None = None
        self.period_s: float | None = None  # the last time step between two ODOMETRY
        self.ticks = 0
        self.repeats = 0
        self.restarts = 0
        self.overruns = 0  # no deadlines in lockstep: never an overrun
        self.meter = RateMeter(now)

    @property
    def time_s(self) -> float:
        return 0.0 if self._time_usec is None else self._time_usec * 1e-6

    def observe(self, time_usec: int, reset_counter: int) -> LockstepEvent:
        """Classify one ODOMETRY (its time_usec and reset_counter) and make its time the control time."""
        previous, counter = self._time_usec, self._reset_counter
        self._time_usec = time_usec
        self._reset_counter = reset_counter
        self.ticks += 1
        self.meter.tick()
        if previous is None:
            return LockstepEvent.FIRST
        if reset_counter != counter or time_usec < previous:
            self.restarts += 1
            self.period_s = None
            return LockstepEvent.RESTART
        if time_usec == previous:
            self.repeats += 1
            return LockstepEvent.REPEAT
        self.period_s = (time_usec - previous) * 1e-6
        return LockstepEvent.TICK

    def work_done(self, seconds: float) -> None:
        self.meter.work(seconds)

    @property
    def rate_hz(self) -> float:
        return self.meter.rate_hz
