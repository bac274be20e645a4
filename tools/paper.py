"""uuv-paper: the simulation study of Fjellstad & Fossen, section 4, reproduced offline.

Settings from the paper: the section-4 vehicle (vehicles/paper.toml), c = 1,
K_P = R^T(q_d) (lambda = 1), K_d = I, x_d a third-order filtered square wave
0..5 m with period 20 s, alpha_d a third-order filtered square wave
0..2pi/3 rad with period 20 s about n_d = [1 1 1]/sqrt(3), RK4 with
h = 0.1 s, Gamma = 0.02 I, theta^(0) = 0, starting on the reference at rest.

Choices the paper leaves open (each an option): the filter bandwidth
(default 1 rad/s, critically damped), the direction the position wave moves
along (default all three NED axes, as x_d is a vector), which parameters
theta holds (default the six diagonal entries of M, matching Gamma's 6x6;
damping and restoring terms are known), and how the law meets RK4: by
default the continuous-time law inside the RK4 derivative, theta^ integrated
with the plant (the paper's analysis is continuous); ``--loop sampled`` runs
it as the autopilot does, held over each period with an Euler step of theta^.

Two runs: adaptive (eq. 46) and non-adaptive with the true model (eq. 24).
Per 20 s cycle: RMS and max position error |x~| (m), RMS and max attitude
error angle (deg), max |tau_i| over the axes (N or N m).

``--autopilot`` flies the same study with the autopilot's controller instead
of the paper's: built from the vehicle's parameters exactly as uuv-autopilot
builds it (uuv_autopilot.settings: the gains of the vehicle, the robust
adaptation, the rotor-lag compensation, the allocator's priorities; theta^(0)
the nominal model), with ``--param NAME=VALUE`` over them. This is the
offline twin of ``uuv-sim --scenario paper``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass

import numpy as np

from protocols.errors import UuvError
from tools.cycle_metrics import CycleMetrics, per_cycle
from tools.offline import Actuation, OfflineResult, PaperReference, simulate, simulate_continuous
from tools.square_wave import PAPER_AXIS, PAPER_PERIOD_S, paper_angle_target_rad, paper_position_target_m
from uuv_autopilot.controller_log import ControllerLogWriter
from uuv_autopilot.gnc.allocation import Allocator
from uuv_autopilot.gnc.control import TrackingGains
from uuv_autopilot.gnc.controller import AdaptationSettings, Controller, ControllerSettings
from uuv_autopilot.gnc.dynamics import RigidBodyState
from uuv_autopilot.gnc.lyapunov_w import WKind, WShape
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.gnc.reference_attitude import AngleAxisReference
from uuv_autopilot.gnc.reference_position import PositionReference
from uuv_autopilot.gnc.regressor import ParameterGroup, Regressor
from uuv_autopilot.params import ParamStore
from uuv_autopilot.settings import VehicleContext, build_controller, param_defs_for
from uuv_autopilot.vehicles import load_vehicle

GROUP_NAMES = {g.name.lower(): g for g in ParameterGroup}
W_NAMES = {k.name.lower(): k for k in WKind}


@dataclass(frozen=True)
class PaperSettings:
    w: WKind = WKind.ONE_MINUS_ABS
    p: int = 1
    groups: tuple[ParameterGroup, ...] = (ParameterGroup.INERTIA,)
    gamma: float = 0.02
    plant_step_s: float = 0.1
    control_dt_s: float = 0.1
    duration_s: float = 200.0
    bandwidth_rads: float = 1.0
    direction: tuple[float, float, float] = (1.0, 1.0, 1.0)
    actuation: Actuation = Actuation.IDEAL
    vehicle: str = "paper"
    # theta^(0): zeros (the paper), or the vehicle file's values for the chosen groups (as the autopilot starts)
    theta0_nominal: bool = False
    # True: the law inside the RK4 derivative (ideal actuation, one step); False: sampled, held over
    # each control period; None: continuous where it can be (ideal actuation, control step = RK4 step)
    continuous: bool | None = None
    # the autopilot's controller from the vehicle's parameter defaults with these over them, instead of
    # the paper's law (w, p, groups, gamma and theta0_nominal are then the parameters' business)
    autopilot_params: tuple[tuple[str, float], ...] | None = None

    def __post_init__(self) -> None:
        if self.autopilot_params is not None and (self.continuous or self.actuation is not Actuation.THRUSTERS):
            raise ValueError("the autopilot's controller runs sampled, on its thrusters: use --thrusters")
        if self.continuous and self.actuation is not Actuation.IDEAL:
            raise ValueError("the continuous-time loop has ideal actuation; thrusters need the sampled loop")
        if self.continuous and abs(self.control_dt_s - self.plant_step_s) > 1e-12:
            raise ValueError("the continuous-time loop has one step: control sample time = RK4 step")

    @property
    def is_continuous(self) -> bool:
        if self.continuous is not None:
            return self.continuous
        return self.actuation is Actuation.IDEAL and abs(self.control_dt_s - self.plant_step_s) <= 1e-12


def cycle_metrics(result: OfflineResult, period_s: float = PAPER_PERIOD_S) -> tuple[CycleMetrics, ...]:
    """Metrics of every complete period of the square waves (from time 0, :mod:`tools.cycle_metrics`)."""
    return per_cycle(result.time_s, result.position_error_m, np.degrees(result.attitude_error_rad), period_s,
                     origin_s=0.0, tau=result.tau)


def run(settings: PaperSettings, *, adaptive: bool, log_path: str | None = None) -> OfflineResult:
    """One closed-loop run of the study."""
    vehicle = load_vehicle(settings.vehicle)
    model = Model.from_vehicle(vehicle)
    if settings.autopilot_params is not None:
        controller = autopilot_controller(vehicle, settings, adaptive=adaptive)
    else:
        adaptation = None
        if adaptive:
            theta0 = Regressor(model, settings.groups).true_theta(model) if settings.theta0_nominal else None
            adaptation = AdaptationSettings(groups=settings.groups, gamma=settings.gamma, theta0=theta0)
        gains = TrackingGains(lambda_=1.0, c=1.0, k_d=(1.0,) * 6, w=WShape(settings.w, settings.p))
        ctrl_settings = ControllerSettings(dt_s=settings.control_dt_s, gains=gains, adaptation=adaptation)
        allocator = Allocator.from_vehicle(vehicle) if settings.actuation is Actuation.THRUSTERS else None
        controller = Controller(model, ctrl_settings, allocator)
    dt = settings.control_dt_s
    reference = PaperReference(
        position=PositionReference(bandwidth_rads=settings.bandwidth_rads, dt_s=dt),
        attitude=AngleAxisReference(axis=PAPER_AXIS, bandwidth_rads=settings.bandwidth_rads, dt_s=dt),
        position_target=lambda t: paper_position_target_m(t, direction=settings.direction),
        angle_target=paper_angle_target_rad,
    )
    initial = RigidBodyState(0.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 6)
    log = None
    if log_path:
        names = controller.adaptive_law.regressor.names if adaptive else ()
        log = ControllerLogWriter(log_path, n_thrusters=len(vehicle.thrusters) if allocator else 0,
                                  theta_names=names, metadata={"vehicle": vehicle.name, "run": "paper",
                                                               "adaptive": str(adaptive)})
    try:
        if settings.is_continuous:
            return simulate_continuous(controller=controller, plant=model, reference=reference,
                                       duration_s=settings.duration_s, initial=initial, log=log)
        return simulate(controller=controller, plant=model, reference=reference, duration_s=settings.duration_s,
                        plant_step_s=settings.plant_step_s, initial=initial, actuation=settings.actuation,
                        thrusters=vehicle.thrusters, log=log)
    finally:
        if log is not None:
            log.close()


def autopilot_controller(vehicle, settings: PaperSettings, *, adaptive: bool) -> Controller:
    """The controller uuv-autopilot builds for this vehicle from its parameters (UUV_ADAPT 0: eq. 24)."""
    ctx = VehicleContext.of(vehicle)
    store = ParamStore(param_defs_for(ctx))
    for name, value in (*settings.autopilot_params, ("UUV_ADAPT", 1 if adaptive else 0)):
        result = store.set(name, value)
        if not result.accepted:
            raise ValueError(f"--param {name}={value:g}: {result.reason}")
    return build_controller(store.snapshot(), ctx, settings.control_dt_s)


def parse_param(text: str) -> tuple[str, float]:
    """NAME=VALUE of --param."""
    name, sep, value = text.partition("=")
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE such as UUV_ADAPT_BW=0.5, got {text!r}") from None


def figure(adaptive: OfflineResult, nominal: OfflineResult, path: str, *, theta_names=(), title: str = "") -> None:
    """A PNG in the spirit of the paper's Figure 1 (matplotlib, Agg backend: no screen needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = adaptive.time_s
    fig, axes = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    axes[0].plot(t, adaptive.position_error_m, label="adaptive (eq. 46)")
    axes[0].plot(nominal.time_s, nominal.position_error_m, "--", label="true model (eq. 24)")
    axes[0].set_ylabel("|x - x_d| (m)")
    axes[0].legend(loc="upper right")
    axes[1].plot(t, np.degrees(adaptive.attitude_error_rad), label="adaptive")
    axes[1].plot(nominal.time_s, np.degrees(nominal.attitude_error_rad), "--", label="true model")
    axes[1].set_ylabel("attitude error (deg)")
    axes[1].legend(loc="upper right")
    for i, name in enumerate(("X", "Y", "Z", "K", "M", "N")):
        axes[2].plot(t, adaptive.tau[:, i], label=name)
    axes[2].set_ylabel("tau, adaptive (N, N m)")
    axes[2].legend(loc="upper right", ncol=6, fontsize="small")
    if adaptive.theta_hat.shape[1]:
        for i in range(adaptive.theta_hat.shape[1]):
            label = theta_names[i] if i < len(theta_names) else f"theta_{i}"
            axes[3].plot(t, adaptive.theta_hat[:, i], label=label)
        axes[3].legend(loc="lower right", ncol=6, fontsize="small")
    axes[3].set_ylabel("theta^")
    axes[3].set_xlabel("time (s)")
    fig.suptitle(title or "Fjellstad & Fossen section 4: vector-quaternion feedback, adaptive case")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _metrics_dict(metrics: tuple[CycleMetrics, ...]) -> list[dict]:
    return [m.__dict__.copy() for m in metrics]


def _table(name: str, metrics: tuple[CycleMetrics, ...]) -> str:
    lines = [f"{name}:", "  cycle  rms|x~| m  max|x~| m  rms ang deg  max ang deg  max|tau|"]
    for m in metrics:
        lines.append(f"  {m.cycle:5d}  {m.rms_position_error_m:9.4f}  {m.max_position_error_m:9.4f}  "
                     f"{m.rms_attitude_error_deg:11.3f}  {m.max_attitude_error_deg:11.3f}  {m.max_abs_tau:8.1f}")
    return "\n".join(lines)


def _parse_direction(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected three numbers N,E,D such as 1,1,1 or 1,0,0, got {text!r}")
    return values


def _parse_groups(text: str) -> tuple[ParameterGroup, ...]:
    out = []
    for name in text.split(","):
        if name.strip().lower() not in GROUP_NAMES:
            raise argparse.ArgumentTypeError(f"unknown parameter group {name!r}; choose from {', '.join(GROUP_NAMES)}")
        out.append(GROUP_NAMES[name.strip().lower()])
    return tuple(out)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uuv-paper", description=__doc__.split("\n\n")[0])
    p.add_argument("--w", choices=sorted(W_NAMES), default="one_minus_abs", help="W of Table 1 (default 1-|eta~|)")
    p.add_argument("--p", type=int, default=1, help="exponent p of the Table 1 rows that have one")
    p.add_argument("--groups", type=_parse_groups, default=(ParameterGroup.INERTIA,),
                   help=f"parameter groups theta holds, comma separated ({', '.join(GROUP_NAMES)}); default inertia")
    p.add_argument("--gamma", type=float, default=0.02, help="Gamma = gamma I (default 0.02)")
    p.add_argument("--h", type=float, default=0.1, help="RK4 step of the plant, s (default 0.1)")
    p.add_argument("--dt", type=float, default=None, help="control sample time, s (default: --h)")
    p.add_argument("--duration", type=float, default=200.0, help="simulated time, s (default 200: ten cycles)")
    p.add_argument("--bandwidth", type=float, default=1.0, help="reference filter bandwidth, rad/s (default 1)")
    p.add_argument("--direction", type=_parse_direction, default=(1.0, 1.0, 1.0),
                   help="NED direction of the 0..5 m position wave (default 1,1,1)")
    p.add_argument("--loop", choices=("continuous", "sampled"),
                   help="continuous: the law inside the RK4 derivative (default with ideal actuation); "
                        "sampled: held over each control period, as the autopilot runs it (default with --thrusters)")
    p.add_argument("--thrusters", action="store_true",
                   help="actuate through the vehicle's 8 thrusters (allocation, int14, curve, rotor lag)")
    p.add_argument("--autopilot", action="store_true",
                   help="fly the autopilot's controller (its parameters for this vehicle) instead of the paper's law; "
                        "implies --thrusters")
    p.add_argument("--param", type=parse_param, action="append", default=[], metavar="NAME=VALUE",
                   help="with --autopilot: a parameter over the vehicle's defaults (repeat for more)")
    p.add_argument("--vehicle", default="paper", help="vehicle file (default paper, the section-4 vehicle)")
    p.add_argument("--only", choices=("adaptive", "nominal"), help="run only one of the two laws")
    p.add_argument("--figure", default="paper.png", help="PNG to write (default paper.png; '' for none)")
    p.add_argument("--json", dest="json_path", help="write per-cycle metrics to this JSON file")
    p.add_argument("--log-dir", help="write the controller log of each run (CSV, see controller_log) here")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        settings = PaperSettings(
            w=W_NAMES[args.w], p=args.p, groups=args.groups, gamma=args.gamma, plant_step_s=args.h,
            control_dt_s=args.dt if args.dt is not None else args.h, duration_s=args.duration,
            bandwidth_rads=args.bandwidth, direction=args.direction,
            actuation=Actuation.THRUSTERS if args.thrusters or args.autopilot else Actuation.IDEAL,
            continuous=None if args.loop is None else args.loop == "continuous",
            vehicle=args.vehicle,
            autopilot_params=tuple(args.param) if args.autopilot else None,
        )
        if args.param and not args.autopilot:
            raise ValueError("--param sets the autopilot's parameters: give --autopilot too")
        if args.log_dir:
            os.makedirs(args.log_dir, exist_ok=True)
        logs = {k: os.path.join(args.log_dir, f"paper_{k}.csv") if args.log_dir else None
                for k in ("adaptive", "nominal")}
        results, metrics = {}, {}
        for kind in ("adaptive", "nominal"):
            if args.only and args.only != kind:
                continue
            results[kind] = run(settings, adaptive=kind == "adaptive", log_path=logs[kind])
            metrics[kind] = cycle_metrics(results[kind])
            loop = "continuous" if settings.is_continuous else f"sampled every {settings.control_dt_s:g} s"
            law = "eq. 46" if kind == "adaptive" else "eq. 24, true model"
            print(_table(f"{kind} ({law}, {loop})", metrics[kind]))
    except (UuvError, ValueError) as ex:
        print(f"uuv-paper: {ex}", file=sys.stderr)
        return 2
    if args.figure and len(results) == 2:
        vehicle = load_vehicle(settings.vehicle)
        if settings.autopilot_params is not None:
            names = autopilot_controller(vehicle, settings, adaptive=True).adaptive_law.regressor.names
        else:
            names = Regressor(Model.from_vehicle(vehicle), settings.groups).names
        figure(results["adaptive"], results["nominal"], args.figure, theta_names=names)
        print(f"figure: {args.figure}")
    if args.json_path:
        doc = {"settings": {k: (v.name if hasattr(v, "name") else
                                [g.name for g in v] if k == "groups" else v)
                            for k, v in settings.__dict__.items()},
               "cycles": {k: _metrics_dict(v) for k, v in metrics.items()}}
        with open(args.json_path, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=2)
        print(f"metrics: {args.json_path}")
    return 0
