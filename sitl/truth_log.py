"""Ground-truth log of a plant run: a CSV file with a commented header, and its reader.

Format (version 1)
==================
Lines starting with ``#`` are metadata, ``# key: value``, in this order:
``format`` (``uuv-plant truth log 1``), ``vehicle``, ``thrusters`` (names,
comma-separated, vehicle-file order), ``esc_indices``, ``physics_rate_hz``,
``odometry_rate_hz``, ``clock`` (realtime | lockstep | ardupilot-json), ``seed``,
``model_error``, ``command`` (the plant's command line). Then one CSV header
line and one row per sim-link period (the instants ODOMETRY is sent):

==============================  =====================================================  =======
column                          meaning                                                unit
==============================  =====================================================  =======
time_s                          simulation time                                        s
x_m, y_m, z_m                   true position of the body origin (NED)                 m
qw, qx, qy, qz                  true attitude body -> NED                              -
u_ms, v_ms, w_ms                true body linear velocity                              m/s
p_rads, q_rads, r_rads          true body angular velocity                             rad/s
thrust_n_<i>                    thrust of thruster i (vehicle-file order) at time_s    N
cmd_<i>                         command thruster i applies at time_s, -1..1            -
rawcommands                     RawCommand transfers received so far (all, unfiltered) -
stalled                         1 while lockstep waits in vain and thrust is zeroed    -
==============================  =====================================================  =======

Floats are written with ``repr`` (shortest round trip), so a lockstep run
repeated with the same seed gives a byte-identical file. The writer flushes with
the first row written ``flush_period_s`` (0.25 s) of wall time after the last
flush, and on close (the plant closes it on SIGINT/SIGTERM): the launchers' status
line reads the last flushed row once a second, and with a 1 s period rows 0.1 s
apart (``--log-rate 10`` at 1x) were flushed every 1.0-1.1 s, so some reads saw the
clock stand still.
It can thin the rows out (one at most every ``min_period_s`` of simulated
time: ``--log-rate``) and stop at ``max_bytes`` (``--log-max-mb``; whole rows
only, the stop logged once).
"""

from __future__ import annotations

import io
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

FORMAT = "uuv-plant truth log 1"
STATE_COLUMNS = (
    "time_s", "x_m", "y_m", "z_m", "qw", "qx", "qy", "qz",
    "u_ms", "v_ms", "w_ms", "p_rads", "q_rads", "r_rads",
)
_META_KEYS = (
    "format", "vehicle", "thrusters", "esc_indices", "physics_rate_hz", "odometry_rate_hz",
    "clock", "seed", "model_error", "command",
)


@dataclass(frozen=True)
class TruthLogHeader:
    """The metadata of a truth log."""

    vehicle: str
    thrusters: tuple[str, ...]
    esc_indices: tuple[int, ...]
    physics_rate_hz: float
    odometry_rate_hz: float
    clock: str
    seed: int
    model_error: float
    command: str = ""

    def lines(self) -> list[str]:
        values = (
            FORMAT, self.vehicle, ",".join(self.thrusters), ",".join(str(i) for i in self.esc_indices),
            repr(float(self.physics_rate_hz)), repr(float(self.odometry_rate_hz)), self.clock, str(self.seed),
            repr(float(self.model_error)), self.command.replace("\n", " "),
        )
        return [f"# {k}: {v}" for k, v in zip(_META_KEYS, values)]


def column_names(n_thrusters: int) -> tuple[str, ...]:
    return (
        STATE_COLUMNS
        + tuple(f"thrust_n_{i}" for i in range(n_thrusters))
        + tuple(f"cmd_{i}" for i in range(n_thrusters))
        + ("rawcommands", "stalled")
    )


class TruthLogWriter:
    """Appends rows to a truth log file; ``close()`` flushes and is idempotent."""

    def __init__(self, path: str | os.PathLike[str], header: TruthLogHeader, *, flush_period_s: float = 0.25,
                 min_period_s: float = 0.0, max_bytes: int | None = None) -> None:
        if not (min_period_s >= 0.0 and math.isfinite(min_period_s)):
            raise ValueError(f"truth log period must be a finite number of seconds >= 0, got {min_period_s!r}")
        self.path = os.fspath(path)
        self._n = len(header.thrusters)
        self._file: io.TextIOBase | None = open(self.path, "w", encoding="utf-8", newline="\n")
        head = "\n".join(header.lines()) + "\n" + ",".join(column_names(self._n)) + "\n"
        self._file.write(head)
        self.bytes_written = len(head)
        self._min_period_s = min_period_s
        self._last_time_s: float | None = None
        self._max_bytes = max_bytes
        self.full = False
        self._flush_period_s = flush_period_s
        self._last_flush = time.monotonic()

    def write(
        self,
        time_s: float,
        state: Sequence[float],
        thrust_n: Sequence[float],
        commands: Sequence[float],
        rawcommands: int,
        stalled: bool,
    ) -> None:
        if self._file is None:
            raise ValueError(f"truth log {self.path} is closed")
        if len(state) != 13 or len(thrust_n) != self._n or len(commands) != self._n:
            raise ValueError(
                f"truth log row needs 13 state values and {self._n} thrusts and commands; "
                f"got {len(state)}, {len(thrust_n)}, {len(commands)}"
            )
        # half a microsecond of slack: the times are sums of periods, 0.1 s is not exact in binary
        if self.full or (self._last_time_s is not None and time_s - self._last_time_s < self._min_period_s - 5e-7):
            return
        parts = [repr(float(time_s))]
        parts.extend(repr(float(v)) for v in state)
        parts.extend(repr(float(v)) for v in thrust_n)
        parts.extend(repr(float(v)) for v in commands)
        parts.append(str(int(rawcommands)))
        parts.append("1" if stalled else "0")
        row = ",".join(parts) + "\n"
        if self._max_bytes is not None and self.bytes_written + len(row) > self._max_bytes:
            self.full = True
            logging.getLogger("uuv-plant").warning(
                "truth log %s reached its cap of %.3g MB (--log-max-mb): no more rows", self.path,
                self._max_bytes / 1e6)
            return
        self._last_time_s = time_s
        self.bytes_written += len(row)
        self._file.write(row)
        now = time.monotonic()
        if now - self._last_flush >= self._flush_period_s:
            self._file.flush()
            self._last_flush = now

    def restart(self) -> None:
        """The run starts again from t = 0 (ArduPilot SITL restarted): the next row is written whatever its time."""
        self._last_time_s = None

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            f, self._file = self._file, None
            f.close()


@dataclass(frozen=True)
class TruthLog:
    """A truth log read back: the header and one numpy array per quantity (rows = samples)."""

    header: TruthLogHeader
    time_s: np.ndarray  # (N,)
    position_ned_m: np.ndarray  # (N, 3)
    q: np.ndarray  # (N, 4) [w x y z]
    velocity_body_ms: np.ndarray  # (N, 3)
    rates_body_rads: np.ndarray  # (N, 3)
    thrust_n: np.ndarray  # (N, n_thrusters)
    commands: np.ndarray  # (N, n_thrusters)
    rawcommands: np.ndarray  # (N,) int
    stalled: np.ndarray  # (N,) bool


def _header(path: str, meta: dict[str, str]) -> TruthLogHeader:
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: not a truth log (first lines must say '# format: {FORMAT}')")
    missing = [k for k in _META_KEYS if k not in meta]
    if missing:
        raise ValueError(f"{path}: header lacks {', '.join(missing)}")
    return TruthLogHeader(
        vehicle=meta["vehicle"],
        thrusters=tuple(n for n in meta["thrusters"].split(",") if n),
        esc_indices=tuple(int(i) for i in meta["esc_indices"].split(",") if i),
        physics_rate_hz=float(meta["physics_rate_hz"]),
        odometry_rate_hz=float(meta["odometry_rate_hz"]),
        clock=meta["clock"],
        seed=int(meta["seed"]),
        model_error=float(meta["model_error"]),
        command=meta["command"],
    )


def read_truth_header(path: str | os.PathLike[str]) -> TruthLogHeader:
    """Only the header of a truth log (the rows are not read); ValueError when it is not one."""
    path = os.fspath(path)
    meta: dict[str, str] = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            if not line.startswith("#"):
                break
            key, sep, value = line[1:].strip().partition(":")
            if sep:
                meta[key.strip()] = value.strip()
    return _header(path, meta)


def read_truth_log(path: str | os.PathLike[str]) -> TruthLog:
    """Read a truth log; ValueError naming the file and the line when it is not one."""
    path = os.fspath(path)
    meta: dict[str, str] = {}
    with open(path, encoding="utf-8") as f:
        line_no = 0
        for line in f:
            line_no += 1
            if not line.startswith("#"):
                break
            key, sep, value = line[1:].strip().partition(":")
            if sep:
                meta[key.strip()] = value.strip()
        else:
            line = ""
        header = _header(path, meta)
        names = header.thrusters
        expected = ",".join(column_names(len(names)))
        if line.strip() != expected:
            raise ValueError(
                f"{path}:{line_no}: column header does not match {len(names)} thrusters; expected {expected}"
            )
        width = len(column_names(len(names)))
        body = f.read().split("\n")
    # every row ends in a newline: text after the last one is a row cut short (kill -9 mid-write)
    body.pop()
    rows = []
    for k, row_line in enumerate(body):
        if not row_line.strip():
            continue
        values = row_line.split(",")
        try:
            if len(values) != width:
                raise ValueError
            rows.append([float(v) for v in values])
        except ValueError:
            raise ValueError(
                f"{path}:{line_no + 1 + k}: not a row of {width} numbers as the column header says"
            ) from None
    n = len(names)
    data = np.array(rows, dtype=float).reshape(-1, 14 + 2 * n + 2)
    return TruthLog(
        header=header,
        time_s=data[:, 0],
        position_ned_m=data[:, 1:4],
        q=data[:, 4:8],
        velocity_body_ms=data[:, 8:11],
        rates_body_rads=data[:, 11:14],
        thrust_n=data[:, 14 : 14 + n],
        commands=data[:, 14 + n : 14 + 2 * n],
        rawcommands=data[:, 14 + 2 * n].astype(int),
        stalled=data[:, 15 + 2 * n] != 0.0,
    )
