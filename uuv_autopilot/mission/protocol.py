"""The MAVLink mission microservice as a pure state machine (ArduPilot's MissionItemProtocol, type MISSION).

:meth:`MissionProtocol.handle` takes one typed inbound message
(:mod:`uuv_autopilot.mission.messages`), the time in seconds and a
:class:`MissionContext`; :meth:`MissionProtocol.update` takes the time alone
(re-requests and timeouts). Both return a :class:`MissionOutcome`: the
messages to send, as data (addressed to the peer that asked, or broadcast),
STATUSTEXTs, and, when the stored mission changed, the new :class:`Mission`
for the loop to persist and give to AUTO. Nothing here reads a clock or
touches a socket.

==========================  ==========================================================================
inbound                     answer
==========================  ==========================================================================
MISSION_COUNT n             requests for 0 .. n-1, one at a time, then MISSION_ACK ACCEPTED with
                            the new mission's opaque_id and "Flight plan received"; n = 0 clears.
                            n > max_items: NO_SPACE and "Only N items are supported". The same peer
                            may restart its upload; another peer is DENIED while one runs.
MISSION_WRITE_PARTIAL_LIST  requests start .. end (end -1: the last item; end = count appends one),
                            the rest kept; a range outside the mission: ERROR; during an upload: DENIED
MISSION_ITEM(_INT) seq      the expected one: stored (upload_check refusals end the upload with their
                            result, the stored mission unchanged); out of order: the expected one is
                            requested again (not an error); a repeat of the item just stored:
                            dropped; from another peer: DENIED; the last item again after the ACK:
                            the ACK again
MISSION_REQUEST_LIST        MISSION_COUNT (home included) with the opaque_id; during an upload: DENIED
MISSION_REQUEST(_INT) seq   MISSION_ITEM_INT (the legacy MISSION_REQUEST too); seq 0 is the current
                            home; seq past the end: MISSION_COUNT then INVALID_SEQUENCE; during an
                            upload: DENIED
MISSION_CLEAR_ALL           ACCEPTED; in AUTO: ERROR (AP_Mission refuses to clear a running mission)
MISSION_SET_CURRENT seq     MISSION_CURRENT seq (broadcast; 0 restarts at item 1), or a STATUSTEXT
                            saying why not
FENCE, RALLY, other types   MISSION_ACK UNSUPPORTED of that type (ALL is accepted by MISSION_CLEAR_ALL)
MISSION_ACK                 nothing (it ends a download, which holds no state here)
==========================  ==========================================================================

Upload timeouts (MAVLink mission protocol: items 250 ms, 5 retries): while an
upload waits for an item, the request is sent again every ``item_timeout_s``;
after ``max_retries`` requests in a row go unanswered the upload is cancelled
(MISSION_ACK OPERATION_CANCELLED and ArduPilot's "Mission upload timeout"),
``(max_retries + 1) * item_timeout_s`` = 1.5 s after the last item: the
protocol's default timeout. ArduPilot itself re-requests every second and
gives up after 8 s. Downloads are driven by the ground station (its
timeouts); the vehicle answers every request as it comes, repeats included.

Which request: an upload starts with MISSION_REQUEST_INT (the MAVLink rule);
each retry switches between it and the legacy MISSION_REQUEST until the peer
answers one, which is then used for the rest of the upload. ArduPilot sends
only MISSION_REQUEST (MissionItemProtocol::queued_request_send); MAVProxy's wp
module (1.8) and MAVSDK answer MISSION_REQUEST_INT, and a client that answers
only the legacy request costs one item timeout.
A repeat of the item just stored is dropped without a new request: a peer
that answers both kinds, or resends on its own timeout, would otherwise be
asked again for each copy and send more.

Uploads are atomic here: items are staged and the stored mission changes only
when the last one is accepted (the MAVLink rule; ArduPilot writes each item as
it arrives, so a broken upload leaves a mix there). The opaque_id is
:attr:`Mission.opaque_id`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from protocols.ardusub import Severity
from protocols.mission import MissionCmd, MissionResult, MissionState, MissionType
from uuv_autopilot.mavlink_messages import Source
from uuv_autopilot.mission.items import Mission, MissionItem, upload_check
from uuv_autopilot.mission.messages import (
    MissionAckIn,
    MissionClearAll,
    MissionCount,
    MissionInbound,
    MissionItemIn,
    MissionRequest,
    MissionRequestList,
    MissionSetCurrent,
    MissionWritePartialList,
)


class TransferState(enum.Enum):
    IDLE = "idle"
    RECEIVING = "receiving"  # an upload is running: requests out, items in


@dataclass(frozen=True)
class ProtocolSettings:
    item_timeout_s: float = 0.25
    max_retries: int = 5
    # ArduPilot SITL's (and a 32 KB board's) limit: AP_Mission::num_commands_max, (19684 - 4) / 15 bytes of
    # the StorageMission areas; a 16 KB board holds 655
    max_items: int = 1312

    def __post_init__(self) -> None:
        if not self.item_timeout_s > 0.0 or self.max_retries < 0 or self.max_items < 1:
            raise ValueError(f"item_timeout_s must be > 0, max_retries >= 0, max_items >= 1; got {self}")


@dataclass(frozen=True)
class MissionContext:
    """What the protocol needs of the vehicle: home (seq 0 of a download), the current item, AUTO."""

    home: MissionItem
    current_seq: int
    state: MissionState
    auto_running: bool  # AUTO is flying the mission: clearing it is refused


@dataclass(frozen=True)
class CountOut:
    to: Source
    count: int
    mission_type: int
    opaque_id: int


@dataclass(frozen=True)
class ItemOut:
    to: Source
    item: MissionItem


@dataclass(frozen=True)
class RequestOut:
    """MISSION_REQUEST_INT, or the legacy MISSION_REQUEST (module docstring)."""

    to: Source
    seq: int
    mission_type: int
    legacy: bool = False


@dataclass(frozen=True)
class AckOut:
    to: Source
    result: MissionResult
    mission_type: int
    opaque_id: int


@dataclass(frozen=True)
class CurrentOut:
    """MISSION_CURRENT, broadcast. total excludes home, as ArduPilot counts it; in_auto: mission_mode 1, else 2."""

    seq: int
    total: int
    state: MissionState
    in_auto: bool
    mission_id: int


Outbound = CountOut | ItemOut | RequestOut | AckOut | CurrentOut


@dataclass(frozen=True)
class MissionOutcome:
    messages: tuple[Outbound, ...] = ()
    texts: tuple[tuple[Severity, str], ...] = ()
    mission: Mission | None = None  # the stored mission changed to this: persist it, give it to AUTO
    set_current: int | None = None  # MISSION_SET_CURRENT accepted: fly this item next


NOTHING = MissionOutcome()


def current_message(mission: Mission, seq: int, state: MissionState, in_auto: bool) -> CurrentOut:
    """MISSION_CURRENT for the stored mission (streamed, and sent whenever seq, state or the mission changes)."""
    if not mission.present:
        # ArduPilot names no item then (MAVProxy would print "waypoint 1" after `wp clear`)
        seq, state = 0, MissionState.NO_MISSION
    return CurrentOut(seq, max(0, mission.count - 1), state, in_auto, mission.opaque_id)


def _peer(source: Source) -> tuple[int, int, int]:
    return (source.link, source.system, source.component)


@dataclass
class _Upload:
    source: Source
    first: int  # first seq requested
    last: int  # last seq requested
    expected: int
    staged: list[MissionItem | None]
    last_request_s: float
    retries: int = 0
    legacy: bool = False  # the kind of request being sent
    answered: bool = False  # the peer answered that kind: keep it

    def request(self) -> RequestOut:
        return RequestOut(self.source, self.expected, int(MissionType.MISSION), self.legacy)


class MissionProtocol:
    """Upload, download, clear and set-current of the one stored mission (module docstring)."""

    def __init__(self, mission: Mission = Mission(), settings: ProtocolSettings = ProtocolSettings()) -> None:
        self.settings = settings
        self._mission = mission
        self._upload: _Upload | None = None
        self._last_ack: tuple[tuple[int, int, int], int, AckOut] | None = None

    @property
    def mission(self) -> Mission:
        return self._mission

    @property
    def state(self) -> TransferState:
        return TransferState.IDLE if self._upload is None else TransferState.RECEIVING

    def _ack(self, to: Source, result: MissionResult, mission_type: int = MissionType.MISSION) -> AckOut:
        opaque = self._mission.opaque_id if mission_type == MissionType.MISSION else 0
        return AckOut(to, result, int(mission_type), opaque)

    def _only_ack(self, to: Source, result: MissionResult, text: str | None = None,
                  mission_type: int = MissionType.MISSION) -> MissionOutcome:
        texts = ((Severity.WARNING, text),) if text else ()
        return MissionOutcome((self._ack(to, result, mission_type),), texts)

    def handle(self, msg: MissionInbound, now_s: float, ctx: MissionContext) -> MissionOutcome:
        """The answer to one inbound mission message addressed to this vehicle."""
        if isinstance(msg, MissionSetCurrent):
            return self.set_current(msg.seq, ctx)
        if isinstance(msg, MissionAckIn):
            return NOTHING
        mission_type = msg.item.mission_type if isinstance(msg, MissionItemIn) else msg.mission_type
        if isinstance(msg, MissionClearAll) and mission_type == MissionType.ALL:
            mission_type = MissionType.MISSION
        if mission_type != MissionType.MISSION:
            return self._only_ack(msg.source, MissionResult.UNSUPPORTED, mission_type=mission_type)
        if isinstance(msg, MissionCount):
            return self._count(msg, now_s)
        if isinstance(msg, MissionWritePartialList):
            return self._partial(msg, now_s)
        if isinstance(msg, MissionItemIn):
            return self._item(msg, now_s)
        if isinstance(msg, MissionClearAll):
            return self._clear(msg, ctx)
        if self._upload is not None:
            # someone is uploading: no reading of a half-written mission (ArduPilot)
            return self._only_ack(msg.source, MissionResult.DENIED)
        if isinstance(msg, MissionRequestList):
            return MissionOutcome((CountOut(msg.source, self._mission.count, int(MissionType.MISSION),
                                            self._mission.opaque_id),))
        return self._request(msg, ctx)

    def update(self, now_s: float) -> MissionOutcome:
        """Request the awaited item again, or give the upload up (module docstring)."""
        u = self._upload
        if u is None or now_s - u.last_request_s < self.settings.item_timeout_s:
            return NOTHING
        if u.retries >= self.settings.max_retries:
            self._upload = None
            return self._only_ack(u.source, MissionResult.OPERATION_CANCELLED, "Mission upload timeout")
        u.retries += 1
        u.last_request_s = now_s
        if not u.answered:
            u.legacy = not u.legacy
        return MissionOutcome((u.request(),))

    # ------------------------------------------------------------------ upload

    def _take_over(self, source: Source) -> MissionOutcome | None:
        """None if source may start an upload now (its own running one is dropped), else the DENIED answer."""
        if self._upload is not None:
            if _peer(self._upload.source) != _peer(source):
                return self._only_ack(source, MissionResult.DENIED)
            self._upload = None
        return None

    def _begin(self, source: Source, first: int, last: int, staged: list, now_s: float) -> MissionOutcome:
        self._upload = _Upload(source, first, last, first, staged, now_s)
        self._last_ack = None
        return MissionOutcome((self._upload.request(),))

    def _count(self, msg: MissionCount, now_s: float) -> MissionOutcome:
        refused = self._take_over(msg.source)
        if refused is not None:
            return refused
        limit = self.settings.max_items
        if msg.count > limit:
            return self._only_ack(msg.source, MissionResult.NO_SPACE, f"Only {limit} items are supported")
        if msg.count == 0:
            self._mission = Mission()
            return MissionOutcome((self._ack(msg.source, MissionResult.ACCEPTED),), mission=self._mission)
        return self._begin(msg.source, 0, msg.count - 1, [None] * msg.count, now_s)

    def _partial(self, msg: MissionWritePartialList, now_s: float) -> MissionOutcome:
        if self._upload is not None:
            return self._only_ack(msg.source, MissionResult.DENIED)
        count = self._mission.count
        end = count - 1 if msg.end_index == -1 else msg.end_index
        if not 0 <= msg.start_index <= end <= count:
            return self._only_ack(msg.source, MissionResult.ERROR,
                                  f"Flight plan update rejected: {msg.start_index}..{msg.end_index} not in 0..{count}")
        return self._begin(msg.source, msg.start_index, end, list(self._mission.items), now_s)

    def _item(self, msg: MissionItemIn, now_s: float) -> MissionOutcome:
        u = self._upload
        seq = msg.item.seq
        if u is None:
            done = self._last_ack
            if done is not None and done[0] == _peer(msg.source) and done[1] == seq:
                # our ACK was lost and the peer sent its last item again
                return MissionOutcome((done[2],))
            return NOTHING
        if _peer(u.source) != _peer(msg.source):
            return self._only_ack(msg.source, MissionResult.DENIED)
        if u.first <= seq == u.expected - 1 and u.staged[seq] == msg.item:
            return NOTHING
        if seq != u.expected:
            u.last_request_s = now_s
            return MissionOutcome((u.request(),))
        result = msg.invalid or upload_check(msg.item)
        final_count = max(len(u.staged), u.last + 1)
        if result == MissionResult.ACCEPTED and msg.item.command == MissionCmd.DO_JUMP:
            target = int(msg.item.param1)
            if target <= 0 or target >= final_count:
                result = MissionResult.ERROR
        if result != MissionResult.ACCEPTED:
            self._upload = None
            return self._only_ack(msg.source, result)
        if seq < len(u.staged):
            u.staged[seq] = msg.item
        else:
            u.staged.append(msg.item)
        u.expected += 1
        u.retries = 0
        u.answered = True
        u.last_request_s = now_s
        if u.expected <= u.last:
            return MissionOutcome((u.request(),))
        self._upload = None
        self._mission = Mission(tuple(u.staged))
        ack = self._ack(msg.source, MissionResult.ACCEPTED)
        self._last_ack = (_peer(msg.source), seq, ack)
        return MissionOutcome((ack,), ((Severity.INFO, "Flight plan received"),), mission=self._mission)

    # ------------------------------------------------------------------ download, clear, set current

    def _request(self, msg: MissionRequest, ctx: MissionContext) -> MissionOutcome:
        mission = self._mission
        if msg.seq == 0:
            item = ctx.home
        elif msg.seq < mission.count:
            item = mission.items[msg.seq]
        else:
            return MissionOutcome((CountOut(msg.source, mission.count, int(MissionType.MISSION), mission.opaque_id),
                                   self._ack(msg.source, MissionResult.INVALID_SEQUENCE)))
        flagged = MissionItem(item.seq, item.frame, item.command, int(msg.seq == ctx.current_seq), item.autocontinue,
                              *item.params, item.x, item.y, item.z, int(MissionType.MISSION))
        return MissionOutcome((ItemOut(msg.source, flagged),))

    def _clear(self, msg: MissionClearAll, ctx: MissionContext) -> MissionOutcome:
        refused = self._take_over(msg.source)
        if refused is not None:
            return refused
        if ctx.auto_running:
            return self._only_ack(msg.source, MissionResult.ERROR, "Mission clear refused in AUTO: change mode first")
        self._mission = Mission()
        return MissionOutcome((self._ack(msg.source, MissionResult.ACCEPTED),), mission=self._mission)

    def set_current(self, seq: int, ctx: MissionContext) -> MissionOutcome:
        """MISSION_SET_CURRENT, or MAV_CMD_DO_SET_MISSION_CURRENT param1 (ACCEPTED iff set_current is given)."""
        count = self._mission.count
        if count <= 1:
            return MissionOutcome(texts=((Severity.WARNING, "Set current: no mission, upload one first"),))
        if not 0 <= seq < count:
            return MissionOutcome(texts=((Severity.WARNING, f"Set current: item {seq} not in 0..{count - 1}"),))
        # ArduPilot echoes the seq asked for (ground stations take it as the ACK), 0 included
        current = CurrentOut(seq, count - 1, ctx.state, ctx.auto_running, self._mission.opaque_id)
        return MissionOutcome((current,), set_current=max(1, seq))
