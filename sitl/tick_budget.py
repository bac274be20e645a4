"""Where the plant's lockstep ticks spend their wall time, phase by phase.

A tick runs from one ODOMETRY to the next: ``wait`` (for the RawCommand that
answers it: the autopilot's work and both processes' wake-ups), ``physics``
(the period's physics steps and sensor readings), ``send`` (encoding the
readings and ODOMETRY, the datagram out), then ``publish`` (ESC Status,
NodeStatus, the truth-log row: after the ODOMETRY, so they overlap the
autopilot's work instead of delaying it). uuv-plant logs the report at exit
and uuv-bench prints it.
"""

from __future__ import annotations

from collections.abc import Callable

PHASES = ("wait", "physics", "send", "publish")


class TickBudget:
    """Summed wall time per phase; :meth:`mark` closes the phase that ran since the previous mark."""

    def __init__(self, clock: Callable[[], float]) -> None:
        """clock: seconds, monotonic (the plant passes time.perf_counter)."""
        self._clock = clock
        self.seconds = dict.fromkeys(PHASES, 0.0)
        self.ticks = 0
        self._last = clock()

    def restart(self) -> None:
        """Start timing from now (after a pause that belongs to no tick: the first answer, a stall)."""
        self._last = self._clock()

    def mark(self, phase: str) -> None:
        now = self._clock()
        self.seconds[phase] += now - self._last
        self._last = now

    def tick_done(self) -> None:
        self.ticks += 1

    def report(self) -> str:
        """``lockstep tick budget over N ticks (us per tick): wait=... physics=... send=... publish=... total=...``"""
        n = max(self.ticks, 1)
        parts = " ".join(f"{p}={1e6 * self.seconds[p] / n:.0f}" for p in PHASES)
        total = 1e6 * sum(self.seconds.values()) / n
        return f"lockstep tick budget over {self.ticks} ticks (us per tick): {parts} total={total:.0f}"
