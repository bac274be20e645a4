"""uuv-plot on a navigation log (``--nav-log``, ``nav.csv``): the estimate against the truth, with the filter's bounds.

Figures (``<log name>_<figure>.png``):

- ``position_error``: estimate minus truth, north, east and down, with +-3 sigma of the filter's
  position (``sd_pn_m`` ..; that of the IMU point, a few cm from the body origin the columns give);
- ``velocity_error``: the same for the NED velocity (both sides' body velocity turned by their own
  attitude), with +-3 sigma of ``sd_vn_ms`` ..;
- ``attitude_error``: the attitude error angle, and the heading error (the twist about the vertical
  of q_true conj(q^), as ``tools.nav_study``) with +-3 sigma of the body-z attitude error, which is
  the heading's for a vehicle near level.

Metrics over the aligned rows (health 1..3): RMS and 99th percentile of |position error| (m),
|velocity error| (m/s), attitude error (deg) and |heading error| (deg), and the fraction of rows
each position axis lies within its 3 sigma (a consistent filter: about 99.7 %).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocols.errors import ConfigError
from tools.nav_study import heading_error_rad
from uuv_autopilot.gnc.attitude import rotate
from uuv_autopilot.nav_log import NavLog

_NED = ("n", "e", "d")
_AXIS_NAMES = ("north", "east", "down")


@dataclass(frozen=True)
class NavErrors:
    """Estimate minus truth on the aligned rows."""

    time_s: np.ndarray
    position_m: np.ndarray  # (n, 3) NED
    position_sigma_m: np.ndarray  # (n, 3)
    velocity_ms: np.ndarray  # (n, 3) NED
    velocity_sigma_ms: np.ndarray  # (n, 3)
    attitude_deg: np.ndarray
    heading_deg: np.ndarray
    heading_sigma_deg: np.ndarray


@dataclass(frozen=True)
class NavMetrics:
    path: str
    rows: int
    aligned_rows: int
    duration_s: float
    rms_position_m: float
    p99_position_m: float
    rms_velocity_ms: float
    p99_velocity_ms: float
    rms_attitude_deg: float
    p99_attitude_deg: float
    rms_heading_deg: float
    p99_heading_deg: float
    within_3_sigma: tuple[float, float, float]  # fraction of rows, per position axis


def _ned_velocity(q: np.ndarray, v_body: np.ndarray) -> np.ndarray:
    return np.array([rotate(tuple(qi), tuple(vi)) for qi, vi in zip(q, v_body)]).reshape(-1, 3)


def nav_errors(log: NavLog) -> NavErrors:
    """The errors of the rows where the filter had aligned; ConfigError when there are none."""
    cols = lambda names: np.column_stack([log[n] for n in names])  # noqa: E731
    aligned = (log["health"] >= 1) & np.isfinite(log["est_n_m"])
    if not aligned.any():
        raise ConfigError(f"{log.path}: no row with an aligned estimate (health 1..3); nothing to compare")
    pick = lambda names: cols(names)[aligned]  # noqa: E731
    q_est, q_true = pick([f"est_q_{c}" for c in "wxyz"]), pick([f"true_q_{c}" for c in "wxyz"])
    v_est = _ned_velocity(q_est, pick(("est_u_ms", "est_v_ms", "est_w_ms")))
    v_true = _ned_velocity(q_true, pick(("true_u_ms", "true_v_ms", "true_w_ms")))
    heading = np.degrees([heading_error_rad(qt, qe) for qt, qe in zip(q_true, q_est)])
    return NavErrors(
        time_s=log["time_s"][aligned],
        position_m=pick([f"est_{a}_m" for a in _NED]) - pick([f"true_{a}_m" for a in _NED]),
        position_sigma_m=pick([f"sd_p{a}_m" for a in _NED]),
        velocity_ms=v_est - v_true,
        velocity_sigma_ms=pick([f"sd_v{a}_ms" for a in _NED]),
        attitude_deg=log["err_att_deg"][aligned],
        heading_deg=np.asarray(heading, dtype=float),
        heading_sigma_deg=np.degrees(log["sd_thz_rad"][aligned]),
    )


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x ** 2)))


def _p99(x: np.ndarray) -> float:
    return float(np.percentile(x, 99.0))


def nav_metrics(log: NavLog) -> NavMetrics:
    e = nav_errors(log)
    pos = np.linalg.norm(e.position_m, axis=1)
    vel = np.linalg.norm(e.velocity_ms, axis=1)
    head = np.abs(e.heading_deg)
    within = np.mean(np.abs(e.position_m) <= 3.0 * e.position_sigma_m, axis=0)
    t = log["time_s"]
    return NavMetrics(
        log.path, len(t), len(e.time_s), float(t[-1] - t[0]) if len(t) else 0.0,
        _rms(pos), _p99(pos), _rms(vel), _p99(vel), _rms(e.attitude_deg), _p99(e.attitude_deg), _rms(head),
        _p99(head), (float(within[0]), float(within[1]), float(within[2])),
    )


def nav_report(m: NavMetrics) -> str:
    w = m.within_3_sigma
    return "\n".join((
        f"{m.path}: navigation log, {m.rows} rows ({m.aligned_rows} aligned), {m.duration_s:.1f} s",
        "  error (estimate - truth)   RMS        p99",
        f"  position                   {m.rms_position_m:8.4f}   {m.p99_position_m:8.4f} m",
        f"  velocity                   {m.rms_velocity_ms:8.4f}   {m.p99_velocity_ms:8.4f} m/s",
        f"  attitude                   {m.rms_attitude_deg:8.3f}   {m.p99_attitude_deg:8.3f} deg",
        f"  heading                    {m.rms_heading_deg:8.3f}   {m.p99_heading_deg:8.3f} deg",
        f"  within 3 sigma             N {100 * w[0]:.1f} %  E {100 * w[1]:.1f} %  D {100 * w[2]:.1f} %",
    ))


def _bounded(plt, t, error, sigma, names, unit):
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.4 * len(names)), sharex=True)
    for i, name in enumerate(names):
        ax = axes[i]
        ax.plot(t, error[:, i], label="estimate - truth")
        ax.fill_between(t, -3.0 * sigma[:, i], 3.0 * sigma[:, i], alpha=0.25, color="tab:orange",
                        label="+-3 sigma (filter)")
        ax.set_ylabel(f"{name} ({unit})")
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("time (s)")
    return fig


def nav_figures(plt, log: NavLog, out_dir: str, stem: str, save) -> list[str]:
    """The figures of the module docstring; ``save(plt, fig, out_dir, stem, name, title)`` writes one."""
    e = nav_errors(log)
    name = dict(log.metadata).get("vehicle", "vehicle")
    out = [
        save(plt, _bounded(plt, e.time_s, e.position_m, e.position_sigma_m, _AXIS_NAMES, "m"), out_dir, stem,
             "position_error", f"{name}: position error with 3 sigma"),
        save(plt, _bounded(plt, e.time_s, e.velocity_ms, e.velocity_sigma_ms, _AXIS_NAMES, "m/s"), out_dir,
             stem, "velocity_error", f"{name}: velocity error with 3 sigma"),
    ]
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    axes[0].plot(e.time_s, e.attitude_deg)
    axes[0].set_ylabel("attitude error (deg)")
    axes[1].plot(e.time_s, e.heading_deg, label="heading error")
    h = 3.0 * e.heading_sigma_deg
    axes[1].fill_between(e.time_s, -h, h, alpha=0.25, color="tab:orange", label="+-3 sigma (body z)")
    axes[1].set_ylabel("heading error (deg)")
    axes[1].legend(loc="upper right")
    axes[1].set_xlabel("time (s)")
    out.append(save(plt, fig, out_dir, stem, "attitude_error", f"{name}: attitude and heading error"))
    return out
