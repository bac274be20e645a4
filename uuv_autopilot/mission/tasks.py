"""What each mission command does in AUTO, as ArduSub does it (ArduSub/commands_logic.cpp), pure.

A started command is a task: :func:`start_nav` and :func:`start_do` make one
from an item (or say why the item is skipped), :meth:`NavTask.update` /
:meth:`DoTask.update` tell, once per control period, whether it is done
(ArduSub's verify_*). A navigation task owns the carrot's current leg.

=====================  ======================================================  ==============================
command                does                                                    done when
=====================  ======================================================  ==============================
NAV_WAYPOINT 16        straight leg to the point; param1 hold s; param2        carrot there, vehicle within
                       acceptance radius m (0: WPNAV_RADIUS)                   radius, then hold elapsed
NAV_SPLINE_WAYPOINT 82 the same on a Hermite spline through the points         as NAV_WAYPOINT
NAV_LOITER_UNLIM 17    to the point, then hold there                           never
NAV_LOITER_TIME 19     to the point, then hold param1 s                        hold elapsed
NAV_LOITER_TURNS 18    to the circle's edge, then param1 turns at radius       turns done
                       |param3| (0: CIRCLE_RADIUS), counter-clockwise if < 0
NAV_RETURN_TO_LAUNCH   straight to home at the surface (SURFACE_DEPTH)         there, within radius
NAV_LAND 21            surface: to the point at the current depth if it has    at the surface, within radius
                       lat/lon, then straight up at WPNAV_SPEED_UP
NAV_DELAY 93           hold where the carrot is for param1 s                   delay elapsed
CONDITION_DELAY 112    wait param1 s                                           delay elapsed
CONDITION_DISTANCE 114 wait until within param1 m of the navigation target     closer than param1
CONDITION_YAW 115      turn to param1 deg (param4 1: relative, param3 -1: to   heading within 2 deg
                       the left) at param2 deg/s (0: the default rate); held
                       until the next navigation command starts
DO_CHANGE_SPEED 178    param2 > 0: horizontal speed m/s, from now on           at once
DO_SET_HOME 179        param1 1 or no location: home here, else at the point   at once
                       (home stays at the surface: ArduSub's depths are
                       measured from home at the surface)
=====================  ======================================================  ==============================

ArduSub's "fast" waypoint: a NAV_WAYPOINT with no hold is passed as soon as
the carrot arrives, without waiting for the vehicle (AC_WPNav); here that
holds when no acceptance radius is given either. ArduSub ignores param2 and
always uses WPNAV_RADIUS; MAVLink defines param2 as the acceptance radius, so
a radius given there is honoured. Loiter turns may be fractional (ArduSub
stores a whole number).
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

from protocols.ardusub import Frame
from protocols.mission import LOCATION_COMMANDS, MissionCmd, is_nav_command
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.mission.items import MissionItem, Skipped, nav_point
from uuv_autopilot.mission.legs import ArcLeg, HoldLeg, Leg, PathLimits, SplineLeg, StraightLeg, Vec3
from uuv_autopilot.targets import TargetLimits, wrap_pi

# Sub::verify_yaw: the heading counts as reached within 2 degrees
YAW_TOLERANCE_RAD = math.radians(2.0)

NAMES: dict[int, str] = {
    MissionCmd.NAV_WAYPOINT: "WP", MissionCmd.NAV_LOITER_UNLIM: "LoitUnlim", MissionCmd.NAV_LOITER_TURNS: "LoitTurns",
    MissionCmd.NAV_LOITER_TIME: "LoitTime", MissionCmd.NAV_RETURN_TO_LAUNCH: "RTL", MissionCmd.NAV_LAND: "Land",
    MissionCmd.NAV_SPLINE_WAYPOINT: "SplineWP", MissionCmd.NAV_DELAY: "NavDelay",
    MissionCmd.CONDITION_DELAY: "CondDelay", MissionCmd.CONDITION_DISTANCE: "CondDist",
    MissionCmd.CONDITION_YAW: "CondYaw", MissionCmd.DO_JUMP: "Jump", MissionCmd.DO_CHANGE_SPEED: "ChangeSpeed",
    MissionCmd.DO_SET_HOME: "SetHome",
}
RUNNABLE = frozenset(NAMES) - {MissionCmd.DO_JUMP}


def command_name(command: int) -> str:
    return NAMES.get(command, f"cmd {command}")


@dataclass(frozen=True)
class AutoSettings:
    """AUTO's settings beyond ModeSettings (ArduPilot's parameter in each comment)."""

    wp_radius_m: float = 2.0  # WPNAV_RADIUS (ArduSub default 200 cm)
    circle_radius_m: float = 10.0  # CIRCLE_RADIUS (ArduPilot default 1000 cm)
    speed_down_ms: float = 0.5  # WPNAV_SPEED_DN
    accel_mss: float = 0.5  # WPNAV_ACCEL
    accel_z_mss: float = 0.5  # WPNAV_ACCEL_Z

    def __post_init__(self) -> None:
        for name in ("wp_radius_m", "circle_radius_m", "speed_down_ms", "accel_mss", "accel_z_mss"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class Situation:
    """What a task sees in one control period."""

    position_m: Vec3  # measured
    heading_rad: float  # measured
    dt_s: float


@dataclass(frozen=True)
class Neighbours:
    """The navigation points around a spline or waypoint leg (None: none, or a stop there)."""

    previous_start_m: Vec3 | None  # where the previous leg started, when the vehicle did not stop
    next_point_m: Vec3 | None  # the next navigation point, when this one has no hold
    next_is_spline: bool = False


@dataclass(frozen=True)
class StartContext:
    """What starting a command needs: where the carrot is, the frame and limits, home, the settings."""

    carrot_m: Vec3
    carrot_speed_ms: float
    origin: GlobalOrigin | None
    limits: TargetLimits
    home_m: Vec3
    surface_depth_m: float
    path: PathLimits
    settings: AutoSettings


def _distance(a: Vec3, b: Vec3) -> float:
    return math.sqrt(sum((a[i] - b[i]) ** 2 for i in range(3)))


class NavTask(abc.ABC):
    """A running navigation command: the carrot's leg and ArduSub's verify rule."""

    def __init__(self, item: MissionItem, leg: Leg) -> None:
        self.item = item
        self.leg = leg

    @property
    def seq(self) -> int:
        return self.item.seq

    @property
    def destination_m(self) -> Vec3:
        """Where this command goes (CONDITION_DISTANCE measures to it)."""
        return self.leg.end_m

    def replan(self, path: PathLimits) -> None:
        self.leg.replan(path)

    @abc.abstractmethod
    def update(self, s: Situation) -> bool:
        """True once the command is done (call after the carrot has advanced for this period)."""


class _Timer:
    """Time spent since it was started (None: not started)."""

    def __init__(self) -> None:
        self.elapsed_s: float | None = None

    def run(self, dt_s: float) -> float:
        self.elapsed_s = 0.0 if self.elapsed_s is None else self.elapsed_s + dt_s
        return self.elapsed_s


class WaypointTask(NavTask):
    """NAV_WAYPOINT, NAV_SPLINE_WAYPOINT, RTL: reach the point (fast, or within radius), then hold."""

    def __init__(self, item: MissionItem, leg: Leg, radius_m: float, hold_s: float, fast: bool) -> None:
        super().__init__(item, leg)
        self.radius_m, self.hold_s, self.fast = radius_m, hold_s, fast
        self._hold = _Timer()

    @property
    def reached(self) -> bool:
        return self._hold.elapsed_s is not None

    def update(self, s: Situation) -> bool:
        if not self.reached:
            if not self.leg.done or (not self.fast and _distance(s.position_m, self.leg.end_m) > self.radius_m):
                return False
            self._hold.run(0.0)
            return self.hold_s <= 0.0
        return self._hold.run(s.dt_s) >= self.hold_s


class LoiterTask(NavTask):
    """NAV_LOITER_UNLIM (hold_s None) and NAV_LOITER_TIME: go to the point, then hold there."""

    def __init__(self, item: MissionItem, leg: Leg, radius_m: float, hold_s: float | None) -> None:
        super().__init__(item, leg)
        self.radius_m, self.hold_s = radius_m, hold_s
        self._hold = _Timer()

    def update(self, s: Situation) -> bool:
        if self._hold.elapsed_s is None:
            if self.leg.done and _distance(s.position_m, self.leg.end_m) <= self.radius_m:
                self._hold.run(0.0)
            return False
        elapsed = self._hold.run(s.dt_s)
        return self.hold_s is not None and elapsed >= self.hold_s


class CircleTask(NavTask):
    """NAV_LOITER_TURNS: to the edge (if further than 3 m), then round the circle turns times."""

    def __init__(self, item: MissionItem, to_edge: Leg, arc: ArcLeg, radius_m: float) -> None:
        super().__init__(item, to_edge)
        self.arc, self.radius_m = arc, radius_m
        self.circling = False

    @property
    def destination_m(self) -> Vec3:
        return self.arc.center_m

    def replan(self, path: PathLimits) -> None:
        self.leg.replan(path)
        if not self.circling:
            self.arc.replan(path, 0.0)

    def update(self, s: Situation) -> bool:
        if not self.circling:
            if self.leg.done and _distance(s.position_m, self.leg.end_m) <= self.radius_m:
                self.circling, self.leg = True, self.arc
            return False
        return self.arc.done


class SurfaceTask(NavTask):
    """NAV_LAND: to the point at the current depth (when it has one), then straight up to the surface."""

    def __init__(self, item: MissionItem, leg: Leg, ascent: Leg | None, radius_m: float) -> None:
        super().__init__(item, leg)
        self.ascent, self.radius_m = ascent, radius_m

    @property
    def destination_m(self) -> Vec3:
        return (self.ascent or self.leg).end_m

    def replan(self, path: PathLimits) -> None:
        self.leg.replan(path)

    def update(self, s: Situation) -> bool:
        if not self.leg.done or _distance(s.position_m, self.leg.end_m) > self.radius_m:
            return False
        if self.ascent is None:
            return True
        self.leg, self.ascent = self.ascent, None
        return False


class DelayTask(NavTask):
    """NAV_DELAY: hold for a time."""

    def __init__(self, item: MissionItem, leg: Leg, delay_s: float) -> None:
        super().__init__(item, leg)
        self.delay_s = delay_s
        self._timer = _Timer()

    def update(self, s: Situation) -> bool:
        return self._timer.run(s.dt_s) > self.delay_s


def _point(item: MissionItem, ctx: StartContext) -> Vec3 | Skipped:
    p = nav_point(item, ctx.origin, ctx.limits)
    return p if isinstance(p, Skipped) else p.resolved(ctx.carrot_m)


def _straight(ctx: StartContext, end: Vec3) -> StraightLeg:
    return StraightLeg(ctx.carrot_m, end, ctx.path, ctx.carrot_speed_ms)


def _radius(item: MissionItem, ctx: StartContext) -> float:
    return item.param2 if item.param2 > 0.0 else ctx.settings.wp_radius_m


def _spline(item: MissionItem, ctx: StartContext, end: Vec3, around: Neighbours) -> SplineLeg:
    """A Catmull-Rom tangent at each joint the vehicle passes without stopping, zero where it stops."""
    start = ctx.carrot_m
    m0 = (0.0, 0.0, 0.0)
    if around.previous_start_m is not None and ctx.carrot_speed_ms > 0.0:
        m0 = tuple(0.5 * (end[i] - around.previous_start_m[i]) for i in range(3))
    m1, v1 = (0.0, 0.0, 0.0), 0.0
    nxt = around.next_point_m
    if nxt is not None:
        if around.next_is_spline:
            m1 = tuple(0.5 * (nxt[i] - start[i]) for i in range(3))
        else:
            # into a straight leg: along it, as long as this leg's chord (a longer tangent would bulge)
            out = _distance(nxt, end)
            k = _distance(end, start) / out if out > 0.0 else 0.0
            m1 = tuple(k * (nxt[i] - end[i]) for i in range(3))
        v1 = ctx.path.speed_h_ms
    return SplineLeg(start, end, m0, m1, ctx.path, ctx.carrot_speed_ms, v1)


def _circle(item: MissionItem, ctx: StartContext, center: Vec3) -> CircleTask:
    radius = abs(item.param3) if item.param3 != 0.0 else ctx.settings.circle_radius_m
    start = ctx.carrot_m
    dn, de = start[0] - center[0], start[1] - center[1]
    angle = math.atan2(de, dn) if math.hypot(dn, de) > 0.0 else 0.0
    edge = (center[0] + radius * math.cos(angle), center[1] + radius * math.sin(angle), center[2])
    turn = 2.0 * math.pi * max(0.0, item.param1) * (-1.0 if item.param3 < 0.0 else 1.0)
    arc = ArcLeg(center, radius, angle, turn, ctx.path)
    return CircleTask(item, _straight(ctx, edge), arc, ctx.settings.wp_radius_m)


def start_nav(item: MissionItem, ctx: StartContext, around: Neighbours) -> NavTask | Skipped:
    """The task of a navigation item, or why it is skipped (ArduSub's words where it has them)."""
    cmd = item.command
    if cmd not in RUNNABLE or not is_nav_command(cmd):
        return Skipped(f"Skipping invalid cmd #{cmd}")
    if cmd == MissionCmd.NAV_DELAY:
        if item.param1 < 0.0:
            return Skipped("NAV_DELAY at a UTC time unsupported: give param1 s")
        return DelayTask(item, HoldLeg(ctx.carrot_m, ctx.path), item.param1)
    if cmd == MissionCmd.NAV_RETURN_TO_LAUNCH:
        home = (ctx.home_m[0], ctx.home_m[1], ctx.surface_depth_m)
        return WaypointTask(item, _straight(ctx, home), ctx.settings.wp_radius_m, 0.0, False)
    point = _point(item, ctx)
    if isinstance(point, Skipped):
        return point
    if cmd == MissionCmd.NAV_LAND:
        if item.x == 0 and item.y == 0 and item.frame != Frame.LOCAL_NED:
            here = ctx.carrot_m
            up = _straight(ctx, (here[0], here[1], ctx.surface_depth_m))
            return SurfaceTask(item, up, None, ctx.settings.wp_radius_m)
        over = (point[0], point[1], ctx.carrot_m[2])
        ascent = StraightLeg(over, (point[0], point[1], ctx.surface_depth_m), ctx.path)
        return SurfaceTask(item, _straight(ctx, over), ascent, ctx.settings.wp_radius_m)
    if cmd == MissionCmd.NAV_LOITER_TURNS:
        return _circle(item, ctx, point)
    if cmd in (MissionCmd.NAV_LOITER_UNLIM, MissionCmd.NAV_LOITER_TIME):
        hold = item.param1 if cmd == MissionCmd.NAV_LOITER_TIME else None
        return LoiterTask(item, _straight(ctx, point), ctx.settings.wp_radius_m, hold)
    fast = item.param1 <= 0.0 and item.param2 <= 0.0
    if cmd == MissionCmd.NAV_SPLINE_WAYPOINT:
        leg: Leg = _spline(item, ctx, point, around)
    else:
        leg = _straight(ctx, point)
    return WaypointTask(item, leg, _radius(item, ctx), max(0.0, item.param1), fast)


class DoTask(abc.ABC):
    """A running do or condition command."""

    def __init__(self, item: MissionItem) -> None:
        self.item = item

    @property
    def seq(self) -> int:
        return self.item.seq

    @abc.abstractmethod
    def update(self, s: Situation, nav: NavTask | None) -> bool:
        """True once the command is done."""


class Immediate(DoTask):
    """A do command whose effect is applied when it starts (DO_CHANGE_SPEED, DO_SET_HOME), or one to skip."""

    def __init__(self, item: MissionItem, skip_text: str | None = None) -> None:
        super().__init__(item)
        self.skip_text = skip_text

    def update(self, s: Situation, nav: NavTask | None) -> bool:
        return True


class ConditionDelay(DoTask):
    def __init__(self, item: MissionItem) -> None:
        super().__init__(item)
        self._timer = _Timer()

    def update(self, s: Situation, nav: NavTask | None) -> bool:
        return self._timer.run(s.dt_s) > self.item.param1


class ConditionDistance(DoTask):
    def update(self, s: Situation, nav: NavTask | None) -> bool:
        return nav is not None and _distance(s.position_m, nav.destination_m) < self.item.param1


class ConditionYaw(DoTask):
    """Turn to a heading; the mode slews its heading target there at rate_rads."""

    def __init__(self, item: MissionItem, heading_rad: float, rate_rads: float) -> None:
        super().__init__(item)
        self.heading_rad, self.rate_rads = heading_rad, rate_rads

    def update(self, s: Situation, nav: NavTask | None) -> bool:
        return abs(wrap_pi(s.heading_rad - self.heading_rad)) <= YAW_TOLERANCE_RAD


@dataclass(frozen=True)
class SetSpeed:
    speed_ms: float


@dataclass(frozen=True)
class SetHome:
    home_m: Vec3


Effect = SetSpeed | SetHome | None


def condition_yaw(item: MissionItem, yaw_target_rad: float, default_rate_rads: float) -> ConditionYaw:
    """CONDITION_YAW (Sub::set_auto_yaw_look_at_heading): absolute, or relative to the heading target."""
    angle = math.radians(item.param1)
    if item.param4 != 0.0:
        angle = yaw_target_rad + (-angle if item.param3 < 0.0 else angle)
    rate = math.radians(item.param2) if item.param2 > 0.0 else default_rate_rads
    return ConditionYaw(item, wrap_pi(angle), min(rate, default_rate_rads))


def _home_here(item: MissionItem) -> bool:
    """DO_SET_HOME at the current position: param1 1, or no location given (Sub::do_set_home)."""
    return item.param1 == 1.0 or (item.x == 0 and item.y == 0 and item.z == 0.0)


def start_do(item: MissionItem, ctx: StartContext, yaw_target_rad: float,
             default_yaw_rate_rads: float) -> tuple[DoTask, Effect] | Skipped:
    """The task of a do or condition item and the effect to apply now, or why the item is skipped."""
    cmd = item.command
    if cmd == MissionCmd.CONDITION_DELAY:
        return ConditionDelay(item), None
    if cmd == MissionCmd.CONDITION_DISTANCE:
        return ConditionDistance(item), None
    if cmd == MissionCmd.CONDITION_YAW:
        return condition_yaw(item, yaw_target_rad, default_yaw_rate_rads), None
    if cmd == MissionCmd.DO_CHANGE_SPEED:
        # Sub::do_change_speed: only a positive speed changes anything
        effect = SetSpeed(item.param2) if item.param2 > 0.0 else None
        return Immediate(item), effect
    if cmd == MissionCmd.DO_SET_HOME:
        if _home_here(item):
            point: Vec3 | Skipped = ctx.carrot_m
        else:
            point = _point(item, ctx)
        if isinstance(point, Skipped):
            return point
        return Immediate(item), SetHome((point[0], point[1], 0.0))
    return Immediate(item, f"Skipping invalid cmd #{cmd}"), None


def check_runnable(item: MissionItem, origin: GlobalOrigin | None, limits: TargetLimits) -> str | None:
    """None if AUTO could start the item as it stands, else why not (for the AUTO refusal)."""
    cmd = item.command
    if cmd not in RUNNABLE:
        return f"Skipping invalid cmd #{cmd}"
    if cmd == MissionCmd.NAV_DELAY and item.param1 < 0.0:
        return "NAV_DELAY at a UTC time unsupported: give param1 s"
    if cmd in LOCATION_COMMANDS and not (cmd == MissionCmd.DO_SET_HOME and _home_here(item)):
        p = nav_point(item, origin, limits)
        if isinstance(p, Skipped):
            return p.reason
    return None

