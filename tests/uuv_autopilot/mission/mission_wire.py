"""Test helper: the mission protocol on a simulated link, real pymavlink bytes both ways, scripted ground stations.

Not a test module (no test_ prefix). :class:`VehicleEnd` is what the loop will
do with the mission messages: parse bytes, translate, handle, encode, pack.
:class:`Link` carries packets with a latency and a seeded loss. The ground
stations behave as the clients the issue names:

- :class:`MavproxyUpload`: MAVProxy's ``wp load`` (modules/lib/mission_item_protocol.py):
  MISSION_COUNT, then every MISSION_REQUEST answered with MISSION_ITEM_INT;
  MISSION_REQUEST_INT is not answered, and MAVProxy never sends again on its own.
- :class:`MavproxyDownload`: MAVProxy's ``wp list``: MISSION_REQUEST_LIST, then
  MISSION_REQUEST_INT for up to five items ahead at once, again for any not
  received within 2 s (checked every 0.5 s), duplicates dropped; no final ACK.
- :class:`SpecUpload` / :class:`SpecDownload`: the MAVLink protocol's client
  (pymavlink users, MAVSDK): one message at a time, resent after 1.5 s
  (MISSION_COUNT, MISSION_REQUEST_LIST) or 250 ms (items), at most 5 retries;
  the download ends with a MISSION_ACK.
"""

from __future__ import annotations

import abc
import random

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from protocols.mission import MissionResult  # noqa: E402
from uuv_autopilot.mavlink_messages import Source  # noqa: E402
from uuv_autopilot.mission.encode import encode  # noqa: E402
from uuv_autopilot.mission.messages import translate  # noqa: E402

GCS_SYSTEM, GCS_COMPONENT = 255, 190
VEHICLE = (1, 1)
STEP_S = 0.01
RETRIES = 5
DEFAULT_TIMEOUT_S = 1.5
ITEM_TIMEOUT_S = 0.25


def mav(system: int, component: int):
    return mavlink.MAVLink(None, srcSystem=system, srcComponent=component)


class VehicleEnd:
    """Bytes in, MissionProtocol in the middle, bytes out; records what the loop would act on."""

    def __init__(self, protocol, ctx) -> None:
        self.protocol, self.ctx = protocol, ctx
        self.mav = mav(*VEHICLE)
        self.parser = mav(0, 0)
        self.texts: list[str] = []
        self.missions: list = []
        self.set_current: list[int] = []

    def _apply(self, outcome) -> list[bytes]:
        self.texts += [t for _, t in outcome.texts]
        if outcome.mission is not None:
            self.missions.append(outcome.mission)
        if outcome.set_current is not None:
            self.set_current.append(outcome.set_current)
        return [encode(self.mav, o).pack(self.mav) for o in outcome.messages]

    def receive(self, data: bytes, now_s: float, link: int = 0) -> list[bytes]:
        out = []
        for m in self.parser.parse_buffer(data) or []:
            source = Source(link, ("127.0.0.1", 14550 + m.get_srcSystem()), m.get_srcSystem(), m.get_srcComponent(),
                            False)
            typed = translate(m, source, now_s)
            if typed is not None:
                out += self._apply(self.protocol.handle(typed, now_s, self.ctx))
        return out

    def tick(self, now_s: float) -> list[bytes]:
        return self._apply(self.protocol.update(now_s))


class Link:
    """Packets both ways, each delayed by latency_s and dropped with probability loss (seeded).

    The first packet each way always arrives: MAVProxy does not repeat the
    MISSION_COUNT or MISSION_REQUEST_LIST that starts a transfer (its user would).
    """

    def __init__(self, loss: float = 0.0, latency_s: float = 0.02, seed: int = 3) -> None:
        self.loss, self.latency_s = loss, latency_s
        self._rng = random.Random(seed)
        self._queues = {"up": [], "down": []}
        self._sent = {"up": 0, "down": 0}
        self.dropped = 0

    def send(self, direction: str, data: bytes, now_s: float) -> None:
        self._sent[direction] += 1
        if self.loss and self._sent[direction] > 1 and self._rng.random() < self.loss:
            self.dropped += 1
            return
        self._queues[direction].append((now_s + self.latency_s, data))

    def due(self, direction: str, now_s: float) -> list[bytes]:
        queue = self._queues[direction]
        ready = [d for t, d in queue if t <= now_s + 1e-12]
        self._queues[direction] = [(t, d) for t, d in queue if t > now_s + 1e-12]
        return ready


class Client(abc.ABC):
    """A scripted ground station: on_message() for what it hears, tick() for its own timers."""

    def __init__(self) -> None:
        self.mav = mav(GCS_SYSTEM, GCS_COMPONENT)
        self.parser = mav(0, 0)
        self.outbox: list = []
        self.done = False
        self.heard: list = []

    def send(self, msg) -> None:
        self.outbox.append(msg)

    def take(self) -> list[bytes]:
        out = [m.pack(self.mav) for m in self.outbox]
        self.outbox = []
        return out

    @abc.abstractmethod
    def on_message(self, m, now_s: float) -> None:
        """Handle one message from the vehicle."""

    @abc.abstractmethod
    def tick(self, now_s: float) -> None:
        """Start, and resend on the client's own timeouts."""


def fly(vehicle: VehicleEnd, client: Client, link: Link, seconds: float) -> float:
    """Run both ends until the client is done or seconds pass; the time it took."""
    t = 0.0
    client.tick(t)
    while t < seconds:
        for data in client.take():
            link.send("up", data, t)
        for data in link.due("up", t):
            for out in vehicle.receive(data, t):
                link.send("down", out, t)
        for out in vehicle.tick(t):
            link.send("down", out, t)
        for data in link.due("down", t):
            for m in client.parser.parse_buffer(data) or []:
                client.heard.append(m)
                client.on_message(m, t)
        if client.done:
            return t
        t += STEP_S
        client.tick(t)
    return t


def item_int(client_mav, item, target=VEHICLE):
    return client_mav.mission_item_int_encode(*target, item.seq, item.frame, item.command, item.current,
                                              item.autocontinue, item.param1, item.param2, item.param3, item.param4,
                                              item.x, item.y, item.z, item.mission_type)


class MavproxyUpload(Client):
    def __init__(self, items) -> None:
        super().__init__()
        self.items, self.started, self.ack = items, False, None

    def tick(self, now_s: float) -> None:
        if not self.started:
            self.started = True
            self.send(self.mav.mission_count_encode(*VEHICLE, len(self.items), 0))

    def on_message(self, m, now_s: float) -> None:
        if m.get_type() == "MISSION_REQUEST" and m.seq < len(self.items):
            self.send(item_int(self.mav, self.items[m.seq]))
        elif m.get_type() == "MISSION_ACK":
            self.ack, self.done = m.type, True


class SpecUpload(Client):
    def __init__(self, items) -> None:
        super().__init__()
        self.items, self.ack = items, None
        self.last, self.sent_s, self.retries = None, None, 0
        self.failed = False

    def _send(self, msg, now_s: float) -> None:
        self.last, self.sent_s = msg, now_s
        self.send(msg)

    def tick(self, now_s: float) -> None:
        if self.last is None:
            self._send(self.mav.mission_count_encode(*VEHICLE, len(self.items), 0), now_s)
            return
        timeout = DEFAULT_TIMEOUT_S if self.last.get_type() == "MISSION_COUNT" else ITEM_TIMEOUT_S
        if now_s - self.sent_s >= timeout:
            if self.retries >= RETRIES:
                self.failed = self.done = True
                return
            self.retries += 1
            self._send(self.last, now_s)

    def on_message(self, m, now_s: float) -> None:
        if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT") and m.seq < len(self.items):
            self.retries = 0
            self._send(item_int(self.mav, self.items[m.seq]), now_s)
        elif m.get_type() == "MISSION_ACK":
            self.ack, self.done = m.type, True


class SpecDownload(Client):
    def __init__(self) -> None:
        super().__init__()
        self.count, self.items = None, {}
        self.last, self.sent_s, self.retries = None, None, 0
        self.failed = False

    def _send(self, msg, now_s: float) -> None:
        self.last, self.sent_s = msg, now_s
        self.send(msg)

    def tick(self, now_s: float) -> None:
        if self.last is None:
            self._send(self.mav.mission_request_list_encode(*VEHICLE, 0), now_s)
            return
        timeout = DEFAULT_TIMEOUT_S if self.count is None else ITEM_TIMEOUT_S
        if now_s - self.sent_s >= timeout:
            if self.retries >= RETRIES:
                self.failed = self.done = True
                return
            self.retries += 1
            self._send(self.last, now_s)

    def _next(self, now_s: float) -> None:
        self.retries = 0
        if len(self.items) == self.count:
            self.send(self.mav.mission_ack_encode(*VEHICLE, int(MissionResult.ACCEPTED), 0))
            self.done = True
            return
        self._send(self.mav.mission_request_int_encode(*VEHICLE, len(self.items), 0), now_s)

    def on_message(self, m, now_s: float) -> None:
        if m.get_type() == "MISSION_COUNT" and self.count is None:
            self.count = m.count
            self._next(now_s)
        elif m.get_type() == "MISSION_ITEM_INT" and self.count is not None and m.seq == len(self.items):
            self.items[m.seq] = m
            self._next(now_s)


class MavproxyDownload(Client):
    def __init__(self) -> None:
        super().__init__()
        self.count, self.items, self.requested = None, {}, {}
        self.started, self.next_check_s = False, 0.5

    def have(self) -> int:
        """Items received in order from 0 (MAVProxy's loader count)."""
        n = 0
        while n in self.items:
            n += 1
        return n

    def _request_missing(self, now_s: float) -> None:
        have = self.have()
        for seq in range(have, min(have + 5, self.count)):
            if seq in self.items or now_s - self.requested.get(seq, -10.0) < 2.0:
                continue
            self.requested[seq] = now_s
            self.send(self.mav.mission_request_int_encode(*VEHICLE, seq, 0))

    def tick(self, now_s: float) -> None:
        if not self.started:
            self.started = True
            self.send(self.mav.mission_request_list_encode(*VEHICLE, 0))
        elif self.count is not None and now_s >= self.next_check_s:
            self.next_check_s = now_s + 0.5
            self._request_missing(now_s)

    def on_message(self, m, now_s: float) -> None:
        if m.get_type() == "MISSION_COUNT":
            self.count = m.count
            self._request_missing(now_s)
        elif m.get_type() == "MISSION_ITEM_INT" and self.count is not None:
            self.items.setdefault(m.seq, m)  # a duplicate is dropped
            if self.have() == self.count:
                self.done = True
            else:
                self._request_missing(now_s)
