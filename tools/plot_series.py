"""The time-series parts of uuv-plot: lines broken at gaps; theta^ by family beside its nominal and true values.

Gaps. The autopilot writes a controller-log row only while it controls
(armed, fresh state), so a log of a session has holes where the vehicle was
disarmed; a line drawn across one would show a motion that never happened.
:func:`break_gaps` puts a NaN row (matplotlib breaks the line there) wherever
two rows are further apart than :data:`GAP_FACTOR` times the log's usual step.

theta^. The estimates have different units and sizes (a BlueROV2's surge
inertia is some 25 kg, its roll inertia 0.3 kg m^2): one axis for all of them
shows the big ones only. :func:`theta_families` groups them by parameter
family (the regressor's groups, gnc.regressor) and by unit within it
(translation, rotation), one panel each, and :func:`theta_figure` draws with
each estimate its nominal value (the vehicle file's model: theta^(0) of the
autopilot) dashed and, where a plant truth log lies beside the controller
log, its true value (the plant's model, with its seeded --model-error)
dotted. The disturbance family has no true value to draw: it stands for
whatever the model leaves out (a current, a buoyancy the other groups do not
adapt).
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocols.errors import ConfigError
from sitl.physics import PlantParameters, perturb_model
from sitl.truth_log import TruthLogHeader, read_truth_header
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.regressor import ALL_GROUPS, Regressor
from uuv_autopilot.vehicles import load_vehicle

GAP_FACTOR = 3.0  # rows further apart than this many usual steps are a gap
TRUTH_LOG_NAME = "truth.csv"  # where uuv-sim's Stack writes the plant's log, beside controller.csv

# (family title, unit, parameter names): translation and rotation apart, as their units differ
FAMILIES: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("inertia, translation", "kg", ("m_u", "m_v", "m_w")),
    ("inertia, rotation", "kg m^2", ("m_p", "m_q", "m_r")),
    ("linear damping, translation", "N s/m", ("d_lin_u", "d_lin_v", "d_lin_w")),
    ("linear damping, rotation", "N m s/rad", ("d_lin_p", "d_lin_q", "d_lin_r")),
    ("quadratic damping, translation", "N s^2/m^2", ("d_quad_u", "d_quad_v", "d_quad_w")),
    ("quadratic damping, rotation", "N m s^2/rad^2", ("d_quad_p", "d_quad_q", "d_quad_r")),
    ("restoring, W - B", "N", ("w_minus_b_n",)),
    ("restoring, moment arms", "N m", ("moment_arm_x_nm", "moment_arm_y_nm", "moment_arm_z_nm")),
    ("disturbance, force (NED)", "N", ("f_dist_n", "f_dist_e", "f_dist_d")),
    ("disturbance, moment (body)", "N m", ("m_dist_x", "m_dist_y", "m_dist_z")),
)
NO_TRUE_VALUE = frozenset(n for title, _, names in FAMILIES if title.startswith("disturbance") for n in names)


def break_gaps(t: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, ...]:
    """t and the columns with a NaN row inside every gap (module docstring); unchanged without gaps."""
    if len(t) < 3:
        return (t, *columns)
    steps = np.diff(t)
    usual = float(np.median(steps))
    gaps = np.nonzero(steps > GAP_FACTOR * usual)[0] if usual > 0.0 else np.zeros(0, int)
    if not len(gaps):
        return (t, *columns)
    at = gaps + 1
    out_t = np.insert(t, at, t[gaps] + 0.5 * steps[gaps])
    out = [np.insert(np.asarray(c, dtype=float), at, np.nan, axis=0) for c in columns]
    return (out_t, *out)


def theta_families(names: tuple[str, ...]) -> list[tuple[str, str, tuple[str, ...]]]:
    """The families of FAMILIES that names has, with the names it has of each, in FAMILIES order."""
    have = set(names)
    out = []
    for title, unit, members in FAMILIES:
        present = tuple(n for n in members if n in have)
        if present:
            out.append((title, unit, present))
    known = {n for _, _, members in FAMILIES for n in members}
    rest = tuple(n for n in names if n not in known)
    if rest:
        out.append(("other", "", rest))
    return out


@dataclass(frozen=True)
class ThetaReference:
    """Per parameter name: the nominal value (theta^(0)) and the true one (None where unknown)."""

    nominal: dict[str, float]
    true: dict[str, float]
    true_source: str  # what the true values are, for the figure's note


def _theta(model: Model) -> dict[str, float]:
    regressor = Regressor(model, ALL_GROUPS)
    return dict(zip(regressor.names, regressor.true_theta(model)))


def plant_model(header: TruthLogHeader) -> Model:
    """The model the plant integrated: the vehicle file's, with the plant's seeded model error (sitl.main's draw)."""
    params = perturb_model(PlantParameters.from_vehicle(load_vehicle(header.vehicle)), header.model_error,
                           random.Random(f"{header.seed}:model-error"))
    return params.model


def theta_reference(vehicle: str | None, log_path: str | Path, *, offline: bool = False) -> ThetaReference | None:
    """Nominal and true theta for a controller log of this vehicle; None when the vehicle does not load.

    True values come from a plant truth log beside the log (TRUTH_LOG_NAME); an offline run's plant is the
    vehicle's own model (offline=True).
    """
    if not vehicle:
        return None
    try:
        nominal_model = Model.from_vehicle(load_vehicle(vehicle))
    except ConfigError:
        return None
    nominal = _theta(nominal_model)
    if offline:
        return ThetaReference(nominal, dict(nominal), "the offline plant is the vehicle file's model")
    truth = Path(log_path).parent / TRUTH_LOG_NAME
    try:
        header = read_truth_header(truth)
        true = _theta(plant_model(header))
    except (OSError, ValueError, ConfigError):
        return ThetaReference(nominal, {}, f"no plant truth log ({truth.name}) beside the log: true values unknown")
    source = (f"the plant's model ({truth.name}: model error {header.model_error:g}, seed {header.seed})"
              if header.model_error else f"the plant's model ({truth.name}: no model error)")
    return ThetaReference(nominal, true, source)


def theta_figure(plt, t: np.ndarray, theta: dict[str, np.ndarray], reference: ThetaReference | None):
    """One panel per family with data: theta^ solid, its nominal value dashed, its true value dotted."""
    families = [f for f in theta_families(tuple(theta)) if any(np.isfinite(theta[n]).any() for n in f[2])]
    cols = 2 if len(families) > 1 else 1
    rows = max(1, (len(families) + cols - 1) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.8 * rows + 0.8), sharex=True, squeeze=False)
    for ax, (title, unit, names) in zip(axes.flat, families):
        for name in names:
            (line,) = ax.plot(t, theta[name], label=name)
            if reference is None:
                continue
            if name in reference.nominal:
                ax.axhline(reference.nominal[name], color=line.get_color(), linestyle="--", linewidth=0.9)
            if name in reference.true and name not in NO_TRUE_VALUE:
                ax.axhline(reference.true[name], color=line.get_color(), linestyle=":", linewidth=1.2)
        ax.set_title(title, fontsize="medium")
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small", ncol=len(names))
    for ax in list(axes.flat)[len(families):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    note = ("solid theta^, dashed nominal (theta^(0), the vehicle file)"
            + (f", dotted true: {reference.true_source}" if reference is not None and reference.true
               else f"; {reference.true_source}" if reference is not None else "; the vehicle did not load"))
    fig.text(0.5, 0.005, note, ha="center", fontsize="small")
    return fig
