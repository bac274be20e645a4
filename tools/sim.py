"""uuv-sim: the whole stack in one command (uuv-plant + uuv-autopilot, see tools.stack).

Starts the plant and the autopilot on one CAN bus (vcan0 when it exists, else
the DroneCAN multicast bus 0 on loopback, see protocols.dronecan_mcast) with the sim link between
them, waits until the autopilot reports itself healthy over MAVLink, prints
where a ground station connects, then streams a one-line status about once a
second until Ctrl-C, --duration, the end of --scenario, or one of the two
processes dying (which one, its exit code and its last stderr lines are
printed, and the other is stopped).

Ground stations: the autopilot sends to UDP 127.0.0.1:14550 (--gcs-port),
where QGroundControl listens by default and where
``mavproxy.py --master=udpin:127.0.0.1:14550`` or ``uuv-gcs ...`` connect.
``--out udp:HOST:PORT`` (repeatable, as ArduPilot SITL's --out) adds outputs
for more ground stations (``udpin:HOST:PORT``: the autopilot listens there
instead). uuv-sim's own monitor and scenario ground station use further
links on free ports, so 14550 stays free for the user; the autopilot has
MAX_GCS_LINKS links in all. The vehicle is checked before anything starts.

Logs: the controller and truth logs get --log-rate rows per simulated second
(default DEFAULT_LOG_RATE_HZ, every control period with --scenario, whose
reports read them; 0: every period), --log-max-mb caps the folder; the
status line shows its size and the last failsafe announced, and the end of a
run how much it grew per minute.

``--scenario robustness`` is a matrix of stacks rather than one: every case
of tools.robustness (nominal, a current, model error, a failed thruster)
through a fresh stack in lockstep, the combined manoeuvres flown in each,
and a table of what each reached (for --vehicle, default both shipped ones).

Scenarios (``--scenario paper|steps|roll180|lawnmower``, tools.scenarios):
a scripted ground station arms, switches to GUIDED and streams
SET_POSITION_TARGET_LOCAL_NED and SET_ATTITUDE_TARGET. ``paper`` flies the
section-4 study with the paper vehicle and its thruster model and ends with
the per-cycle metrics of this run (from the controller log) next to the
offline study with the same controller (``uuv-paper --autopilot``: the
autopilot's parameters for the vehicle, its thrusters) and a figure of both.
Scenarios pace their targets on the vehicle's telemetry time; in lockstep
that is simulation time but the telemetry streams are paced by the wall
clock, so a lockstep run faster than real time would skip target ticks:
with ``--scenario`` a lockstep run is held to real time (``--speed 1``,
the plant's ``--max-speed``), which keeps lockstep's exact pairing of state
and command through the machine's pauses.

Exit status: 0 after a clean stop (Ctrl-C, --duration, scenario done), 1 when
a process died or the stack never became healthy or a scenario failed, 2 for
bad flags.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path

import numpy as np

from protocols.canbus import vcan_present
from protocols.errors import ConfigError, UuvError
from protocols.home import DEFAULT_HOME, home_argument
from tools.instances import InstancePlan, add_instance_arguments, plan_from_args
from tools.stack import DEFAULT_GCS_LINK, BusChoice, Stack, StackConfig, StackError, free_udp_port
from uuv_autopilot.gcs_link import LinkSpec
from uuv_autopilot.params import MAX_GCS_LINKS
from uuv_autopilot.vehicles import load_vehicle
from uuv_autopilot.vehicles.loader import vehicles_epilog

SCENARIO_NAMES = ("paper", "steps", "roll180", "lawnmower", "robustness")
STATUS_PERIOD_S = 1.0
TAIL_STREAM_PERIODS = 3.0  # a scenario's stack runs on this long (vehicle time) after its last target
HEALTH_TIMEOUT_S = 60.0
DEFAULT_LOG_RATE_HZ = 10.0  # rows per simulated second of an interactive run's controller and truth logs
def default_log_dir(base: str = "runs") -> Path:
    """./runs/YYYYmmdd-HHMMSS (with -2, -3 ... when that exists already)."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    path = Path(base) / stamp
    k = 2
    while path.exists():
        path = Path(base) / f"{stamp}-{k}"
        k += 1
    return path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uuv-sim",
        description="Run the whole UUV stack: uuv-plant + uuv-autopilot on one CAN bus; a ground station "
        "connects on UDP 14550.",
        epilog=vehicles_epilog("uuv-sim", "--vehicle paper --clock lockstep --out udp:127.0.0.1:14551"),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--vehicle", default=None,
                   help="shipped vehicle name or .toml path (default bluerov2_heavy; paper for --scenario paper)")
    p.add_argument("--bus", default="auto",
                   help="auto (vcan0 if present, else dronecan_mcast bus 0, which DroneCAN tools see as mcast:0), "
                   "vcan0, dronecan_mcast[:BUS], udp_multicast (a private bus), socketcan:CHANNEL or "
                   "INTERFACE:CHANNEL (default auto); with -I/--count, auto means vcan<K> or dronecan_mcast bus K "
                   "for instance K")
    p.add_argument("--can-port", type=int, metavar="PORT",
                   help="udp_multicast UDP port (default: a free one, so stacks never share a bus); dronecan_mcast "
                   "port (default 57732, the DroneCAN tools' one)")
    p.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                   help="realtime, or lockstep (as fast as the processes go, repeatable); default realtime")
    p.add_argument("--speed", type=float, metavar="FACTOR",
                   help="lockstep: run at most FACTOR times real time (default: as fast as it goes; "
                   "1 with --scenario, so its ground station sees every tick)")
    p.add_argument("--rate", type=float, default=100.0, metavar="HZ",
                   help="control rate = sim-link rate (default 100)")
    p.add_argument("--physics-rate", type=float, metavar="HZ",
                   help="plant physics rate (default: the smallest multiple of --rate >= 400)")
    p.add_argument("--log-dir", metavar="DIR", help="log folder (default ./runs/YYYYmmdd-HHMMSS)")
    p.add_argument("--log-rate", type=float, metavar="HZ",
                   help=f"controller and truth log rows per simulated second (default {DEFAULT_LOG_RATE_HZ:g}; "
                   "with --scenario every control period; 0: every period)")
    p.add_argument("--log-max-mb", type=float, metavar="MB",
                   help="the log folder stops growing at about MB: the logs stop, the run goes on (default: no cap)")
    p.add_argument("--params", metavar="FILE",
                   help="autopilot parameter file to keep across runs (default: a fresh one in the log folder)")
    p.add_argument("--mission", metavar="FILE",
                   help="autopilot mission file to keep across runs (default: a fresh one in the log folder)")
    p.add_argument("--home", type=home_argument, default=DEFAULT_HOME, metavar="LAT,LON,ALT[,HDG]",
                   help=f"where the vehicle starts, as ArduPilot SITL's --home (default {DEFAULT_HOME.flag()}: "
                   "the Trondheimsfjord off Munkholmen, sea level, heading north)")
    p.add_argument("--gcs-port", type=int, default=14550, metavar="PORT",
                   help="UDP port on 127.0.0.1 the autopilot sends to for your ground station (default 14550)")
    p.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                   help="one more MAVLink output for another ground station, as ArduPilot SITL's --out "
                   "(udpin:HOST:PORT: the autopilot listens there); repeatable")
    p.add_argument("--sim-port", type=int, default=0, metavar="PORT",
                   help="sim-link (sensor readings, ODOMETRY) UDP port (default: a free one)")
    p.add_argument("--scenario", choices=SCENARIO_NAMES, help="fly a scripted scenario, then stop")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario option (uuv-gcs run --list shows them)")
    p.add_argument("--depth", type=float, default=3.0, help="scenario start depth, m (default 3)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds to run (with --scenario: the scenario's duration)")
    p.add_argument("--seed", type=int, default=0,
                   help="plant seed: model error, noise, CAN loss, sensor noise (default 0)")
    p.add_argument("--state", choices=("estimate", "truth"),
                   help="what the autopilot flies on: its EKF's estimate from the plant's sensors (give a "
                   "--floor-depth within the DVL's 50 m) or the ground truth (default: the autopilot's, truth)")
    f = p.add_argument_group("plant faults and options (passed to uuv-plant)")
    f.add_argument("--model-error", metavar="FRACTION", help="plant parameters off by up to +-FRACTION")
    f.add_argument("--fail-thruster", action="append", default=[], metavar="IDX@T",
                   help="thruster IDX fails at sim time T s; repeatable")
    f.add_argument("--can-drop", metavar="RATE", help="fraction of CAN frames the ESCs lose")
    f.add_argument("--current", nargs=3, metavar=("N", "E", "D"), help="constant water current, m/s")
    f.add_argument("--state-noise", nargs="+", metavar="SIGMA", help="noise on the reported state")
    f.add_argument("--floor-depth", metavar="M", help="sea-floor depth (the DVL's bottom lock needs one)")
    f.add_argument("--no-sensors", action="store_true", help="the plant sends ODOMETRY only")
    f.add_argument("--sensor-fault", action="append", default=[], metavar="SENSOR:KIND@T",
                   help="a sensor fault, e.g. dvl:dropout@30-60 (uuv-plant --help); repeatable")
    f.add_argument("--initial-depth", metavar="M", help="start depth")
    f.add_argument("--initial-pose", nargs=6, metavar=("N", "E", "D", "ROLL", "PITCH", "YAW"),
                   help="start pose (m, degrees)")
    f.add_argument("--plant-arg", action="append", default=[], metavar="ARG",
                   help="any other uuv-plant argument, one word each: --plant-arg=--esc-timeout --plant-arg=2")
    f.add_argument("--autopilot-arg", action="append", default=[], metavar="ARG",
                   help="any uuv-autopilot argument, one word each: --autopilot-arg=--sysid --autopilot-arg=2")
    p.add_argument("--record-can", action="store_true", help="record the CAN bus to LOG_DIR/can.log (candump -L)")
    add_instance_arguments(p)
    return p


def plant_fault_args(args: argparse.Namespace) -> list[str]:
    out: list[str] = []
    for flag, value in (("--model-error", args.model_error), ("--can-drop", args.can_drop),
                        ("--floor-depth", args.floor_depth), ("--initial-depth", args.initial_depth)):
        if value is not None:
            out += [flag, str(value)]
    for spec in args.fail_thruster:
        out += ["--fail-thruster", spec]
    for spec in args.sensor_fault:
        out += ["--sensor-fault", spec]
    if args.no_sensors:
        out.append("--no-sensors")
    for flag, values in (("--current", args.current), ("--state-noise", args.state_noise),
                         ("--initial-pose", args.initial_pose)):
        if values:
            out += [flag, *map(str, values)]
    return out + list(args.plant_arg)


def out_links(texts: Sequence[str], scenario: bool) -> tuple[str, ...]:
    """The autopilot's --gcs links of --out: udp:/udpout:HOST:PORT sends there, udpin:HOST:PORT listens."""
    links = []
    for text in texts:
        mode, _, rest = text.partition(":")
        try:
            if mode in ("udp", "udpout"):
                links.append(str(LinkSpec.parse(f"udpout:{rest}")))
            elif mode == "udpin":
                links.append(str(LinkSpec.parse(text)))
            else:
                raise ConfigError(mode)
        except ConfigError:
            raise ConfigError(f"--out {text}: expected udp:HOST:PORT (the autopilot sends there, as ArduPilot SITL's "
                              "--out), e.g. udp:127.0.0.1:14551, or udpin:HOST:PORT") from None
    room = MAX_GCS_LINKS - 2 - (1 if scenario else 0)  # yours on --gcs-port, the monitor, the scenario's
    if len(links) > room:
        raise ConfigError(f"{len(links)} --out given; at most {room}{' with --scenario' if scenario else ''}: the "
                          f"autopilot has {MAX_GCS_LINKS} GCS links, one is --gcs-port's and uuv-sim's monitor "
                          f"takes one{', its scenario another' if scenario else ''}")
    return tuple(links)


def check_bus(bus: BusChoice) -> None:
    """A SocketCAN interface that does not exist is named before anything starts."""
    if bus.interface == "socketcan" and not vcan_present(bus.channel):
        hint = f" (sudo tools/vcan_setup.sh {bus.channel} makes it)" if bus.channel.startswith("vcan") else ""
        raise ConfigError(f"--bus: this host has no CAN interface {bus.channel}{hint}; "
                          "--bus dronecan_mcast needs none")


def config_from_args(args: argparse.Namespace, plan: InstancePlan | None = None) -> StackConfig:
    """The single stack the flags ask for (with plan: its first instance's bus, tools.instances)."""
    if not 1 <= args.gcs_port <= 65535:
        raise ConfigError(f"--gcs-port {args.gcs_port} outside 1..65535")
    if not (args.rate > 0 and math.isfinite(args.rate)):
        raise ConfigError(f"--rate {args.rate}: expected a number of Hz > 0")
    vehicle = args.vehicle or ("paper" if args.scenario == "paper" else "bluerov2_heavy")
    load_vehicle(vehicle)  # an unknown name or a broken file is told before anything starts
    duration = None if args.scenario else args.duration
    outs = out_links(args.out, bool(args.scenario))
    log_rate = args.log_rate if args.log_rate is not None else (None if args.scenario else DEFAULT_LOG_RATE_HZ)
    if log_rate is not None and not (log_rate >= 0.0 and math.isfinite(log_rate)):
        raise ConfigError(f"--log-rate {log_rate:g}: expected a finite number of Hz >= 0 (0: every control period)")
    if args.log_max_mb is not None and not (args.log_max_mb > 0.0 and math.isfinite(args.log_max_mb)):
        raise ConfigError(f"--log-max-mb {args.log_max_mb:g}: expected a finite number of MB > 0")
    bus = plan.bus(plan.first) if plan is not None else BusChoice.parse(args.bus, port=args.can_port)
    check_bus(bus)
    speed = args.speed
    if speed is not None and args.clock != "lockstep":
        raise ConfigError("--speed applies to --clock lockstep only (real time runs at 1x)")
    if speed is not None and not (speed > 0.0 and math.isfinite(speed)):
        raise ConfigError(f"--speed {speed:g}: expected a finite factor > 0, e.g. 1 for real time")
    if speed is None and args.scenario and args.clock == "lockstep":
        speed = 1.0
    return StackConfig(
        log_dir=Path(args.log_dir) if args.log_dir else default_log_dir(),
        vehicle=vehicle,
        clock=args.clock,
        rate_hz=args.rate,
        physics_rate_hz=args.physics_rate,
        bus=bus,
        sim_port=args.sim_port,
        gcs_links=((f"udpout:127.0.0.1:{args.gcs_port}",) if args.gcs_port else (DEFAULT_GCS_LINK,)) + outs,
        params_path=Path(args.params) if args.params else None,
        mission_path=Path(args.mission) if args.mission else None,
        home=args.home,
        seed=args.seed,
        duration_s=duration,
        max_speed=speed,
        plant_args=tuple(plant_fault_args(args)),
        autopilot_args=tuple(args.autopilot_arg),
        record_can=args.record_can,
        state=args.state,
        log_rate_hz=log_rate or None,
        log_max_mb=args.log_max_mb,
    )


def banner(stack: Stack, gcs_port: int, outs: Sequence[str] = ()) -> str:
    c = stack.config
    rate = "every control period" if c.log_rate_hz is None else f"{c.log_rate_hz:g} rows/s"
    cap = f", stop at {c.log_max_mb:g} MB" if c.log_max_mb is not None else ""
    extra = "".join(f", {o.removeprefix('udpout:')}" if o.startswith("udpout:") else f", listening on {o[6:]}"
                    for o in outs)
    gcs = "uuv-gcs" if gcs_port == 14550 else f"uuv-gcs --connect udpin:127.0.0.1:{gcs_port}"
    return "\n".join((
        f"uuv-sim: {c.vehicle}, {c.clock} clock at {c.rate_hz:g} Hz, CAN {c.bus.describe()}, "
        f"sim link UDP {c.sim_port}",
        f"uuv-sim: logs in {stack.log_dir}/ (controller and truth logs {rate}{cap})",
        f"uuv-sim: ready. The autopilot sends MAVLink to UDP 127.0.0.1:{gcs_port}{extra}; a ground station there:",
        "    QGroundControl: starts listening on UDP 14550 by default" if gcs_port == 14550
        else f"    QGroundControl: add a UDP comm link on port {gcs_port}",
        f"    MAVProxy:       mavproxy.py --master=udpin:127.0.0.1:{gcs_port}",
        f"    uuv-gcs:        {gcs} session start   (keeps the GCS heartbeat between commands), then",
        f"                    {gcs} mode GUIDED; {gcs} arm; {gcs} goto 2 0 3   ({gcs} session stop at the end)",
        "uuv-sim: Ctrl-C stops both processes",
    ))


# -- the paper scenario's report ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class StackRun:
    """The controller log of a stack run cut to the scenario's time: arrays per control period."""

    time_s: np.ndarray
    position_error_m: np.ndarray
    attitude_error_rad: np.ndarray
    tau: np.ndarray
    theta_hat: np.ndarray
    theta_names: tuple[str, ...]


def scenario_time_offset(log, scenario, start) -> float:
    """Controller-log time at scenario time 0, from where the reference first crosses the middle of its first move.

    The autopilot tracks a moving target with its velocity and acceleration
    fed forward with zero lag, so its reference x_d equals the streamed target
    up to the link and sample-and-hold delay; that delay is what is left in
    the offset (under one stream period).
    """
    times = np.array(scenario.times())
    sp = np.array([start.apply(scenario.sample(t)).position_m for t in times])
    axis = int(np.argmax(sp.max(axis=0) - sp.min(axis=0)))
    col = sp[:, axis]
    lo = col[0]
    hi = col.max() if col.max() - lo >= lo - col.min() else col.min()
    mid = 0.5 * (lo + hi)
    rising = hi > lo

    def first_cross(t, x):
        hit = np.nonzero(x >= mid)[0] if rising else np.nonzero(x <= mid)[0]
        if not len(hit):
            raise UuvError("the controller log never shows the scenario's first move: did the run reach it?")
        i = hit[0]
        if i == 0:
            return float(t[0])
        return float(t[i - 1] + (mid - x[i - 1]) * (t[i] - t[i - 1]) / (x[i] - x[i - 1]))

    t_sp = first_cross(times, sp[:, axis])
    ref = log[("ref_n_m", "ref_e_m", "ref_d_m")[axis]]
    armed = log["armed"] > 0.5 if "armed" in log.names else np.ones(len(ref), bool)
    t_log = log["time_s"]
    # search after the approach to the start pose: the last time the reference sat at the start value
    at_start = np.nonzero(armed & (np.abs(ref - lo) < 0.05 * abs(hi - lo)))[0]
    begin = at_start[0] if len(at_start) else 0
    return first_cross(t_log[begin:], ref[begin:]) - t_sp


def stack_run_from_log(path: Path, offset_s: float, duration_s: float) -> StackRun:
    from uuv_autopilot.controller_log import read_log

    log = read_log(path)
    t = log["time_s"] - offset_s
    sel = (t >= -1e-9) & (t <= duration_s + 1e-9)
    theta_names = tuple(n[len("theta_"):] for n in log.names if n.startswith("theta_"))
    err = np.stack([log[n] for n in ("err_n_m", "err_e_m", "err_d_m")], axis=1)[sel]
    return StackRun(
        time_s=t[sel],
        position_error_m=np.linalg.norm(err, axis=1),
        attitude_error_rad=log["err_angle_rad"][sel],
        tau=np.stack([log[n] for n in ("tau_X_n", "tau_Y_n", "tau_Z_n", "tau_K_nm", "tau_M_nm", "tau_N_nm")],
                     axis=1)[sel],
        theta_hat=np.stack([log[f"theta_{n}"] for n in theta_names], axis=1)[sel] if theta_names
        else np.zeros((int(sel.sum()), 0)),
        theta_names=theta_names,
    )


def paper_report(stack: Stack, scenario, result, rate_hz: float) -> str:
    """Per-cycle metrics of the stack run vs the offline study with the same settings; figure + JSON in the log
    folder."""
    from tools import paper
    from tools.offline import Actuation, OfflineResult
    from uuv_autopilot.controller_log import read_log
    from uuv_autopilot.gnc.dynamics import RigidBodyState

    log = read_log(stack.controller_log_path)
    offset = scenario_time_offset(log, scenario, result.start)
    run = stack_run_from_log(stack.controller_log_path, offset, scenario.duration_s)
    final = RigidBodyState(float(run.time_s[-1]), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 6)
    as_offline = OfflineResult(run.time_s, run.position_error_m, run.attitude_error_rad, run.tau, run.theta_hat,
                               np.full(len(run.time_s), math.nan), final)
    options = dict(scenario.options)
    direction = tuple(float(v) for v in options.get("direction", "1,1,1").split(","))
    physics = stack.config.physics_rate()
    settings = paper.PaperSettings(
        control_dt_s=1.0 / rate_hz, plant_step_s=1.0 / physics, duration_s=scenario.duration_s,
        bandwidth_rads=float(options.get("bandwidth_rads", 1.0)), direction=direction,
        actuation=Actuation.THRUSTERS, vehicle=stack.config.vehicle,
        autopilot_params=tuple(stack.config.params),  # the controller the autopilot built from them
    )
    offline = paper.run(settings, adaptive=True)
    stack_cycles = paper.cycle_metrics(as_offline)
    offline_cycles = paper.cycle_metrics(offline)
    figure_path = stack.log_dir / "paper_stack.png"
    paper_figure(run, offline, figure_path)
    doc = {
        "settings": {"rate_hz": rate_hz, "physics_rate_hz": physics, "duration_s": scenario.duration_s,
                     "vehicle": stack.config.vehicle, "direction": direction, "clock": stack.config.clock,
                     "scenario_stream_hz": scenario.rate_hz, "time_offset_s": offset},
        "cycles": {"stack": [m.__dict__ for m in stack_cycles], "offline": [m.__dict__ for m in offline_cycles]},
    }
    metrics_path = stack.log_dir / "paper_metrics.json"
    metrics_path.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    lines = [
        f"paper study, stack vs offline (uuv-paper --autopilot: the same controller, thrusters, control "
        f"{1.0 / rate_hz * 1e3:g} ms, RK4 {1e3 / physics:g} ms; the stack adds the sim link, CAN and the ground "
        f"station's {scenario.rate_hz:g} Hz target stream, which the autopilot follows between samples):",
        "  cycle | rms|x~| m stack offline | max|x~| m stack offline | rms ang deg stack offline | "
        "max ang deg stack offline | max|tau| stack offline",
    ]
    for s, o in zip(stack_cycles, offline_cycles):
        lines.append(
            f"  {s.cycle:5d} | {s.rms_position_error_m:15.4f} {o.rms_position_error_m:7.4f} | "
            f"{s.max_position_error_m:15.4f} {o.max_position_error_m:7.4f} | "
            f"{s.rms_attitude_error_deg:17.3f} {o.rms_attitude_error_deg:7.3f} | "
            f"{s.max_attitude_error_deg:17.3f} {o.max_attitude_error_deg:7.3f} | "
            f"{s.max_abs_tau:14.1f} {o.max_abs_tau:7.1f}"
        )
    lines.append(f"  figure: {figure_path}")
    lines.append(f"  metrics: {metrics_path}")
    return "\n".join(lines)


def paper_figure(run: StackRun, offline, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    axes[0].plot(run.time_s, run.position_error_m, label="whole stack")
    axes[0].plot(offline.time_s, offline.position_error_m, "--", label="offline (uuv-paper --autopilot)")
    axes[0].set_ylabel("|x - x_d| (m)")
    axes[0].legend(loc="upper right")
    axes[1].plot(run.time_s, np.degrees(run.attitude_error_rad), label="whole stack")
    axes[1].plot(offline.time_s, np.degrees(offline.attitude_error_rad), "--", label="offline")
    axes[1].set_ylabel("attitude error (deg)")
    axes[1].legend(loc="upper right")
    for i, name in enumerate(("X", "Y", "Z", "K", "M", "N")):
        axes[2].plot(run.time_s, run.tau[:, i], label=name)
    axes[2].set_ylabel("tau, stack (N, N m)")
    axes[2].legend(loc="upper right", ncol=6, fontsize="small")
    for i, name in enumerate(run.theta_names):
        axes[3].plot(run.time_s, run.theta_hat[:, i], label=name)
    if run.theta_names:
        axes[3].legend(loc="lower right", ncol=6, fontsize="small")
    axes[3].set_ylabel("theta^, stack")
    axes[3].set_xlabel("scenario time (s)")
    fig.suptitle("Fjellstad & Fossen section 4 through the whole stack (plant, CAN, MAVLink) vs offline")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# -- the run ---------------------------------------------------------------------------------------------------------


class _ScenarioThread(threading.Thread):
    """Flies a scenario with a ground station of its own (one more GCS link of the autopilot)."""

    def __init__(self, port: int, scenario, depth_m: float, csv_path: Path):
        super().__init__(name="scenario", daemon=True)
        self.port = port
        self.scenario = scenario
        self.depth_m = depth_m
        self.csv_path = csv_path
        self.result = None
        self.error: BaseException | None = None
        self.lines: list[str] = []
        self._lock = threading.Lock()

    def say(self, line: str) -> None:
        with self._lock:
            self.lines.append(line)

    def take_lines(self) -> list[str]:
        with self._lock:
            out, self.lines = self.lines, []
        return out

    def run(self) -> None:
        from tools import scenarios
        from tools.gcs_client import GcsClient

        try:
            with GcsClient(f"udpin:127.0.0.1:{self.port}") as gcs:
                gcs.wait_heartbeat(10.0)
                self.result = scenarios.run(gcs, self.scenario, depth_m=self.depth_m, csv_path=str(self.csv_path),
                                            progress=self.say)
                # the tail on the vehicle's clock (a VM stall must not eat it): the controller log then covers
                # the last target's link and sample-and-hold delay
                gcs.wait_vehicle_time(gcs.vehicle_time_s + TAIL_STREAM_PERIODS / self.scenario.rate_hz)
        except BaseException as ex:  # reported by the main thread
            self.error = ex


def run_robustness(args: argparse.Namespace) -> int:
    """--scenario robustness: the matrix of tools.robustness, one fresh lockstep stack per case."""
    from tools import robustness

    vehicles = [args.vehicle] if args.vehicle else ["bluerov2_heavy", "paper"]
    for vehicle in vehicles:
        load_vehicle(vehicle)  # told before the first stack starts
    log_dir = Path(args.log_dir) if args.log_dir else default_log_dir()
    passed = True
    for vehicle in vehicles:
        results = robustness.run_matrix(vehicle, log_dir / vehicle,
                                        say=lambda line: print(f"uuv-sim: {line}", flush=True))
        print(robustness.table(vehicle, results), flush=True)
        passed &= all(r.passed for r in results)
    print(f"uuv-sim: logs in {log_dir}/", flush=True)
    return 0 if passed else 1


def run(args: argparse.Namespace) -> int:
    if args.scenario == "robustness":
        return run_robustness(args)
    plan = plan_from_args(args)
    config = config_from_args(args, plan)
    if plan is not None and plan.count > 1:
        from tools import fleet

        return fleet.run(args, plan, config, check_bus)
    if plan is not None:
        config = plan.config(config, plan.first, args.gcs_port)
    if config.bus is not None and config.bus.interface != "udp_multicast":
        from tools.fleet import taken_buses

        # vcan and DroneCAN multicast buses are the host's, not the stack's: another stack on one would fly ours
        taken = taken_buses([(plan.first if plan is not None else 0, config.bus)])
        if taken:
            raise StackError(taken[0])
    scenario = None
    scenario_port = None
    if args.scenario:
        from tools import scenarios

        try:
            scenario = scenarios.build(args.scenario, None, args.duration, args.option)
        except ValueError as ex:
            raise ConfigError(str(ex)) from None
        scenario_port = free_udp_port()
        config = replace(config, gcs_links=config.gcs_links + (f"udpout:127.0.0.1:{scenario_port}",),
                         params=scenario.parameters)
        if config.max_speed is not None and config.max_speed > 1.0:
            print(f"uuv-sim: warning: at {config.max_speed:g}x real time the scenario's ground station sees the "
                  "autopilot's telemetry (paced on the wall clock) only every few ticks and skips target ticks; "
                  "--speed 1 (the default with --scenario) sends every one", file=sys.stderr)

    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    stack = Stack(config)
    status = 0
    finished = None
    reported: set[str] = set()  # the processes whose end was already told
    try:
        stack.start()
        print(f"uuv-sim: starting uuv-plant (pid {stack.plant.pid}) and uuv-autopilot (pid {stack.autopilot.pid}), "
              f"logs in {stack.log_dir}/", flush=True)
        deadline = time.monotonic() + HEALTH_TIMEOUT_S
        while not stack.healthy():
            dead = stack.check()
            if dead is not None:
                print(f"uuv-sim: {dead.describe()}", file=sys.stderr)
                reported.add(dead.name)
                return 1
            if stop.is_set():
                return 0
            if time.monotonic() > deadline:
                print(f"uuv-sim: {stack.not_healthy_reason(HEALTH_TIMEOUT_S)}", file=sys.stderr)
                return 1
            stack.poll_monitor(0.1)
        print(banner(stack, args.gcs_port, config.gcs_links[1:len(config.gcs_links) - (1 if scenario else 0)]),
              flush=True)
        worker = None
        if scenario is not None:
            worker = _ScenarioThread(scenario_port, scenario, args.depth,
                                     stack.log_dir / f"scenario-{scenario.name}.csv")
            worker.start()
            print(f"uuv-sim: flying scenario {scenario.name} ({scenario.duration_s:g} s)", flush=True)
        next_status = time.monotonic()
        while not stop.is_set():
            stack.poll_monitor(0.05)
            if stack.monitor is not None:
                stack.monitor.take_statustexts()  # the status line has the last failsafe: the rest would pile up
            dead = stack.check()
            if dead is not None:
                if dead.name == "uuv-plant" and dead.returncode == 0 and config.duration_s is not None:
                    print(f"uuv-sim: the plant finished its {config.duration_s:g} s", flush=True)
                else:
                    print(f"uuv-sim: {dead.describe()}", file=sys.stderr)
                    reported.add(dead.name)
                    status = 1
                break
            if worker is not None:
                alive = worker.is_alive()  # before taking its lines, so a finished worker's last line is printed
                for line in worker.take_lines():
                    print(f"scenario: {line}", flush=True)
                if not alive:
                    finished = worker
                    break
            now = time.monotonic()
            if now >= next_status:
                print(stack.status().line(), flush=True)
                next_status = max(next_status + STATUS_PERIOD_S, now)
    except (StackError, ConfigError) as ex:
        print(f"uuv-sim: error: {ex}", file=sys.stderr)
        status = 1
    finally:
        exits = stack.stop()
        for e in exits:
            if e.name in reported:
                continue
            clean = e.returncode == 0
            print(f"uuv-sim: {e.name} (pid {e.pid}) {'stopped' if clean else e.describe()}",
                  file=sys.stdout if clean else sys.stderr)
    if finished is not None:
        status = _finish_scenario(stack, finished, scenario, args.rate)
    print(f"uuv-sim: logs in {stack.log_dir}/ ({log_growth(stack)})", flush=True)
    return status


def log_growth(stack: Stack) -> str:
    """What the log folder holds and how fast it grew over the run's wall time (uuv-sim's measure of it)."""
    size = stack.log_bytes()
    wall = stack.status().wall_s
    per_minute = f", {size / 1e6 / (wall / 60.0):.2f} MB per minute over {wall:.0f} s" if wall > 0.0 else ""
    return f"{size / 1e6:.1f} MB{per_minute}"


def _finish_scenario(stack: Stack, worker: _ScenarioThread, scenario, rate_hz: float) -> int:
    """The scenario's summary (and the paper report), read from the logs of the stopped stack."""
    from tools import scenarios

    if worker.error is not None:
        print(f"uuv-sim: scenario {scenario.name} failed: {worker.error}", file=sys.stderr)
        return 1
    print(scenarios.summary(worker.result), flush=True)
    if scenario.name == "paper":
        try:
            print(paper_report(stack, scenario, worker.result, rate_hz), flush=True)
        except UuvError as ex:
            print(f"uuv-sim: paper report: {ex}", file=sys.stderr)
            return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    os.environ.setdefault("MAVLINK20", "1")
    try:
        return run(args)
    except ConfigError as ex:
        print(f"uuv-sim: error: {ex}", file=sys.stderr)
        return 2
    except UuvError as ex:
        print(f"uuv-sim: error: {ex}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
