"""uuv-autopilot: the MAVLink autopilot process (console script).

Opens the GCS links (MAVLink 2 over UDP, default udpout:127.0.0.1:14550), the
sim-link socket (sensor readings and the ground-truth ODOMETRY in, default UDP
127.0.0.1:14560; ``--state`` chooses which the controller flies on), the CAN bus
(python-can: flags, python-can's configuration, else vcan0, else
udp_multicast on the interface-local group), loads the vehicle file and the
parameter file, and runs :class:`uuv_autopilot.loop.Autopilot` until SIGINT or
SIGTERM: then it sends zero thrust, announces MODE_OFFLINE on the bus, closes
its logs and exits 0. A bad vehicle or parameter file, a bad flag or a port in
use gives one error line and exit status 2 (configuration) or 1 (links).

Every second one machine-readable status line goes to stderr::

    uuv-autopilot status mode=GUIDED armed=1 healthy=1 state_age_ms=4 escs_alive=8/8 ...

``healthy=1`` (fresh sim-link state and every ESC alive) is what a launcher
waits for; the same is in SYS_STATUS health (AHRS and MOTOR_OUTPUTS bits).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from protocols.canbus import add_bus_arguments, open_bus_from_args
from protocols.dronecan import AUTOPILOT_NODE_ID, NODE_OFFLINE_TIMEOUT_S
from protocols.errors import ConfigError, UuvError
from protocols.home import DEFAULT_HOME, home_argument
from protocols.simlink import DEFAULT_SIM_PORT
from uuv_autopilot.can_link import CanLink
from uuv_autopilot.clock import LockstepClock, WallClock
from uuv_autopilot.controller_log import ControllerLogWriter
from uuv_autopilot.estimation import StateSource
from uuv_autopilot.gcs_link import DEFAULT_GCS_LINK, LinkSpec, Signing
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.gnc.regressor import ALL_GROUPS
from uuv_autopilot.log_budget import LogBudget
from uuv_autopilot.loop import Autopilot
from uuv_autopilot.mavlink_gcs import GroundStation
from uuv_autopilot.mission.store import MissionStore
from uuv_autopilot.missions import MissionService
from uuv_autopilot.nav_log import NavLogWriter
from uuv_autopilot.params import MAX_GCS_LINKS, ParamStore
from uuv_autopilot.settings import VehicleContext, param_defs_for
from uuv_autopilot.sim_link import SimLinkReceiver
from uuv_autopilot.vehicles import load_vehicle
from uuv_autopilot.vehicles.loader import vehicles_epilog
from uuv_autopilot.vehicles.sensors import located

log = logging.getLogger("uuv-autopilot")

MAX_RATE_HZ = 1000.0
DEFAULT_STATE = StateSource.TRUTH


def _state_dir() -> Path:
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "uuv-autopilot"


def default_params_path(vehicle_name: str) -> Path:
    """One parameter file per vehicle: each vehicle has its own defaults (uuv_autopilot.settings)."""
    return _state_dir() / f"{vehicle_name}.parm"


def default_mission_path(vehicle_name: str) -> Path:
    """The stored mission, beside the vehicle's parameter file."""
    return _state_dir() / f"{vehicle_name}.mission"


def _rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of Hz") from None
    if not 1.0 <= value <= MAX_RATE_HZ:
        raise argparse.ArgumentTypeError(f"control rate {value:g} Hz outside 1..{MAX_RATE_HZ:g}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port {value} outside 1..65535")
    return value


def _log_rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of Hz (0: every control period)") from None
    if not (value >= 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"log rate {text} must be a finite number of Hz >= 0 (0: every period)")
    return value


def _megabytes(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of megabytes") from None
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"log cap {text} must be a finite number of MB > 0")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uuv-autopilot",
        description="Adaptive unit-quaternion 6-DOF UUV autopilot speaking MAVLink (ArduSub-compatible) "
        "and DroneCAN (thrusters).",
        epilog=vehicles_epilog("uuv-autopilot", "--vehicle paper --clock lockstep --gcs udpout:127.0.0.1:14550"),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--vehicle", default="bluerov2_heavy",
                   help="shipped vehicle name or a .toml path (default %(default)s; the names are below)")
    p.add_argument("--gcs", action="append", metavar="udpout:HOST:PORT|udpin:HOST:PORT",
                   help=f"a ground-station link; repeat for more (default {DEFAULT_GCS_LINK})")
    p.add_argument("--sim-port", type=_port, default=DEFAULT_SIM_PORT,
                   help="UDP port the sim link (sensor readings, ODOMETRY) arrives on (default %(default)s)")
    p.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                   help="realtime: wall-clock deadlines; lockstep: one tick per ODOMETRY (default realtime)")
    p.add_argument("--rate", type=_rate, metavar="HZ",
                   help="control rate (default: parameter SCHED_LOOP_RATE, 100); in lockstep the sim-link rate rules")
    p.add_argument("--params", metavar="FILE",
                   help=f"parameter file, persisted atomically (default {default_params_path('VEHICLE')})")
    p.add_argument("--mission", metavar="FILE",
                   help=f"mission file, persisted atomically (default {default_mission_path('VEHICLE')})")
    p.add_argument("--home", type=home_argument, default=DEFAULT_HOME, metavar="LAT,LON,ALT[,HDG]",
                   help=f"global origin and home, as ArduPilot SITL's --home (default {DEFAULT_HOME.flag()})")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key file (32 bytes or 64 hex digits)")
    p.add_argument("--tlog", metavar="FILE", help="telemetry log of the GCS links (MAVProxy .tlog)")
    p.add_argument("--log", metavar="FILE", help="controller log, one CSV row per control period (see --log-rate)")
    p.add_argument("--log-rate", type=_log_rate, default=0.0, metavar="HZ",
                   help="controller and navigation log rows per second of the control clock (default 0: every "
                   "control period)")
    p.add_argument("--log-max-mb", type=_megabytes, default=None, metavar="MB",
                   help="the controller log, the --nav-log and the --tlog together stop growing at MB "
                   "(default: no cap)")
    p.add_argument("--state", choices=[s.value for s in StateSource], default=DEFAULT_STATE.value,
                   help="what the controller flies on: the estimate from the sim link's sensor readings (error-state "
                   "EKF) or the plant's ground truth (ODOMETRY); the other is kept for comparison "
                   "(default %(default)s)")
    p.add_argument("--nav-log", metavar="FILE",
                   help="navigation log: estimate, its standard deviations and the truth, one CSV row per tick "
                   "(--log-rate and --log-max-mb apply)")
    add_bus_arguments(p)
    p.add_argument("--node-id", type=int, default=AUTOPILOT_NODE_ID, help="DroneCAN node id (default %(default)s)")
    p.add_argument("--sysid", type=int, help="MAVLink system id for this run (overrides SYSID_THISMAV, not saved)")
    p.add_argument("-v", "--verbose", action="store_true", help="log more")
    return p


class _Resources:
    """What main opened, closed in reverse order (each close is idempotent)."""

    def __init__(self) -> None:
        self._closers: list = []

    def add(self, closer) -> None:
        self._closers.append(closer)

    def close(self) -> None:
        for closer in reversed(self._closers):
            try:
                closer()
            except Exception:  # closing must go on
                log.exception("while closing")
        self._closers.clear()


def can_link(bus, vehicle, params: ParamStore, *, node_id: int = AUTOPILOT_NODE_ID, recorder=None) -> CanLink:
    """The autopilot's CAN link to the vehicle's ESCs on bus (an ESC is lost after UUV_ESC_TIMEOUT)."""
    status_timeout = min(float(params.get("UUV_ESC_TIMEOUT")), NODE_OFFLINE_TIMEOUT_S)
    esc_count = max(t.esc_index for t in vehicle.thrusters) + 1
    return CanLink(bus, outputs=tuple((t.esc_index, t.curve) for t in vehicle.thrusters), esc_count=esc_count,
                   node_id=node_id, status_timeout_s=status_timeout, recorder=recorder)


def controller_log(path, vehicle, clock: str, rate_hz: float, *, log_rate_hz: float = 0.0,
                   budget: LogBudget | None = None, state: str = "truth") -> ControllerLogWriter:
    """The controller log of --log: every parameter of every group (UUV_ADAPT_GROUPS may change mid-run), at most
    log_rate_hz rows per second of the control clock (0: every period, --log-rate), within budget (--log-max-mb)."""
    return ControllerLogWriter(
        path,
        n_thrusters=len(vehicle.thrusters),
        theta_names=tuple(n for g in ALL_GROUPS for n in g.parameter_names),
        extra=("mode", "armed"),
        metadata={"vehicle": vehicle.name, "clock": clock, "rate_hz": f"{rate_hz:g}", "state": state,
                  "source": "uuv-autopilot", "log_rate_hz": f"{log_rate_hz:g}" if log_rate_hz else "every period"},
        min_period_s=1.0 / log_rate_hz if log_rate_hz else 0.0, budget=budget,
    )


def run(args: argparse.Namespace) -> int:
    home = args.home
    # the sensor site is home, as the plant's: GPS fixes and the global origin share one local frame
    vehicle = located(load_vehicle(args.vehicle), latitude_deg=home.lat_deg, longitude_deg=home.lon_deg,
                      altitude_m=home.alt_m)
    context = VehicleContext.of(vehicle)
    params_path = Path(args.params) if args.params else default_params_path(vehicle.name)
    try:
        params_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as ex:
        raise ConfigError(f"cannot create the folder of parameter file {params_path}: {ex}") from ex
    params = ParamStore(param_defs_for(context), path=params_path)
    mission_path = Path(args.mission) if args.mission else default_mission_path(vehicle.name)
    missions = MissionService(MissionStore(mission_path))
    if args.sysid is not None:
        result = params.set("SYSID_THISMAV", args.sysid, persist=False)
        if not result.accepted:
            raise ConfigError(f"--sysid {args.sysid}: {result.reason}")
    rate = args.rate if args.rate is not None else float(params.get("SCHED_LOOP_RATE"))
    if not 1 <= args.node_id <= 127:
        raise ConfigError(f"--node-id {args.node_id} outside 1..127")

    res = _Resources()
    try:
        signing = Signing(key_path=args.signing_key)
        specs = [LinkSpec.parse(text) for text in (args.gcs or [DEFAULT_GCS_LINK])]
        if len(specs) > MAX_GCS_LINKS:
            raise ConfigError(f"{len(specs)} --gcs links given; at most {MAX_GCS_LINKS} (SR0_..SR{MAX_GCS_LINKS - 1}_)")
        budget = LogBudget(None if args.log_max_mb is None else int(args.log_max_mb * 1e6))
        gcs = GroundStation(specs, params, 0.0, signing=signing, tlog_path=args.tlog, log_budget=budget)
        res.add(gcs.close)
        sim = SimLinkReceiver(args.sim_port)
        res.add(sim.close)
        bus = open_bus_from_args(args)
        res.add(bus.close)
        can = can_link(bus.bus, vehicle, params, node_id=args.node_id, recorder=bus.recorder)
        clock: LockstepClock | WallClock
        if args.clock == "lockstep":
            clock = LockstepClock(now=time.monotonic)
        else:
            clock = WallClock(rate, now=time.monotonic, sleep=time.sleep)
        autopilot = Autopilot(
            vehicle=context, params=params, gcs=gcs, sim=sim, can=can, clock=clock, rate_hz=rate,
            status_sink=lambda line: print(line, file=sys.stderr, flush=True), missions=missions,
            origin=GlobalOrigin(args.home.lat_deg, args.home.lon_deg, args.home.alt_m),
            state_source=StateSource(args.state),
        )
        if args.log:
            autopilot.controller_log = controller_log(args.log, vehicle, args.clock, rate, log_rate_hz=args.log_rate,
                                                      budget=budget, state=args.state)
        if args.nav_log:
            try:
                autopilot.nav_log = NavLogWriter(args.nav_log, metadata={
                    "vehicle": vehicle.name, "clock": args.clock, "rate_hz": f"{rate:g}", "state": args.state,
                    "source": "uuv-autopilot",
                    "log_rate_hz": f"{args.log_rate:g}" if args.log_rate else "every period"},
                    min_period_s=1.0 / args.log_rate if args.log_rate else 0.0, budget=budget)
            except OSError as ex:
                raise ConfigError(f"cannot write the navigation log {args.nav_log}: {ex.strerror or ex}") from ex

        def stop(signum, frame):
            autopilot.stop_requested = True

        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGTERM, stop)
        log.info(
            "vehicle %s, %s clock at %g Hz, flying on the %s, GCS %s, sim link UDP %d, CAN %s, params %s, "
            "mission %s (%d items), home %s",
            vehicle.name, args.clock, rate, args.state, ", ".join(str(s) for s in specs), args.sim_port,
            bus.config.describe(), params_path, mission_path, max(0, missions.mission.count - 1), args.home.flag(),
        )
        autopilot.run()
    finally:
        res.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="uuv-autopilot: %(levelname)s %(message)s",
        stream=sys.stderr,
    )
    if not args.verbose:
        logging.getLogger("can").setLevel(logging.ERROR)
    try:
        return run(args)
    except KeyboardInterrupt:  # stopped while starting, before the clean-stop handler was in place
        print("uuv-autopilot: interrupted while starting", file=sys.stderr)
        return 130
    except ConfigError as ex:
        print(f"uuv-autopilot: error: {ex}", file=sys.stderr)
        return 2
    except UuvError as ex:  # a link, protocol or other project error at start-up or shutdown
        print(f"uuv-autopilot: error: {ex}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
