"""``uuv-gcs run mission``: upload a mission, fly it in AUTO, report each item reached and where the vehicle was.

The mission is a file (``--option file=PATH``: a .plan, a QGC WPL 110 file
or a uuv-sim ``mission.txt``, flown as it is) or, by default, the demo mission
built around where the vehicle is when the run starts (position P, start
depth D = ``--depth``; north, east, depth in metres, in GLOBAL_RELATIVE_ALT_INT
through the vehicle's GPS_GLOBAL_ORIGIN, as a ground station plans it)::

    1 NAV_WAYPOINT     P at depth D, hold hold_s            (down to the start depth)
    2 NAV_WAYPOINT     P + (leg_m, 0) at D, hold hold_s     (north, at WPNAV_SPEED)
    3 DO_CHANGE_SPEED  speed_ms                             (from here on)
    4 CONDITION_YAW    yaw_deg, absolute                    (held on the next leg, not along it)
    5 NAV_WAYPOINT     P + (leg_m, leg_m) at D + dive_m, hold hold_s
    6 NAV_LOITER_TIME  P + (0, leg_m) at D + dive_m, loiter_s
    7 NAV_LAND         where it is                          (ArduSub: surface)

The runner asks for LOCAL_POSITION_NED and ATTITUDE_QUATERNION at 20 Hz (so
the position given with each MISSION_ITEM_REACHED is at most 50 ms old on the
wall clock, which is that many times the stack's speed on the vehicle's
clock), reads GPS_GLOBAL_ORIGIN, uploads, starts (arm, MISSION_START: see
:func:`tools.gcs_client.mission.start`) and follows the mission to its end
(:func:`tools.gcs_client.mission.follow`). For each item reached it prints
where the vehicle was and, for an item with a position, how far that is from
the item's point (in the coordinates the item gives: a depth of 0 or a
latitude and longitude of 0 mean "where the vehicle is", as ArduSub reads
them).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from protocols.ardusub import Frame, MsgId
from protocols.mission import LOCATION_COMMANDS, MissionCmd
from tools.gcs_client import mission as gm
from tools.gcs_client.client import GcsClient
from tools.gcs_client.reports import NoVehicleError, command_name
from tools.mission_files import read_mission
from uuv_autopilot.gnc.geo import GlobalOrigin, local_to_global
from uuv_autopilot.gnc.vec import Vec3
from uuv_autopilot.mission.items import Mission, MissionItem, NavPoint, Skipped, nav_point
from uuv_autopilot.targets import TargetLimits

TELEMETRY_HZ = 20.0
ANY_PLACE = TargetLimits(max_depth_m=math.inf, max_horizontal_m=math.inf)  # where a point is, not whether it may be


@dataclass(frozen=True)
class MissionScenario:
    """A mission to fly: build(origin, vehicle position, start depth) gives it."""

    name: str
    description: str
    build: Callable[[GlobalOrigin, Vec3, float], Mission]
    options: tuple[tuple[str, str], ...] = ()


def demo_mission(origin: GlobalOrigin, start_ned_m: Vec3, depth_m: float, *, leg_m: float = 10.0,
                 dive_m: float = 2.0, hold_s: float = 3.0, loiter_s: float = 5.0, speed_ms: float = 0.25,
                 yaw_deg: float = 270.0) -> Mission:
    """The demo mission of the module docstring around start_ned_m (north, east) at depth_m."""
    n0, e0, _ = start_ned_m

    def at(seq: int, command: MissionCmd, north_m: float, east_m: float, depth: float, param1: float):
        lat, lon, _ = local_to_global(origin, n0 + north_m, e0 + east_m, 0.0)
        return MissionItem(seq, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(command), param1=param1, x=round(lat * 1e7),
                           y=round(lon * 1e7), z=-depth)

    deep = depth_m + dive_m
    return Mission((
        MissionItem(0, int(Frame.GLOBAL), int(MissionCmd.NAV_WAYPOINT), x=round(origin.lat_deg * 1e7),
                    y=round(origin.lon_deg * 1e7), z=origin.alt_m),
        at(1, MissionCmd.NAV_WAYPOINT, 0.0, 0.0, depth_m, param1=hold_s),
        at(2, MissionCmd.NAV_WAYPOINT, leg_m, 0.0, depth_m, param1=hold_s),
        MissionItem(3, int(Frame.MISSION), int(MissionCmd.DO_CHANGE_SPEED), param1=1.0, param2=speed_ms),
        MissionItem(4, int(Frame.MISSION), int(MissionCmd.CONDITION_YAW), param1=yaw_deg),
        at(5, MissionCmd.NAV_WAYPOINT, leg_m, leg_m, deep, param1=hold_s),
        at(6, MissionCmd.NAV_LOITER_TIME, 0.0, leg_m, deep, param1=loiter_s),
        MissionItem(7, int(Frame.GLOBAL_RELATIVE_ALT_INT), int(MissionCmd.NAV_LAND)),
    ))


def mission(*, file: str = "", leg_m: float = 10.0, dive_m: float = 2.0, hold_s: float = 3.0, loiter_s: float = 5.0,
            speed_ms: float = 0.25, yaw_deg: float = 270.0) -> MissionScenario:
    """Fly a mission in AUTO: the file given, or waypoints with holds, a speed change, a yaw, a loiter, surface."""
    for name, value in (("leg_m", leg_m), ("hold_s", hold_s), ("loiter_s", loiter_s), ("speed_ms", speed_ms)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    if not (math.isfinite(dive_m) and math.isfinite(yaw_deg)):
        raise ValueError(f"dive_m and yaw_deg must be finite, got {dive_m!r}, {yaw_deg!r}")
    if file:
        flown = read_mission(file)  # read now: a bad file is said before the vehicle is touched
        return MissionScenario("mission", f"the mission of {file}", lambda origin, start, depth: flown,
                               (("file", file),))
    options = (("leg_m", leg_m), ("dive_m", dive_m), ("hold_s", hold_s), ("loiter_s", loiter_s),
               ("speed_ms", speed_ms), ("yaw_deg", yaw_deg))

    def build(origin: GlobalOrigin, start: Vec3, depth: float) -> Mission:
        return demo_mission(origin, start, depth, **dict(options))

    return MissionScenario("mission", "the demo mission around where the vehicle starts", build,
                           tuple((k, repr(v)) for k, v in options))


SCENARIOS: Mapping[str, Callable[..., MissionScenario]] = {"mission": mission}


def build(name: str, options: Sequence[str] = ()) -> MissionScenario:
    """A mission scenario by name with KEY=VALUE options (strings, as on the command line)."""
    factory = SCENARIOS[name]
    params = inspect.signature(factory).parameters
    kwargs: dict[str, object] = {}
    for item in options:
        key, sep, text = item.partition("=")
        if not sep or key not in params:
            raise ValueError(f"scenario {name}: option {item!r} is not KEY=VALUE with KEY one of {', '.join(params)}")
        if isinstance(params[key].default, str):
            kwargs[key] = text
            continue
        try:
            kwargs[key] = float(text)
        except ValueError:
            raise ValueError(f"option {key}={text!r}: expected a number") from None
    try:
        return factory(**kwargs)
    except ValueError as ex:
        raise ValueError(f"scenario {name}: {ex}") from None


def describe_all() -> str:
    lines = []
    for name, factory in SCENARIOS.items():
        lines.append(f"{name}: {(inspect.getdoc(factory) or name).splitlines()[0]}")
        for key, p in inspect.signature(factory).parameters.items():
            default = "(the demo mission)" if p.default == "" else p.default
            lines.append(f"    {key} = {default}  (--option)")
        lines.append("    --depth: the demo's start depth; --duration: the most vehicle time it may take")
    return "\n".join(lines)


def item_point(item: MissionItem, origin: GlobalOrigin) -> NavPoint | None:
    """The local NED point an item names (None coordinates: where the vehicle is), None for an item without one."""
    if item.command not in LOCATION_COMMANDS:
        return None
    p = nav_point(item, origin, ANY_PLACE)
    return None if isinstance(p, Skipped) else p


@dataclass(frozen=True)
class ReachedReport:
    """One MISSION_ITEM_REACHED, the item, where the vehicle was and how far from the item's point."""

    reached: gm.ItemReached
    item: MissionItem | None
    distance_m: float | None


@dataclass(frozen=True)
class MissionRunResult:
    scenario: str
    completed: bool
    items: int
    upload: gm.MissionTransfer
    started_with: str
    flight: gm.MissionFlight
    reports: tuple[ReachedReport, ...]

    @property
    def reason(self) -> str:
        return self.flight.reason


def _distance(p: NavPoint | None, where: Vec3 | None) -> float | None:
    if p is None or where is None:
        return None
    target = p.resolved(where)
    return math.dist(target, where)


def report_line(r: ReachedReport) -> str:
    e = r.reached
    name = command_name(r.item.command).removeprefix("MAV_CMD_") if r.item is not None else "?"
    t = f"t {e.vehicle_time_s:7.1f} s" if e.vehicle_time_s is not None else "t       - s"
    where = "NED " + " ".join(f"{v:6.2f}" for v in e.position_ned_m) + " m" if e.position_ned_m else "no position"
    heading = f", heading {e.heading_deg:6.1f} deg" if e.heading_deg is not None else ""
    off = f", {r.distance_m:.2f} m from its point" if r.distance_m is not None else ""
    return f"  item {e.seq:3d} {name:<18} reached at {t}: {where}{heading}{off}"


def run(gcs: GcsClient, scenario: MissionScenario, *, depth_m: float = 3.0, arm: bool = True,
        timeout_s: float | None = None, progress: Callable[[str], None] | None = None) -> MissionRunResult:
    """Upload the scenario's mission, start it and follow it to its end (module docstring)."""
    say = progress or (lambda line: None)
    for msg_id in (MsgId.LOCAL_POSITION_NED, MsgId.ATTITUDE_QUATERNION):
        ack = gcs.set_message_interval(int(msg_id), TELEMETRY_HZ)
        if not ack.accepted:
            say(f"warning: {msg_id.name} at {TELEMETRY_HZ:g} Hz refused ({ack.result_name}): positions may lag")
    position = gcs.wait_telemetry().position_ned_m
    if position is None:
        raise NoVehicleError("no LOCAL_POSITION_NED from the vehicle: the mission is built around where it is")
    origin = gm.global_origin(gcs)
    flown = scenario.build(origin, position, depth_m)
    say(f"{scenario.name}: {scenario.description}; origin {origin.lat_deg:.7f} {origin.lon_deg:.7f}")
    for item in flown.items:
        say(f"  {gm.item_line(item)}")
    transfer = gm.upload(gcs, flown)
    say(f"uploaded {flown.count} items in {transfer.elapsed_s:.2f} s")
    started = gm.start(gcs, arm=arm)
    for what, ack in started.acks:
        if not ack.accepted:
            raise gm.MissionRefused("start", None, f"{what} -> {ack.result_name}", ack.statustexts)
    if not started.running:
        raise gm.MissionRefused("start", None, f"{started.how} accepted, but no heartbeat showed AUTO, armed")
    say(f"started with {started.how}")
    items = {it.seq: it for it in flown.items}
    points = {seq: item_point(it, origin) for seq, it in items.items()}
    reports: list[ReachedReport] = []

    def on_event(event: gm.FlightEvent) -> None:
        if isinstance(event, gm.ItemReached):
            r = ReachedReport(event, items.get(event.seq), _distance(points.get(event.seq), event.position_ned_m))
            reports.append(r)
            say(report_line(r))
        elif isinstance(event, gm.StatusText):
            say(f"  STATUSTEXT {event.severity_name}: {event.text}")

    flight = gm.follow(gcs, after=started, timeout_s=timeout_s if timeout_s is not None else 3600.0, on_event=on_event)
    return MissionRunResult(scenario.name, flight.completed, flown.count, transfer, started.how, flight,
                            tuple(reports))


def summary(result: MissionRunResult) -> str:
    f = result.flight
    state = "completed" if result.completed else "not completed"
    lines = [f"{result.scenario}: {state}: {len(f.reached)} MISSION_ITEM_REACHED of {result.items - 1} items, "
             f"{f.vehicle_duration_s:.1f} s vehicle time in {f.wall_duration_s:.1f} s wall "
             f"(upload {result.upload.elapsed_s:.2f} s, started with {result.started_with})"]
    lines += [report_line(r) for r in result.reports]
    if result.reason:
        lines.append(f"  stopped early: {result.reason}")
    return "\n".join(lines)
