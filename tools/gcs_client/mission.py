"""The MAVLink mission protocol from the ground station's side: upload, download, clear, set current, start, follow.

Upload (mission type MISSION): MISSION_COUNT, then every MISSION_REQUEST_INT,
and every legacy MISSION_REQUEST, is answered with the MISSION_ITEM_INT of the
seq it names (what QGroundControl sends a vehicle that advertises
MAV_PROTOCOL_CAPABILITY_MISSION_INT), repeated and out-of-order requests
included, until the MISSION_ACK. An ACK other than ACCEPTED ends the upload
with :class:`MissionRefused`, which names the MAV_MISSION_RESULT, the item
last sent and the vehicle's STATUSTEXT reasons.

Download: MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_REQUEST_INT per
seq -> MISSION_ITEM_INT (a float MISSION_ITEM is taken too, scaled as the
autopilot scales it), then MISSION_ACK ACCEPTED. Seq 0 is the vehicle's home,
as on ArduPilot. Clear: MISSION_CLEAR_ALL -> MISSION_ACK. Set current:
MISSION_SET_CURRENT -> MISSION_CURRENT with that seq.

Timeouts and retries. Each wait for the vehicle's next message is
``item_timeout_s`` (default: the client's reply timeout); when it passes, the
last message is sent again (MISSION_COUNT before the first request, else the
item last sent, which the vehicle drops if it already has it or answers with
its ACK again if the ACK was lost), ``retries`` times in a row at most, and
then :class:`~tools.gcs_client.reports.NoVehicleError`. The vehicle runs its
own timer as well (it asks again for an item that does not come), so a lost
packet in either direction costs one timeout, never the transfer. A whole
transfer is also bounded by ``timeout_s`` (default: every message of it
timing out ``retries`` times).

Start (:func:`start`), as ArduSub users do it: arm (ArduSub arms in a pilot or
guided mode, not in AUTO), then MAV_CMD_MISSION_START (what QGroundControl's
"Start Mission" sends; ArduSub answers it only when armed), or with
``by_mode`` DO_SET_MODE AUTO. Either way the heartbeat must then show AUTO,
armed. A vehicle already in AUTO (its mission done, or another one uploaded
since) is started again with MISSION_SET_CURRENT: there ArduSub takes
MISSION_START and mode AUTO as the mode it is in, and does nothing.
:func:`follow` then reports each MISSION_ITEM_REACHED with where the vehicle
was, until MISSION_CURRENT says the mission is complete, the vehicle leaves
AUTO, or a vehicle-time limit passes.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import Cmd, Frame, Mode, MsgId, Result
from protocols.errors import UuvError
from protocols.mission import DEG_E7, LOCAL_M_E4, LOCATION_COMMANDS, MissionResult, MissionState, MissionType
from tools.gcs_client.client import REASON_WAIT_S, GcsClient
from tools.gcs_client.reports import CommandAck, NoVehicleError, StatusText, Vec3, VehicleHeartbeat, command_name
from uuv_autopilot.gnc.attitude import to_euler
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.mavlink_messages import Source
from uuv_autopilot.mission.items import Mission, MissionItem
from uuv_autopilot.mission.messages import MissionItemIn, translate

MISSION = int(MissionType.MISSION)
_NO_LINK = ("", 0)


def result_name(result: int) -> str:
    """MAV_MISSION_<NAME> of a MAV_MISSION_RESULT value (the number for one MAVLink does not define)."""
    try:
        return f"MAV_MISSION_{MissionResult(result).name}"
    except ValueError:
        return f"MAV_MISSION_RESULT {result}"


class MissionRefused(UuvError):
    """The vehicle answered a mission request with a MISSION_ACK other than ACCEPTED, or refused to start."""

    def __init__(self, operation: str, result: int | None, detail: str, statustexts: tuple[StatusText, ...] = ()):
        self.operation, self.result, self.statustexts = operation, result, statustexts
        reasons = "; ".join(s.text for s in statustexts)
        named = f"{result_name(result)} " if result is not None else ""
        super().__init__(f"mission {operation} refused: {named}{detail}"
                         f"{': ' + reasons if reasons else ' (the vehicle gave no STATUSTEXT reason)'}")


@dataclass(frozen=True)
class MissionTransfer:
    """How an upload, download or clear went; elapsed_s is wall time, answered the requests served or sent."""

    operation: str
    items: int  # MISSION_COUNT: home included
    elapsed_s: float
    answered: int
    repeats: int  # requests the vehicle made again (it lost an item or was slow), or our re-sends
    statustexts: tuple[StatusText, ...] = ()


@dataclass(frozen=True)
class ItemReached:
    """One MISSION_ITEM_REACHED and where the vehicle was (its last LOCAL_POSITION_NED and attitude)."""

    seq: int
    vehicle_time_s: float | None
    position_ned_m: Vec3 | None
    heading_deg: float | None


@dataclass(frozen=True)
class CurrentChanged:
    """MISSION_CURRENT named another item, or another mission_state."""

    seq: int
    state: int
    vehicle_time_s: float | None


@dataclass(frozen=True)
class MissionFlight:
    """How a followed mission went: the items reached in order, the MISSION_CURRENT changes, the end."""

    completed: bool
    reached: tuple[ItemReached, ...]
    currents: tuple[CurrentChanged, ...]
    vehicle_duration_s: float
    wall_duration_s: float
    reason: str = ""  # why it stopped before MISSION_CURRENT said complete
    statustexts: tuple[StatusText, ...] = ()


FlightEvent = ItemReached | CurrentChanged | StatusText


@dataclass(frozen=True)
class MissionStart:
    """What start did: each command and its answer, whether the heartbeat then showed AUTO, armed, and the
    mission's events that came meanwhile (for :func:`follow`); vehicle_time_s: when the start was sent."""

    how: str  # "MISSION_START" or "mode AUTO"
    acks: tuple[tuple[str, CommandAck], ...]
    running: bool
    events: tuple[FlightEvent, ...] = ()
    vehicle_time_s: float | None = None

    @property
    def accepted(self) -> bool:
        return all(ack.accepted for _, ack in self.acks)


def item_line(item: MissionItem) -> str:
    """One item as a person reads it: seq, command, frame, params, position (degrees, or metres in LOCAL_NED)."""
    frame = _enum_label("MAV_FRAME", item.frame)
    where = ""
    if item.command in LOCATION_COMMANDS:
        if item.frame == Frame.LOCAL_NED:
            where = f"  N {item.x / LOCAL_M_E4:.2f} E {item.y / LOCAL_M_E4:.2f} D {item.z:.2f} m"
        else:
            where = f"  lat {item.x / DEG_E7:.7f} lon {item.y / DEG_E7:.7f} alt {item.z:.2f} m"
    params = " ".join(f"{p:g}" for p in item.params)
    return f"{item.seq:4d} {command_name(item.command).removeprefix('MAV_CMD_'):<22} {frame:<24} p {params}{where}"


def _enum_label(enum_name: str, value: int) -> str:
    entry = mavlink.enums[enum_name].get(value)
    return entry.name.removeprefix("MAV_FRAME_") if entry is not None else f"{enum_name} {value}"


def _timing(gcs: GcsClient, item_timeout_s: float | None, retries: int | None) -> tuple[float, int]:
    timeout = gcs.reply_timeout_s if item_timeout_s is None else item_timeout_s
    retries = gcs.retries if retries is None else retries
    if not timeout > 0.0 or retries < 0:
        raise ValueError(f"item timeout must be > 0 s and retries >= 0, got {timeout}, {retries}")
    return timeout, retries


class _Inbox:
    """The vehicle's messages in order: a match takes the first that fits and keeps those after it for the next."""

    def __init__(self, gcs: GcsClient) -> None:
        self.gcs = gcs
        self.pending: deque = deque()

    def wait(self, match: Callable, timeout_s: float):
        """The first value match(msg) gives that is not None within timeout_s (wall), else None."""
        deadline = time.monotonic() + timeout_s
        while True:
            while self.pending:
                value = match(self.pending.popleft())
                if value is not None:
                    return value
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return None
            self.pending.extend(self.gcs.poll(remaining))


def _ack_of(msg) -> int | None:
    if msg.get_type() == "MISSION_ACK" and getattr(msg, "mission_type", 0) == MISSION:
        return int(msg.type)
    return None


def _refused(gcs: GcsClient, operation: str, result: int, detail: str) -> MissionRefused:
    gcs.poll_for(REASON_WAIT_S)
    return MissionRefused(operation, result, detail, gcs.take_statustexts())


def _item_name(item: MissionItem) -> str:
    return f"item {item.seq}: {command_name(item.command)}"


def _budget(timeout_s: float | None, messages: int, item_timeout_s: float, retries: int) -> float:
    return timeout_s if timeout_s is not None else messages * (retries + 1) * item_timeout_s


def upload(gcs: GcsClient, mission: Mission, *, item_timeout_s: float | None = None, retries: int | None = None,
           timeout_s: float | None = None) -> MissionTransfer:
    """Upload mission (seq 0 = home, as in the file); MissionRefused with the vehicle's result and reason."""
    item_timeout_s, retries = _timing(gcs, item_timeout_s, retries)
    count = mission.count
    sysid, compid = gcs.target
    gcs.poll(0.0)
    gcs.take_statustexts()
    t0 = time.monotonic()
    deadline = t0 + _budget(timeout_s, count + 1, item_timeout_s, retries)
    inbox = _Inbox(gcs)
    gcs.mav.mission_count_send(sysid, compid, count, MISSION)
    served: set[int] = set()
    last_sent: int | None = None
    answered = repeats = quiet = 0

    def match(msg):
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and getattr(msg, "mission_type", 0) == MISSION:
            return ("request", int(msg.seq))
        result = _ack_of(msg)
        return None if result is None else ("ack", result)

    while True:
        if time.monotonic() > deadline:
            raise NoVehicleError(f"mission upload of {count} items not done within {deadline - t0:.1f} s "
                                 f"({answered} requests answered){gcs.signing_hint()}")
        got = inbox.wait(match, item_timeout_s)
        if got is None:
            quiet += 1
            if quiet > retries:
                asked = "MISSION_REQUEST" if last_sent is None else f"request or MISSION_ACK after item {last_sent}"
                raise NoVehicleError(f"no {asked} after {retries + 1} tries ({item_timeout_s:g} s each): the vehicle "
                                     f"stopped answering the mission upload{gcs.signing_hint()}")
            if last_sent is None:
                gcs.mav.mission_count_send(sysid, compid, count, MISSION)
            else:
                _send_item(gcs, mission.items[last_sent])
            repeats += 1
            continue
        quiet = 0
        kind, value = got
        if kind == "ack":
            if value == MissionResult.ACCEPTED:
                if count == 0 or last_sent == count - 1:
                    gcs.poll_for(REASON_WAIT_S)  # "Flight plan received" follows the ACK
                    return MissionTransfer("upload", count, time.monotonic() - t0, answered, repeats,
                                           gcs.take_statustexts())
                continue  # an ACK left over from an earlier transfer
            detail = "at MISSION_COUNT" if last_sent is None else f"at {_item_name(mission.items[last_sent])}"
            raise _refused(gcs, "upload", value, detail)
        if not 0 <= value < count:
            continue  # not an item of this upload: the vehicle's own timer will ask for the right one
        repeats += value in served
        served.add(value)
        answered += 1
        last_sent = value
        _send_item(gcs, mission.items[value])


def _send_item(gcs: GcsClient, it: MissionItem) -> None:
    sysid, compid = gcs.target
    gcs.mav.mission_item_int_send(sysid, compid, it.seq, it.frame, it.command, it.current, it.autocontinue,
                                  it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, MISSION)


def _with_retries(inbox: _Inbox, send: Callable[[], None], match: Callable, what: str, item_timeout_s: float,
                  retries: int):
    """send, then the first match within item_timeout_s, sent again up to retries times; NoVehicleError after."""
    for _ in range(retries + 1):
        send()
        got = inbox.wait(match, item_timeout_s)
        if got is not None:
            return got
    raise NoVehicleError(f"no {what} after {retries + 1} tries ({item_timeout_s:g} s each): the vehicle stopped "
                         f"answering{inbox.gcs.signing_hint()}")


def download(gcs: GcsClient, *, item_timeout_s: float | None = None,
             retries: int | None = None) -> tuple[Mission, MissionTransfer]:
    """The vehicle's mission (seq 0 = its home now); MissionRefused if it answers with an error."""
    item_timeout_s, retries = _timing(gcs, item_timeout_s, retries)
    sysid, compid = gcs.target
    source = Source(0, _NO_LINK, sysid, compid, False)
    gcs.poll(0.0)
    gcs.take_statustexts()
    inbox = _Inbox(gcs)
    t0 = time.monotonic()

    def count_or_ack(msg):
        if msg.get_type() == "MISSION_COUNT" and getattr(msg, "mission_type", 0) == MISSION:
            return ("count", int(msg.count))
        result = _ack_of(msg)
        return None if result is None else ("ack", result)

    kind, count = _with_retries(inbox, lambda: gcs.mav.mission_request_list_send(sysid, compid, MISSION),
                                count_or_ack, "MISSION_COUNT", item_timeout_s, retries)
    if kind == "ack":
        raise _refused(gcs, "download", count, "at MISSION_REQUEST_LIST")
    items: list[MissionItem] = []
    repeats = 0
    for seq in range(count):
        tries = 0

        def item_or_ack(msg, seq=seq):
            if msg.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM") and msg.seq == seq:
                typed = translate(msg, source, 0.0)
                if isinstance(typed, MissionItemIn) and typed.item.mission_type == MISSION:
                    return ("item", typed.item)
            result = _ack_of(msg)
            return None if result is None or result == MissionResult.ACCEPTED else ("ack", result)

        def request(seq=seq):
            nonlocal tries
            tries += 1
            gcs.mav.mission_request_int_send(sysid, compid, seq, MISSION)

        kind, value = _with_retries(inbox, request, item_or_ack, f"MISSION_ITEM_INT {seq} of {count}", item_timeout_s,
                                    retries)
        if kind == "ack":
            raise _refused(gcs, "download", value, f"at item {seq} of {count}")
        repeats += tries - 1
        items.append(value)
    if count:
        gcs.mav.mission_ack_send(sysid, compid, int(MissionResult.ACCEPTED), MISSION)
    transfer = MissionTransfer("download", count, time.monotonic() - t0, count, repeats, gcs.take_statustexts())
    return Mission(tuple(items)), transfer


def clear(gcs: GcsClient, *, item_timeout_s: float | None = None, retries: int | None = None) -> MissionTransfer:
    """MISSION_CLEAR_ALL; MissionRefused with the vehicle's result (ArduPilot refuses while AUTO flies it)."""
    item_timeout_s, retries = _timing(gcs, item_timeout_s, retries)
    sysid, compid = gcs.target
    gcs.poll(0.0)
    gcs.take_statustexts()
    inbox = _Inbox(gcs)
    t0 = time.monotonic()
    tries = 0

    def send() -> None:
        nonlocal tries
        tries += 1
        gcs.mav.mission_clear_all_send(sysid, compid, MISSION)

    result = _with_retries(inbox, send, _ack_of, "MISSION_ACK to MISSION_CLEAR_ALL", item_timeout_s, retries)
    if result != MissionResult.ACCEPTED:
        raise _refused(gcs, "clear", result, "at MISSION_CLEAR_ALL")
    return MissionTransfer("clear", 0, time.monotonic() - t0, 1, tries - 1, gcs.take_statustexts())


def set_current(gcs: GcsClient, seq: int, *, item_timeout_s: float | None = None, retries: int | None = None) -> int:
    """MISSION_SET_CURRENT seq, confirmed by the MISSION_CURRENT that echoes it; MissionRefused with the reason.

    The vehicle refuses with a STATUSTEXT and no echo (ArduPilot's way), so a
    STATUSTEXT without the echo ends the wait at the first timeout.
    """
    if not 0 <= seq <= 65535:
        raise ValueError(f"a mission item number is 0..65535, got {seq}")
    item_timeout_s, retries = _timing(gcs, item_timeout_s, retries)
    sysid, compid = gcs.target
    gcs.poll(0.0)
    gcs.take_statustexts()
    inbox = _Inbox(gcs)
    for _ in range(retries + 1):
        gcs.mav.mission_set_current_send(sysid, compid, seq)
        got = inbox.wait(lambda m: m.seq if m.get_type() == "MISSION_CURRENT" and m.seq == seq else None,
                         item_timeout_s)
        if got is not None:
            return got
        texts = gcs.take_statustexts()
        if texts:
            raise MissionRefused("set current", None, f"item {seq}", texts)
    raise NoVehicleError(f"no MISSION_CURRENT {seq} after {retries + 1} MISSION_SET_CURRENTs: the vehicle stopped "
                         f"answering{gcs.signing_hint()}")


def start(gcs: GcsClient, first_seq: int = 0, *, arm: bool = True, by_mode: bool = False,
          confirm_s: float = 3.0) -> MissionStart:
    """Arm (unless armed, or arm is False), then MISSION_START from first_seq (0: where the mission stands) or,
    with by_mode, mode AUTO (after MISSION_SET_CURRENT first_seq when it is > 0). Stops at the first refusal.

    While the heartbeat is awaited (it comes once a wall second, which a lockstep stack may turn into many
    seconds of mission) the mission's messages are kept in the result, for :func:`follow` to take on.
    """
    acks: list[tuple[str, CommandAck]] = []
    how = "mode AUTO" if by_mode else "MISSION_START"
    watch = _Watch(gcs)

    def done(running: bool = False) -> MissionStart:
        return MissionStart(how, tuple(acks), running, tuple(watch.events), watch.t0)

    if not _heartbeat(gcs).armed:
        if not arm:
            raise MissionRefused("start", None, "the vehicle is disarmed (and arming was not asked for)")
        acks.append(("arm", gcs.arm()))
        if not acks[-1][1].accepted:
            return done()
        if gcs.wait_state(lambda h: h.armed, timeout_s=confirm_s) is None:
            raise NoVehicleError(f"arm was accepted but no heartbeat showed the vehicle armed within {confirm_s:g} s")
    if _heartbeat(gcs).mode == Mode.AUTO:
        # MISSION_START and mode AUTO do nothing in AUTO (ArduSub's set_mode to the mode it is in): the mission
        # starts again from first_seq (item 1 for 0) as a ground station's "set current" starts it
        how = "MISSION_SET_CURRENT (already in AUTO)"
        watch.t0 = gcs.vehicle_time_s
        set_current(gcs, first_seq)
    elif by_mode:
        if first_seq > 0:
            set_current(gcs, first_seq)
        watch.t0 = gcs.vehicle_time_s
        acks.append(("mode AUTO", gcs.set_mode(Mode.AUTO)))
    else:
        watch.t0 = gcs.vehicle_time_s
        acks.append((f"MISSION_START from item {first_seq}", gcs.command_long(Cmd.MISSION_START, (float(first_seq),))))
    if acks and not acks[-1][1].accepted:
        return done()
    deadline = time.monotonic() + confirm_s
    while time.monotonic() < deadline:
        for msg in gcs.poll(0.05):
            watch.take(msg)
        hb = _heartbeat(gcs)
        if hb.mode == Mode.AUTO and hb.armed:
            return done(True)
    return done()


def _heartbeat(gcs: GcsClient) -> VehicleHeartbeat:
    hb = gcs.telemetry().heartbeat
    if hb is None:
        raise NoVehicleError("no heartbeat from the vehicle yet: call wait_heartbeat() first")
    return hb


class _Watch:
    """The mission's messages as events: each MISSION_ITEM_REACHED stamped with the telemetry of its arrival,
    MISSION_CURRENT when it changes; complete once COMPLETE follows an ACTIVE."""

    def __init__(self, gcs: GcsClient, events: tuple[FlightEvent, ...] = (), t0: float | None = None) -> None:
        self.gcs, self.t0 = gcs, t0
        self.events: list[FlightEvent] = []
        self.active_seen = self.complete = False
        self.last: tuple[int, int] | None = None
        for event in events:
            self.record(event)

    def record(self, event: FlightEvent) -> FlightEvent:
        self.events.append(event)
        if isinstance(event, CurrentChanged):
            self.last = (event.seq, event.state)
            self.active_seen = self.active_seen or event.state == MissionState.ACTIVE
            self.complete = self.complete or (self.active_seen and event.state == MissionState.COMPLETE)
        return event

    def take(self, msg) -> FlightEvent | None:
        kind = msg.get_type()
        if kind == "MISSION_ITEM_REACHED":
            tel = self.gcs.telemetry()
            heading = math.degrees(to_euler(tel.q)[2]) if tel.q is not None else None
            return self.record(ItemReached(int(msg.seq), tel.vehicle_time_s, tel.position_ned_m, heading))
        if kind == "MISSION_CURRENT" and (int(msg.seq), int(msg.mission_state)) != self.last:
            return self.record(CurrentChanged(int(msg.seq), int(msg.mission_state), self.gcs.vehicle_time_s))
        return None


def global_origin(gcs: GcsClient, *, timeout_s: float | None = None, retries: int | None = None) -> GlobalOrigin:
    """The vehicle's GPS_GLOBAL_ORIGIN (asked for with REQUEST_MESSAGE); MissionRefused when it has none."""
    timeout_s, retries = _timing(gcs, timeout_s, retries)
    sysid, compid = gcs.target
    gcs.take_statustexts()
    inbox = _Inbox(gcs)

    def match(msg):
        if msg.get_type() == "GPS_GLOBAL_ORIGIN":
            return GlobalOrigin(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        if msg.get_type() == "COMMAND_ACK" and msg.command == Cmd.REQUEST_MESSAGE and msg.result != Result.ACCEPTED:
            return int(msg.result)
        return None

    got = _with_retries(inbox, lambda: gcs.mav.command_long_send(sysid, compid, int(Cmd.REQUEST_MESSAGE), 0,
                                                               float(MsgId.GPS_GLOBAL_ORIGIN), 0, 0, 0, 0, 0, 0),
                        match, "GPS_GLOBAL_ORIGIN", timeout_s, retries)
    if isinstance(got, int):
        gcs.poll_for(REASON_WAIT_S)
        texts = gcs.take_statustexts()
        raise MissionRefused("global origin", None, f"REQUEST_MESSAGE GPS_GLOBAL_ORIGIN -> {Result(got).name}", texts)
    return got


def follow(gcs: GcsClient, *, after: MissionStart | None = None, timeout_s: float = 3600.0,
           wall_timeout_s: float | None = None, on_event: Callable[[FlightEvent], None] | None = None) -> MissionFlight:
    """Report the running mission until MISSION_CURRENT says COMPLETE, the vehicle leaves AUTO (or disarms),
    timeout_s of vehicle time or wall_timeout_s of wall time pass; after: the start, whose events come first.
    A COMPLETE counts only after ACTIVE was seen (an older one may still be on its way)."""
    now = gcs.wait_telemetry().vehicle_time_s or 0.0
    say = on_event or (lambda event: None)
    t0 = after.vehicle_time_s if after is not None and after.vehicle_time_s is not None else now
    watch = _Watch(gcs, after.events if after is not None else (), t0)
    wall0 = time.monotonic()
    texts: list[StatusText] = []
    for early in watch.events:
        say(early)

    def finish(completed: bool, reason: str = "") -> MissionFlight:
        reached = tuple(e for e in watch.events if isinstance(e, ItemReached))
        currents = tuple(e for e in watch.events if isinstance(e, CurrentChanged))
        return MissionFlight(completed, reached, currents, (gcs.vehicle_time_s or t0) - t0,
                             time.monotonic() - wall0, reason, tuple(texts))

    def texts_now() -> None:
        for text in gcs.take_statustexts():
            texts.append(text)
            say(text)

    while True:
        for msg in gcs.poll(0.05):
            taken = watch.take(msg)
            if taken is not None:
                say(taken)
        if watch.complete:
            gcs.poll_for(REASON_WAIT_S)  # the STATUSTEXT that says so
            texts_now()
            return finish(True)
        texts_now()
        hb = gcs.telemetry().heartbeat
        if hb is not None and (hb.mode != Mode.AUTO or not hb.armed):
            why = f": {texts[-1].text}" if texts else ""
            return finish(False, f"the vehicle left the mission: {hb.mode_name}, "
                                 f"{'armed' if hb.armed else 'disarmed'}{why}")
        vt = gcs.vehicle_time_s
        if vt is not None and vt - t0 > timeout_s:
            return finish(False, f"not complete after {timeout_s:g} s of vehicle time")
        if wall_timeout_s is not None and time.monotonic() - wall0 > wall_timeout_s:
            return finish(False, f"not complete after {wall_timeout_s:g} s of wall time")
        gcs.check_fresh()
