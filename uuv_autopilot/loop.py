"""The autopilot's main loop: a scheduler table (as ArduSub's) over the links, modes and the GNC pipeline.

One :class:`Autopilot` owns the state of the process: armed, the mode, the
controller state, the last sim-link state and the link-health times. Its
:meth:`Autopilot.iterate` runs one pass of :data:`the task table
<Autopilot.tasks>`:

==================  ===========  =========  ===============================================
task                rate         budget us  what
==================  ===========  =========  ===============================================
sim_link_input      control      500        newest ODOMETRY (real time; lockstep: the tick's), readings queued
navigation          control      1000       the state flown: the estimate (readings fed to it first) or the truth
mavlink_input       every pass   1000       GCS messages: commands, targets, missions, params, sticks
mission             every pass   300        upload re-requests and timeouts, AUTO's events, MISSION_CURRENT
failsafe            every pass   100        failsafe decisions (failsafe.py), applied
mode_reference      control      200        the mode's setpoint, free axes follow the state
controller          control      1500       reference models + law + adaptation + allocation
send_thrust         control      300        one RawCommand (zeros when not controlling)
shadow_navigation   control      1000       flying the truth: the readings fed to the estimator now
can_poll            every pass   500        ESC Status / NodeStatus, own NodeStatus
controller_log      control      200        one row of the controller log
nav_log             control      200        one row of the navigation log (estimate beside truth)
telemetry           50 Hz        2000       streams due on each link, PARAM_VALUE lists
param_flush         1 Hz         20000      write changed parameters (atomic)
status_line         1 Hz         300        one machine-readable status line (stderr)
==================  ===========  =========  ===============================================

The control tasks of one tick hand each other a frozen :class:`Tick`: the
navigation task starts it with the pose of the tick (the estimate or the
truth, ``uuv_autopilot.estimation``; the truth is kept beside it for the
navigation log and the comparison), the mode adds its
command, the controller its output and the reference it tracked; the
thrust, the log and (until the next tick) the telemetry read it. What is
reported is built from one frozen :class:`~uuv_autopilot.status.AutopilotSnapshot`
per pass (uuv_autopilot.status); the parameters are read through one typed
:class:`~uuv_autopilot.settings.AutopilotSettings`, rebuilt on a change.

A pass is a control tick (all tasks) or, in lockstep while no ODOMETRY comes,
an idle pass every IDLE_WAKE_S (the non-control tasks): the ground station,
the CAN bus and the failsafes are served even when the plant is gone. The bus
is read after the RawCommand went out, not before: ESC health one pass old is
as good for the failsafes and the allocation, and reading some eight frames
(the ESCs' Status and our own echo) no longer delays the answer to the plant.
For the same reason the estimator in the shadow (``--state truth``) takes its
readings after the RawCommand: nothing before it reads the filter, and its
work (a third of a tick) overlaps the plant's physics instead of preceding it.

Clocks. Real time (:class:`~uuv_autopilot.clock.WallClock`): a tick every
control period on absolute deadlines, the newest state taken, a RawCommand
every period. Lockstep (:class:`~uuv_autopilot.clock.LockstepClock`): each
ODOMETRY is one tick at its time_usec and is answered by exactly one
RawCommand; the controller's dt is the sim-link period (rebuilt when the
period changes); a changed reset_counter or time going backwards is a plant
restart: announced, disarmed, references re-held at the new pose. Link
health (state freshness, ESCs, GCS heartbeats, pilot input, target stream)
is judged on the wall clock in both, since the plant, pilots and ground
stations live in wall time.

Vehicle time (``vehicle_time_s``, the time_boot_ms of telemetry): the wall
clock since boot in real time; in lockstep the simulation time the plant
advanced, plus the wall time while it is silent (its state stale, beyond
UUV_SIM_TIMEOUT after the last tick), so a ground station sees the simulated
vehicle's time (as ArduPilot SITL reports it), and that time never stops or
runs backwards. The idle passes between the ticks of a plant that merely
paces itself (``--speed``) add nothing: a ground station that schedules on
vehicle time stays on the plant's clock. The streams themselves stay on the
wall clock, so a lockstep run faster than real time does not flood a ground
station.

Control on fresh state only: while the state is stale or the vehicle is
disarmed no control runs and the RawCommand is all zeros.

Health for launchers: SYS_STATUS onboard_control_sensors_health has the AHRS
bit (and the gyro, accelerometer, pressure bits) set while the sim-link state
is fresh and MOTOR_OUTPUTS while every ESC is alive; both set = ready to arm.
The same is in the status line: ``healthy=1``.

Errors. Only :meth:`Autopilot.iterate` catches broadly: an exception in a
task is logged and counted; in a control task it also zeroes the thrust and
disarms (fail safe).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from protocols.ardusub import (
    MAV_TYPE_GCS,
    STATE_TEXT_MESSAGE,
    TARGET_REFUSED,
    FsGcsAction,
    Mode,
    MsgId,
    Result,
    Severity,
)
from protocols.sensor_samples import DvlSample, GpsSample, ImuSample, MagSample, PressureSample
from protocols.simlink import SimState, time_usec_from_s
from uuv_autopilot import status as st
from uuv_autopilot import telemetry as tm
from uuv_autopilot.clock import LockstepClock, LockstepEvent, WallClock
from uuv_autopilot.commands import (
    ArmAction,
    ArmingInputs,
    CommandContext,
    CommandOutcome,
    DisarmAction,
    GetIntervalAction,
    IntervalAction,
    MissionCurrentAction,
    MissionStartAction,
    ModeAction,
    RepositionAction,
    SendMessageAction,
    SetHomeAction,
    handle_command,
    handle_set_mode,
)
from uuv_autopilot.estimation import StateEstimation, StateSource
from uuv_autopilot.failsafe import EkfVariances, FailsafeDecision, FailsafeInputs, FailsafeMonitor
from uuv_autopilot.gnc.controller import ControllerOutput, ControllerState
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.interfaces import ControllerLog, GcsLinks, IntervalScheduler, NavigationLog, SimLink, ThrusterBus
from uuv_autopilot.mavlink_messages import (
    CommandInt,
    CommandLong,
    Heartbeat,
    Inbound,
    ManualControl,
    SetAttitudeTarget,
    SetGpsGlobalOrigin,
    SetMode,
    SetPositionTargetGlobalInt,
    SetPositionTargetLocalNed,
    Source,
)
from uuv_autopilot.mission import messages as mission_messages
from uuv_autopilot.mission.encode import encode as encode_mission_message
from uuv_autopilot.mission.encode import encode_mission_item_reached
from uuv_autopilot.mission.protocol import CurrentOut, MissionOutcome
from uuv_autopilot.mission.store import MissionStore
from uuv_autopilot.missions import MissionService
from uuv_autopilot.modes import (
    FlightMode,
    GuidedMode,
    ManualMode,
    ModeCommand,
    ModeInput,
    PilotInput,
    Pose,
    create_mode,
    follow_measurement,
)
from uuv_autopilot.modes.auto import AutoMode, HomeSet, ItemReached, MissionText
from uuv_autopilot.params import ParamStore
from uuv_autopilot.sensor_telemetry import SensorReadings
from uuv_autopilot.settings import AutopilotSettings, VehicleContext, autopilot_settings, build_controller
from uuv_autopilot.targets import Rejected, attitude_target, global_position_target, local_position_target

log = logging.getLogger("uuv-autopilot")

CONTROL = "control"  # a task of the control tick
EVERY_PASS = "every pass"  # control ticks and idle passes
IDLE_WAKE_S = 0.01  # lockstep: longest wait for ODOMETRY before an idle pass
TELEMETRY_HZ = 50.0
TEXT_RATE_LIMIT_S = 2.0  # a refusal text repeated more often than this is said once (Autopilot.text)
OVERRUN_REPORT_PERIOD_S = 10.0  # overruns are logged at most this often
HOME_NED_M = (0.0, 0.0, 0.0)  # home starts at the origin of the local frame (DO_SET_HOME moves it)
AUTOPILOT_UID_BASE = 0x5555_0000  # AUTOPILOT_VERSION.uid = base + SYSID_THISMAV


@dataclass(frozen=True)
class Task:
    """One row of the scheduler table: when it runs, its time budget, what it does."""

    name: str
    rate: str | float  # CONTROL, EVERY_PASS or a rate in Hz (wall clock)
    budget_us: int
    run: Callable[[], None]


@dataclass
class TaskStats:
    runs: int = 0
    over_budget: int = 0
    errors: int = 0
    worst_us: float = 0.0
    total_us: float = 0.0

    @property
    def mean_us(self) -> float:
        return self.total_us / self.runs if self.runs else 0.0


@dataclass(frozen=True)
class Tick:
    """What the control tasks of one tick hand each other (module docstring); IDLE while not controlling."""

    pose: Pose | None = None  # the fresh state of this tick, None when there is none
    command: ModeCommand | None = None  # the mode's answer: control runs when there is one
    output: ControllerOutput | None = None
    reference: ControllerState | None = None  # the reference the output tracked
    repeat: bool = False  # lockstep: the plant re-sent the last time; answered with the last RawCommand


IDLE = Tick()


class Autopilot:
    """The process state and the scheduler table (module docstring).

    The links are what uuv_autopilot.interfaces describes (the real ones come from
    uuv_autopilot.main); wall: monotonic seconds, unix: time.time, perf: time.perf_counter.
    """

    def __init__(
        self,
        *,
        vehicle: VehicleContext,
        params: ParamStore,
        gcs: GcsLinks,
        sim: SimLink,
        can: ThrusterBus,
        clock: WallClock | LockstepClock,
        rate_hz: float,
        wall: Callable[[], float] = time.monotonic,
        unix: Callable[[], float] = time.time,
        perf: Callable[[], float] = time.perf_counter,
        controller_log: ControllerLog | None = None,
        status_sink: Callable[[str], None] | None = None,
        missions: MissionService | None = None,
        origin: GlobalOrigin | None = None,
        state_source: StateSource = StateSource.TRUTH,
        nav_log: NavigationLog | None = None,
    ) -> None:
        self.vehicle_context = vehicle
        self.params = params
        self.gcs = gcs
        self.sim = sim
        self.can = can
        self.clock = clock
        self.lockstep = bool(clock.lockstep)
        self._wall = wall
        self._unix = unix
        self._perf = perf
        self.controller_log = controller_log
        self.nav_log = nav_log
        self.status_sink = status_sink
        self.boot_wall_s = wall()

        thrusters = vehicle.vehicle.thrusters
        self.esc_count = max(t.esc_index for t in thrusters) + 1
        self._thruster_of_esc = {t.esc_index: i for i, t in enumerate(thrusters)}
        self._all_alive = (True,) * self.esc_count
        self.dt_s = 1.0 / float(rate_hz)

        snap = params.snapshot()
        self.settings: AutopilotSettings = autopilot_settings(snap, vehicle)
        self.params_problem: str | None = None
        self.controller = build_controller(snap, vehicle, self.dt_s)
        self.cstate: ControllerState = self.controller.initial_state(position_m=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0))
        self.failsafes = FailsafeMonitor(self.settings.failsafe)
        self._params_changed = False
        params.add_listener(self._on_param)

        self.armed = False
        self.mode: FlightMode = ManualMode(self.settings.modes)
        self._mode_entered = False  # mode.enter(pose) ran since the mode was made (or the vehicle re-armed)
        self._restart_references = False  # arming kept a GUIDED target: re-hold the references at the next tick
        self.mode_entered_wall_s = self.boot_wall_s
        self.armed_wall_s: float | None = None

        self.estimation = StateEstimation(vehicle.vehicle, state_source)
        self.truth: SimState | None = None  # the last ODOMETRY: the plant's ground truth
        self.truth_wall_s: float | None = None
        self.state: SimState | None = None  # what the controller flies on: the estimate or the truth
        self.state_wall_s: float | None = None  # when it was last fresh
        self._tick_state: SimState | None = None
        self.tick = IDLE
        self.pilot = PilotInput()
        self.pilot_wall_s: float | None = None
        self.gcs_heartbeat_wall_s: float | None = None
        self.target_wall_s: float | None = None
        self.origin: GlobalOrigin | None = origin  # the local frame's origin (EKF origin), home at start
        self.home_ned_m = HOME_NED_M
        self.missions = missions if missions is not None else MissionService(MissionStore())
        self._mission_current_sent: CurrentOut | None = None
        self.decision: FailsafeDecision | None = None
        self.disarm_reason: tuple[float, str] | None = None  # (vehicle time, why) of the last disarm
        self.failed: frozenset[int] = frozenset()
        self.rawcommands_sent = 0
        self.errors = 0
        self._text_times: dict[str, float] = {}
        self._next_due: dict[str, float] = {}
        self.vehicle_time_s = 0.0
        self._pass_wall_s = self.boot_wall_s
        self._tick_wall_s = self.boot_wall_s  # wall time of the last control tick
        self.stop_requested = False
        self._reported_overruns = 0
        self._overrun_report_s = -math.inf

        self.tasks: tuple[Task, ...] = (
            #    task               rate          budget_us  what
            Task("sim_link_input", CONTROL, 500, self._sim_link_input),  # real time: decodes the readings too
            Task("navigation", CONTROL, 1000, self._navigation),
            Task("mavlink_input", EVERY_PASS, 1000, self._mavlink_input),
            Task("mission", EVERY_PASS, 300, self._mission),
            Task("failsafe", EVERY_PASS, 100, self._failsafe),
            Task("mode_reference", CONTROL, 200, self._mode_reference),
            Task("controller", CONTROL, 1500, self._control),
            Task("send_thrust", CONTROL, 300, self._send_thrust),
            Task("shadow_navigation", CONTROL, 1000, self._shadow_navigation),
            Task("can_poll", EVERY_PASS, 500, self._can_poll),
            Task("controller_log", CONTROL, 200, self._log_row),
            Task("nav_log", CONTROL, 200, self._nav_log_row),
            Task("telemetry", TELEMETRY_HZ, 2000, self._telemetry),
            Task("param_flush", 1.0, 20000, self._param_flush),
            Task("status_line", 1.0, 300, self._status_line),
        )
        self.task_stats = {t.name: TaskStats() for t in self.tasks}
        # inbound messages and what handles them
        self._handlers: dict[type, Callable[[Inbound, float], None]] = {
            Heartbeat: self._on_heartbeat,
            ManualControl: self._on_manual_control,
            CommandLong: self._on_command,
            CommandInt: self._on_command,
            SetMode: self._on_set_mode,
            SetPositionTargetLocalNed: self._on_target,
            SetPositionTargetGlobalInt: self._on_target,
            SetAttitudeTarget: self._on_target,
            SetGpsGlobalOrigin: self._on_origin,
        }
        for mission_type in (mission_messages.MissionCount, mission_messages.MissionRequestList,
                             mission_messages.MissionRequest, mission_messages.MissionItemIn,
                             mission_messages.MissionAckIn, mission_messages.MissionClearAll,
                             mission_messages.MissionSetCurrent, mission_messages.MissionWritePartialList):
            self._handlers[mission_type] = self._on_mission

    # ------------------------------------------------------------------ the loop

    def iterate(self) -> None:
        """One pass: wait for the next tick (or idle wake), run what is due."""
        if isinstance(self.clock, LockstepClock):
            if not self.sim.wait(IDLE_WAKE_S):
                self._pass(control=False)
                return
            items = self.sim.receive()
            ticked = False
            for item in items:
                if isinstance(item, SimState):
                    self._tick_state = item
                    self._pass(control=True)
                    ticked = True
                else:  # a reading: the estimator takes it at the tick of the ODOMETRY that follows it
                    self.estimation.add(item)
            if not ticked:
                self._pass(control=False)
        else:
            self.clock.wait_next()
            self._pass(control=True)

    def run(self) -> None:
        """Iterate until stop_requested, then shut down cleanly."""
        try:
            while not self.stop_requested:
                self.iterate()
        finally:
            self.shutdown()

    def _pass(self, *, control: bool) -> None:
        t_start = self._perf()
        now_wall = self._wall()
        if not self.lockstep:
            self.vehicle_time_s = now_wall - self.boot_wall_s
        elif not control:
            # the plant silent (stale) since silent_s: vehicle time follows the wall, so ground stations see it move
            silent_s = self._tick_wall_s + self.settings.failsafe.state_timeout_s
            if now_wall > silent_s:
                self.vehicle_time_s += now_wall - max(self._pass_wall_s, silent_s)
        else:
            self._tick_wall_s = now_wall
        self._pass_wall_s = now_wall
        for task in self.tasks:
            if task.rate == CONTROL:
                if not control:
                    continue
            elif task.rate != EVERY_PASS:
                due = self._next_due.get(task.name, now_wall)
                if now_wall < due:
                    continue
                period = 1.0 / float(task.rate)
                nxt = due + period
                self._next_due[task.name] = nxt if nxt > now_wall else now_wall + period
            self._run_task(task)
        if control:
            self.clock.work_done(self._perf() - t_start)

    def _run_task(self, task: Task) -> None:
        stats = self.task_stats[task.name]
        t0 = self._perf()
        try:
            task.run()
        except Exception as ex:  # the one broad catch: log, count, fail safe
            stats.errors += 1
            self.errors += 1
            log.exception("task %s failed", task.name)
            if task.rate == CONTROL:
                self._fail_safe(f"{task.name} failed: {type(ex).__name__}")
        us = (self._perf() - t0) * 1e6
        stats.runs += 1
        stats.total_us += us
        if us > task.budget_us:
            stats.over_budget += 1
        if us > stats.worst_us:
            stats.worst_us = us

    def _fail_safe(self, why: str) -> None:
        self.tick = IDLE
        if self.armed:
            self._disarm(f"Error: {why}, disarmed")
        if self.task_stats["send_thrust"].runs and any(self.can.last_values):
            try:
                self._send_zero()
            except Exception:  # the bus itself may be what failed
                log.exception("could not send zero thrust")

    def task_report(self) -> str:
        """One line per task: runs, mean and worst time, budget overruns, errors."""
        rows = []
        for t in self.tasks:
            stats = self.task_stats[t.name]
            rows.append(
                f"{t.name:<15} runs={stats.runs} mean_us={stats.mean_us:.0f} worst_us={stats.worst_us:.0f} "
                f"budget_us={t.budget_us} over_budget={stats.over_budget} errors={stats.errors}"
            )
        return "\n".join(rows)

    def shutdown(self) -> None:
        """Zero thrust, MODE_OFFLINE on the bus, close the controller log, write the parameters."""
        log.info("task table:\n%s", self.task_report())
        now = self._wall()
        try:
            self.can.send_zero(now)
        except Exception:
            log.exception("could not send zero thrust at shutdown")
        try:
            self.can.close(now)
        except Exception:
            log.exception("could not close the CAN link")
        if self.controller_log is not None:
            self.controller_log.close()
        if self.nav_log is not None:
            self.nav_log.close()
        try:
            self.params.flush()
        except Exception:
            log.exception("could not write the parameter file")

    # ------------------------------------------------------------------ helpers

    def state_fresh(self, now_wall: float) -> bool:
        return (
            self.state is not None
            and self.state_wall_s is not None
            and now_wall - self.state_wall_s <= self.settings.failsafe.state_timeout_s
        )

    def pose(self) -> Pose | None:
        # freshness at the start of this pass, so that every task of one pass sees the same answer: judged
        # at each call, the state could age out between the control task and the log task of one tick
        s = self.state
        if s is None or not self.state_fresh(self._pass_wall_s):
            return None
        return Pose(s.position_ned_m, s.q, s.velocity_body_ms + s.rates_body_rads)

    def text(self, severity: Severity, text: str, *, limit: bool = False) -> None:
        """Queue a STATUSTEXT for every link (and the log); limit: once per run of repeats closer than
        TEXT_RATE_LIMIT_S (a refusal is told once, not once per target of a stream)."""
        now = self._wall()
        if limit:
            # said once while it keeps coming (each repeat within the window extends it), again after a pause;
            # texts carry numbers (a refused target's value): keep only the ones still inside their window
            last = self._text_times.get(text)
            self._text_times = {t: s for t, s in self._text_times.items() if now - s < TEXT_RATE_LIMIT_S}
            self._text_times[text] = now
            if last is not None and now - last < TEXT_RATE_LIMIT_S:
                return
        log.log(logging.WARNING if severity <= Severity.WARNING else logging.INFO, "%s", text)
        self.gcs.statustext(severity, text)

    def _esc_alive(self, now: float) -> tuple[bool, ...]:
        lost = self.can.lost_escs(now)
        if not lost:
            return self._all_alive
        return tuple(i not in lost for i in range(self.esc_count))

    # ------------------------------------------------------------------ parameters

    def _on_param(self, name: str, value: object) -> None:
        self._params_changed = True

    def _apply_params(self) -> None:
        """Rebuild what depends on parameters (after a PARAM_SET), keeping theta^ when it still fits."""
        self._params_changed = False
        self.settings = autopilot_settings(self.params.snapshot(), self.vehicle_context)
        self.mode.settings = self.settings.modes
        self.failsafes.settings = self.settings.failsafe
        self._rebuild_controller(self.dt_s)

    def _rebuild_controller(self, dt_s: float) -> None:
        try:
            controller = build_controller(self.params.snapshot(), self.vehicle_context, dt_s)
        except ValueError as ex:
            self.params_problem = str(ex)
            self.text(Severity.ERROR, f"Params: {ex}")
            return
        self.params_problem = None
        self.cstate = controller.carry_over(self.controller, self.cstate)
        self.controller = controller
        self.dt_s = dt_s

    # ------------------------------------------------------------------ arming and modes

    def _arm(self) -> None:
        self.armed = True
        self.armed_wall_s = self._wall()
        if not self.settings.keep_adaptation:
            self.cstate = self.controller.reset_adaptation(self.cstate)
        if isinstance(self.mode, GuidedMode) and self._mode_entered and self.target_wall_s is not None:
            # a GUIDED target given while disarmed stands; the references start from the pose at arming
            self._restart_references = True
        else:
            self._mode_entered = False  # re-enter: hold the pose at arming (ArduSub relaxes while disarmed)
        self.text(Severity.INFO, f"Armed in {self.mode.name}")

    def _disarm(self, why: str) -> None:
        if not self.armed:
            return
        self.armed = False
        self.armed_wall_s = None
        self.tick = IDLE
        self.disarm_reason = (self.vehicle_time_s, why)
        self.text(Severity.CRITICAL if why != "Disarmed" else Severity.INFO, why)

    def _set_mode(self, mode: Mode) -> bool:
        plan = None
        if mode is Mode.AUTO:
            plan = self.missions.plan(self.origin, self.settings.limits, self.home_ned_m, self.settings.auto)
        made = create_mode(int(mode), self.settings.modes, plan)
        if not isinstance(made, FlightMode):
            self.text(Severity.WARNING, made.reason)
            return False
        if isinstance(self.mode, AutoMode):
            self.missions.left(self.mode)
        self.mode = made
        self._mode_entered = False
        self.mode_entered_wall_s = self._wall()
        self.target_wall_s = None
        self.text(Severity.INFO, f"Mode {made.name}")
        return True

    def _enter_mode(self) -> bool:
        """Enter the mode at the pose of this pass if it has not been; False without a fresh pose."""
        if self._mode_entered:
            return True
        pose = self.pose()
        if pose is None:
            return False
        self.mode.enter(pose)
        self.cstate = self.controller.hold(self.cstate, position_m=pose.position_ned_m, q=pose.q)
        self._mode_entered = True
        return True

    # ------------------------------------------------------------------ tasks: inputs

    def _sim_link_input(self) -> None:
        now = self._wall()
        previous, self.tick = self.tick, IDLE
        if isinstance(self.clock, LockstepClock):
            state = self._tick_state
            if state is None:  # iterate() sets it before every control pass
                return
            event = self.clock.observe(state.time_usec, state.reset_counter)
            self._take_truth(state, now, restarted=event is LockstepEvent.RESTART)
            period = self.clock.period_s
            if event is LockstepEvent.TICK:
                self.vehicle_time_s += period
                if abs(period - self.dt_s) > 1e-6:
                    log.info("lockstep: sim-link period %.6f s; controller dt follows", period)
                    self._rebuild_controller(period)
            if event is LockstepEvent.REPEAT:
                # answered with the last RawCommand: what was computed for this time stands
                self.tick = Tick(self.pose(), output=previous.output, reference=previous.reference, repeat=True)
        else:
            newest, restarted = None, False
            for item in self.sim.receive():
                if not isinstance(item, SimState):
                    self.estimation.add(item)
                    continue
                before = newest if newest is not None else self.truth
                if before is not None and (item.reset_counter != before.reset_counter
                                           or item.time_usec < before.time_usec):
                    restarted = True
                    self.estimation.discard_pending()  # readings of the plant that went away
                newest = item
            if newest is not None:
                self._take_truth(newest, now, restarted=restarted)

    def _take_truth(self, state: SimState, now_wall: float, *, restarted: bool) -> None:
        if restarted:
            self.text(Severity.WARNING, "Sim link: plant restarted")
            self._disarm("Disarmed: plant restarted")
            self._mode_entered = False
            self.cstate = self.controller.reset_adaptation(self.cstate)
            self.estimation.reset()
        self.truth = state
        self.truth_wall_s = now_wall

    def _navigation(self) -> None:
        """The state flown (uuv_autopilot.estimation; the estimate after the tick's readings) and the tick's pose."""
        est = self.estimation
        if est.source is StateSource.TRUTH:
            self.state, self.state_wall_s = self.truth, self.truth_wall_s
        else:
            before = est.time_s
            self._feed_estimator()
            if (s := est.estimate()) is not None and est.time_s > before:
                counter = 0 if self.truth is None else self.truth.reset_counter
                self.state = SimState(time_usec_from_s(s.time_s), s.position_ned_m, s.q, s.velocity_body_ms,
                                      s.rates_body_rads, counter)
                self.state_wall_s = self._wall()
        if not self.tick.repeat:
            self.tick = Tick(self.pose())

    def _shadow_navigation(self) -> None:
        if self.estimation.source is StateSource.TRUTH:
            self._feed_estimator()

    def _feed_estimator(self) -> None:
        est = self.estimation
        est.update()
        announcement = est.health_text()
        if announcement is not None:
            self.text(*announcement)

    def _mavlink_input(self) -> None:
        now = self._wall()
        for msg in self.gcs.poll(now):
            handler = self._handlers.get(type(msg))
            if handler is not None:
                handler(msg, now)
        if self._params_changed:
            self._apply_params()

    def _on_heartbeat(self, msg: Heartbeat, now: float) -> None:
        if msg.source.system == self.settings.gcs_sysid and msg.type == MAV_TYPE_GCS:
            self.gcs_heartbeat_wall_s = now

    def _on_manual_control(self, msg: ManualControl, now: float) -> None:
        self.pilot = PilotInput(msg.forward or 0.0, msg.lateral or 0.0, msg.throttle or 0.0, msg.yaw or 0.0)
        self.pilot_wall_s = now

    def _on_command(self, msg: CommandLong | CommandInt, now: float) -> None:
        self._ack(msg, self._apply(handle_command(msg, self._command_context()), msg.source))

    def _on_set_mode(self, msg: SetMode, now: float) -> None:
        self._ack(msg, self._apply(handle_set_mode(msg, self._command_context()), msg.source))

    def _on_origin(self, msg: SetGpsGlobalOrigin, now: float) -> None:
        try:
            self.origin = GlobalOrigin(msg.lat_deg, msg.lon_deg, msg.alt_m)
        except ValueError as ex:
            self.text(Severity.WARNING, f"Origin refused: {ex}"[:50])
            return
        self.text(Severity.INFO, "Global origin set")
        origin, unix = self.origin, self._unix()
        self.gcs.broadcast(lambda mav: tm.encode_gps_global_origin(mav, origin, unix))
        self._send_home()

    def _command_context(self) -> CommandContext:
        now = self._wall()
        pose = self.pose()
        return CommandContext(
            armed=self.armed,
            mode=self.mode.number,
            arming=ArmingInputs(
                state_age_s=None if self.state_wall_s is None else now - self.state_wall_s,
                state_timeout_s=self.settings.failsafe.state_timeout_s,
                esc_alive=self._esc_alive(now),
                params_problem=self.params_problem,
                arming_check=self.settings.arming_check,
                ekf_problem=self.estimation.prearm_problem(),
                gcs_sysid=self.settings.gcs_sysid,
                gcs_heartbeat_age_s=None if self.gcs_heartbeat_wall_s is None else now - self.gcs_heartbeat_wall_s,
                gcs_timeout_s=(None if self.settings.failsafe.gcs_action is FsGcsAction.DISABLED
                               else self.settings.failsafe.gcs_timeout_s),
            ),
            pose=pose,
            limits=self.settings.limits,
            origin=self.origin,
            home_alt_m=self.home_alt_m(),
        )

    def _apply(self, outcome: CommandOutcome, source: Source) -> Result:
        """Carry out the outcome's action; the ACK result (the scheduler's for interval requests)."""
        for severity, text in outcome.texts:
            self.text(severity, text)
        action, result = outcome.action, outcome.result
        sched = self.gcs.schedulers[source.link]
        if isinstance(action, ArmAction):
            self._arm()
        elif isinstance(action, DisarmAction):
            self._disarm("Disarmed")
        elif isinstance(action, ModeAction):
            if not self._set_mode(action.mode):
                result = Result.FAILED
        elif isinstance(action, IntervalAction):
            result = sched.set_interval(action.message_id, action.interval_us)
        elif isinstance(action, GetIntervalAction):
            interval = sched.interval_us(action.message_id)
            self.gcs.reply(source, lambda mav: tm.encode_message_interval(mav, action.message_id, interval))
        elif isinstance(action, SendMessageAction):
            if action.message_id == STATE_TEXT_MESSAGE:
                self._state_text()
            else:
                result = self._request_message(sched, action.message_id)
        elif isinstance(action, RepositionAction):
            if action.switch_to_guided and not self._set_mode(Mode.GUIDED):
                return Result.FAILED
            if not self._enter_mode():
                self.text(Severity.WARNING, "Reposition refused: no fresh sim-link state")
                return Result.TEMPORARILY_REJECTED
            self.mode.set_position_target(action.target)
            self.target_wall_s = self._wall()
        elif isinstance(action, SetHomeAction):
            self.home_ned_m = action.home_ned_m
            self.text(Severity.INFO, "Home set")
            self._send_home()
        elif isinstance(action, MissionCurrentAction):
            outcome = self.missions.set_current_command(action.seq, self.mode, self.origin, self.home_ned_m)
            self._send_mission(outcome)
            if outcome.set_current is None:
                result = Result.FAILED
        elif isinstance(action, MissionStartAction):
            if action.first_seq is not None and not self.missions.set_current(action.first_seq, self.mode):
                self.text(Severity.WARNING, f"Mission start: no item {action.first_seq}")
                return Result.DENIED
            if self.mode.number is not Mode.AUTO and not self._set_mode(Mode.AUTO):
                return Result.FAILED
        return result

    def home_alt_m(self) -> float | None:
        """Home's altitude AMSL (the reference of the relative-altitude frames), None without an origin."""
        return None if self.origin is None else self.origin.alt_m - self.home_ned_m[2]

    def _send_home(self) -> None:
        origin, home, unix = self.origin, self.home_ned_m, self._unix()
        if origin is None:
            return
        self.gcs.broadcast(lambda mav: tm.encode_gps_global_origin(mav, origin, unix))
        self.gcs.broadcast(lambda mav: tm.encode_home_position(mav, origin, home, unix))

    def _request_message(self, sched: IntervalScheduler, message_id: int) -> Result:
        if message_id in (MsgId.GPS_GLOBAL_ORIGIN, MsgId.HOME_POSITION) and self.origin is None:
            self.text(Severity.WARNING, "No global origin: send SET_GPS_GLOBAL_ORIGIN", limit=True)
            return Result.DENIED
        return sched.request(message_id)

    def _state_text(self) -> None:
        """Why the vehicle is armed or disarmed, for a ground station that was not listening then (ardusub Refusals)."""
        if self.armed:
            since = self.armed_wall_s if self.armed_wall_s is not None else self._wall()
            self.text(Severity.INFO, f"Armed in {self.mode.name} for {self._wall() - since:.0f} s")
        elif self.disarm_reason is None:
            self.text(Severity.INFO, "Disarmed since boot")
        else:
            when, why = self.disarm_reason
            self.text(Severity.INFO, f"{why} ({self.vehicle_time_s - when:.0f} s ago)")

    def _ack(self, msg: CommandLong | CommandInt | SetMode, result: Result) -> None:
        command = msg.command if isinstance(msg, (CommandLong, CommandInt)) else int(MsgId.SET_MODE)
        src = msg.source
        self.gcs.reply(src, lambda mav: tm.encode_command_ack(mav, command, result, src.system, src.component))

    def _on_target(self, msg: SetPositionTargetLocalNed | SetPositionTargetGlobalInt | SetAttitudeTarget,
                   now: float) -> None:
        if self.mode.number is not Mode.GUIDED:
            self.text(Severity.WARNING, f"{TARGET_REFUSED}not in GUIDED", limit=True)
            return
        pose = self.pose()
        if pose is None or not self._enter_mode():
            self.text(Severity.WARNING, f"{TARGET_REFUSED}no fresh sim-link state", limit=True)
            return
        if isinstance(msg, SetPositionTargetLocalNed):
            target = local_position_target(msg, pose.position_ned_m, pose.q, self.settings.limits)
        elif isinstance(msg, SetPositionTargetGlobalInt):
            target = global_position_target(msg, pose.position_ned_m, self.settings.limits, self.origin,
                                            self.home_alt_m())
        else:
            target = attitude_target(msg, self.settings.limits)
        if isinstance(target, Rejected):
            self.text(Severity.WARNING, f"{TARGET_REFUSED}{target.reason}", limit=True)
            return
        if isinstance(msg, SetAttitudeTarget):
            self.mode.set_attitude_target(target)
        else:
            self.mode.set_position_target(target)
        self.target_wall_s = now

    def _on_mission(self, msg: mission_messages.MissionInbound, now: float) -> None:
        self._send_mission(self.missions.handle(msg, now, self.mode, self.origin, self.home_ned_m))

    def _send_mission(self, outcome: MissionOutcome) -> None:
        for severity, text in outcome.texts:
            self.text(severity, text)
        for out in outcome.messages:
            if isinstance(out, CurrentOut):
                self.gcs.broadcast(lambda mav, out=out: encode_mission_message(mav, out))
                self._mission_current_sent = out
            else:
                self.gcs.reply(out.to, lambda mav, out=out: encode_mission_message(mav, out))

    def _mission(self) -> None:
        """Upload timeouts; what AUTO did this tick; MISSION_CURRENT whenever it changes."""
        self._send_mission(self.missions.update(self._wall()))
        if isinstance(self.mode, AutoMode):
            for event in self.mode.take_events():
                if isinstance(event, ItemReached):
                    seq = event.seq
                    self.gcs.broadcast(lambda mav: encode_mission_item_reached(mav, seq))
                elif isinstance(event, MissionText):
                    self.text(event.severity, event.text)
                elif isinstance(event, HomeSet):
                    self.home_ned_m = event.home_ned_m
                    self._send_home()
        current = self.missions.current(self.mode)
        if current != self._mission_current_sent:
            self._mission_current_sent = current
            self.gcs.broadcast(lambda mav: encode_mission_message(mav, current))

    def _can_poll(self) -> None:
        self.can.poll(self._wall())

    # ------------------------------------------------------------------ failsafes

    def _failsafe(self) -> None:
        now = self._wall()
        last_pilot = max(
            (t for t in (self.pilot_wall_s, self.armed_wall_s, self.mode_entered_wall_s) if t is not None),
            default=None,
        )
        d = self.failsafes.update(
            FailsafeInputs(
                now_s=now,
                armed=self.armed,
                mode=self.mode.number,
                pilot_mode=self.mode.uses_pilot_input,
                last_state_s=self.state_wall_s,
                esc_alive=self._esc_alive(now),
                last_gcs_heartbeat_s=self.gcs_heartbeat_wall_s,
                last_pilot_s=last_pilot,
                last_target_s=self.target_wall_s,
                target_moves=isinstance(self.mode, GuidedMode) and self._mode_entered and self.mode.target_moves,
                ekf_variances=self._ekf_variances(),
            )
        )
        self.decision = d
        for a in d.announcements:
            self.text(a.severity, a.text)
        if d.set_mode is not None and self.state_fresh(now):
            self._set_mode(d.set_mode)
        if d.disarm:
            self._disarm(f"Disarmed by failsafe: {d.disarm_reason}")
        if d.hold_target and isinstance(self.mode, GuidedMode) and self._mode_entered:
            self.mode.hold_last()
        if d.pilot_neutral:
            self.pilot = PilotInput()
        self.failed = frozenset(self._thruster_of_esc[e] for e in d.failed_escs if e in self._thruster_of_esc)

    def _ekf_variances(self) -> EkfVariances | None:
        """The EKF check's ratios: only when the vehicle flies on the estimate and the filter has aligned."""
        est = self.estimation
        s = est.status
        if est.source is not StateSource.ESTIMATE or s is None or not s.aligned:
            return None
        return EkfVariances(s.compass_variance, s.velocity_variance, s.pos_horiz_variance)

    # ------------------------------------------------------------------ tasks: control

    def _mode_reference(self) -> None:
        tick = self.tick
        stale = self.decision is None or self.decision.zero_thrust
        if not self.armed or stale or tick.repeat or tick.pose is None:
            return
        if self._params_changed:
            self._apply_params()
        if not self._enter_mode():
            return
        pose = tick.pose
        if self._restart_references:
            self.cstate = self.controller.hold(self.cstate, position_m=pose.position_ned_m, q=pose.q)
            self._restart_references = False
        self.tick = dataclasses.replace(tick, command=self.mode.update(ModeInput(self.dt_s, pose, self.pilot)))

    def _control(self) -> None:
        tick = self.tick
        command, pose = tick.command, tick.pose
        if command is None or pose is None:
            return
        self.cstate, output = self.controller.update(
            self.cstate,
            position_m=pose.position_ned_m,
            q=pose.q,
            nu=pose.nu,
            setpoint=command.setpoint,
            failed=self.failed,
            follow=lambda reference: follow_measurement(reference, command, pose),
        )
        self.tick = dataclasses.replace(tick, output=output, reference=self.cstate)

    def _send_thrust(self) -> None:
        tick, now = self.tick, self._wall()
        if tick.repeat:
            self.can.resend(now)
        elif tick.output is not None and self.armed:
            self.can.send_thrust(tick.output.command_n, self.failed, now)
        else:
            self._send_zero()
            return
        self.rawcommands_sent += 1

    def _send_zero(self) -> None:
        self.can.send_zero(self._wall())
        self.cstate = self.controller.coast(self.cstate)
        self.rawcommands_sent += 1

    def _nav_log_row(self) -> None:
        if self.nav_log is not None and not self.tick.repeat and self.truth is not None:
            self.nav_log.write(self.truth, self.estimation)

    def _log_row(self) -> None:
        tick = self.tick
        if self.controller_log is None or tick.output is None or tick.repeat or tick.pose is None:
            return
        self.controller_log.write(
            time_s=self.clock.time_s,
            position_m=tick.pose.position_ned_m,
            q=tick.pose.q,
            nu=tick.pose.nu,
            state=tick.reference,
            output=tick.output,
            extra=(float(self.mode.number), 1.0 if self.armed else 0.0),
        )

    # ------------------------------------------------------------------ tasks: telemetry and housekeeping

    def snapshot(self) -> st.AutopilotSnapshot:
        """The state everything reported in this pass is built from (uuv_autopilot.status)."""
        now = self._wall()
        meter = self.clock.meter
        s = self.state
        vehicle = None if s is None else tm.VehicleSnapshot(
            self.vehicle_time_s, s.position_ned_m, s.q, s.velocity_body_ms, s.rates_body_rads
        )
        return st.AutopilotSnapshot(
            vehicle_time_s=self.vehicle_time_s,
            unix_time_s=self._unix(),
            armed=self.armed,
            mode=self.mode.number,
            mode_name=self.mode.name,
            uses_pilot_input=self.mode.uses_pilot_input,
            decision=self.decision,
            vehicle=vehicle,
            state_age_s=None if self.state_wall_s is None else now - self.state_wall_s,
            state_fresh=self.state_fresh(now),
            escs=self.can.escs(now),
            esc_alive=self._esc_alive(now),
            output=self.tick.output,
            reference=self.tick.reference,
            control_rate_hz=1.0 / self.dt_s,
            clock=st.ClockFigures(self.clock.rate_hz, self.clock.overruns, meter.work_mean_s, meter.work_max_s),
            outputs=self.can.last_values,
            max_heave_n=self.vehicle_context.max_wrench[2],
            comm_errors=self.gcs.stats.dropped(),
            origin=self.origin,
            home_ned_m=self.home_ned_m,
            home_alt_m=self.home_alt_m(),
            mission_current=self.missions.current(self.mode),
            uid=AUTOPILOT_UID_BASE + self.settings.sysid,
            rawcommands_sent=self.rawcommands_sent,
            errors=self.errors,
            ekf=self.estimation.status,
            last_failsafe=self.failsafes.last_triggered,
            readings=self._readings(),
        )

    def _readings(self) -> SensorReadings | None:
        """The latest reading of each sensor for the GCS link; the compass through the navigator's calibration."""
        est = self.estimation
        if not est.latest:
            return None
        nav = est.navigator
        mag = est.latest_of(MagSample)
        if mag is not None:
            o, m = nav.mag_offsets_ut, mag.field_ut
            mag = MagSample(mag.time_s, (m[0] - o[0], m[1] - o[1], m[2] - o[2]))
        dvl = nav.sensors.dvl
        return SensorReadings(est.latest_of(ImuSample), mag, est.latest_of(PressureSample), est.latest_of(DvlSample),
                              est.latest_of(GpsSample), dvl.min_altitude_m, dvl.max_altitude_m)

    def _telemetry(self) -> None:
        self.gcs.send_telemetry(self._wall() - self.boot_wall_s, st.telemetry_frame(self.snapshot()))

    def _param_flush(self) -> None:
        self.gcs.flush()

    def status_line(self) -> str:
        return st.status_line(self.snapshot())

    def _status_line(self) -> None:
        if self.status_sink is not None:
            self.status_sink(self.status_line())
        overruns = self.clock.overruns
        now = self._wall()
        if overruns > self._reported_overruns and now - self._overrun_report_s >= OVERRUN_REPORT_PERIOD_S:
            log.warning(
                "real time: %d overruns so far (ticks over one period late), achieved %.1f Hz, worst tick %.1f ms",
                overruns, self.clock.rate_hz, 1e3 * self.clock.meter.work_max_s,
            )
            self._reported_overruns = overruns
            self._overrun_report_s = now
