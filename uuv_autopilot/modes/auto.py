"""AUTO: fly the stored mission (ArduSub's AUTO, mode 3) through the same reference models and law as GUIDED.

The mode moves a target point (the carrot, :mod:`uuv_autopilot.mission.legs`)
along each leg at WPNAV_SPEED (horizontal) and WPNAV_SPEED_UP / _DN
(vertical) with WPNAV_ACCEL / _ACCEL_Z, and hands it to the controller as
GUIDED hands a planned trajectory: the carrot's position, velocity and
acceleration are consistent and within the WPNAV limits, so the position
reference takes it as given (``follow_position``, as AC_WPNav's target is the
position controller's) instead of filtering it again: a second filter whose
speed limit is the carrot's own speed could never close the lag it built up
while the carrot accelerated (1.1 m at 0.54 m/s), so a waypoint's hold would
be spent still approaching it. A carrot the reference is far from (a jump)
is filtered until caught up (gnc.reference_position). The heading target
along the path, which turns at a corner at once, is filtered as GUIDED's;
a CONDITION_YAW turn is planned here, rest to rest within UUV_REF_ATT_ACC at
its rate, and followed as given too (a filtered turn whose rate stops dead
at the heading overshoots it: 18 degrees at 15 deg/s). What each command
does and when it is done is :mod:`uuv_autopilot.mission.tasks`; the order of
the commands (DO_JUMP included) is :mod:`uuv_autopilot.mission.sequence`. As
AP_Mission runs them:

- a navigation slot and a do slot. When a navigation command is done, the
  search for the next one starts the first do or condition command met on the
  way (the rest wait), so the commands between two navigation commands run
  while the second one runs; each next do command starts once the previous
  one is done, and those left when the navigation command ends are dropped;
- a navigation item AUTO cannot start is skipped with a STATUSTEXT saying why
  ("BAD NAV ALT", "Skipping invalid cmd #22", ...), a do item it does not
  know when it would be done;
- every item done is an :class:`ItemReached` (MISSION_ITEM_REACHED), every
  navigation item started a :class:`CurrentItem` (MISSION_CURRENT);
- after the last item the vehicle holds at its stopping point, heading held,
  and says so (ArduSub's auto loiter at the end of a mission).

The vehicle yaws along the path (the tangent of the leg; it keeps its heading
on vertical legs and while holding) unless CONDITION_YAW has set a heading,
which then holds until the next navigation command starts; the turn starts
from where the vehicle points (ArduSub turns from its attitude target, which
never jumps; the path heading here does). The pilot sticks
are ignored. The mode reads no clock: time advances by ModeInput.dt_s.

Symbols
=======
=========  ==============================================  ======  =========
symbol     meaning                                         unit    frame
=========  ==============================================  ======  =========
x_t, v_t   carrot position, velocity (a_t acceleration)    m, m/s  NED
psi_t      heading target, r_t its rate                    rad     NED
=========  ==============================================  ======  =========
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from protocols.ardusub import Mode, Severity
from protocols.mission import MissionCmd, MissionState, is_nav_command
from uuv_autopilot.gnc.attitude import from_euler, rotate
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.mission.items import Mission, MissionItem, Skipped, nav_point
from uuv_autopilot.mission.legs import HoldLeg, Leg, PathLimits, Vec3
from uuv_autopilot.mission.sequence import MAX_JUMPS_PER_SEARCH, Sequencer
from uuv_autopilot.mission.tasks import (
    AutoSettings,
    ConditionYaw,
    DoTask,
    Immediate,
    NavTask,
    Neighbours,
    SetHome,
    SetSpeed,
    Situation,
    StartContext,
    WaypointTask,
    check_runnable,
    command_name,
    start_do,
    start_nav,
)
from uuv_autopilot.modes.base import (
    FlightMode,
    ModeCommand,
    ModeInput,
    ModeSettings,
    Pose,
    Refusal,
    TargetPose,
    heading,
    ned_yaw_rate_in_target_frame,
)
from uuv_autopilot.targets import TargetLimits, wrap_pi

FIRST_ITEM = 1  # seq 0 is home
NO_NEIGHBOURS = Neighbours(None, None)


@dataclass(frozen=True)
class MissionPlan:
    """Everything AUTO flies from: the mission, the global origin, the target limits, home, the settings.

    start_seq: the item to start from (MISSION_SET_CURRENT, or where an earlier AUTO left off).
    """

    mission: Mission
    origin: GlobalOrigin | None
    limits: TargetLimits
    home_ned_m: Vec3 = (0.0, 0.0, 0.0)
    settings: AutoSettings = field(default_factory=AutoSettings)
    start_seq: int = FIRST_ITEM


@dataclass(frozen=True)
class ItemReached:
    seq: int


@dataclass(frozen=True)
class CurrentItem:
    seq: int


@dataclass(frozen=True)
class MissionText:
    severity: Severity
    text: str


@dataclass(frozen=True)
class HomeSet:
    home_ned_m: Vec3


@dataclass(frozen=True)
class MissionFinished:
    last_seq: int


AutoEvent = ItemReached | CurrentItem | MissionText | HomeSet | MissionFinished


def auto_refusal(plan: MissionPlan | None) -> Refusal | None:
    """Why AUTO cannot fly this plan (no mission, or no item it could start), None if it can."""
    if plan is None or not plan.mission.present:
        return Refusal("AUTO: no mission: upload one first")
    first: tuple[int, str] | None = None
    for item in plan.mission.items[FIRST_ITEM:]:
        if item.command == MissionCmd.DO_JUMP:
            continue
        why = check_runnable(item, plan.origin, plan.limits)
        if why is None:
            return None
        first = first or (item.seq, why)
    if first is None:
        return Refusal("AUTO: the mission holds only DO_JUMPs")
    return Refusal(f"AUTO: no valid item; #{first[0]}: {first[1]}")


class AutoMode(FlightMode):
    number = Mode.AUTO

    def __init__(self, settings: ModeSettings, plan: MissionPlan) -> None:
        super().__init__(settings)
        self.plan = plan
        self._sequencer = Sequencer(plan.mission.items)
        self._events: list[AutoEvent] = []
        self._state = MissionState.NOT_STARTED
        self._speed_h_ms = settings.horizontal_speed_ms
        self.home_ned_m = tuple(plan.home_ned_m)
        start = plan.start_seq
        self._current = start if FIRST_ITEM <= start < plan.mission.count else FIRST_ITEM

    # ------------------------------------------------------------------ the loop's interface

    @property
    def state(self) -> MissionState:
        """MISSION_CURRENT.mission_state."""
        return self._state

    @property
    def current_seq(self) -> int:
        """MISSION_CURRENT.seq: the navigation item running (the last one once the mission is complete)."""
        return self._current

    def take_events(self) -> tuple[AutoEvent, ...]:
        """The events since the last call, oldest first."""
        events, self._events = tuple(self._events), []
        return events

    def enter(self, pose: Pose) -> None:
        self._leg: Leg = HoldLeg(tuple(pose.position_ned_m), self._path())
        self._pose = pose  # measured, as of the last update
        self._heading = heading(pose.q)
        self._yaw_t = self._heading
        self._yaw_rate = self._yaw_accel = 0.0
        self._yaw_override: ConditionYaw | None = None
        self._nav: NavTask | None = None
        self._do: DoTask | None = None
        self._last_do_seq: int | None = None
        self._do_all_done = False
        self._previous_leg_start: Vec3 | None = None
        start = self._current
        self._state = MissionState.ACTIVE
        if start == FIRST_ITEM:
            self._sequencer.reset_jumps()
        if not self._advance_nav(start):
            self._finish()

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT while flying: start seq now (0 restarts at the first item); False if out of range."""
        count = len(self._sequencer.items)
        if not 0 <= seq < count or count <= FIRST_ITEM:
            return False
        if self._state is MissionState.NOT_STARTED:
            self._current = max(FIRST_ITEM, seq)  # enter() starts there
            return True
        if seq == 0 or self._state is MissionState.COMPLETE:
            self._sequencer.reset_jumps()
        self._state = MissionState.ACTIVE
        self._nav = None
        if not self._advance_nav(max(FIRST_ITEM, seq)):
            self._finish()
        return True

    def replace_mission(self, mission: Mission) -> None:
        """A new mission uploaded while flying: the running command goes on, the next ones come from it."""
        self.plan = MissionPlan(mission, self.plan.origin, self.plan.limits, self.home_ned_m, self.plan.settings)
        self._sequencer = Sequencer(mission.items)

    def update(self, inputs: ModeInput) -> ModeCommand:
        dt = inputs.dt_s
        carrot = self._leg.carrot()
        self._steer_yaw(carrot.heading_rad, carrot.heading_rate_rads, dt)
        q_t = from_euler(0.0, 0.0, self._yaw_t)
        # follow (module docstring): the carrot always, the heading while CONDITION_YAW slews it within limits
        target = TargetPose(carrot.position_m, q_t, carrot.velocity_ms, carrot.accel_mss,
                            ned_yaw_rate_in_target_frame(q_t, self._yaw_rate),
                            ned_yaw_rate_in_target_frame(q_t, self._yaw_accel), follow_position=True,
                            follow_attitude=self._yaw_override is not None)
        command = ModeCommand(target.setpoint())
        self._leg.advance(dt)
        if self._state is MissionState.ACTIVE:
            pose = self._pose = inputs.pose
            self._heading = heading(pose.q)
            self._run(Situation(tuple(pose.position_ned_m), self._heading, dt))
            if self._nav is not None:
                # a task may move on to its next leg (to the circle, then round it; to the point, then up)
                self._leg = self._nav.leg
        return command

    # ------------------------------------------------------------------ mission logic

    def _say(self, severity: Severity, text: str) -> None:
        self._events.append(MissionText(severity, text))

    def _path(self) -> PathLimits:
        a = self.plan.settings
        return PathLimits(self._speed_h_ms, self.settings.surface_speed_ms, a.speed_down_ms, a.accel_mss,
                          a.accel_z_mss)

    def _start_context(self) -> StartContext:
        return StartContext(
            carrot_m=self._leg.carrot().position_m,
            carrot_speed_ms=self._leg.speed_ms,
            origin=self.plan.origin,
            limits=self.plan.limits,
            home_m=self.home_ned_m,
            surface_depth_m=self.settings.surface_depth_m,
            path=self._path(),
            settings=self.plan.settings,
        )

    def _next_nav(self, after_seq: int) -> MissionItem | None:
        """The next navigation item after after_seq, jumps followed but not counted (AP_Mission::get_next_nav_cmd)."""
        index = after_seq + 1
        while True:
            item = self._sequencer.next_command(index, count_jumps=False)
            if item is None or is_nav_command(item.command):
                return item
            index = item.seq + 1

    def _neighbours(self, item: MissionItem, ctx: StartContext) -> Neighbours:
        if item.param1 > 0.0 or item.param2 > 0.0:
            return Neighbours(self._previous_leg_start, None)
        nxt = self._next_nav(item.seq)
        if nxt is None or nxt.command not in (MissionCmd.NAV_WAYPOINT, MissionCmd.NAV_SPLINE_WAYPOINT):
            return Neighbours(self._previous_leg_start, None)
        p = nav_point(nxt, ctx.origin, ctx.limits)
        here = nav_point(item, ctx.origin, ctx.limits)
        if isinstance(p, Skipped) or isinstance(here, Skipped):
            return Neighbours(self._previous_leg_start, None)
        # the next point's missing coordinates default to this point's (Sub::do_spline_wp)
        return Neighbours(self._previous_leg_start, p.resolved(here.resolved(ctx.carrot_m)),
                          nxt.command == MissionCmd.NAV_SPLINE_WAYPOINT)

    def _advance_nav(self, start: int) -> bool:
        """Start the next navigation item at or after start, and the first do item on the way; False at the end."""
        self._do, self._last_do_seq, self._do_all_done = None, None, False
        self._yaw_override = None
        index = start
        budget = MAX_JUMPS_PER_SEARCH * (len(self._sequencer.items) + 1)  # a jump loop over skipped items ends
        while budget > 0:
            budget -= 1
            item = self._sequencer.next_command(index, count_jumps=True)
            if item is None:
                return False
            index = item.seq + 1
            if not is_nav_command(item.command):
                if self._do is None:
                    self._start_do(item)
                continue
            self._say(Severity.INFO, f"Mission: {item.seq} {command_name(item.command)}")
            ctx = self._start_context()
            around = self._neighbours(item, ctx) if item.command == MissionCmd.NAV_SPLINE_WAYPOINT else NO_NEIGHBOURS
            started = start_nav(item, ctx, around)
            if isinstance(started, Skipped):
                self._say(Severity.WARNING, started.reason)
                continue
            self._previous_leg_start = ctx.carrot_m
            self._nav, self._leg, self._current = started, started.leg, item.seq
            self._events.append(CurrentItem(item.seq))
            if self._do is None:
                self._do_all_done = True
            return True
        self._say(Severity.WARNING, "Mission: DO_JUMP loop over skipped items, ended")
        return False

    def _start_do(self, item: MissionItem) -> None:
        self._say(Severity.INFO, f"Mission: {item.seq} {command_name(item.command)}")
        started = start_do(item, self._start_context(), self._yaw_t, self.settings.yaw_rate_rads)
        self._last_do_seq = item.seq
        if isinstance(started, Skipped):
            self._say(Severity.WARNING, started.reason)
            return
        task, effect = started
        self._do = task
        if isinstance(task, ConditionYaw):
            # the slew starts at rest from where the vehicle points (ArduSub: from its attitude target, which
            # never jumps), not from a path heading it may not have turned to yet
            self._yaw_override = task
            self._yaw_t, self._yaw_rate, self._yaw_accel = self._heading, 0.0, 0.0
        if isinstance(effect, SetSpeed):
            self._speed_h_ms = effect.speed_ms
            if self._nav is not None:
                self._nav.replan(self._path())
        elif isinstance(effect, SetHome):
            self.home_ned_m = effect.home_m
            self._events.append(HomeSet(effect.home_m))

    def _advance_do(self) -> None:
        if self._do_all_done or self._last_do_seq is None:
            self._do_all_done = True
            return
        item = self._sequencer.next_command(self._last_do_seq + 1, count_jumps=False)
        if item is None or is_nav_command(item.command):
            self._do_all_done = True
            return
        self._start_do(item)

    def _reached(self, seq: int, say_reached: bool) -> None:
        self._events.append(ItemReached(seq))
        if say_reached:
            self._say(Severity.INFO, f"Reached command #{seq}")

    def _run(self, s: Situation) -> None:
        nav = self._nav
        if nav is not None and nav.update(s):
            self._reached(nav.seq, isinstance(nav, WaypointTask))
            if not self._advance_nav(nav.seq + 1):
                self._finish()
                return
        if self._do is None:
            self._advance_do()
        elif self._do.update(s, self._nav):
            if isinstance(self._do, Immediate) and self._do.skip_text:
                self._say(Severity.WARNING, self._do.skip_text)
            self._reached(self._do.seq, False)
            self._do = None

    def _finish(self) -> None:
        """End of the mission: hold at the vehicle's stopping point, heading held (ArduSub's auto_loiter_start).

        Where the vehicle stops, not where the carrot is: after NAV_LAND the carrot is at SURFACE_DEPTH, which
        a vehicle heavier than water reaches only partly out of it, and holding that target wound the
        disturbance estimate up (the vertical force grew by 0.75 N every second of the hold).
        """
        self._leg = HoldLeg(self._stopping_point(), self._path())
        self._nav, self._do, self._yaw_override = None, None, None
        self._state = MissionState.COMPLETE
        self._say(Severity.INFO, "Mission complete, holding position")
        self._events.append(MissionFinished(self._current))

    def _stopping_point(self) -> Vec3:
        """Where the vehicle stops braking at WPNAV_ACCEL / _ACCEL_Z from its velocity, not above SURFACE_DEPTH."""
        p, v = self._pose.position_ned_m, rotate(self._pose.q, self._pose.nu[0:3])
        a = (self.plan.settings.accel_mss, self.plan.settings.accel_mss, self.plan.settings.accel_z_mss)
        n, e, d = (p[i] + v[i] * abs(v[i]) / (2.0 * a[i]) for i in range(3))
        return (n, e, max(d, self.settings.surface_depth_m))

    def _steer_yaw(self, path_heading: float | None, path_rate: float, dt_s: float) -> None:
        """psi_t toward CONDITION_YAW's heading, else along the path, else held."""
        if self._yaw_override is not None:
            self._slew(self._yaw_override.heading_rad, self._yaw_override.rate_rads, dt_s)
            return
        self._yaw_accel = 0.0
        if self._nav is not None and path_heading is not None:
            self._yaw_t, self._yaw_rate = path_heading, path_rate
        else:
            self._yaw_rate = 0.0

    def _slew(self, target_rad: float, rate_rads: float, dt_s: float) -> None:
        """One step of a turn to target_rad at rate_rads that starts and stops at the acceleration limit a.

        With e the angle left and v the rate toward the target, the next rate v' is the largest (up to
        rate_rads, within a dt_s of v) that keeps the state on or inside the braking parabola after the step,
        v'^2 <= 2 a (e - (v + v') dt_s / 2); psi_t moves by the mean of the two rates, so it arrives at rest
        without passing the target. The rate and its change are the fed-forward omega_t and omega_t_dot of a
        trajectory followed as given.
        """
        a, dt = self.settings.yaw_accel_rads2, dt_s
        error = wrap_pi(target_rad - self._yaw_t)
        toward = 1.0 if error >= 0.0 else -1.0
        e, v = abs(error), toward * self._yaw_rate
        room = (-a * dt + math.sqrt(max(0.0, a * a * dt * dt + 8.0 * a * e - 4.0 * a * dt * v))) / 2.0
        v_next = v + max(-a * dt, min(a * dt, max(0.0, min(rate_rads, room)) - v))
        step = 0.5 * (v + v_next) * dt
        if e <= step or (e <= 0.5 * a * dt * dt and abs(v_next) <= a * dt):
            self._yaw_t, self._yaw_rate, self._yaw_accel = target_rad, 0.0, 0.0
            return
        self._yaw_t = wrap_pi(self._yaw_t + toward * step)
        self._yaw_rate, self._yaw_accel = toward * v_next, toward * (v_next - v) / dt
