"""The controller log: one CSV row per control period, written by the autopilot and the offline simulator.

Format (version 1): a first line ``# uuv-autopilot controller log v1``, optional
``# key: value`` metadata lines (vehicle, settings), then a CSV header and one
row per period. Units are in the column names. Columns, in order:

- ``time_s``
- state: ``pos_n_m pos_e_m pos_d_m``, ``q_w q_x q_y q_z``, ``u_ms v_ms w_ms p_rads q_rads r_rads``
- reference: ``ref_n_m ref_e_m ref_d_m``, ``ref_vn_ms ref_ve_ms ref_vd_ms``,
  ``ref_q_w ref_q_x ref_q_y ref_q_z``, ``ref_wx_rads ref_wy_rads ref_wz_rads`` (D frame)
- errors: ``err_n_m err_e_m err_d_m`` (x~ = x - x_d, NED), ``err_eps_x err_eps_y err_eps_z``
  (eps~ of q~ = conj(q_d) q), ``err_angle_rad``
- ``s_u s_v s_w s_p s_q s_r`` (s = nu - nu_r, eq. 20)
- ``tau_X_n tau_Y_n tau_Z_n tau_K_nm tau_M_nm tau_N_nm`` (demanded), ``ach_X_n ... ach_N_nm`` (achieved)
- ``saturated`` (bit i set: axis i of tau saturated), ``frozen`` (adaptation frozen)
- ``thrust_<i>_n`` per thruster
- ``theta_<name>`` per adaptive parameter (regressor names) the log was opened with; a parameter
  the running law does not estimate (the groups can change mid-run) is NaN
- ``V21_j`` (eq. 21), ``V45_j`` (eq. 45, NaN where the true parameters are unknown)
- any extra columns the writer was given (e.g. ``mode``, ``armed``)

:func:`read_log` returns the columns as numpy arrays for the plotting and
analysis tools. This module does file I/O only; it never reads a clock.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from uuv_autopilot.csv_log import read_commented_csv, starts_with
from uuv_autopilot.gnc.controller import ControllerOutput, ControllerState
from uuv_autopilot.log_budget import LogBudget

MAGIC = "# uuv-autopilot controller log v1"

_STATE = ("pos_n_m", "pos_e_m", "pos_d_m", "q_w", "q_x", "q_y", "q_z",
          "u_ms", "v_ms", "w_ms", "p_rads", "q_rads", "r_rads")
_REF = ("ref_n_m", "ref_e_m", "ref_d_m", "ref_vn_ms", "ref_ve_ms", "ref_vd_ms",
        "ref_q_w", "ref_q_x", "ref_q_y", "ref_q_z", "ref_wx_rads", "ref_wy_rads", "ref_wz_rads")
_ERR = ("err_n_m", "err_e_m", "err_d_m", "err_eps_x", "err_eps_y", "err_eps_z", "err_angle_rad")
_S = ("s_u", "s_v", "s_w", "s_p", "s_q", "s_r")
_TAU = ("tau_X_n", "tau_Y_n", "tau_Z_n", "tau_K_nm", "tau_M_nm", "tau_N_nm")
_ACH = ("ach_X_n", "ach_Y_n", "ach_Z_n", "ach_K_nm", "ach_M_nm", "ach_N_nm")


def columns(n_thrusters: int, theta_names: Sequence[str], extra: Sequence[str] = ()) -> tuple[str, ...]:
    """The header of a log with these thrusters, parameters and extra columns."""
    return (("time_s",) + _STATE + _REF + _ERR + _S + _TAU + _ACH + ("saturated", "frozen")
            + tuple(f"thrust_{i}_n" for i in range(n_thrusters))
            + tuple(f"theta_{n}" for n in theta_names) + ("V21_j", "V45_j") + tuple(extra))


class ControllerLogWriter:
    """Appends one row per control period; ``close()`` is idempotent.

    min_period_s thins the rows out (one at most every min_period_s of the log's time: ``--log-rate``);
    budget caps the bytes (:class:`~uuv_autopilot.log_budget.LogBudget`, ``--log-max-mb``).
    """

    def __init__(self, path: str | os.PathLike, *, n_thrusters: int, theta_names: Sequence[str] = (),
                 extra: Sequence[str] = (), metadata: Mapping[str, str] | None = None, min_period_s: float = 0.0,
                 budget: LogBudget | None = None):
        if not (min_period_s >= 0.0 and math.isfinite(min_period_s)):
            raise ValueError(f"controller log period must be a finite number of seconds >= 0, got {min_period_s!r}")
        self.path = os.fspath(path)
        self._extra = tuple(extra)
        self._n_thrusters = n_thrusters
        self._theta_names = tuple(theta_names)
        self._min_period_s = min_period_s
        self._last_time_s: float | None = None
        self._budget = budget if budget is not None else LogBudget()
        self._file: TextIO | None = open(self.path, "w", newline="", encoding="utf-8")
        head = [MAGIC] + [f"# {key}: {value}" for key, value in (metadata or {}).items()]
        head.append(",".join(columns(n_thrusters, self._theta_names, self._extra)))
        header = "\n".join(head) + "\n"
        self._budget.charge(len(header))
        self._file.write(header)

    def _put(self, text: str) -> None:
        f = self._file
        if f is not None and self._budget.take(len(text), f"controller log {self.path}"):
            f.write(text)

    def write(self, *, time_s: float, position_m: Sequence[float], q: Sequence[float], nu: Sequence[float],
              state: ControllerState, output: ControllerOutput, V45: float = math.nan,
              extra: Sequence[float] = ()) -> None:
        """One row: the measured state, the reference the law used (``state``) and its output."""
        if self._file is None:
            raise ValueError(f"controller log {self.path} is closed")
        # half a microsecond of slack: the times are sums of periods, 0.1 s is not exact in binary
        if self._last_time_s is not None and time_s - self._last_time_s < self._min_period_s - 5e-7:
            return
        self._last_time_s = time_s
        pr, ar, tr = state.position_ref, state.attitude_ref, output.tracking
        thrust = output.thrust_n if output.thrust_n else (math.nan,) * self._n_thrusters
        theta = output.theta_hat
        if output.theta_names != self._theta_names:
            by_name = dict(zip(output.theta_names, theta))
            theta = tuple(by_name.get(n, math.nan) for n in self._theta_names)
        sat = sum(1 << i for i, v in enumerate(output.saturated_axes) if v)
        row = ((time_s,) + tuple(position_m) + tuple(q) + tuple(nu)
               + pr.x_d + pr.v_d + tuple(ar.q_d) + tuple(ar.omega_d)
               + tuple(tr.e) + (tr.error_angle_rad,) + tuple(tr.s)
               + tuple(output.tau_demanded) + tuple(output.tau_achieved) + (sat, int(output.adaptation_frozen))
               + tuple(thrust) + tuple(theta) + (output.V, V45) + tuple(extra))
        self._put(",".join(map(repr, row)) + "\n")

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> ControllerLogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class ControllerLog:
    """A controller log read back: metadata and one float array per column."""

    path: str
    metadata: tuple[tuple[str, str], ...]
    names: tuple[str, ...]
    data: np.ndarray  # rows x columns

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{self.path} has no column {name!r}; it has {', '.join(self.names)}") from None

    def prefixed(self, prefix: str) -> tuple[str, ...]:
        return tuple(n for n in self.names if n.startswith(prefix))


def is_controller_log(path: str | os.PathLike) -> bool:
    return starts_with(path, MAGIC)


def read_log(path: str | os.PathLike) -> ControllerLog:
    """Read a controller log; a file of another kind or a broken row raises ConfigError."""
    path = os.fspath(path)
    return ControllerLog(path, *read_commented_csv(path, MAGIC, "controller log"))
