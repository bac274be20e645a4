"""The navigation log: the estimate, its standard deviations and the ground truth side by side, one row per tick.

Written by the autopilot (``uuv-autopilot --nav-log FILE``) at every control tick
that has a sim-link state. Format (version 1): a first line
``# uuv-autopilot navigation log v1``, ``# key: value`` metadata lines, a CSV
header, then one row per tick. Columns, in order:

- ``time_s``: simulation time of the tick's ground truth (ODOMETRY)
- ``flying_estimate`` (1: the controller flies on the estimate, 0: on the truth), ``health``
  (-1: no readings yet, 0 initialising, 1 healthy, 2 degraded, 3 unusable), ``missing`` (bits of the
  aids not fused within their timeouts: 1 depth, 2 DVL, 4 heading)
- the estimate of the body origin, NaN until aligned: ``est_time_s``, ``est_n_m est_e_m est_d_m``,
  ``est_q_w est_q_x est_q_y est_q_z``, ``est_u_ms est_v_ms est_w_ms``, ``est_p_rads est_q_rads est_r_rads``,
  the biases ``est_ab_x_ms2 .. est_ab_z_ms2``, ``est_wb_x_rads .. est_wb_z_rads``
- the standard deviations of the error state (``uuv_autopilot.gnc.estimator``: IMU point, NED position
  and velocity, body-frame attitude error and biases): ``sd_pn_m sd_pe_m sd_pd_m``, ``sd_vn_ms ..``,
  ``sd_thx_rad ..``, ``sd_abx_ms2 ..``, ``sd_wbx_rads ..``
- the truth: ``true_n_m .. true_d_m``, ``true_q_w .. true_q_z``, ``true_u_ms ..``, ``true_p_rads ..``
- ``err_pos_m`` (|x^ - x|) and ``err_att_deg`` (angle of conj(q^) q), NaN until aligned

:func:`read_nav_log` returns the columns as numpy arrays. File I/O only; no clock.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, TextIO

import numpy as np

from uuv_autopilot.csv_log import read_commented_csv
from uuv_autopilot.estimation import StateEstimation, StateSource
from uuv_autopilot.gnc.estimator import Aid, EkfHealth
from uuv_autopilot.log_budget import LogBudget

MAGIC = "# uuv-autopilot navigation log v1"

_AXES = ("x", "y", "z")
_NED = ("n", "e", "d")
COLUMNS = (
    ("time_s", "flying_estimate", "health", "missing", "est_time_s")
    + tuple(f"est_{a}_m" for a in _NED) + tuple(f"est_q_{c}" for c in "wxyz")
    + ("est_u_ms", "est_v_ms", "est_w_ms", "est_p_rads", "est_q_rads", "est_r_rads")
    + tuple(f"est_ab_{a}_ms2" for a in _AXES) + tuple(f"est_wb_{a}_rads" for a in _AXES)
    + tuple(f"sd_p{a}_m" for a in _NED) + tuple(f"sd_v{a}_ms" for a in _NED) + tuple(f"sd_th{a}_rad" for a in _AXES)
    + tuple(f"sd_ab{a}_ms2" for a in _AXES) + tuple(f"sd_wb{a}_rads" for a in _AXES)
    + tuple(f"true_{a}_m" for a in _NED) + tuple(f"true_q_{c}" for c in "wxyz")
    + ("true_u_ms", "true_v_ms", "true_w_ms", "true_p_rads", "true_q_rads", "true_r_rads")
    + ("err_pos_m", "err_att_deg")
)
HEALTH_CODES = {EkfHealth.INITIALISING: 0, EkfHealth.HEALTHY: 1, EkfHealth.DEGRADED: 2, EkfHealth.UNUSABLE: 3}
MISSING_BITS = {Aid.DEPTH: 1, Aid.DVL: 2, Aid.HEADING: 4}
_NAN_ESTIMATE = (math.nan,) * (1 + 3 + 4 + 6 + 6 + 15)


class TrueState(Protocol):
    """The ground truth of a tick (the sim link's ``protocols.simlink.SimState``)."""

    @property
    def time_s(self) -> float: ...

    @property
    def position_ned_m(self) -> Sequence[float]: ...

    @property
    def q(self) -> Sequence[float]: ...

    @property
    def velocity_body_ms(self) -> Sequence[float]: ...

    @property
    def rates_body_rads(self) -> Sequence[float]: ...


class NavLogWriter:
    """Appends one row per tick; ``close()`` is idempotent.

    As the controller log's: min_period_s thins the rows out (``--log-rate``), budget caps the bytes
    (:class:`~uuv_autopilot.log_budget.LogBudget`, ``--log-max-mb``, shared with the other logs).
    """

    def __init__(self, path: str | os.PathLike, *, metadata: Mapping[str, str] | None = None,
                 min_period_s: float = 0.0, budget: LogBudget | None = None) -> None:
        if not (min_period_s >= 0.0 and math.isfinite(min_period_s)):
            raise ValueError(f"navigation log period must be a finite number of seconds >= 0, got {min_period_s!r}")
        self.path = os.fspath(path)
        self._min_period_s = min_period_s
        self._last_time_s: float | None = None
        self._budget = budget if budget is not None else LogBudget()
        self._file: TextIO | None = open(self.path, "w", newline="", encoding="utf-8")
        head = [MAGIC] + [f"# {key}: {value}" for key, value in (metadata or {}).items()] + [",".join(COLUMNS)]
        header = "\n".join(head) + "\n"
        self._budget.charge(len(header))
        self._file.write(header)

    def write(self, truth: TrueState, estimation: StateEstimation) -> None:
        """The row of one tick: the estimation as it stands after the tick's readings, and the tick's truth."""
        if self._file is None:
            raise ValueError(f"navigation log {self.path} is closed")
        # half a microsecond of slack: the times are sums of periods, 0.1 s is not exact in binary
        if self._last_time_s is not None and truth.time_s - self._last_time_s < self._min_period_s - 5e-7:
            return
        self._last_time_s = truth.time_s
        status = estimation.status
        health = -1 if status is None else HEALTH_CODES[status.health]
        missing = 0 if status is None else sum(MISSING_BITS[a] for a in status.missing)
        sol = estimation.solution()
        error = estimation.error(truth.position_ned_m, truth.q)
        if sol is None or error is None:
            estimate = _NAN_ESTIMATE
            errors = (math.nan, math.nan)
        else:
            s = estimation.navigator.filter.state()
            estimate = ((sol.time_s,) + sol.position_ned_m + tuple(sol.q) + sol.velocity_body_ms
                        + sol.rates_body_rads + s.accel_bias_ms2 + s.gyro_bias_rads + tuple(s.sigma))
            errors = (error.position_m, math.degrees(error.attitude_rad))
        row = ((truth.time_s, float(estimation.source is StateSource.ESTIMATE), float(health), float(missing))
               + estimate + tuple(truth.position_ned_m) + tuple(truth.q) + tuple(truth.velocity_body_ms)
               + tuple(truth.rates_body_rads) + errors)
        text = ",".join(map(repr, row)) + "\n"
        if self._budget.take(len(text), f"navigation log {self.path}"):
            self._file.write(text)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


@dataclass(frozen=True)
class NavLog:
    """A navigation log read back: metadata and one float array per column."""

    path: str
    metadata: tuple[tuple[str, str], ...]
    names: tuple[str, ...]
    data: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{self.path} has no column {name!r}; it has {', '.join(self.names)}") from None


def read_nav_log(path: str | os.PathLike) -> NavLog:
    """Read a navigation log; a file of another kind or a broken row raises ConfigError."""
    path = os.fspath(path)
    return NavLog(path, *read_commented_csv(path, MAGIC, "navigation log"))
