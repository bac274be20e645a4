"""Every ground-station link of the process behind one object, for the main loop.

:class:`GroundStation` owns the :class:`~uuv_autopilot.gcs_link.GcsLink` of
each configured link, the shared :class:`~uuv_autopilot.gcs_link.Signing`
and telemetry log, the parameter protocol and one telemetry scheduler per
link (link n reads its SRn_ rates). It answers on its own what needs no
vehicle decision, as ArduPilot's GCS_MAVLINK does:

==========================  ==================================================
PARAM_REQUEST_LIST          list streamed on that link, rate-limited
PARAM_REQUEST_READ          PARAM_VALUE on that link (unknown: no reply)
PARAM_SET                   PARAM_VALUE on every link, also when refused;
                            a refusal adds a STATUSTEXT with the reason
TIMESYNC (tc1 = 0)          TIMESYNC reply on that link
REQUEST_DATA_STREAM         SRn_ rates of that link, live only
SETUP_SIGNING               applied by the link; STATUSTEXT announces it
SYSID_THISMAV change        every link sends and filters with the new id
==========================  ==================================================

Everything else (HEARTBEAT, MANUAL_CONTROL, targets, commands, SET_MODE,
SET_GPS_GLOBAL_ORIGIN) is returned by :meth:`poll` for the loop to decide;
:meth:`reply` answers on the link a message came from (COMMAND_ACK,
MESSAGE_INTERVAL), :meth:`broadcast` and :meth:`statustext` go to every link,
and :meth:`send_telemetry` sends what each link's scheduler says is due.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from protocols.ardusub import MAV_COMP_ID_AUTOPILOT1, MsgId, Severity
from uuv_autopilot.gcs_link import Clock, DatagramSocket, GcsLink, LinkSpec, LinkStats, Signing, TlogWriter
from uuv_autopilot.log_budget import LogBudget
from uuv_autopilot.mavlink_messages import (
    Inbound,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    RequestDataStream,
    SetupSigning,
    Source,
    Timesync,
)
from uuv_autopilot.mission.encode import encode_mission_current
from uuv_autopilot.params import MAX_GCS_LINKS, ParamProtocol, ParamStore, Value
from uuv_autopilot.telemetry import (
    TelemetryFrame,
    TelemetryScheduler,
    apply_request_data_stream,
    encode_attitude,
    encode_attitude_quaternion,
    encode_attitude_target,
    encode_autopilot_version,
    encode_ekf_status_report,
    encode_esc_telemetry,
    encode_global_position_int,
    encode_gps_global_origin,
    encode_heartbeat,
    encode_home_position,
    encode_local_position_ned,
    encode_named_values,
    encode_param_value,
    encode_position_target_local_ned,
    encode_servo_output_raw,
    encode_statustext,
    encode_sys_status,
    encode_system_time,
    encode_timesync_reply,
    encode_vfr_hud,
)

Encoder = Callable[[Any], Any]


def _encode(msg_id: int, mav: Any, f: TelemetryFrame) -> list[Any]:
    """The messages for one due id, [] when the frame lacks what it needs."""
    v = f.vehicle
    if msg_id == MsgId.HEARTBEAT:
        return [encode_heartbeat(mav, f.status)]
    if msg_id == MsgId.SYS_STATUS:
        return [encode_sys_status(mav, f.status)]
    if msg_id == MsgId.SYSTEM_TIME:
        return [encode_system_time(mav, f.time_s, f.unix_time_s)]
    if msg_id == MsgId.AUTOPILOT_VERSION:
        return [encode_autopilot_version(mav, f.uid)]
    if msg_id == MsgId.SERVO_OUTPUT_RAW:
        return [encode_servo_output_raw(mav, f.time_s, f.outputs)] if f.outputs else []
    if msg_id == MsgId.ESC_TELEMETRY_1_TO_4:
        return encode_esc_telemetry(mav, f.escs[:4])
    if msg_id == MsgId.ESC_TELEMETRY_5_TO_8:
        return encode_esc_telemetry(mav, f.escs)[1:]
    if msg_id == MsgId.NAMED_VALUE_FLOAT:
        return encode_named_values(mav, f.time_s, f.named_values)
    if msg_id == MsgId.GPS_GLOBAL_ORIGIN:
        return [encode_gps_global_origin(mav, f.origin, f.unix_time_s)] if f.origin else []
    if msg_id == MsgId.HOME_POSITION:
        if f.origin is None or f.home_ned_m is None:
            return []
        return [encode_home_position(mav, f.origin, f.home_ned_m, f.unix_time_s)]
    if msg_id == MsgId.EKF_STATUS_REPORT:
        return [encode_ekf_status_report(mav, f.ekf)] if f.ekf is not None else []
    if msg_id == MsgId.MISSION_CURRENT:
        return [encode_mission_current(mav, f.mission_current)] if f.mission_current is not None else []
    if msg_id in (MsgId.POSITION_TARGET_LOCAL_NED, MsgId.ATTITUDE_TARGET):
        if f.reference is None:
            return []
        fn = encode_position_target_local_ned if msg_id == MsgId.POSITION_TARGET_LOCAL_NED else encode_attitude_target
        return [fn(mav, f.reference)]
    if v is None:
        return []
    if msg_id == MsgId.ATTITUDE:
        return [encode_attitude(mav, v)]
    if msg_id == MsgId.ATTITUDE_QUATERNION:
        return [encode_attitude_quaternion(mav, v)]
    if msg_id == MsgId.LOCAL_POSITION_NED:
        return [encode_local_position_ned(mav, v)]
    if msg_id == MsgId.GLOBAL_POSITION_INT:
        return [encode_global_position_int(mav, v, f.origin, f.home_alt_m)] if f.origin else []
    if msg_id == MsgId.VFR_HUD:
        return [encode_vfr_hud(mav, v, f.status, f.origin)]
    return []


class GroundStation:
    """The GCS links, parameter protocol and telemetry streams of the autopilot."""

    def __init__(
        self,
        specs: Sequence[LinkSpec | str],
        store: ParamStore,
        now_s: float,
        *,
        signing: Signing | None = None,
        tlog_path: Path | str | None = None,
        log_budget: LogBudget | None = None,
        wall_clock: Clock = time.time,
        component_id: int = MAV_COMP_ID_AUTOPILOT1,
        socks: Sequence[DatagramSocket] | None = None,
    ) -> None:
        """socks: one open datagram endpoint per spec instead of UDP sockets (an in-process run)."""
        if socks is not None and len(socks) != len(specs):
            raise ValueError(f"give one socket per GCS link: {len(specs)} links, {len(socks)} sockets")
        if not 1 <= len(specs) <= MAX_GCS_LINKS:
            raise ValueError(
                f"give 1..{MAX_GCS_LINKS} GCS links (SR0_..SR{MAX_GCS_LINKS - 1}_ rates), got {len(specs)}")
        self.store = store
        self.signing = signing if signing is not None else Signing(wall_clock=wall_clock)
        self.tlog = TlogWriter(tlog_path, wall_clock, budget=log_budget) if tlog_path is not None else None
        self.params = ParamProtocol(store)
        system_id = store.get_int("SYSID_THISMAV")
        self.links: list[GcsLink] = []
        try:
            for i, spec in enumerate(specs):
                self.links.append(GcsLink(spec, index=i, system_id=system_id, component_id=component_id,
                                          signing=self.signing, tlog=self.tlog,
                                          sock=None if socks is None else socks[i]))
        except Exception:
            self.close()
            raise
        self.schedulers = [TelemetryScheduler(i, store, now_s) for i in range(len(self.links))]
        self._text_id = 0
        store.add_listener(self._on_param)

    def _on_param(self, name: str, value: Value) -> None:
        if name == "SYSID_THISMAV":
            for link in self.links:
                link.system_id = int(value)

    @property
    def stats(self) -> LinkStats:
        """Counters summed over every link."""
        total = LinkStats()
        for link in self.links:
            for key, value in vars(link.stats).items():
                setattr(total, key, getattr(total, key) + value)
        return total

    def poll(self, now_s: float) -> list[Inbound]:
        """Read every link (bounded), answer the protocol-level messages, return the rest in order."""
        out: list[Inbound] = []
        for link in self.links:
            for msg in link.poll(now_s):
                if not self._handled(link, msg, now_s):
                    out.append(msg)
            for value in self.params.pending(link.index, now_s):
                link.send(encode_param_value(link.mav, value))
        return out

    def _handled(self, link: GcsLink, msg: Inbound, now_s: float) -> bool:
        if isinstance(msg, ParamRequestList):
            self.params.request_list(link.index)
        elif isinstance(msg, ParamRequestRead):
            value = self.params.request_read(msg)
            if value is not None:
                link.send(encode_param_value(link.mav, value))
        elif isinstance(msg, ParamSet):
            value, reason = self.params.set(msg)
            if value is not None:
                self.broadcast(lambda mav: encode_param_value(mav, value))
            if reason is not None:
                self.statustext(Severity.WARNING, reason)
        elif isinstance(msg, Timesync):
            reply = encode_timesync_reply(link.mav, msg, int(now_s * 1e9))
            if reply is not None:
                link.send(reply)
        elif isinstance(msg, RequestDataStream):
            apply_request_data_stream(self.store, link.index, msg)
        elif isinstance(msg, SetupSigning):
            self.statustext(Severity.NOTICE, "Signing key set" if self.signing.enabled else "Signing disabled")
        else:
            return False
        return True

    def reply(self, source: Source, encoder: Encoder) -> None:
        """Send encoder(mav) on the link the message from source came in on."""
        link = self.links[source.link]
        link.send(encoder(link.mav))

    def broadcast(self, encoder: Encoder) -> None:
        """Send encoder(mav) on every link (encoded per link: each has its own sequence)."""
        for link in self.links:
            link.send(encoder(link.mav))

    def statustext(self, severity: Severity, text: str) -> None:
        """STATUSTEXT on every link; texts over 50 characters go as chunks sharing one id."""
        text_id = 0
        if len(text.encode("ascii", errors="replace")) > 50:
            self._text_id = self._text_id % 65535 + 1
            text_id = self._text_id
        for link in self.links:
            for msg in encode_statustext(link.mav, severity, text, text_id):
                link.send(msg)

    def send_telemetry(self, now_s: float, frame: TelemetryFrame) -> int:
        """Send every message due on each link now; returns how many were sent."""
        sent = 0
        for link, sched in zip(self.links, self.schedulers):
            for msg_id in sched.due(now_s):
                for msg in _encode(msg_id, link.mav, frame):
                    link.send(msg)
                    sent += 1
        return sent

    def flush(self) -> None:
        """Slow-task housekeeping: write changed parameters."""
        self.store.flush()

    def close(self) -> None:
        for link in self.links:
            link.close()
        if self.tlog is not None:
            self.tlog.close()
