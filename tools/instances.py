"""Several vehicles on one host, with ArduPilot SITL's conventions: what instance K of ``uuv-sim`` is.

``uuv-sim -I K`` runs instance K alone; ``uuv-sim --count N`` runs instances
K..K+N-1 (K from ``-I``, default 0), each a whole stack of its own
(tools.fleet supervises them). Instance K differs from a single stack by:

- **Ports it owns, shifted by 10*K**, as ArduPilot's ``-I``: the CAN bus's
  udp_multicast port is ``43113 + 10*K`` (python-can's default port, which a
  lone ``uuv-autopilot`` uses), or with SocketCAN the interface ``vcan<K>``
  (ArduPilot's SIM_CAN_TYPE=2). A port or bus given explicitly is not
  shifted; with more than one vehicle it is refused, since vehicles never
  share a bus. The sim link and uuv-sim's monitor links stay on free ports:
  they join processes uuv-sim starts itself, nothing else connects to them.
- **MAVLink outputs**: every instance sends to ``--gcs-port`` (127.0.0.1:14550
  by default), so one QGroundControl sees every vehicle, each by its system
  id; ``--gcs-per-instance`` sends instance K to ``--gcs-port + 10*K``
  instead (one ground station per vehicle, as older sim_vehicle.py's
  MAVProxy outputs), for clients that talk to one vehicle per port.
- **System id**: ``--auto-sysid`` gives instance K SYSID_THISMAV = K+1 (not
  saved in its parameter file); without it every instance is system 1, as in
  ArduPilot.
- **Files**: instance K's logs, parameter file and mission file are in
  ``LOG_DIR/vehicle-K/``.
- **Home**: ``--auto-offset-line BEARING,DISTANCE`` (sim_vehicle.py's option)
  puts instance K's home K*DISTANCE metres from ``--home`` along BEARING
  (degrees from north), heading unchanged. The default here is 90,5 (5 m
  apart, eastwards), so the vehicles never start inside each other on a
  ground station's map; ``0,0`` starts them all at ``--home``, ArduPilot's
  default.
- **Seed**: instance K's plant draws from ``--seed + K``, so vehicles with
  model error or noise differ as real ones do; instance 0 is the single
  stack's run.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace
from pathlib import Path

from protocols.canbus import vcan_present
from protocols.errors import ConfigError
from protocols.home import HomeLocation
from tools.stack import BusChoice, StackConfig
from uuv_autopilot.gnc.geo import GlobalOrigin, local_to_global

PORT_STEP = 10  # ArduPilot's -I: instance K adds 10*K to each port it owns
CAN_BASE_PORT = 43113  # python-can's udp_multicast default port
MAX_SYSID = 255


@dataclass(frozen=True)
class OffsetLine:
    """sim_vehicle.py's --auto-offset-line: instance K's home K*distance_m along bearing_deg from home."""

    bearing_deg: float
    distance_m: float

    @classmethod
    def parse(cls, text: str) -> OffsetLine:
        parts = [p.strip() for p in text.split(",")]
        try:
            bearing, distance = (float(p) for p in parts)
        except ValueError:
            raise ConfigError(f"--auto-offset-line {text!r}: expected BEARING,DISTANCE (degrees from north, "
                              "metres), e.g. 90,5") from None
        if not (math.isfinite(bearing) and math.isfinite(distance) and distance >= 0.0):
            raise ConfigError(f"--auto-offset-line {text!r}: the bearing must be finite and the distance "
                              "a finite number of metres >= 0")
        return cls(bearing, distance)

    def home_of(self, home: HomeLocation, instance: int) -> HomeLocation:
        """Instance K's home: K*distance along the bearing from home (rhumb line), same altitude and heading."""
        d = instance * self.distance_m
        if d == 0.0:
            return home
        b = math.radians(self.bearing_deg)
        lat, lon, _ = local_to_global(GlobalOrigin(home.lat_deg, home.lon_deg, home.alt_m),
                                      d * math.cos(b), d * math.sin(b), 0.0)
        return replace(home, lat_deg=lat, lon_deg=lon)


DEFAULT_OFFSET = OffsetLine(90.0, 5.0)


def add_instance_arguments(parser: argparse.ArgumentParser) -> None:
    """uuv-sim's flags for several vehicles (this module's docstring)."""
    g = parser.add_argument_group("several vehicles (ArduPilot SITL's conventions; see tools/instances.py)")
    g.add_argument("-I", "--instance", type=int, metavar="K",
                   help="run instance K: its own ports (+10*K), CAN bus, files in LOG_DIR/vehicle-K/ and home; "
                   "with --count the first of N")
    g.add_argument("--count", type=int, metavar="N", help="run N vehicles, instances K..K+N-1, each a stack of its own")
    g.add_argument("--auto-sysid", action="store_true", help="instance K is MAVLink system K+1 (else all are 1)")
    g.add_argument("--auto-offset-line", metavar="BEARING,DISTANCE",
                   help=f"instance K starts K*DISTANCE m from --home along BEARING deg (default "
                   f"{DEFAULT_OFFSET.bearing_deg:g},{DEFAULT_OFFSET.distance_m:g}; 0,0: all at --home)")
    g.add_argument("--gcs-per-instance", action="store_true",
                   help="instance K sends to --gcs-port + 10*K (default: every instance to --gcs-port)")
    g.add_argument("--keep-going", action="store_true",
                   help="with --count: when a vehicle's process dies, say which and keep the others running "
                   "(default: stop them all)")


@dataclass(frozen=True)
class InstancePlan:
    """Which instances to run and how each differs from the single stack (this module's docstring)."""

    first: int = 0
    count: int = 1
    auto_sysid: bool = False
    offset: OffsetLine = DEFAULT_OFFSET
    gcs_per_instance: bool = False
    keep_going: bool = False
    bus_text: str = "auto"
    can_port: int | None = None  # given: used as is (one vehicle only)

    def __post_init__(self) -> None:
        if self.first < 0:
            raise ConfigError(f"-I {self.first}: an instance number is 0 or more")
        if self.count < 1:
            raise ConfigError(f"--count {self.count}: run at least one vehicle")
        last = self.first + self.count - 1
        if self.auto_sysid and last + 1 > MAX_SYSID:
            raise ConfigError(f"--auto-sysid: instance {last} would be system {last + 1}; MAVLink system ids "
                              f"end at {MAX_SYSID}")
        if self.can_port is None and CAN_BASE_PORT + PORT_STEP * last > 65535:
            raise ConfigError(f"instance {last}'s CAN port {CAN_BASE_PORT + PORT_STEP * last} is beyond 65535; "
                              "choose smaller instance numbers")

    @property
    def instances(self) -> range:
        return range(self.first, self.first + self.count)

    def sysid(self, k: int) -> int | None:
        """The system id --auto-sysid gives instance k (None: the parameter file's, 1 by default)."""
        return k + 1 if self.auto_sysid else None

    def bus(self, k: int) -> BusChoice:
        """Instance k's own CAN bus: vcan<k>, else dronecan_mcast bus k, or udp_multicast on port 43113 + 10*k;
        a bus given explicitly as is."""
        text = self.bus_text.strip()
        if text == "auto":
            text = "vcan" if vcan_present(f"vcan{k}") else "dronecan_mcast"
        if text == "vcan":
            return BusChoice("socketcan", f"vcan{k}")
        if text == "dronecan_mcast":
            return BusChoice.parse(f"dronecan_mcast:{k}", port=self.can_port)
        choice = BusChoice.parse(text, port=self.can_port)
        if choice.interface == "udp_multicast" and self.can_port is None:
            return replace(choice, port=CAN_BASE_PORT + PORT_STEP * k)
        return choice

    def gcs_port(self, base_port: int, k: int) -> int:
        return base_port + PORT_STEP * k if self.gcs_per_instance else base_port

    def config(self, base: StackConfig, k: int, gcs_port: int) -> StackConfig:
        """Instance k's stack: base with the bus, files, home, seed, system id and GCS output of instance k."""
        user_link = f"udpout:127.0.0.1:{gcs_port}"
        own_link = f"udpout:127.0.0.1:{self.gcs_port(gcs_port, k)}"
        sysid = self.sysid(k)
        return replace(
            base,
            log_dir=Path(base.log_dir) / f"vehicle-{k}",
            bus=self.bus(k),
            home=self.offset.home_of(base.home, k),
            seed=base.seed + k,
            gcs_links=tuple(own_link if link == user_link else link for link in base.gcs_links),
            # first, so that an explicit --autopilot-arg=--sysid (parsed last) wins
            autopilot_args=(("--sysid", str(sysid)) if sysid is not None else ()) + tuple(base.autopilot_args),
        )


def plan_from_args(args: argparse.Namespace) -> InstancePlan | None:
    """The instances uuv-sim's flags ask for; None without -I and --count (the single stack, as before)."""
    flags = [name for name, on in (("--auto-sysid", args.auto_sysid), ("--gcs-per-instance", args.gcs_per_instance),
                                   ("--keep-going", args.keep_going),
                                   ("--auto-offset-line", args.auto_offset_line is not None)) if on]
    if args.instance is None and args.count is None:
        if flags:
            raise ConfigError(f"{', '.join(flags)} applies to several vehicles: add -I K or --count N")
        return None
    plan = InstancePlan(
        first=args.instance if args.instance is not None else 0,
        count=args.count if args.count is not None else 1,
        auto_sysid=args.auto_sysid,
        offset=OffsetLine.parse(args.auto_offset_line) if args.auto_offset_line is not None else DEFAULT_OFFSET,
        gcs_per_instance=args.gcs_per_instance,
        keep_going=args.keep_going,
        bus_text=args.bus,
        can_port=args.can_port,
    )
    if plan.count > 1:
        _refuse_shared(args, plan)
    return plan


def _refuse_shared(args: argparse.Namespace, plan: InstancePlan) -> None:
    """What one vehicle may be given but N vehicles cannot share."""
    n = plan.count
    shared = [(args.can_port is not None, f"--can-port {args.can_port}", "every vehicle needs a bus of its own; "
               f"leave it out for port {CAN_BASE_PORT} + 10*K"),
              (bool(args.sim_port), f"--sim-port {args.sim_port}", "each vehicle's sim link needs a port of its own; "
               "leave it out for free ones"),
              (args.params is not None, f"--params {args.params}", "each vehicle keeps its own parameter file in "
               "LOG_DIR/vehicle-K/; run -I K --params FILE per vehicle to keep one across runs"),
              (args.mission is not None, f"--mission {args.mission}", "each vehicle keeps its own mission file in "
               "LOG_DIR/vehicle-K/; run -I K --mission FILE per vehicle to keep one across runs"),
              (args.scenario is not None, f"--scenario {args.scenario}", "a scenario flies one vehicle; fly a fleet "
               "from your ground station, or run -I K --scenario NAME per vehicle")]
    for given, what, why in shared:
        if given:
            raise ConfigError(f"{what} with --count {n}: {why}")
    text = args.bus.strip()
    if text not in ("auto", "vcan", "dronecan_mcast") and BusChoice.parse(text).interface != "udp_multicast":
        raise ConfigError(f"--bus {text} with --count {n}: every vehicle needs a bus of its own; --bus vcan gives "
                          f"instance K vcan<K>, --bus dronecan_mcast bus K, --bus udp_multicast port "
                          f"{CAN_BASE_PORT} + 10*K")
