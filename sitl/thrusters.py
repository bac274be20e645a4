"""The plant's thrusters: command -> static curve -> first-order rotor lag -> thrust,
and the rotor speed, current and voltage an ESC reports.

Symbols
=======
=========  =================================================  =====  ========
symbol     meaning                                            unit   frame
=========  =================================================  =====  ========
u_i        normalised ESC command of thruster i, -1..1        -      -
F_d,i      demanded thrust T_i(u_i) from the static curve     N      thruster
F_i        thrust, + along the thruster's direction d_i       N      thruster
T_i        rotor time constant (time_constant_s)              s      -
h          physics step                                       s      -
F_avg,i    mean thrust over one step (what tau = B F uses)    N      thruster
n_i        rotor speed, thrust ~ n^2 (bollard)                rpm    -
I_i        ESC input current, power law of thrust             A      -
V          supply voltage, V_s - R_s sum(I) (shared battery)  V      -
=========  =================================================  =====  ========

Rotor lag: T_i dF_i/dt = F_d,i - F_i with F_d,i held over a step, discretised
exactly: F(t+h) = F_d + (F(t) - F_d) a with a = exp(-h/T); the mean over the
step, F_avg = F_d + (F(t) - F_d) (1 - a) T / h, is the thrust held in the RK4
step, so the impulse each step delivers is exact. A failed thruster gives no
thrust (its rotor stops at once) whatever its command. Pure: stdlib math only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

#: Internal resistance of the shared battery (a 4S Li-ion pack as on a BlueROV2,
#: some tens of milliohms); it makes the reported voltage sag under load.
DEFAULT_SUPPLY_RESISTANCE_OHM = 0.03


@dataclass(frozen=True, slots=True)
class ThrusterReading:
    """What one ESC measures: signed rotor speed, input current, supply voltage."""

    rpm: float
    current_a: float
    voltage_v: float
    power_rating_pct: int
    failed: bool


class ThrusterBank:
    """All thrusters of a vehicle, in vehicle-file order (index i = position in the file).

    ``thrusters`` are ``uuv_autopilot.vehicles.Thruster`` (curve, time_constant_s,
    rpm_from_thrust, current_a_from_thrust, supply_voltage_v, max_current_a...).
    """

    def __init__(
        self,
        thrusters: Sequence,
        *,
        supply_resistance_ohm: float = DEFAULT_SUPPLY_RESISTANCE_OHM,
        thrust_gains: Sequence[float] | None = None,
    ) -> None:
        if not thrusters:
            raise ValueError("a thruster bank needs at least one thruster")
        if not supply_resistance_ohm >= 0.0:
            raise ValueError(f"supply resistance must be >= 0 ohm, got {supply_resistance_ohm!r}")
        n = len(thrusters)
        gains = tuple(float(g) for g in thrust_gains) if thrust_gains is not None else (1.0,) * n
        if len(gains) != n or not all(g > 0.0 for g in gains):
            raise ValueError(f"thrust_gains must be {n} positive factors, got {thrust_gains!r}")
        self.thrusters = tuple(thrusters)
        self.names = tuple(t.name for t in thrusters)
        self.supply_resistance_ohm = float(supply_resistance_ohm)
        self._gain = gains
        self._tc = tuple(float(t.time_constant_s) for t in thrusters)
        self._curve = tuple(t.curve for t in thrusters)
        self.n = n
        self._h: float | None = None
        self._a: list[float] = []
        self._b: list[float] = []
        self.reset()

    def reset(self) -> None:
        """All commands 0, all rotors at rest, no thruster failed."""
        n = self.n
        self.command = [0.0] * n
        self.demand_n = [0.0] * n
        self.thrust_n = [0.0] * n
        self.mean_thrust_n = [0.0] * n
        self.failed = [False] * n

    def set_command(self, i: int, u: float) -> None:
        """Normalised command of thruster i (clamped to [-1, 1] by the curve)."""
        if u != self.command[i]:
            self.command[i] = u
            self.demand_n[i] = 0.0 if self.failed[i] else self._gain[i] * self._curve[i].thrust_from_command(u)

    def set_commands(self, commands: Sequence[float]) -> None:
        if len(commands) != self.n:
            raise ValueError(f"got {len(commands)} commands for {self.n} thrusters")
        for i, u in enumerate(commands):
            self.set_command(i, u)

    def fail(self, i: int) -> None:
        """Thruster i stops producing thrust from now on."""
        if not 0 <= i < self.n:
            raise ValueError(f"thruster index {i} out of range 0..{self.n - 1}")
        self.failed[i] = True
        self.demand_n[i] = 0.0
        self.thrust_n[i] = 0.0

    def _coefficients(self, h: float) -> None:
        self._h = h
        self._a = [math.exp(-h / t) for t in self._tc]
        self._b = [(1.0 - a) * t / h for a, t in zip(self._a, self._tc)]

    def step(self, h: float) -> list[float]:
        """Advance the rotors by h; return the mean thrust of each over the step (N)."""
        if h != self._h:
            if not h > 0.0:
                raise ValueError(f"thruster step must be > 0 s, got {h!r}")
            self._coefficients(h)
        f = self.thrust_n
        fd = self.demand_n
        a = self._a
        b = self._b
        mean = self.mean_thrust_n
        for i in range(self.n):
            e = f[i] - fd[i]
            mean[i] = fd[i] + e * b[i]
            f[i] = fd[i] + e * a[i]
        return mean

    def readings(self) -> tuple[ThrusterReading, ...]:
        """ESC measurements from the present thrust (rotor speed, current, shared supply voltage)."""
        currents = []
        rpms = []
        for i, t in enumerate(self.thrusters):
            f = self.thrust_n[i] / self._gain[i]
            rpms.append(0.0 if self.failed[i] else t.rpm_from_thrust(f))
            currents.append(0.0 if self.failed[i] else t.current_a_from_thrust(f))
        sag = self.supply_resistance_ohm * sum(currents)
        out = []
        for i, t in enumerate(self.thrusters):
            peak = max(t.max_current_a, t.max_reverse_current_a)
            pct = int(round(100.0 * currents[i] / peak)) if peak > 0.0 else 0
            out.append(
                ThrusterReading(
                    rpm=rpms[i],
                    current_a=currents[i],
                    voltage_v=max(t.supply_voltage_v - sag, 0.0),
                    power_rating_pct=min(max(pct, 0), 127),
                    failed=self.failed[i],
                )
            )
        return tuple(out)
