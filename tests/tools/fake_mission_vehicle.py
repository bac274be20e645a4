"""A vehicle that serves the mission protocol for ground-station tests: the autopilot's own GcsLink, its pure
MissionProtocol and its mission encoders on a real UDP socket, in a thread, with packets dropped on request.

Faults: ``drop_out`` names outbound messages to lose once each, as (message type, seq) with seq None for a
MISSION_ACK; ``drop_in`` inbound ones, as (message type, seq); ``silent`` answers no mission message at all.
Every mission message both ways is recorded (type, seq) in ``sent`` and ``received``.
"""

from __future__ import annotations

import threading
import time

from protocols.ardusub import Mode, Severity
from protocols.mission import MissionState
from uuv_autopilot.gcs_link import GcsLink
from uuv_autopilot.mission.encode import encode
from uuv_autopilot.mission.items import Mission, home_item
from uuv_autopilot.mission.messages import MissionInbound, MissionItemIn
from uuv_autopilot.mission.protocol import (
    AckOut,
    CountOut,
    CurrentOut,
    ItemOut,
    MissionContext,
    MissionProtocol,
    ProtocolSettings,
    RequestOut,
)
from uuv_autopilot.telemetry import StatusSnapshot, encode_heartbeat, encode_statustext

_TYPES = {CountOut: "MISSION_COUNT", ItemOut: "MISSION_ITEM_INT", AckOut: "MISSION_ACK", CurrentOut: "MISSION_CURRENT"}


def _out_key(out) -> tuple[str, int | None]:
    if isinstance(out, RequestOut):
        return ("MISSION_REQUEST" if out.legacy else "MISSION_REQUEST_INT", out.seq)
    if isinstance(out, ItemOut):
        return ("MISSION_ITEM_INT", out.item.seq)
    return (_TYPES[type(out)], getattr(out, "seq", None))


def _in_key(msg) -> tuple[str, int | None]:
    name = type(msg).__name__
    if isinstance(msg, MissionItemIn):
        return ("MISSION_ITEM_FLOAT" if msg.from_float else "MISSION_ITEM_INT", msg.item.seq)
    return (name, getattr(msg, "seq", None))


class FakeMissionVehicle:
    def __init__(self, gcs_port: int, *, mission: Mission = Mission(), max_items: int = 700,
                 drop_out: tuple[tuple[str, int | None], ...] = (), drop_in: tuple[tuple[str, int | None], ...] = (),
                 silent: bool = False) -> None:
        self.link = GcsLink(f"udpout:127.0.0.1:{gcs_port}")
        self.protocol = MissionProtocol(mission, ProtocolSettings(max_items=max_items))
        self.drop_out, self.drop_in = list(drop_out), list(drop_in)
        self.silent = silent
        self.sent: list[tuple[str, int | None]] = []
        self.received: list[tuple[str, int | None]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._text_id = 0

    @property
    def mission(self) -> Mission:
        return self.protocol.mission

    def __enter__(self) -> FakeMissionVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.link.close()

    def _send(self, outcome) -> None:
        for severity, text in outcome.texts:
            self._text(severity, text)
        for out in outcome.messages:
            key = _out_key(out)
            if key in self.drop_out:
                self.drop_out.remove(key)
                continue
            self.sent.append(key)
            self.link.send(encode(self.link.mav, out))

    def _text(self, severity: Severity, text: str) -> None:
        self._text_id += 1
        for m in encode_statustext(self.link.mav, severity, text, self._text_id):
            self.link.send(m)

    def _context(self) -> MissionContext:
        return MissionContext(home_item(None, (0.0, 0.0, 0.0)), 1, MissionState.NOT_STARTED, False)

    def _run(self) -> None:
        last_hb = -1.0
        status = StatusSnapshot(armed=False, mode=Mode.MANUAL, failsafe_active=False, state_healthy=True,
                                escs_healthy=True)
        while not self._stop.is_set():
            now = time.monotonic()
            for msg in self.link.poll(now):
                if not isinstance(msg, MissionInbound):
                    continue
                key = _in_key(msg)
                if key in self.drop_in:
                    self.drop_in.remove(key)
                    continue
                self.received.append(key)
                if not self.silent:
                    self._send(self.protocol.handle(msg, now, self._context()))
            if not self.silent:
                self._send(self.protocol.update(now))
            if now - last_hb >= 0.2:
                last_hb = now
                self.link.send(encode_heartbeat(self.link.mav, status))
            time.sleep(0.001)
