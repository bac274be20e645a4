"""The autopilot's main loop: a scheduler table (as ArduSub's) over the links, modes and the GNC pipeline.

One :class:`Autopilot` owns the state of the process: armed, the mode, the
controller state, the last sim-link state and the link-health times. Its
:meth:`Autopilot.iterate` runs one pass of :data:`the task table
<Autopilot.tasks>`:

==================  ===========  =========  ===============================================
task                rate         budget us  what
==================  ===========  =========  ===============================================
sim_link_input      control      200        newest ODOMETRY (real time; lockstep: the tick's)
mavlink_input       every pass   1000       GCS messages: commands, targets, params, sticks
failsafe            every pass   100        failsafe decisions (failsafe.py), applied
mode_reference      control      200        the mode's setpoint, free axes follow the state
controller          control      1500       reference models + law + adaptation + allocation
send_thrust         control      300        one RawCommand (zeros when not controlling)
can_poll            every pass   500        ESC Status / NodeStatus, own NodeStatus
controller_log      control      200        one row of the controller log
telemetry           50 Hz        2000       streams due on each link, PARAM_VALUE lists
param_flush         1 Hz         20000      write changed parameters (atomic)
status_line         1 Hz         300        one machine-readable status line (stderr)
==================  ===========  =========  ===============================================

A pass is a control tick (all tasks) or, in lockstep while no ODOMETRY comes,
an idle pass every IDLE_WAKE_S (the non-control tasks): the ground station,
the CAN bus and the failsafes are served even when the plant is gone. The bus
is read after the RawCommand went out, not before: ESC health one pass old is
as good for the failsafes and the allocation, and reading some eight frames
(the ESCs' Status and our own echo) no longer delays the answer to the plant.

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
vehicle time stays on the plant's clock. The streams themselves stay on the wall clock, so a
lockstep run faster than real time does not flood a ground station.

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

import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

from protocols.ardusub import (
    MAV_TYPE_GCS,
    Mode,
    MsgId,
    Result,
    Severity,
)
from protocols.simlink import SimState
from uuv_autopilot import telemetry as tm
from uuv_autopilot.commands import (
    ArmAction,
    ArmingInputs,
    CommandContext,
    CommandOutcome,
    DisarmAction,
    GetIntervalAction,
    IntervalAction,
    ModeAction,
    RepositionAction,
    SendMessageAction,
    handle_command,
    handle_set_mode,
)
from uuv_autopilot.gnc.controller import ControllerOutput, ControllerState
from uuv_autopilot.failsafe import Failsafe, FailsafeDecision, FailsafeInputs, FailsafeMonitor
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.mavlink_messages import (
    CommandInt,
    CommandLong,
    Heartbeat,
    ManualControl,
    SetAttitudeTarget,
    SetGpsGlobalOrigin,
    SetMode,
    SetPositionTargetGlobalInt,
    SetPositionTargetLocalNed,
)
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
from uuv_autopilot.mavlink_gcs import TelemetryFrame
from uuv_autopilot.params import ParamStore
from uuv_autopilot.settings import (
    VehicleContext,
    build_controller,
    failsafe_settings,
    mode_settings,
    target_limits,
)
from uuv_autopilot.targets import (
    Pose as TargetPose,
    Rejected,
    attitude_target,
    global_position_target,
    local_position_target,
)

log = logging.getLogger("uuv-autopilot")

CONTROL = "control"  # a task of the control tick
EVERY_PASS = "every pass"  # control ticks and idle passes
IDLE_WAKE_S = 0.01  # lockstep: longest wait for ODOMETRY before an idle pass
TELEMETRY_HZ = 50.0
TEXT_RATE_LIMIT_S = 2.0  # the same refusal text at most this often
OVERRUN_REPORT_PERIOD_S = 10.0  # overruns are logged at most this often
INT14_MAX = 8191
HOME_NED_M = (0.0, 0.0, 0.0)  # home is the origin of the local frame
AUTOPILOT_UID_BASE = 0x5555_0000  # AUTOPILOT_VERSION.uid = base + SYSID_THISMAV



@dataclass(frozen=True)
class Task:
    """One row of the scheduler table: when it runs, its time budget, what it does."""

    name: str
    rate: Union[str, float]  # CONTROL, EVERY_PASS or a rate in Hz (wall clock)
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


def _named(name: str, index: int) -> str:
    return name if len(name) <= tm.NAMED_VALUE_LEN else f"TH{index}"


class Autopilot:
    """The process state and the scheduler table (module docstring).

    gcs: a :class:`~uuv_autopilot.mavlink_gcs.GroundStation` (it answers the parameter protocol,
    TIMESYNC and stream-rate requests itself); sim: SimLinkReceiver-like (receive(), wait(timeout_s));
    can: CanLink-like (poll, send_thrust, send_zero, resend, last_values, escs, lost_escs, close).
    clock: WallClock or LockstepClock. wall: monotonic seconds; unix: time.time.
    """

    def __init__(
        self,
        *,
        vehicle: VehicleContext,
        params: ParamStore,
        gcs: Any,
        sim: Any,
        can: Any,
        clock: Any,
        rate_hz: float,
        wall: Callable[[], float] = time.monotonic,
        unix: Callable[[], float] = time.time,
        perf: Callable[[], float] = time.perf_counter,
        controller_log: Any = None,
        status_sink: Optional[Callable[[str], None]] = None,
    ) -> None:
        self.vehicle = vehicle.vehicle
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
        self.status_sink = status_sink
        self.boot_wall_s = wall()

        self.vehicle_context = vehicle
        self.model = vehicle.model
        self.thrusters = tuple(self.vehicle.thrusters)
        self.esc_count = max(t.esc_index for t in self.thrusters) + 1
        self._thruster_of_esc = {t.esc_index: i for i, t in enumerate(self.thrusters)}
        self.max_wrench = self.vehicle_context.max_wrench
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz

        snap = params.snapshot()
        self.params_problem: Optional[str] = None
        self.controller = build_controller(snap, self.vehicle_context, self.dt_s)
        self.cstate: ControllerState = self.controller.initial_state(position_m=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0))
        self.mode_settings = mode_settings(snap, self.max_wrench)
        self.limits = target_limits(snap)
        self.failsafes = FailsafeMonitor(failsafe_settings(snap))
        self._params_changed = False
        params.add_listener(self._on_param)

        self.armed = False
        self.mode: FlightMode = ManualMode(self.mode_settings)
        self._mode_entered = False
        self.mode_entered_wall_s = self.boot_wall_s
        self.armed_wall_s: Optional[float] = None

        self.state: Optional[SimState] = None
        self.state_wall_s: Optional[float] = None
        self._tick_state: Optional[SimState] = None
        self.pilot = PilotInput()
        self.pilot_wall_s: Optional[float] = None
        self.gcs_heartbeat_wall_s: Optional[float] = None
        self.target_wall_s: Optional[float] = None
        self.origin: Optional[GlobalOrigin] = None
        self.decision: Optional[FailsafeDecision] = None
        self.failed: frozenset[int] = frozenset()
        self.command: Optional[ModeCommand] = None
        self.output: Optional[ControllerOutput] = None
        self.used_state: Optional[ControllerState] = None
        self.controlling = False
        self._all_alive = (True,) * self.esc_count
        self.rawcommands_sent = 0
        self.errors = 0
        self._text_times: dict[str, float] = {}
        self._next_due: dict[str, float] = {}
        self.vehicle_time_s = 0.0
        self._pass_wall_s = self.boot_wall_s
        self._tick_wall_s = self.boot_wall_s  # wall time of the last control tick
        self.stop_requested = False
        self._repeat = False  # lockstep: this tick repeats the last ODOMETRY time
        self._rehold = False  # arming kept the mode's target: restart the references at the pose
        self._reported_overruns = 0
        self._overrun_report_s = -math.inf

        self.tasks: tuple[Task, ...] = (
            #    task               rate          budget_us  what
            Task("sim_link_input", CONTROL, 200, self._sim_link_input),
            Task("mavlink_input", EVERY_PASS, 1000, self._mavlink_input),
            Task("failsafe", EVERY_PASS, 100, self._failsafe),
            Task("mode_reference", CONTROL, 200, self._mode_reference),
            Task("controller", CONTROL, 1500, self._control),
            Task("send_thrust", CONTROL, 300, self._send_thrust),
            Task("can_poll", EVERY_PASS, 500, self._can_poll),
            Task("controller_log", CONTROL, 200, self._log_row),
            Task("telemetry", TELEMETRY_HZ, 2000, self._telemetry),
            Task("param_flush", 1.0, 20000, self._param_flush),
            Task("status_line", 1.0, 300, self._status_line),
        )
        self.task_stats = {t.name: TaskStats() for t in self.tasks}

    # ------------------------------------------------------------------ the loop

    def iterate(self) -> None:
        """One pass: wait for the next tick (or idle wake), run what is due."""
        if self.lockstep:
            if not self.sim.wait(IDLE_WAKE_S):
                self._pass(control=False)
                return
            states = self.sim.receive()
            if not states:
                self._pass(control=False)
                return
            for state in states:
                self._tick_state = state
                self._pass(control=True)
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
            silent_s = self._tick_wall_s + self.failsafes.settings.state_timeout_s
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
                period = 1.0 / task.rate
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
        self.output = None
        self.controlling = False
        if self.armed:
            self._disarm(f"Error: {why}, disarmed")
        if self.task_stats["send_thrust"].runs and any(self.can.last_values):
            try:
                self.can.send_zero(self._wall())
                self.rawcommands_sent += 1
            except Exception:  # the bus itself may be what failed
                log.exception("could not send zero thrust")

    def task_report(self) -> str:
        """One line per task: runs, mean and worst time, budget overruns, errors."""
        rows = []
        for t in self.tasks:
            st = self.task_stats[t.name]
            rows.append(
                f"{t.name:<15} runs={st.runs} mean_us={st.mean_us:.0f} worst_us={st.worst_us:.0f} "
                f"budget_us={t.budget_us} over_budget={st.over_budget} errors={st.errors}"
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
        try:
            self.params.flush()
        except Exception:
            log.exception("could not write the parameter file")

    # ------------------------------------------------------------------ helpers

    def state_fresh(self, now_wall: float) -> bool:
        return (
            self.state is not None
            and self.state_wall_s is not None
            and now_wall - self.state_wall_s <= self.failsafes.settings.state_timeout_s
        )

    def pose(self) -> Optional[Pose]:
        # freshness at the start of this pass, so that every task of one pass sees the same answer: judged
        # at each call, the state could age out between the control task and the log task of one tick
        s = self.state
        if s is None or not self.state_fresh(self._pass_wall_s):
            return None
        return Pose(s.position_ned_m, s.q, s.velocity_body_ms + s.rates_body_rads)

    def text(self, severity: Severity, text: str, *, limit: bool = False) -> None:
        """Queue a STATUSTEXT for every link (and the log); limit: at most once per TEXT_RATE_LIMIT_S."""
        now = self._wall()
        if limit:
            last = self._text_times.get(text)
            if last is not None and now - last < TEXT_RATE_LIMIT_S:
                return
            self._text_times[text] = now
        log.log(logging.WARNING if severity <= Severity.WARNING else logging.INFO, "%s", text)
        self.gcs.statustext(severity, text)

    def _on_param(self, name: str, value: Any) -> None:
        self._params_changed = True

    def _apply_params(self) -> None:
        """Rebuild what depends on parameters (after a PARAM_SET), keeping theta^ when it still fits."""
        self._params_changed = False
        snap = self.params.snapshot()
        self.mode_settings = mode_settings(snap, self.max_wrench)
        self.mode.settings = self.mode_settings
        self.limits = target_limits(snap)
        self.failsafes.settings = failsafe_settings(snap)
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
        if not int(self.params.get("UUV_ADAPT_KEEP")):
            self.cstate = self.controller.reset_adaptation(self.cstate)
        if isinstance(self.mode, GuidedMode) and self._mode_entered and self.target_wall_s is not None:
            # a GUIDED target given while disarmed stands; the references start from the pose at arming
            self._rehold = True
        else:
            self._mode_entered = False  # re-enter: hold the pose at arming (ArduSub relaxes while disarmed)
        self.text(Severity.INFO, f"Armed in {self.mode.name}")

    def _disarm(self, why: str) -> None:
        if not self.armed:
            return
        self.armed = False
        self.armed_wall_s = None
        self.controlling = False
        self.output = None
        self.text(Severity.CRITICAL if why != "Disarmed" else Severity.INFO, why)

    def _set_mode(self, mode: Mode) -> bool:
        made = create_mode(int(mode), self.mode_settings)
        if not isinstance(made, FlightMode):
            self.text(Severity.WARNING, made.reason)
            return False
        self.mode = made
        self._mode_entered = False
        self.mode_entered_wall_s = self._wall()
        self.target_wall_s = None
        self.text(Severity.INFO, f"Mode {made.name}")
        return True

    # ------------------------------------------------------------------ tasks: inputs

    def _sim_link_input(self) -> None:
        now = self._wall()
        if self.lockstep:
            state = self._tick_state
            event = self.clock.observe(state.time_usec, state.reset_counter)
            self._take_state(state, now, restarted=event.name == "RESTART")
            period = self.clock.period_s
            if event.name == "TICK":
                self.vehicle_time_s += period
            if event.name == "TICK" and period is not None and abs(period - self.dt_s) > 1e-6:
                log.info("lockstep: sim-link period %.6f s; controller dt follows", period)
                self._rebuild_controller(period)
            self._repeat = event.name == "REPEAT"
            return
        self._repeat = False
        newest, restarted = None, False
        for state in self.sim.receive():
            before = newest if newest is not None else self.state
            if before is not None and (state.reset_counter != before.reset_counter or state.time_usec < before.time_usec):
                restarted = True
            newest = state
        if newest is not None:
            self._take_state(newest, now, restarted=restarted)

    def _take_state(self, state: SimState, now_wall: float, *, restarted: bool) -> None:
        if restarted:
            self.text(Severity.WARNING, "Sim link: plant restarted")
            self._disarm("Disarmed: plant restarted")
            self._mode_entered = False
            self.cstate = self.controller.reset_adaptation(self.cstate)
        self.state = state
        self.state_wall_s = now_wall

    def _mavlink_input(self) -> None:
        now = self._wall()
        for msg in self.gcs.poll(now):
            self._handle(msg, now)
        if self._params_changed:
            self._apply_params()

    def _handle(self, msg: Any, now: float) -> None:
        if isinstance(msg, Heartbeat):
            if msg.source.system == int(self.params.get("SYSID_MYGCS")) and msg.type == MAV_TYPE_GCS:
                self.gcs_heartbeat_wall_s = now
        elif isinstance(msg, ManualControl):
            self.pilot = PilotInput(
                msg.forward or 0.0, msg.lateral or 0.0, msg.throttle or 0.0, msg.yaw or 0.0
            )
            self.pilot_wall_s = now
        elif isinstance(msg, (CommandLong, CommandInt)):
            self._ack(msg, self._apply(handle_command(msg, self._command_context()), msg.source))
        elif isinstance(msg, SetMode):
            self._ack(msg, self._apply(handle_set_mode(msg, self._command_context()), msg.source))
        elif isinstance(msg, (SetPositionTargetLocalNed, SetPositionTargetGlobalInt, SetAttitudeTarget)):
            self._target(msg, now)
        elif isinstance(msg, SetGpsGlobalOrigin):
            try:
                self.origin = GlobalOrigin(msg.lat_deg, msg.lon_deg, msg.alt_m)
            except ValueError as ex:
                self.text(Severity.WARNING, f"Origin refused: {ex}"[:50])
                return
            self.text(Severity.INFO, "Global origin set")
            origin, unix = self.origin, self._unix()
            self.gcs.broadcast(lambda mav: tm.encode_gps_global_origin(mav, origin, unix))
            self.gcs.broadcast(lambda mav: tm.encode_home_position(mav, origin, HOME_NED_M, unix))

    def _command_context(self) -> CommandContext:
        now = self._wall()
        age = None if self.state_wall_s is None else now - self.state_wall_s
        pose = self.pose()
        return CommandContext(
            armed=self.armed,
            mode=self.mode.number,
            arming=ArmingInputs(
                state_age_s=age,
                state_timeout_s=self.failsafes.settings.state_timeout_s,
                esc_alive=self._esc_alive(now),
                params_problem=self.params_problem,
                arming_check=int(self.params.get("ARMING_CHECK")),
            ),
            pose=None if pose is None else TargetPose(pose.position_ned_m, pose.q),
            limits=self.limits,
            origin=self.origin,
            home_alt_m=None,
        )

    def _apply(self, outcome: CommandOutcome, source: Any) -> Result:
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
            result = self._request_message(sched, action.message_id)
        elif isinstance(action, RepositionAction):
            if action.switch_to_guided and not self._set_mode(Mode.GUIDED):
                return Result.FAILED
            self._enter_mode_if_needed()
            self.mode.set_position_target(action.target)
            self.target_wall_s = self._wall()
        return result

    def _request_message(self, sched: Any, message_id: int) -> Result:
        if message_id in (MsgId.GPS_GLOBAL_ORIGIN, MsgId.HOME_POSITION) and self.origin is None:
            self.text(Severity.WARNING, "No global origin: send SET_GPS_GLOBAL_ORIGIN")
            return Result.DENIED
        return sched.request(message_id)

    def _ack(self, msg: Any, result: Result) -> None:
        command = msg.command if isinstance(msg, (CommandLong, CommandInt)) else int(MsgId.SET_MODE)
        src = msg.source
        self.gcs.reply(src, lambda mav: tm.encode_command_ack(mav, command, result, src.system, src.component))

    def _target(self, msg: Any, now: float) -> None:
        if self.mode.number is not Mode.GUIDED:
            self.text(Severity.WARNING, "Target ignored: not in GUIDED", limit=True)
            return
        pose = self.pose()
        if pose is None:
            self.text(Severity.WARNING, "Target refused: no fresh sim-link state", limit=True)
            return
        here = TargetPose(pose.position_ned_m, pose.q)
        if isinstance(msg, SetPositionTargetLocalNed):
            target = local_position_target(msg, here, self.limits)
        elif isinstance(msg, SetPositionTargetGlobalInt):
            target = global_position_target(msg, here, self.limits, self.origin)
        else:
            target = attitude_target(msg, self.limits)
        if isinstance(target, Rejected):
            self.text(Severity.WARNING, target.reason, limit=True)
            return
        self._enter_mode_if_needed()
        if isinstance(msg, SetAttitudeTarget):
            self.mode.set_attitude_target(target)
        else:
            self.mode.set_position_target(target)
        self.target_wall_s = now

    def _can_poll(self) -> None:
        self.can.poll(self._wall())

    def _esc_alive(self, now: float) -> tuple[bool, ...]:
        lost = self.can.lost_escs(now)
        if not lost:
            return self._all_alive
        return tuple(i not in lost for i in range(self.esc_count))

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
            )
        )
        self.decision = d
        for a in d.announcements:
            self.text(a.severity, a.text)
        if d.set_mode is not None and self.state_fresh(now):
            self._set_mode(d.set_mode)
        if d.disarm:
            self._disarm("Disarmed by failsafe")
        if d.hold_target and isinstance(self.mode, GuidedMode) and self._mode_entered:
            self.mode.hold_last()
        if d.pilot_neutral:
            self.pilot = PilotInput()
        self.failed = frozenset(self._thruster_of_esc[e] for e in d.failed_escs if e in self._thruster_of_esc)

    # ------------------------------------------------------------------ tasks: control

    def _enter_mode_if_needed(self) -> bool:
        if self._mode_entered:
            return True
        pose = self.pose()
        if pose is None:
            return False
        self.mode.enter(pose)
        self.cstate = self.controller.hold(self.cstate, position_m=pose.position_ned_m, q=pose.q)
        self._mode_entered = True
        return True

    def _mode_reference(self) -> None:
        self.command = None
        stale = self.decision is None or self.decision.zero_thrust
        if not self.armed or stale or self._repeat:
            return
        if self._params_changed:
            self._apply_params()
        if not self._enter_mode_if_needed():
            return
        pose = self.pose()
        if self._rehold:
            self.cstate = self.controller.hold(self.cstate, position_m=pose.position_ned_m, q=pose.q)
            self._rehold = False
        self.command = self.mode.update(ModeInput(self.dt_s, pose, self.pilot))

    def _control(self) -> None:
        command = self.command
        if command is None:
            if not self._repeat:
                self.output = None
                self.controlling = False
            return
        pose = self.pose()
        self.cstate, self.output = self.controller.update(
            self.cstate,
            position_m=pose.position_ned_m,
            q=pose.q,
            nu=pose.nu,
            setpoint=command.setpoint,
            failed=self.failed,
            follow=lambda reference: follow_measurement(reference, command, pose),
        )
        self.used_state = self.cstate
        self.controlling = True

    def _send_thrust(self) -> None:
        out = self.output
        if out is None or not self.armed or not self.controlling:
            self.cstate = self.controller.coast(self.cstate)
            self.can.send_zero(self._wall())
        elif self._repeat:
            self.can.resend(self._wall())
        else:
            self.can.send_thrust(out.command_n, self.failed, self._wall())
        self.rawcommands_sent += 1

    def _log_row(self) -> None:
        if self.controller_log is None or self.output is None or self._repeat or self.used_state is None:
            return
        pose = self.pose()
        self.controller_log.write(
            time_s=self.clock.time_s,
            position_m=pose.position_ned_m,
            q=pose.q,
            nu=pose.nu,
            state=self.used_state,
            output=self.output,
            extra=(float(self.mode.number), 1.0 if self.armed else 0.0),
        )

    # ------------------------------------------------------------------ tasks: telemetry and housekeeping

    def status(self) -> tm.StatusSnapshot:
        now = self._wall()
        alive = self._esc_alive(now)
        d = self.decision
        out = self.output
        throttle = 50
        if out is not None and self.max_wrench[2] > 0:
            # heave force is + down (NED); the throttle goes up from 50 for thrust upwards
            throttle = round(50.0 - 50.0 * out.tau_achieved[2] / self.max_wrench[2])
        return tm.StatusSnapshot(
            armed=self.armed,
            mode=self.mode.number,
            failsafe_active=d is not None and d.any_active,
            state_healthy=self.state_fresh(now),
            escs_healthy=all(alive),
            pilot_input_expected=self.mode.uses_pilot_input,
            pilot_input_healthy=not (d is not None and Failsafe.PILOT_INPUT in d.active),
            load_permille=int(min(1000.0, 1000.0 * self.clock.meter.work_mean_s * self.rate_hz)),
            throttle_pct=throttle,
            comm_errors=self.gcs.stats.dropped(),
        )

    def named_values(self) -> list[tuple[str, float]]:
        values = [("LOOP_HZ", self.clock.rate_hz), ("OVERRUNS", float(self.clock.overruns)),
                  ("LOOP_US", self.clock.meter.work_mean_s * 1e6)]
        out = self.output
        if out is not None:
            e = out.tracking.e
            values.append(("TRK_ERR", math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])))
            values.append(("ATT_ERR", math.degrees(out.tracking.error_angle_rad)))
            values.append(("LYAP_V", out.V))
            law = self.controller.adaptive_law
            if law is not None and out.theta_hat:
                for i, (name, value) in enumerate(zip(law.regressor.names, out.theta_hat)):
                    values.append((_named(name, i), value))
        return values

    def _telemetry(self) -> None:
        now = self._wall()
        boot = self.vehicle_time_s
        s = self.state
        vehicle = None if s is None else tm.VehicleSnapshot(boot, s.position_ned_m, s.q, s.velocity_body_ms, s.rates_body_rads)
        frame = TelemetryFrame(
            time_s=boot,
            unix_time_s=self._unix(),
            status=self.status(),
            vehicle=vehicle,
            reference=self._reference_snapshot(boot),
            outputs=tuple(v / INT14_MAX for v in self.can.last_values[:16]),
            escs=tuple(self._esc_telemetry(now)),
            named_values=tuple(self.named_values()),
            origin=self.origin,
            home_ned_m=HOME_NED_M,
            uid=AUTOPILOT_UID_BASE + int(self.params.get("SYSID_THISMAV")),
        )
        self.gcs.send_telemetry(now - self.boot_wall_s, frame)

    def _reference_snapshot(self, boot: float) -> Optional[tm.ReferenceSnapshot]:
        st = self.used_state
        if st is None or self.output is None:
            return None
        pr, ar = st.position_ref, st.attitude_ref
        return tm.ReferenceSnapshot(boot, pr.x_d, pr.v_d, pr.a_d, ar.q_d, ar.omega_d)

    def _esc_telemetry(self, now: float) -> list:
        out = []
        for e in self.can.escs(now)[:8]:
            if e.last_status_s is None:
                out.append(None)
                continue
            temp = e.temperature_k - 273.15 if math.isfinite(e.temperature_k) else 0.0
            out.append(tm.EscTelemetry(float(e.rpm), e.voltage_v, e.current_a, temp))
        return out

    def _param_flush(self) -> None:
        self.gcs.flush()

    def status_line(self) -> str:
        now = self._wall()
        s = self.state
        age = "inf" if self.state_wall_s is None else f"{(now - self.state_wall_s) * 1e3:.0f}"
        alive = self._esc_alive(now)
        healthy = self.state_fresh(now) and all(alive)
        out = self.output
        trk = att = math.nan
        if out is not None:
            e = out.tracking.e
            trk = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            att = math.degrees(out.tracking.error_angle_rad)
        pos = "nan,nan,nan" if s is None else ",".join(f"{v:.3f}" for v in s.position_ned_m)
        active = ",".join(sorted(f.value for f in self.decision.active)) if self.decision else ""
        return (
            f"uuv-autopilot status mode={self.mode.name} armed={int(self.armed)} healthy={int(healthy)} "
            f"state_age_ms={age} escs_alive={sum(alive)}/{len(alive)} pos_ned_m={pos} trk_err_m={trk:.4f} "
            f"att_err_deg={att:.3f} loop_hz={self.clock.rate_hz:.1f} overruns={self.clock.overruns} "
            f"work_us={self.clock.meter.work_mean_s * 1e6:.0f} rawcommands={self.rawcommands_sent} "
            f"errors={self.errors} failsafes={active or '-'}"
        )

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
