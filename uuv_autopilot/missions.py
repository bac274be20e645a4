"""The stored mission, its MAVLink protocol and where AUTO stands in it, as the loop uses them.

:class:`MissionService` joins the pure protocol
(:mod:`uuv_autopilot.mission.protocol`) to the file
(:mod:`uuv_autopilot.mission.store`): a mission the protocol accepts is
written, atomically, before its MISSION_ACK leaves, so a ground station that
saw ACCEPTED knows the mission survives a kill of the process. If the write
fails, the ACK says ERROR and a STATUSTEXT says why; the new mission still
flies from memory (the vehicle keeps what the ground station sent) but will
not survive a restart.

Between two AUTO flights the service keeps where the mission stands, as
ArduPilot's AP_Mission does (MIS_RESTART 0): leaving AUTO mid-mission pauses
it at the running item, and the next AUTO resumes there; a completed mission
starts again at item 1; MISSION_SET_CURRENT outside AUTO sets the item the
next AUTO starts at; a new upload starts at item 1.
"""

from __future__ import annotations

import dataclasses
import logging

from protocols.ardusub import Mode, Severity
from protocols.errors import UuvError
from protocols.mission import MissionResult, MissionState
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.gnc.vec import Vec3
from uuv_autopilot.mission.items import Mission, home_item
from uuv_autopilot.mission.messages import MissionInbound
from uuv_autopilot.mission.protocol import (
    AckOut,
    CurrentOut,
    MissionContext,
    MissionOutcome,
    MissionProtocol,
    ProtocolSettings,
    current_message,
)
from uuv_autopilot.mission.store import MissionStore
from uuv_autopilot.mission.tasks import AutoSettings
from uuv_autopilot.modes import FlightMode
from uuv_autopilot.modes.auto import FIRST_ITEM, AutoMode, MissionPlan
from uuv_autopilot.targets import TargetLimits

log = logging.getLogger("uuv-autopilot")


class MissionService:
    """One stored mission: the protocol's answers, persisted before they are acknowledged (module docstring)."""

    def __init__(self, store: MissionStore, settings: ProtocolSettings = ProtocolSettings()) -> None:
        self.store = store
        self.protocol = MissionProtocol(store.mission, settings)
        self.save_errors = 0
        self.resume_seq = FIRST_ITEM
        self._outside_auto = MissionState.NOT_STARTED  # the state MISSION_CURRENT reports outside AUTO

    @property
    def mission(self) -> Mission:
        return self.protocol.mission

    # ------------------------------------------------------------------ the protocol

    def handle(self, msg: MissionInbound, now_s: float, mode: FlightMode, origin: GlobalOrigin | None,
               home_ned_m: Vec3) -> MissionOutcome:
        """The answer to one mission message; a new mission reaches a running AUTO, a set-current too."""
        return self._applied(self._persisted(self.protocol.handle(msg, now_s, self._context(mode, origin, home_ned_m))),
                             mode)

    def set_current_command(self, seq: int, mode: FlightMode, origin: GlobalOrigin | None,
                            home_ned_m: Vec3) -> MissionOutcome:
        """MAV_CMD_DO_SET_MISSION_CURRENT: as MISSION_SET_CURRENT (accepted iff outcome.set_current is set)."""
        return self._applied(self.protocol.set_current(seq, self._context(mode, origin, home_ned_m)), mode)

    def _context(self, mode: FlightMode, origin: GlobalOrigin | None, home_ned_m: Vec3) -> MissionContext:
        return MissionContext(home_item(origin, home_ned_m), self.current_seq(mode), self.state(mode),
                              self.auto_running(mode))

    def _applied(self, outcome: MissionOutcome, mode: FlightMode) -> MissionOutcome:
        if outcome.mission is not None:
            self._mission_changed(outcome.mission, mode)
        if outcome.set_current is not None:
            self.set_current(outcome.set_current, mode)
        return outcome

    def update(self, now_s: float) -> MissionOutcome:
        """Re-requests and timeouts of a running upload."""
        return self.protocol.update(now_s)

    def set_current(self, seq: int, mode: FlightMode) -> bool:
        """Fly item seq next (now in AUTO, else when AUTO starts); False if the mission has no such item."""
        if isinstance(mode, AutoMode):
            return mode.set_current(seq)
        if not FIRST_ITEM <= max(FIRST_ITEM, seq) < self.mission.count:
            return False
        self.resume_seq = max(FIRST_ITEM, seq)
        return True

    def _mission_changed(self, mission: Mission, mode: FlightMode) -> None:
        if isinstance(mode, AutoMode):
            mode.replace_mission(mission)
        else:
            self.resume_seq = FIRST_ITEM
            self._outside_auto = MissionState.NOT_STARTED

    # ------------------------------------------------------------------ AUTO

    def plan(self, origin: GlobalOrigin | None, limits: TargetLimits, home_ned_m: Vec3,
             settings: AutoSettings) -> MissionPlan:
        """What a new AUTO flies: the stored mission from the item it resumes at."""
        start = self.resume_seq if self.resume_seq < self.mission.count else FIRST_ITEM
        return MissionPlan(self.mission, origin, limits, home_ned_m, settings, start)

    def left(self, auto: AutoMode) -> None:
        """AUTO ends (another mode, or disarmed into another): remember where the mission stands."""
        if auto.state is MissionState.ACTIVE:
            self.resume_seq, self._outside_auto = auto.current_seq, MissionState.PAUSED
        elif auto.state is MissionState.COMPLETE:
            self.resume_seq, self._outside_auto = FIRST_ITEM, MissionState.COMPLETE

    @staticmethod
    def auto_running(mode: FlightMode) -> bool:
        return isinstance(mode, AutoMode) and mode.state is MissionState.ACTIVE

    def state(self, mode: FlightMode) -> MissionState:
        if not self.mission.present:
            return MissionState.NO_MISSION
        return mode.state if isinstance(mode, AutoMode) else self._outside_auto

    def current_seq(self, mode: FlightMode) -> int:
        return mode.current_seq if isinstance(mode, AutoMode) else self.resume_seq

    def current(self, mode: FlightMode) -> CurrentOut:
        """MISSION_CURRENT now (streamed, and sent whenever it changes)."""
        return current_message(self.mission, self.current_seq(mode), self.state(mode), mode.number is Mode.AUTO)

    def _persisted(self, outcome: MissionOutcome) -> MissionOutcome:
        if outcome.mission is None:
            return outcome
        self.store.replace(outcome.mission)
        if self.store.path is None:
            return outcome
        try:
            self.store.save()
        except (OSError, UuvError) as ex:
            self.save_errors += 1
            log.error("mission not saved to %s: %s", self.store.path, ex)
            failed = tuple(dataclasses.replace(m, result=MissionResult.ERROR) if isinstance(m, AckOut) else m
                           for m in outcome.messages)
            text = (Severity.ERROR, f"Mission not saved: {type(ex).__name__}")
            return dataclasses.replace(outcome, messages=failed, texts=outcome.texts + (text,))
        return outcome
