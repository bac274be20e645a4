"""What every sensor model shares: the true motion it reads, its sample clock, and its faults.

Symbols
=======
=========  ==================================================  ==========  =====
symbol     meaning                                             unit        frame
=========  ==================================================  ==========  =====
x, q, nu   the plant's 13-state: position, attitude, velocity  m, -, SI    NED, body
nu_dot     d(nu)/dt, from the model's acceleration (eq. 9)     SI          body
y          a sensor's raw reading vector (NaN: no reading)     sensor's    sensor's
=========  ==================================================  ==========  =====

A sensor turns the true motion into y at its own rate, passes y through its
faults, and wraps it in a sample (``protocols.sensor_samples``). Faults act on
y, in the sensor's own units and order (documented in each model):

- DROPOUT: no sample at all (``update`` returns None);
- FROZEN: the last y before the fault, repeated with fresh timestamps (a hung driver);
- STUCK: y replaced by the fault's ``value`` (a sensor pinned at one reading);
- BIAS: the fault's ``value`` added to y.

Each lasts from ``time_s`` to ``end_s`` (default: the end of the run); where
faults overlap, the one that started last acts.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum

from sitl.physics import Plant
from uuv_autopilot.gnc.vec import Vec6

State13 = tuple[float, ...]


@dataclass(frozen=True, slots=True)
class TrueMotion:
    """The plant's true state at a time, with its body-frame acceleration."""

    time_s: float
    state: State13
    nu_dot: Vec6


def motion_of(plant: Plant, derivative: Callable) -> TrueMotion:
    """The plant's motion after its last step: nu_dot from ``derivative`` (``make_derivative`` of the plant's
    model) with the wrench held over that step, ``plant.tau`` (thrusters and surface). The sea-floor clamp is
    an impulse, which no acceleration here shows."""
    s = plant.state
    d = derivative(s, plant.tau, plant.config.current_ned_ms)
    return TrueMotion(plant.time_s, s, (d[7], d[8], d[9], d[10], d[11], d[12]))


class SensorId(Enum):
    IMU = "imu"
    MAGNETOMETER = "magnetometer"
    PRESSURE = "pressure"
    DVL = "dvl"
    GPS = "gps"


class FaultKind(Enum):
    DROPOUT = "dropout"
    FROZEN = "frozen"
    STUCK = "stuck"
    BIAS = "bias"


@dataclass(frozen=True)
class SensorFault:
    """``sensor`` misbehaves as ``kind`` from ``time_s`` until ``end_s``; ``value`` for STUCK and BIAS."""

    sensor: SensorId
    kind: FaultKind
    time_s: float
    end_s: float = math.inf
    value: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_s) and self.time_s >= 0.0 and self.end_s > self.time_s):
            raise ValueError(f"a {self.sensor.value} fault needs 0 <= time_s < end_s, got {self.time_s!r}, "
                             f"{self.end_s!r}")
        needs_value = self.kind in (FaultKind.STUCK, FaultKind.BIAS)
        if needs_value != bool(self.value):
            raise ValueError(f"a {self.kind.value} fault of the {self.sensor.value} "
                             f"{'needs' if needs_value else 'takes no'} value, got {self.value!r}")


class Schedule:
    """Readings at t = n / rate_hz: ``due(t)`` is True at the first call at or after each, once."""

    def __init__(self, rate_hz: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"a sensor rate must be a finite number > 0 Hz, got {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.reset()

    def reset(self) -> None:
        self._next = 0

    def due(self, time_s: float) -> bool:
        # a relative margin, so that t = n h from the plant's integer step count hits slot n
        slot = time_s * self.rate_hz * (1.0 + 1e-12) + 1e-9
        if slot < self._next:
            return False
        self._next = math.floor(slot) + 1
        return True


class FaultGate:
    """Applies one sensor's faults to its raw readings y (see the module docstring)."""

    def __init__(self, sensor: SensorId, width: int, faults: Sequence[SensorFault]) -> None:
        mine = [f for f in faults if f.sensor is sensor]
        for f in mine:
            if f.value and len(f.value) != width:
                raise ValueError(f"a {f.kind.value} fault of the {sensor.value} needs {width} values (its reading "
                                 f"vector), got {len(f.value)}")
        self._faults = tuple(sorted(mine, key=lambda f: f.time_s))
        self.reset()

    def reset(self) -> None:
        self._held: tuple[float, ...] | None = None
        self._last: tuple[float, ...] | None = None

    def apply(self, time_s: float, y: tuple[float, ...]) -> tuple[float, ...] | None:
        fault = None
        for f in self._faults:
            if f.time_s <= time_s < f.end_s:
                fault = f
        if fault is None or fault.kind is not FaultKind.FROZEN:
            self._held = None
        if fault is None:
            self._last = y
            return y
        kind = fault.kind
        if kind is FaultKind.DROPOUT:
            return None
        if kind is FaultKind.FROZEN:
            if self._held is None:
                self._held = self._last if self._last is not None else y
            return self._held
        if kind is FaultKind.STUCK:
            return fault.value
        return tuple(a + b for a, b in zip(y, fault.value))


def gauss3(rng, sigma: float) -> tuple[float, float, float]:
    """Three independent N(0, sigma^2) draws (drawn even when sigma is 0, so the streams stay aligned)."""
    g = rng.gauss
    return (sigma * g(0.0, 1.0), sigma * g(0.0, 1.0), sigma * g(0.0, 1.0))
