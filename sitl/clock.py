"""The plant's two clocks: real time with absolute deadlines, and the lockstep gate.

Real time: tick k is due at t0 + k * period on the monotonic clock. Deadlines
are computed by multiplication, never by adding periods, so no error accumulates
over an hour. A tick that starts more than one period late is an overrun (the
ticks of one stall, caught up back to back, are one late episode); when
the plant falls further behind than ``max_lag_s`` (the machine stalled), it
re-anchors t0 instead of replaying the backlog in a burst, and counts a resync.

Lockstep (the rules are in protocols.simlink): after ODOMETRY(k) is sent the
gate waits for the first RawCommand received after it. If none comes within the
timeout in wall time, the gate is STALLED: the plant zeroes thrust and runs in
real time until a RawCommand arrives again.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from enum import Enum


class RealTimeClock:
    """Absolute deadlines t0 + k * period on a monotonic clock, with overrun counting."""

    def __init__(
        self, period_s: float, *, max_lag_s: float = 0.5, now: Callable[[], float] = time.monotonic
    ) -> None:
        if not period_s > 0.0:
            raise ValueError(f"clock period must be > 0 s, got {period_s!r}")
        if not max_lag_s >= period_s:
            raise ValueError(f"max_lag_s must be at least one period ({period_s} s), got {max_lag_s!r}")
        self.period_s = float(period_s)
        self.max_lag_s = float(max_lag_s)
        self._now = now
        self._t0 = now()
        self._k = 0
        self.overruns = 0
        self.late_episodes = 0
        self.resyncs = 0
        self._late = False
        self.worst_lateness_s = 0.0

    def start(self) -> None:
        """Tick 0 is due now."""
        self._t0 = self._now()
        self._k = 0

    @property
    def ticks(self) -> int:
        """Number of ticks passed since start."""
        return self._k

    def remaining(self) -> float:
        """Seconds until the next tick is due (negative when late)."""
        return self._t0 + (self._k + 1) * self.period_s - self._now()

    def advance(self) -> float:
        """Pass the next deadline (call when remaining() <= 0); return how late it was taken (s)."""
        self._k += 1
        late = self._now() - (self._t0 + self._k * self.period_s)
        if late > self.worst_lateness_s:
            self.worst_lateness_s = late
        if late > self.period_s:
            self.overruns += 1
            if not self._late:
                self.late_episodes += 1
            self._late = True
            if late > self.max_lag_s:
                self._t0 = self._now() - self._k * self.period_s
                self.resyncs += 1
        else:
            self._late = False
        return late

    def sleep_until_next(self, sleep: Callable[[float], None] = time.sleep) -> None:
        """Sleep until the next deadline, then advance."""
        left = self.remaining()
        if left > 0.0:
            sleep(left)
        self.advance()


class LockstepPhase(Enum):
    WAITING = 1   # ODOMETRY sent, answer not yet received
    ANSWERED = 2  # answer received: the plant may advance one sim-link period
    STALLED = 3   # no answer within the timeout: thrust zeroed, real time


class LockstepGate:
    """Which RawCommand answers which ODOMETRY, and when an absent answer is a stall."""

    def __init__(self, timeout_s: float) -> None:
        if not timeout_s > 0.0:
            raise ValueError(f"lockstep answer timeout must be > 0 s, got {timeout_s!r}")
        self.timeout_s = float(timeout_s)
        self.phase = LockstepPhase.ANSWERED
        self._sent_s = 0.0
        self.stalls = 0
        self.answers = 0
        self.unanswered_commands = 0

    def odometry_sent(self, wall_s: float) -> None:
        """ODOMETRY(k) went out at wall time wall_s; a stalled gate stays stalled."""
        if self.phase is not LockstepPhase.STALLED:
            self.phase = LockstepPhase.WAITING
            self._sent_s = wall_s

    def command_received(self, wall_s: float) -> bool:
        """A complete RawCommand arrived; True if it ends a wait or a stall."""
        if self.phase is LockstepPhase.ANSWERED:
            self.unanswered_commands += 1
            return False
        self.phase = LockstepPhase.ANSWERED
        self.answers += 1
        return True

    def time_left(self, wall_s: float) -> float:
        """Wall seconds until a wait becomes a stall (inf unless waiting)."""
        if self.phase is not LockstepPhase.WAITING:
            return float("inf")
        return self._sent_s + self.timeout_s - wall_s

    def check(self, wall_s: float) -> bool:
        """True exactly once when a wait turns into a stall."""
        if self.phase is LockstepPhase.WAITING and wall_s - self._sent_s >= self.timeout_s:
            self.phase = LockstepPhase.STALLED
            self.stalls += 1
            return True
        return False
