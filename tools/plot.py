"""uuv-plot LOG: standard figures (PNG, matplotlib Agg) and metrics for any log of the stack.

Three kinds of log, told apart by their first line:

- controller log (:mod:`uuv_autopilot.controller_log`, written by uuv-autopilot
  and the offline simulator): position vs reference, attitude error angle,
  tau demanded vs achieved, thrust per thruster, theta^ by parameter family
  with its nominal and true values, V (eq. 21, 45); lines break where the
  vehicle was disarmed (the log has no rows there, :mod:`tools.plot_series`).
  Metrics: RMS/max |x~| (m), RMS/max attitude error angle (deg), max |tau_i|,
  fraction of periods with a saturated axis.
- plant truth log (:mod:`sitl.truth_log`): trajectory (plan view and depth),
  attitude (Euler angles and quaternion), thrust and command per thruster.
  Metrics: depth range, max |thrust|, fraction of rows with a saturated
  command (|cmd| >= 0.999), fraction stalled. With a mission (``--mission
  FILE``, else the ``mission.txt`` the stack keeps beside the log) the
  trajectory figure also draws the mission path (the path AUTO plans for it,
  :mod:`tools.mission_path`, from where the vehicle was when AUTO started:
  the first AUTO row of the ``controller.csv`` beside the log, else the first
  row), each navigation item numbered where it is reached, a side view (east,
  depth), and the metrics give the largest distance of the track from that
  path while in AUTO (the whole log without a controller log).
- scenario log (:mod:`tools.scenarios`, written by ``uuv-gcs run --csv``):
  position vs the setpoint, attitude error angle, quaternion vs the setpoint.
  Metrics: RMS/max position error, RMS/max attitude error angle.
- navigation log (:mod:`uuv_autopilot.nav_log`, ``uuv-autopilot --nav-log``, ``nav.csv``):
  estimate minus truth per axis with the filter's 3-sigma bounds, attitude and
  heading error (:mod:`tools.plot_nav`). Metrics: RMS and 99th percentile of
  the position, velocity, attitude and heading errors.

``--cycle S`` adds the metrics per S-second cycle (complete cycles only;
the paper's study uses 20 s). Figures go to ``--out DIR`` (default: the
log's folder) as ``<log name>_<figure>.png``; ``--json FILE`` writes the
metrics for scripts.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from protocols.ardusub import Mode
from protocols.errors import ConfigError
from sitl.truth_log import FORMAT as TRUTH_FORMAT
from sitl.truth_log import TruthLog, read_truth_log
from tools.cycle_metrics import CycleMetrics, peak, per_cycle, rms
from tools.mission_files import read_mission
from tools.mission_path import PlannedPath, origin_from_command, planned_path
from tools.plot_nav import nav_figures, nav_metrics, nav_report
from tools.plot_series import break_gaps, theta_figure, theta_reference
from tools.scenarios import ScenarioLog, is_scenario_log, read_scenario_log
from uuv_autopilot.controller_log import MAGIC as CONTROLLER_MAGIC
from uuv_autopilot.controller_log import ControllerLog, is_controller_log, read_log
from uuv_autopilot.nav_log import MAGIC as NAV_MAGIC
from uuv_autopilot.nav_log import read_nav_log

KIND_CONTROLLER = "controller"
KIND_TRUTH = "truth"
KIND_SCENARIO = "scenario"
KIND_NAV = "navigation"
CMD_SATURATED = 0.999
SAME_PLACE_M = 0.3  # mission items reached closer than this share one label in the plan view
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


@dataclass(frozen=True)
class Metrics:
    """Whole-log figures; None where the kind of log has no such quantity."""

    kind: str
    path: str
    samples: int
    duration_s: float
    rms_position_error_m: float | None = None
    max_position_error_m: float | None = None
    rms_attitude_error_deg: float | None = None
    max_attitude_error_deg: float | None = None
    max_abs_tau: float | None = None
    saturation_fraction: float | None = None
    max_abs_thrust_n: float | None = None
    min_depth_m: float | None = None
    max_depth_m: float | None = None
    stalled_fraction: float | None = None
    cycles: tuple[CycleMetrics, ...] = ()
    mission_file: str | None = None
    max_off_mission_path_m: float | None = None


def log_kind(path: str | os.PathLike) -> str:
    """KIND_CONTROLLER, KIND_TRUTH, KIND_SCENARIO or KIND_NAV; ConfigError saying what each kind starts with
    otherwise."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            first = f.readline().rstrip("\n")
    except OSError as ex:
        raise ConfigError(f"cannot read {path}: {ex.strerror}") from None
    if is_controller_log(path):
        return KIND_CONTROLLER
    if is_scenario_log(path):
        return KIND_SCENARIO
    if first.startswith("#") and first[1:].strip() == f"format: {TRUTH_FORMAT}":
        return KIND_TRUTH
    if first == NAV_MAGIC:
        return KIND_NAV
    raise ConfigError(
        f"{path}: unknown kind of log (first line {first[:60]!r}). uuv-plot reads a controller log "
        f"(first line {CONTROLLER_MAGIC!r}), a plant truth log ('# format: {TRUTH_FORMAT}'), a scenario log "
        f"from uuv-gcs run --csv ('# uuv-gcs scenario log v1') or a navigation log ({NAV_MAGIC!r})")


# -- analysis ------------------------------------------------------------------------------------------------


def _controller_metrics(log: ControllerLog, cycle_s: float | None) -> Metrics:
    t = log["time_s"]
    pe = np.sqrt(log["err_n_m"] ** 2 + log["err_e_m"] ** 2 + log["err_d_m"] ** 2)
    ae = np.degrees(log["err_angle_rad"])
    tau = np.column_stack([log[n] for n in log.prefixed("tau_")])
    sat = log["saturated"]
    thrust_cols = [log[n] for n in log.names if n.startswith("thrust_")]
    thrust = np.column_stack(thrust_cols) if thrust_cols else np.zeros((len(t), 0))
    finite_thrust = thrust[np.isfinite(thrust)]
    return Metrics(
        KIND_CONTROLLER, log.path, len(t), float(t[-1] - t[0]) if len(t) else 0.0,
        rms(pe), peak(pe), rms(ae), peak(ae), float(np.max(np.abs(tau))) if len(t) else math.nan,
        float(np.mean(sat != 0)) if len(t) else math.nan,
        max_abs_thrust_n=float(np.max(np.abs(finite_thrust))) if finite_thrust.size else None,
        cycles=per_cycle(t, pe, ae, cycle_s, tau=tau, saturated=sat) if cycle_s else (),
    )


def _truth_metrics(log: TruthLog, path: str, overlay: MissionOverlay | None = None) -> Metrics:
    t = log.time_s
    depth = log.position_ned_m[:, 2]
    sat = np.any(np.abs(log.commands) >= CMD_SATURATED, axis=1) if log.commands.shape[1] else np.zeros(len(t), bool)
    off = None
    if overlay is not None and overlay.in_auto.any() and len(overlay.planned.points_m) > 1:
        off = float(np.max(distance_to_path(log.position_ned_m[overlay.in_auto], overlay.planned.points_m)))
    return Metrics(
        KIND_TRUTH, path, len(t), float(t[-1] - t[0]) if len(t) else 0.0,
        saturation_fraction=float(np.mean(sat)) if len(t) else math.nan,
        max_abs_thrust_n=float(np.max(np.abs(log.thrust_n))) if log.thrust_n.size else None,
        min_depth_m=_min_or_nan(depth), max_depth_m=peak(depth),
        stalled_fraction=float(np.mean(log.stalled)) if len(t) else math.nan,
        mission_file=overlay.path if overlay is not None else None, max_off_mission_path_m=off,
    )


# -- the mission beside a truth log ----------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionOverlay:
    """A mission to draw over a truth log: the file, its planned path, the log rows flown in AUTO."""

    path: str
    planned: PlannedPath
    in_auto: np.ndarray  # (N,) bool, per truth-log row


def distance_to_path(points: np.ndarray, path: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Each point's (N x 3) distance to the polyline path (M x 3)."""
    a, b = path[:-1], path[1:]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
    out = np.empty(len(points))
    for i in range(0, len(points), chunk):
        p = points[i:i + chunk, None, :]
        s = np.clip(np.einsum("nmk,mk->nm", p - a, d) / dd, 0.0, 1.0)
        out[i:i + chunk] = np.min(np.linalg.norm(p - (a + s[..., None] * d), axis=2), axis=1)
    return out


def _auto_rows(log: TruthLog, log_path: str) -> tuple[np.ndarray, int]:
    """Which truth rows were flown in AUTO (by the controller.csv beside the log), and the row AUTO started at."""
    controller = os.path.join(os.path.dirname(os.path.abspath(log_path)), "controller.csv")
    everything = np.ones(len(log.time_s), bool)
    if not (os.path.exists(controller) and is_controller_log(controller)):
        return everything, 0
    clog = read_log(controller)
    if "mode" not in clog.names or not np.any(clog["mode"] == Mode.AUTO):
        return everything, 0
    auto = clog["mode"] == Mode.AUTO
    nearest = np.clip(np.searchsorted(clog["time_s"], log.time_s), 0, len(auto) - 1)
    rows = auto[nearest]
    return rows, int(np.argmax(rows))


def mission_overlay(log: TruthLog, log_path: str, mission_file: str | None) -> MissionOverlay | None:
    """The mission to draw (mission_file, else mission.txt beside the log), None when there is none to draw."""
    if mission_file is None:
        beside = os.path.join(os.path.dirname(os.path.abspath(log_path)), "mission.txt")
        if not os.path.exists(beside):
            return None
        mission_file = beside
    mission = read_mission(mission_file)
    if not mission.present or not len(log.time_s):
        return None
    in_auto, start = _auto_rows(log, log_path)
    q = log.q[start]
    heading = math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
    planned = planned_path(mission, origin_from_command(log.header.command), tuple(log.position_ned_m[start]), heading)
    return MissionOverlay(mission_file, planned, in_auto)


def _min_or_nan(x: np.ndarray) -> float:
    return float(np.min(x)) if len(x) else math.nan


def _scenario_metrics(log: ScenarioLog, cycle_s: float | None) -> Metrics:
    t = log["time_s"]
    pe, ae = log["err_pos_m"], log["err_angle_deg"]
    return Metrics(
        KIND_SCENARIO, log.path, len(t), float(t[-1] - t[0]) if len(t) else 0.0,
        rms(pe), peak(pe), rms(ae), peak(ae),
        min_depth_m=_min_or_nan(log["pos_d_m"]), max_depth_m=peak(log["pos_d_m"]),
        cycles=per_cycle(t, pe, ae, cycle_s) if cycle_s else (),
    )


def _read_truth(path: str) -> TruthLog:
    try:
        return read_truth_log(path)
    except ValueError as ex:
        raise ConfigError(str(ex)) from None


def analyse(path: str | os.PathLike, cycle_s: float | None = None, mission_file: str | None = None) -> Metrics:
    """The metrics of a controller, truth or scenario log (ConfigError for an unknown or broken file, and for a
    navigation log: :func:`tools.plot_nav.nav_metrics`); mission_file: a truth log's mission."""
    path = os.fspath(path)
    kind = log_kind(path)
    if kind == KIND_NAV:
        raise ConfigError(f"{path} is a navigation log: its metrics are tools.plot_nav.nav_metrics'")
    if kind == KIND_CONTROLLER:
        return _controller_metrics(read_log(path), cycle_s)
    if kind == KIND_SCENARIO:
        return _scenario_metrics(read_scenario_log(path), cycle_s)
    log = _read_truth(path)
    return _truth_metrics(log, path, mission_overlay(log, path, mission_file))


# -- figures -------------------------------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, out_dir: str, stem: str, name: str, title: str) -> str:
    fig.suptitle(title)
    fig.tight_layout()
    path = os.path.join(out_dir, f"{stem}_{name}.png")
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _position_figure(plt, t, actual, reference, ref_label: str):
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for i, axis in enumerate(("north", "east", "down")):
        axes[i].plot(t, actual[:, i], label="vehicle")
        axes[i].plot(t, reference[:, i], "--", label=ref_label)
        axes[i].set_ylabel(f"{axis} (m)")
    axes[0].legend(loc="upper right")
    axes[2].set_xlabel("time (s)")
    return fig


def _single_figure(plt, t, y, ylabel: str):
    fig, ax = plt.subplots(1, 1, figsize=(9, 3.5))
    ax.plot(t, y)
    ax.set_ylabel(ylabel)
    ax.set_xlabel("time (s)")
    ax.grid(True, alpha=0.3)
    return fig


def _columns_figure(plt, t, data, labels: Sequence[str], ylabel: str):
    fig, ax = plt.subplots(1, 1, figsize=(9, 4.5))
    for i, label in enumerate(labels):
        ax.plot(t, data[:, i], label=label)
    ax.set_ylabel(ylabel)
    ax.set_xlabel("time (s)")
    ax.legend(loc="upper right", ncol=min(len(labels), 6), fontsize="small")
    ax.grid(True, alpha=0.3)
    return fig


def _controller_figures(plt, log: ControllerLog, out_dir: str, stem: str) -> list[str]:
    # every series with a NaN row in each disarmed gap, so that no line joins across one
    t, data = break_gaps(log["time_s"], log.data)
    by_name = {n: data[:, i] for i, n in enumerate(log.names)}
    col = lambda names: np.column_stack([by_name[n] for n in names])  # noqa: E731
    out = []
    fig = _position_figure(plt, t, col(("pos_n_m", "pos_e_m", "pos_d_m")), col(("ref_n_m", "ref_e_m", "ref_d_m")),
                           "reference x_d")
    out.append(_save(plt, fig, out_dir, stem, "position", "position vs reference"))
    fig = _single_figure(plt, t, np.degrees(by_name["err_angle_rad"]), "attitude error angle (deg)")
    out.append(_save(plt, fig, out_dir, stem, "attitude_error", "attitude error angle of q~ = conj(q_d) q"))
    tau_names, ach_names = log.prefixed("tau_"), log.prefixed("ach_")
    fig, axes = plt.subplots(6, 1, figsize=(9, 11), sharex=True)
    for i, (dn, an) in enumerate(zip(tau_names, ach_names)):
        axes[i].plot(t, by_name[dn], label="demanded")
        axes[i].plot(t, by_name[an], "--", label="achieved")
        axes[i].set_ylabel(dn.split("_")[1])
    axes[0].legend(loc="upper right")
    axes[5].set_xlabel("time (s)")
    out.append(_save(plt, fig, out_dir, stem, "tau", "tau demanded vs achieved (N, N m)"))
    thrust = [n for n in log.names if n.startswith("thrust_")]
    if thrust and np.isfinite(col(thrust)).any():
        fig = _columns_figure(plt, t, col(thrust), [n.split("_")[1] for n in thrust], "thrust (N)")
        out.append(_save(plt, fig, out_dir, stem, "thrust", "thrust per thruster"))
    theta = {n[len("theta_"):]: by_name[n] for n in log.prefixed("theta_")}
    if theta and any(np.isfinite(v).any() for v in theta.values()):
        meta = dict(log.metadata)
        reference = theta_reference(meta.get("vehicle"), log.path, offline=meta.get("run") == "paper")
        fig = theta_figure(plt, t, theta, reference)
        out.append(_save(plt, fig, out_dir, stem, "theta", "adaptive estimates theta^ by parameter family"))
    v_names = [n for n in ("V21_j", "V45_j") if np.isfinite(by_name[n]).any()]
    if v_names:
        labels = [{"V21_j": "V (eq. 21)", "V45_j": "V (eq. 45)"}[n] for n in v_names]
        fig = _columns_figure(plt, t, col(v_names), labels, "V (J)")
        out.append(_save(plt, fig, out_dir, stem, "lyapunov", "Lyapunov function V"))
    return out


def _euler_deg(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.degrees(np.column_stack([roll, pitch, yaw]))


def _draw_mission(plan, side, overlay: MissionOverlay) -> None:
    m = overlay.planned.points_m
    label = f"mission ({os.path.basename(overlay.path)})"
    plan.plot(m[:, 1], m[:, 0], "--", color="tab:orange", label=label)
    side.plot(m[:, 1], m[:, 2], "--", color="tab:orange", label=label)
    labels: list[tuple[tuple[float, float], list[str]]] = []  # items reached at one place share a label
    for seq, (n, e, d) in overlay.planned.reached:
        plan.plot(e, n, "o", color="tab:orange", markersize=4)
        side.plot(e, d, "o", color="tab:orange", markersize=4)
        near = [names for (ln, le), names in labels if math.hypot(ln - n, le - e) < SAME_PLACE_M]
        if near:
            near[0].append(str(seq))
        else:
            labels.append(((n, e), [str(seq)]))
    for (n, e), names in labels:
        plan.annotate(",".join(names), (e, n), textcoords="offset points", xytext=(4, 4), fontsize="small")


def _truth_figures(plt, log: TruthLog, out_dir: str, stem: str, overlay: MissionOverlay | None = None) -> list[str]:
    t = log.time_s
    p = log.position_ned_m
    out = []
    if overlay is None:
        fig, (plan, depth) = plt.subplots(1, 2, figsize=(11, 4.5))
    else:
        fig, (plan, side, depth) = plt.subplots(1, 3, figsize=(16, 4.5))
        side.plot(p[:, 1], p[:, 2], label="track")
        side.invert_yaxis()
        side.set_xlabel("east (m)")
        side.set_ylabel("depth (m)")
        _draw_mission(plan, side, overlay)
    plan.plot(p[:, 1], p[:, 0], label="track", zorder=1)
    plan.set_xlabel("east (m)")
    plan.set_ylabel("north (m)")
    plan.set_aspect("equal", adjustable="datalim")
    if overlay is not None:
        plan.legend(loc="best", fontsize="small")
    depth.plot(t, p[:, 2])
    depth.invert_yaxis()
    depth.set_xlabel("time (s)")
    depth.set_ylabel("depth (m)")
    out.append(_save(plt, fig, out_dir, stem, "trajectory", f"trajectory ({log.header.vehicle})"))
    fig, (eul, quat) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    e = _euler_deg(log.q)
    for i, n in enumerate(("roll", "pitch", "yaw")):
        eul.plot(t, e[:, i], label=n)
    eul.set_ylabel("Euler ZYX (deg)")
    eul.legend(loc="upper right")
    for i, n in enumerate(("w", "x", "y", "z")):
        quat.plot(t, log.q[:, i], label=n)
    quat.set_ylabel("quaternion")
    quat.set_xlabel("time (s)")
    quat.legend(loc="upper right", ncol=4)
    out.append(_save(plt, fig, out_dir, stem, "attitude", "true attitude body -> NED"))
    names = list(log.header.thrusters)
    if names:
        fig = _columns_figure(plt, t, log.thrust_n, names, "thrust (N)")
        out.append(_save(plt, fig, out_dir, stem, "thrust", "thrust per thruster"))
        fig = _columns_figure(plt, t, log.commands, names, "command (-1..1)")
        out.append(_save(plt, fig, out_dir, stem, "commands", "commands applied per thruster"))
    return out


def _scenario_figures(plt, log: ScenarioLog, out_dir: str, stem: str) -> list[str]:
    t = log["time_s"]
    col = lambda names: np.column_stack([log[n] for n in names])  # noqa: E731
    name = log.meta("scenario", "scenario")
    out = []
    fig = _position_figure(plt, t, col(("pos_n_m", "pos_e_m", "pos_d_m")), col(("ref_n_m", "ref_e_m", "ref_d_m")),
                           "setpoint")
    out.append(_save(plt, fig, out_dir, stem, "position", f"{name}: position vs setpoint"))
    fig = _single_figure(plt, t, log["err_angle_deg"], "attitude error angle (deg)")
    out.append(_save(plt, fig, out_dir, stem, "attitude_error", f"{name}: attitude error angle"))
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    for i, c in enumerate("wxyz"):
        axes[i].plot(t, log[f"q_{c}"], label="vehicle")
        axes[i].plot(t, log[f"ref_q_{c}"], "--", label="setpoint")
        axes[i].set_ylabel(f"q_{c}")
    axes[0].legend(loc="upper right")
    axes[3].set_xlabel("time (s)")
    out.append(_save(plt, fig, out_dir, stem, "attitude", f"{name}: quaternion vs setpoint"))
    return out


def figures(path: str | os.PathLike, out_dir: str | None = None, mission_file: str | None = None) -> tuple[str, ...]:
    """Write the standard PNG figures of a log; returns their paths. mission_file: a truth log's mission."""
    path = os.fspath(path)
    kind = log_kind(path)
    out_dir = out_dir or os.path.dirname(os.path.abspath(path))
    os.makedirs(out_dir, exist_ok=True)
    stem = os.path.splitext(os.path.basename(path))[0]
    plt = _pyplot()
    if kind == KIND_CONTROLLER:
        return tuple(_controller_figures(plt, read_log(path), out_dir, stem))
    if kind == KIND_SCENARIO:
        return tuple(_scenario_figures(plt, read_scenario_log(path), out_dir, stem))
    if kind == KIND_NAV:
        return tuple(nav_figures(plt, read_nav_log(path), out_dir, stem, _save))
    log = _read_truth(path)
    return tuple(_truth_figures(plt, log, out_dir, stem, mission_overlay(log, path, mission_file)))


# -- command line --------------------------------------------------------------------------------------------


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None or not math.isfinite(value) else format(value, spec)


def report(m: Metrics) -> str:
    lines = [f"{m.path}: {m.kind} log, {m.samples} rows, {m.duration_s:.1f} s"]
    if m.rms_position_error_m is not None:
        lines.append(f"  position error  RMS {_fmt(m.rms_position_error_m, '.4f')} m   "
                     f"max {_fmt(m.max_position_error_m, '.4f')} m")
        lines.append(f"  attitude error  RMS {_fmt(m.rms_attitude_error_deg, '.3f')} deg "
                     f"max {_fmt(m.max_attitude_error_deg, '.3f')} deg")
    if m.max_abs_tau is not None:
        lines.append(f"  max |tau|       {_fmt(m.max_abs_tau, '.1f')} (N, N m)")
    if m.saturation_fraction is not None:
        what = "periods with a saturated axis" if m.kind == KIND_CONTROLLER else "rows with a saturated command"
        lines.append(f"  saturation      {_fmt(100.0 * m.saturation_fraction, '.1f')} % of {what}")
    if m.max_abs_thrust_n is not None:
        lines.append(f"  max |thrust|    {_fmt(m.max_abs_thrust_n, '.1f')} N")
    if m.max_depth_m is not None:
        lines.append(f"  depth           {_fmt(m.min_depth_m, '.2f')} .. {_fmt(m.max_depth_m, '.2f')} m")
    if m.stalled_fraction is not None:
        lines.append(f"  stalled         {_fmt(100.0 * m.stalled_fraction, '.1f')} % of rows")
    if m.mission_file is not None:
        lines.append(f"  mission path    {_fmt(m.max_off_mission_path_m, '.3f')} m at most off it in AUTO "
                     f"({m.mission_file})")
    if m.cycles:
        lines.append("  cycle  start s  rms|x~| m  max|x~| m  rms ang deg  max ang deg  max|tau|   sat %")
        for c in m.cycles:
            sat_pct = None if c.saturation_fraction is None else 100 * c.saturation_fraction
            lines.append(f"  {c.cycle:5d}  {c.start_s:7.1f}  {c.rms_position_error_m:9.4f}"
                         f"  {c.max_position_error_m:9.4f}"
                         f"  {c.rms_attitude_error_deg:11.3f}  {c.max_attitude_error_deg:11.3f}"
                         f"  {_fmt(c.max_abs_tau, '8.1f'):>8}  {_fmt(sat_pct, '6.1f'):>6}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uuv-plot", description=__doc__.split("\n\n")[0])
    p.add_argument("log", help="a controller log, a plant truth log, a scenario CSV, a navigation log, or a "
                               "campaign's folder (uuv-campaign --out: its figures, tools/campaign/plot.py)")
    p.add_argument("--out", default=None, help="folder for the PNG figures (default: the log's folder)")
    p.add_argument("--cycle", type=float, default=None, metavar="S",
                   help="also print metrics per S-second cycle (the paper: 20); a scenario log's own cycle by default")
    p.add_argument("--json", default=None, metavar="FILE", help="write the metrics as JSON")
    p.add_argument("--no-figures", action="store_true", help="metrics only")
    p.add_argument("--mission", default=None, metavar="FILE",
                   help="a truth log's mission (.plan, QGC WPL 110 or the stack's mission.txt; default: the "
                        "mission.txt beside the log)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if os.path.isdir(args.log):  # a campaign's results folder (uuv-campaign --out): tools.campaign.plot
        from tools.campaign.plot import main as campaign_main

        return campaign_main(args.log, args.out, args.no_figures, args.json)
    if args.cycle is not None and (not math.isfinite(args.cycle) or args.cycle <= 0.0):
        print(f"error: --cycle must be a number of seconds > 0, got {args.cycle}", file=sys.stderr)
        return EXIT_USAGE
    try:
        kind = log_kind(args.log)
        if kind == KIND_NAV:
            return _main_nav(args)
        cycle = args.cycle
        if cycle is None and kind == KIND_SCENARIO:
            own = float(read_scenario_log(args.log).meta("cycle_s", "0") or 0.0)
            cycle = own if own > 0.0 else None
        metrics = analyse(args.log, cycle, args.mission)
        written = () if args.no_figures else figures(args.log, args.out, args.mission)
    except (ConfigError, OSError) as ex:
        print(f"error: {ex}", file=sys.stderr)
        return EXIT_FAILED
    return _print_results(report(metrics), written, args.json, metrics)


def _print_results(text: str, written, json_path: str | None, metrics) -> int:
    """The report, the figures written and, with --json, the metrics as JSON."""
    print(text)
    for path in written:
        print(f"  figure: {path}")
    if json_path:
        with open(json_path, "w", encoding="utf-8") as f:
            json.dump(asdict(metrics), f, indent=2)
    return EXIT_OK


def _main_nav(args: argparse.Namespace) -> int:
    try:
        nav = nav_metrics(read_nav_log(args.log))
        written = () if args.no_figures else figures(args.log, args.out)
    except (ConfigError, OSError) as ex:
        print(f"error: {ex}", file=sys.stderr)
        return EXIT_FAILED
    return _print_results(nav_report(nav), written, args.json, nav)


if __name__ == "__main__":
    sys.exit(main())
