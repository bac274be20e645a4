"""Rotor-lag compensation: the thrust to command so that the thrusters' first-order lag makes the allocated thrust.

The plant's rotors (and the vehicle file's model of them) follow
T_i dF_i/dt = F_d,i - F_i with the demand F_d,i held over each control
period. The allocator asks for f*_i; commanded as it is, the thrust arrives
with a lag of T_i (0.1 s on both shipped vehicles), which the tracking law
(eq. 24, 46) does not model: the adaptive law then explains the missing
thrust as missing inertia and theta^ drifts high.

The compensator keeps the thrust each rotor should have now, F^_i (an
open-loop observer of the lag driven by what was commanded), and chooses the
demand that brings F^ to f* after N control periods if it were held that long:

    F(t + N h) = F_d + (F(t) - F_d) a^N,   a = exp(-h / T_i)    (the lag, solved exactly)
    F_d = (f* - a^N F^) / (1 - a^N)                               (set F(t + N h) = f*)

then clamps F_d to the thruster's limits and advances F^ by one period with
the demand actually sent. N = 1 is dead-beat (largest commands); a larger N
is gentler, N -> infinity is no compensation. A thruster whose demand was
clamped is reported as ``limited``: for that period the wrench lags the law.
A failed thruster's estimate is held at zero.

Symbols
=======
=======  ===========================================  =====  =====
symbol   meaning                                      unit   frame
=======  ===========================================  =====  =====
f*_i     thrust the allocator asks of thruster i      N      -
F_d,i    thrust demand sent (the static curve's)      N      -
F^_i     estimated rotor thrust at the period start   N      -
T_i      rotor time constant (vehicle file)           s      -
h        control period                               s      -
N        compensation horizon in periods, >= 1        -      -
=======  ===========================================  =====  =====
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class LagState:
    """F^: the estimated thrust of each rotor at the start of the period (N)."""

    thrust_n: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class LagOutput:
    command_n: tuple[float, ...]  # F_d, within the limits
    limited: bool  # some thruster's demand had to be clamped


class RotorLagCompensator:
    """F_d from f* for first-order rotor lags (module docstring)."""

    def __init__(
        self,
        *,
        time_constants_s: Sequence[float],
        dt_s: float,
        horizon_periods: float,
        max_forward_n: Sequence[float],
        max_reverse_n: Sequence[float],
    ) -> None:
        n = len(time_constants_s)
        if n == 0 or len(max_forward_n) != n or len(max_reverse_n) != n:
            raise ValueError(
                f"need one time constant and one limit pair per thruster, got {n} time constants, "
                f"{len(max_forward_n)} forward and {len(max_reverse_n)} reverse limits"
            )
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be a finite control period > 0 s, got {dt_s!r}")
        if not (math.isfinite(horizon_periods) and horizon_periods >= 1.0):
            raise ValueError(f"horizon_periods must be >= 1 (1 is dead-beat), got {horizon_periods!r}")
        for t in time_constants_s:
            if not (math.isfinite(t) and t >= 0.0):
                raise ValueError(f"rotor time constants must be finite and >= 0 s, got {tuple(time_constants_s)}")
        self.n = n
        self.dt_s = float(dt_s)
        self.horizon_periods = float(horizon_periods)
        # a = exp(-h/T) per period; T = 0 is an ideal rotor (a = 0: the demand is the thrust)
        self._a = tuple(0.0 if t == 0.0 else math.exp(-dt_s / t) for t in time_constants_s)
        self._a_n = tuple(a ** horizon_periods for a in self._a)
        self._gain = tuple(1.0 / (1.0 - a) for a in self._a_n)
        self._hi = tuple(float(v) for v in max_forward_n)
        self._lo = tuple(-float(v) for v in max_reverse_n)

    def reset(self) -> LagState:
        """Every rotor at rest."""
        return LagState((0.0,) * self.n)

    def coast(self, state: LagState) -> LagState:
        """F^ one period later with zero demand sent (disarmed, or not controlling)."""
        return LagState(tuple(f * a for f, a in zip(state.thrust_n, self._a)))

    def update(
        self, state: LagState, *, thrust_n: Sequence[float], failed: frozenset[int] = frozenset()
    ) -> tuple[LagOutput, LagState]:
        """The demand for this period and F^ at the start of the next one."""
        f_hat = state.thrust_n
        command: list[float] = []
        nxt: list[float] = []
        limited = False
        rows = zip(thrust_n, f_hat, self._a_n, self._gain, self._a, self._lo, self._hi)
        for i, (f_star, fh, a_n, gain, a, lo, hi) in enumerate(rows):
            if failed and i in failed:
                command.append(0.0)
                nxt.append(0.0)
                continue
            fd = (f_star - a_n * fh) * gain  # F(t + N h) = f*
            if fd > hi:
                fd, limited = hi, True
            elif fd < lo:
                fd, limited = lo, True
            command.append(fd)
            nxt.append(fd + (fh - fd) * a)  # the lag over one period, exact
        return LagOutput(tuple(command), limited), LagState(tuple(nxt))
