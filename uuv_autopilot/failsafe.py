"""Failsafes: pure decisions from times and link health (ArduSub names and semantics where they exist).

:class:`FailsafeMonitor` is stepped by the loop with a :class:`FailsafeInputs`
snapshot (times in seconds of one monotonic clock; the loop uses the wall
clock, since ground stations and pilots live in wall time) and returns a
:class:`FailsafeDecision`: what is active, what to do, what to announce.
No clock is read here, so every rule is unit-tested with stepped time.

============  ===========================================  ==============================================
failsafe      trigger                                      action
============  ===========================================  ==============================================
SIM_STATE     no ODOMETRY for UUV_SIM_TIMEOUT              zero thrust, no control, disarm (never control
                                                           on stale data); active while disarmed too
ESC           an ESC not alive (CanLink)                   warn, mark its thruster failed, the allocator
                                                           re-allocates over the rest
GCS           no heartbeat from SYSID_MYGCS for            FS_GCS_ENABLE: 1 warn, 2 disarm, 3 ALT_HOLD
              FS_GCS_TIMEOUT after one was heard, armed    (hold depth), 4 SURFACE; once per loss; a warning
                                                           naming the awaited id every 30 s while lost
                                                           (ArduSub's "MYGCS: 255, heartbeat lost")
PILOT_INPUT   no MANUAL_CONTROL for FS_PILOT_TIMEOUT in a  neutral sticks; FS_PILOT_INPUT 2 disarms
              pilot mode, armed (counted from the later
              of the last input, arming and mode entry)
TARGET        GUIDED target stream silent for              hold the last target (rates zeroed)
              UUV_TGT_TIMEOUT while the last target moves
              (velocity, acceleration, rates, a trajectory)
EKF           two of the EKF's variance ratios (compass,   FS_EKF_ACTION: 1 warn, 2 disarm; "EKF variance"
              velocity, horizontal position; those of      once per episode; clears after as long below
              EKF_STATUS_REPORT) at or over FS_EKF_THRESH
              for EKF_CHECK_S, armed, flying on the
              estimate
============  ===========================================  ==============================================

A position or attitude target that does not move needs no refreshing: GUIDED
holds it (as ArduSub does), so a single target, or a stream of the same one
that stops, is no failsafe; only a target whose motion would run on is.

The EKF check is ArduSub's (its wiki's "any two of the variances for compass,
position or velocity higher than FS_EKF_THRESH for 1 second"; under water the
position ratio is GPS's and stays low, so in practice it is compass and
velocity together; parameter names, values and defaults as ArduSub's parameter
list). An estimate the filter itself calls unusable is no
pose at all: the loop then gets no fresh state and SIM_STATE acts, as for a
silent plant; an aid that stops (a DVL without lock) only degrades the filter,
which dead-reckons, and is no failsafe by itself.

Each trigger and each recovery is announced once (STATUSTEXT); the active set
goes into SYS_STATUS health and HEARTBEAT.system_status. A failsafe that
disarms names itself in :attr:`FailsafeDecision.disarm_reason`, which the loop
keeps as the reason the vehicle is disarmed.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from protocols.ardusub import FsEkfAction, FsGcsAction, FsPilotAction, Mode, Severity

GCS_WARN_PERIOD_S = 30.0
EKF_CHECK_S = 1.0  # ArduSub: ten 10 Hz checks over the threshold trigger, as many under it clear


class Failsafe(enum.Enum):
    SIM_STATE = "sim_state"
    ESC = "esc"
    GCS = "gcs"
    PILOT_INPUT = "pilot_input"
    TARGET = "target"
    EKF = "ekf"


@dataclass(frozen=True)
class FailsafeSettings:
    gcs_action: FsGcsAction = FsGcsAction.DISARM  # FS_GCS_ENABLE
    gcs_timeout_s: float = 5.0  # FS_GCS_TIMEOUT
    pilot_action: FsPilotAction = FsPilotAction.DISARM  # FS_PILOT_INPUT
    pilot_timeout_s: float = 3.0  # FS_PILOT_TIMEOUT
    target_timeout_s: float = 3.0  # UUV_TGT_TIMEOUT
    state_timeout_s: float = 0.5  # UUV_SIM_TIMEOUT
    gcs_sysid: int = 255  # SYSID_MYGCS: the ground station whose heartbeats are awaited
    ekf_action: FsEkfAction = FsEkfAction.DISABLED  # FS_EKF_ACTION (ArduSub's default)
    ekf_thresh: float = 0.8  # FS_EKF_THRESH; <= 0 disables the check, as ArduSub

    def __post_init__(self) -> None:
        for name in ("gcs_timeout_s", "pilot_timeout_s", "target_timeout_s", "state_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a finite time > 0 s, got {v!r}")
        if not math.isfinite(self.ekf_thresh):
            raise ValueError(f"ekf_thresh (FS_EKF_THRESH) must be finite, e.g. 0.8, got {self.ekf_thresh!r}")


@dataclass(frozen=True)
class FailsafeInputs:
    """One moment of the loop, as the failsafes see it. None = never happened."""

    now_s: float
    armed: bool
    mode: Mode
    pilot_mode: bool  # the mode takes MANUAL_CONTROL
    last_state_s: float | None  # last ODOMETRY received
    esc_alive: tuple[bool, ...]  # per ESC index (CanLink)
    last_gcs_heartbeat_s: float | None  # last HEARTBEAT from SYSID_MYGCS
    last_pilot_s: float | None  # later of last MANUAL_CONTROL, arming, mode entry
    last_target_s: float | None  # last accepted GUIDED target since entering GUIDED
    target_moves: bool = False  # the GUIDED target moves on by itself (velocity, acceleration, rates)
    ekf_variances: EkfVariances | None = None  # the EKF's ratios when flying on the estimate; None otherwise


@dataclass(frozen=True)
class EkfVariances:
    """The variance ratios of EKF_STATUS_REPORT the EKF check looks at (1: on the innovation gate)."""

    compass: float
    velocity: float
    position: float  # horizontal

    def over(self, thresh: float) -> bool:
        """Two of the three at or over ``thresh`` (ArduSub's EKF failsafe)."""
        return sum(v >= thresh for v in (self.compass, self.velocity, self.position)) >= 2


@dataclass(frozen=True)
class Announcement:
    severity: Severity
    text: str


@dataclass(frozen=True)
class FailsafeDecision:
    active: frozenset[Failsafe]
    zero_thrust: bool  # do not control: send zeros
    disarm: bool  # disarm now
    set_mode: Mode | None  # switch to this mode now
    hold_target: bool  # GUIDED: hold the last target (once, at the trigger)
    pilot_neutral: bool  # ignore the sticks: centred
    failed_escs: frozenset[int]  # thrusters the allocator must leave out
    announcements: tuple[Announcement, ...]
    disarm_reason: str | None = None  # which failsafe disarms, when disarm is set

    @property
    def any_active(self) -> bool:
        return bool(self.active)


class FailsafeMonitor:
    """Stateful edge detection over :class:`FailsafeInputs`; see the module docstring."""

    def __init__(self, settings: FailsafeSettings = FailsafeSettings()) -> None:
        self.settings = settings
        self._state_seen = False
        self._stale = False
        self._ever_alive: set[int] = set()
        self._lost: frozenset[int] = frozenset()
        self._gcs_triggered = False
        self._gcs_warned_s: float | None = None
        self._pilot_triggered = False
        self._target_lost = False
        self._ekf_bad = False
        self._ekf_since_s: float | None = None  # since when the check's verdict differs from _ekf_bad
        self.trigger_counts = {f: 0 for f in Failsafe}
        self.last_triggered: Failsafe | None = None  # the failsafe that triggered last (the status line shows it)

    def _trigger(self, failsafe: Failsafe) -> None:
        self.trigger_counts[failsafe] += 1
        self.last_triggered = failsafe

    def update(self, i: FailsafeInputs) -> FailsafeDecision:
        s = self.settings
        say: list[Announcement] = []
        active: set[Failsafe] = set()
        disarm = False
        disarm_reason: str | None = None
        set_mode = None
        now = i.now_s

        # sim-link state
        stale = i.last_state_s is None or now - i.last_state_s > s.state_timeout_s
        if stale:
            active.add(Failsafe.SIM_STATE)
            if self._state_seen and not self._stale:
                self._trigger(Failsafe.SIM_STATE)
                say.append(Announcement(Severity.CRITICAL, "Failsafe: sim-link state stale, thrust zero"))
            if i.armed:
                disarm, disarm_reason = True, "sim-link state stale"
        elif self._stale and self._state_seen:
            say.append(Announcement(Severity.INFO, "Sim-link state fresh again"))
        if not stale:
            self._state_seen = True
        self._stale = stale

        # ESCs: only an ESC that was once alive is announced when lost (boot is quiet)
        lost = frozenset(e for e, alive in enumerate(i.esc_alive) if not alive)
        for e in sorted(lost - self._lost):
            if e in self._ever_alive:
                self._trigger(Failsafe.ESC)
                say.append(Announcement(Severity.CRITICAL, f"Failsafe: ESC {e} lost, thruster marked failed"))
        for e in sorted(self._lost - lost):
            if e in self._ever_alive:
                say.append(Announcement(Severity.INFO, f"ESC {e} alive again"))
        self._ever_alive.update(e for e, alive in enumerate(i.esc_alive) if alive)
        self._lost = lost
        if lost:
            active.add(Failsafe.ESC)

        # GCS heartbeat (ArduSub: only once a GCS was heard, and only if enabled)
        if s.gcs_action is not FsGcsAction.DISABLED and i.last_gcs_heartbeat_s is not None:
            if now - i.last_gcs_heartbeat_s <= s.gcs_timeout_s:
                if self._gcs_triggered:
                    say.append(Announcement(Severity.INFO, "GCS heartbeat back"))
                self._gcs_triggered = False
                self._gcs_warned_s = None
            else:
                if self._gcs_warned_s is None or now - self._gcs_warned_s >= GCS_WARN_PERIOD_S:
                    self._gcs_warned_s = now
                    say.append(Announcement(Severity.WARNING, f"MYGCS: {s.gcs_sysid}, heartbeat lost"))
                if not self._gcs_triggered and i.armed:
                    self._gcs_triggered = True
                    self._trigger(Failsafe.GCS)
                    action = s.gcs_action
                    if action is FsGcsAction.DISARM:
                        disarm, disarm_reason = True, disarm_reason or f"MYGCS {s.gcs_sysid} heartbeat lost"
                        say.append(Announcement(Severity.CRITICAL, "Failsafe: GCS lost, disarming"))
                    elif action is FsGcsAction.DEPTH_HOLD:
                        set_mode = Mode.ALT_HOLD
                        say.append(Announcement(Severity.CRITICAL, "Failsafe: GCS lost, holding depth"))
                    elif action is FsGcsAction.SURFACE:
                        set_mode = Mode.SURFACE
                        say.append(Announcement(Severity.CRITICAL, "Failsafe: GCS lost, surfacing"))
                    else:
                        say.append(Announcement(Severity.CRITICAL, "Failsafe: GCS lost (warn only)"))
        else:
            self._gcs_triggered = False
        if self._gcs_triggered:
            active.add(Failsafe.GCS)

        # pilot input
        pilot_neutral = False
        pilot_lost = (
            s.pilot_action is not FsPilotAction.DISABLED
            and i.pilot_mode
            and (i.last_pilot_s is None or now - i.last_pilot_s > s.pilot_timeout_s)
        )
        if pilot_lost:
            pilot_neutral = True
            if i.armed and not self._pilot_triggered:
                self._pilot_triggered = True
                self._trigger(Failsafe.PILOT_INPUT)
                if s.pilot_action is FsPilotAction.DISARM:
                    disarm, disarm_reason = True, disarm_reason or "lost manual control"
                    say.append(Announcement(Severity.CRITICAL, "Failsafe: lost manual control, disarming"))
                else:
                    say.append(Announcement(Severity.CRITICAL, "Failsafe: lost manual control"))
        elif self._pilot_triggered:
            self._pilot_triggered = False
            if i.pilot_mode:
                say.append(Announcement(Severity.INFO, "Manual control back"))
        if self._pilot_triggered:
            active.add(Failsafe.PILOT_INPUT)

        # GUIDED target stream: only a target that moves on by itself needs one (module docstring)
        hold = False
        silent = (
            i.mode is Mode.GUIDED and i.last_target_s is not None and now - i.last_target_s > s.target_timeout_s
        )
        if not silent:
            self._target_lost = False
        elif not self._target_lost and i.target_moves:
            self._target_lost = True  # until a fresh target: holding stops the motion the trigger looked at
            hold = True
            self._trigger(Failsafe.TARGET)
            say.append(Announcement(Severity.WARNING, "Failsafe: target stream lost, holding"))
        if self._target_lost:
            active.add(Failsafe.TARGET)

        # EKF variances: a verdict held for EKF_CHECK_S flips the state (both ways), as ArduSub's counter
        v = i.ekf_variances
        checked = s.ekf_action is not FsEkfAction.DISABLED and s.ekf_thresh > 0.0 and i.armed and v is not None
        over = checked and v is not None and v.over(s.ekf_thresh)
        if over == self._ekf_bad or (not checked and not self._ekf_bad):
            self._ekf_since_s = None
        elif self._ekf_since_s is None:
            self._ekf_since_s = now
        if self._ekf_since_s is not None and (now - self._ekf_since_s >= EKF_CHECK_S or not i.armed):
            self._ekf_since_s = None
            self._ekf_bad = over
            if over:
                self._trigger(Failsafe.EKF)
                if s.ekf_action is FsEkfAction.DISARM:
                    disarm, disarm_reason = True, disarm_reason or "EKF variance"
                    say.append(Announcement(Severity.CRITICAL, "Failsafe: EKF variance, disarming"))
                else:
                    say.append(Announcement(Severity.CRITICAL, "Failsafe: EKF variance (warn only)"))
            elif i.armed:
                say.append(Announcement(Severity.INFO, "EKF variance cleared"))
        if self._ekf_bad:
            active.add(Failsafe.EKF)

        return FailsafeDecision(
            active=frozenset(active),
            zero_thrust=stale,
            disarm=disarm,
            set_mode=set_mode,
            hold_target=hold,
            pilot_neutral=pilot_neutral,
            failed_escs=lost,
            announcements=tuple(say),
            disarm_reason=disarm_reason if disarm else None,
        )
