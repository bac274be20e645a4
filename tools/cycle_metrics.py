"""Tracking errors per cycle of a periodic reference (the paper's square waves), one row per complete cycle.

Cycle c (from 1) holds the samples of [origin_s + (c-1) cycle_s, origin_s + c cycle_s);
it is complete when the samples reach within two sampling steps (the median
step) of its end, so a run of n whole periods has n rows whether or not its
last sample falls on the boundary. uuv-paper measures its runs from time 0,
uuv-plot a log from its first time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CycleMetrics:
    """Errors over one cycle [start_s, start_s + cycle_s) of the samples' time."""

    cycle: int
    start_s: float
    rms_position_error_m: float
    max_position_error_m: float
    rms_attitude_error_deg: float
    max_attitude_error_deg: float
    max_abs_tau: float | None = None
    saturation_fraction: float | None = None


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x ** 2))) if len(x) else math.nan


def peak(x: np.ndarray) -> float:
    return float(np.max(x)) if len(x) else math.nan


def per_cycle(t: np.ndarray, pos_err_m: np.ndarray, ang_err_deg: np.ndarray, cycle_s: float, *,
              origin_s: float | None = None, tau: np.ndarray | None = None,
              saturated: np.ndarray | None = None) -> tuple[CycleMetrics, ...]:
    """Metrics of every complete cycle of cycle_s from origin_s (default: the first time).

    tau (one row per sample) adds the largest |tau| of each cycle, saturated
    (nonzero = saturated) the fraction of saturated samples.
    """
    if not len(t):
        return ()
    if not math.isfinite(cycle_s) or cycle_s <= 0.0:
        raise ValueError(f"cycle length must be a finite number of seconds > 0, got {cycle_s!r}")
    origin = float(t[0]) if origin_s is None else origin_s
    t_rel = t - origin
    dt = float(np.median(np.diff(t_rel))) if len(t) > 1 else 0.0
    out = []
    c = 0
    while (c + 1) * cycle_s <= t_rel[-1] + 2.0 * dt + 1e-9:
        sel = (t_rel >= c * cycle_s - 1e-9) & (t_rel < (c + 1) * cycle_s - 1e-9)
        if sel.any():
            out.append(CycleMetrics(
                c + 1, float(origin + c * cycle_s), rms(pos_err_m[sel]), peak(pos_err_m[sel]),
                rms(ang_err_deg[sel]), peak(ang_err_deg[sel]),
                None if tau is None else float(np.max(np.abs(tau[sel]))),
                None if saturated is None else float(np.mean(saturated[sel] != 0)),
            ))
        c += 1
    return tuple(out)
