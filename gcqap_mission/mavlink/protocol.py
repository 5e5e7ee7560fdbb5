"""Sans-IO state machines for the ground side of the MAVLink mission protocol.

Each transfer (:class:`MissionUpload`, :class:`MissionDownload`, :class:`MissionClear`), and
setting the current item (:class:`MissionSetCurrent`), is handed
decoded events and the time; it returns the events to send. Nothing here reads a clock or touches a
socket, so every failure case of the protocol is testable on a fake clock.

Driver contract::

    out = sm.start(now_s)
    while not sm.done:
        out = sm.receive(event, now_s)   # for each event from the vehicle
        out = sm.poll(now_s)             # when now_s >= sm.wakeup_s: resend, or fail
    value = sm.outcome()                 # the result, or raises the transfer's MavlinkError

Retry policy: the spec's timeouts (1.5 s default, 0.25 s while items are requested) set when a
message is resent. There is no per-item give-up (MAVSDK fails a transfer after 5 resends of one item,
which loses most uploads on a 40 %-loss link); a transfer fails when its overall ``deadline_s``
passes, or when the vehicle has sent nothing for this transfer for ``silence_s`` (it is gone, or it
dropped the transfer and its cancel was lost: a driver may then start a new transfer). A failing transfer
sends ``MISSION_ACK(OPERATION_CANCELLED)`` so that the vehicle goes idle too.

Per-exchange timeout (``adaptive_timeout``, off by default here, on in the client): while items
flow, an unanswered message is resent when its answer is later than the link's measured round trip
allows, instead of always after ``item_timeout_s``: ``min_item_timeout_s`` plus twice the median
of the last :data:`RTT_WINDOW` round trips, at most ``item_timeout_s``. Samples come only from
messages sent once (Karn's rule); a median, unlike RFC 6298's mean and deviation, is not dragged up
by the answers that only came on the vehicle's own re-request timer (those would otherwise keep the
timeout near the vehicle's 250 ms), nor by the odd held or delayed datagram. Only *when* we resend changes, never what or in which order: an upload still
answers requests and resends the last item (plus the lookahead), a download re-requests the item
it waits for. The first message (COUNT / REQUEST_LIST) and the wait for the final ACK keep the
spec's timeouts. On a 30 %-loss link most exchanges need a resend, so the timeout sets the speed:
the round trip on a loopback or a good radio is far below 250 ms. (MAVSDK's mission transfer
resends on a fixed timeout per item; see its ``MavlinkMissionTransfer``.)
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

from gcqap_mission.errors import ConfigError, MavlinkError, MissionRejected, MissionTimeout
from gcqap_mission.mission.items import MavCmd, MavResult, MissionItem, MissionResult, MissionType

_log = logging.getLogger(__name__)

DEFAULT_TIMEOUT_S = 1.5  # mission protocol spec: default timeout
ITEM_TIMEOUT_S = 0.25  # mission protocol spec: while plan items are being requested
RTT_WINDOW = 16  # round-trip samples the per-exchange timeout is taken from


# --- events: what crosses the (sans-IO) boundary -------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True)
class Count:
    """MISSION_COUNT: ``count`` items of ``mission_type``; ``opaque_id`` is the plan id (0 = none)."""

    count: int
    mission_type: int = MissionType.MISSION
    opaque_id: int = 0


@dataclass(frozen=True, slots=True, kw_only=True)
class RequestInt:
    """MISSION_REQUEST_INT (a deprecated MISSION_REQUEST decodes to this too)."""

    seq: int
    mission_type: int = MissionType.MISSION


@dataclass(frozen=True, slots=True, kw_only=True)
class ItemInt:
    """MISSION_ITEM_INT carrying ``item`` (its seq and mission_type are the item's)."""

    item: MissionItem


@dataclass(frozen=True, slots=True, kw_only=True)
class Ack:
    """MISSION_ACK with a MAV_MISSION_RESULT ``result``."""

    result: int
    mission_type: int = MissionType.MISSION
    opaque_id: int = 0


@dataclass(frozen=True, slots=True, kw_only=True)
class RequestList:
    """MISSION_REQUEST_LIST: start a download."""

    mission_type: int = MissionType.MISSION


@dataclass(frozen=True, slots=True, kw_only=True)
class ClearAll:
    """MISSION_CLEAR_ALL."""

    mission_type: int = MissionType.MISSION


MissionEvent = Count | RequestInt | ItemInt | Ack | RequestList | ClearAll


def result_name(result: int) -> str:
    """``"MAV_MISSION_DENIED"`` for 14; ``"MAV_MISSION_RESULT_<n>"`` for unknown codes."""
    try:
        return f"MAV_MISSION_{MissionResult(result).name}"
    except ValueError:
        return f"MAV_MISSION_RESULT_{result}"


def command_result_name(result: int) -> str:
    """``"MAV_RESULT_DENIED"`` for 2; ``"MAV_RESULT_<n>"`` for unknown codes (COMMAND_ACK)."""
    try:
        return f"MAV_RESULT_{MavResult(result).name}"
    except ValueError:
        return f"MAV_RESULT_{result}"


def rejected(result: int, what: str) -> MissionRejected:
    """The :class:`MissionRejected` for an error ``result`` ending ``what`` (e.g. "upload")."""
    name = result_name(result)
    return MissionRejected(f"{what} ended with {name} ({result})", result=result, result_name=name)


def _event_type(event: MissionEvent) -> int:
    if isinstance(event, ItemInt):
        return event.item.mission_type
    return event.mission_type


class Phase(Enum):
    """Where a transfer is."""

    IDLE = "idle"
    WAIT_FIRST = "wait_first"  # upload: COUNT sent, no request yet; download: REQUEST_LIST sent
    ITEMS = "items"  # items are being requested / sent
    WAIT_ACK = "wait_ack"  # upload: last item sent, waiting for the vehicle's ACK
    DONE = "done"


@dataclass(kw_only=True)
class _Transfer:
    """Shared timing, retry and completion bookkeeping."""

    mission_type: int = MissionType.MISSION
    timeout_s: float = DEFAULT_TIMEOUT_S
    item_timeout_s: float = ITEM_TIMEOUT_S
    deadline_s: float | None = None  # overall budget from start(); None = _default_deadline_s()
    silence_s: float = 5.0  # no message of this transfer this long: the vehicle dropped it
    adaptive_timeout: bool = False  # see the module docstring, "Per-exchange timeout"
    min_item_timeout_s: float = 0.02  # floor of the per-exchange timeout

    phase: Phase = field(default=Phase.IDLE, init=False)
    retries: int = field(default=0, init=False)  # messages resent on timeout
    wakeup_s: float = field(default=math.inf, init=False)  # call poll() at or after this time
    heard: bool = field(default=False, init=False)  # the vehicle answered this transfer at all
    _error: MavlinkError | None = field(default=None, init=False)
    _started_s: float = field(default=0.0, init=False)
    _heard_s: float = field(default=0.0, init=False)
    _end_s: float = field(default=math.inf, init=False)
    _resend_s: float = field(default=math.inf, init=False)
    _last: list[MissionEvent] = field(default_factory=list, init=False)  # resent on timeout
    # seq -> time of its only send so far (None once sent again: no RTT sample from it); -1 = the
    # first message (COUNT / REQUEST_LIST)
    _first_sent: dict[int, float | None] = field(default_factory=dict, init=False)
    _rtts: list[float] = field(default_factory=list, init=False)  # the last RTT_WINDOW samples

    _what = "transfer"

    def __post_init__(self) -> None:
        if self.mission_type not in tuple(MissionType):
            raise ConfigError(f"unknown mission_type {self.mission_type}", field="mission_type")

    @property
    def done(self) -> bool:
        return self.phase is Phase.DONE

    @property
    def error(self) -> MavlinkError | None:
        return self._error

    def _default_deadline_s(self) -> float:
        return 30.0

    def _begin(self, now_s: float, out: list[MissionEvent], wait_s: float) -> list[MissionEvent]:
        if self.phase is not Phase.IDLE:
            raise RuntimeError(f"{self._what} already started")
        self._started_s = self._heard_s = now_s
        budget = self.deadline_s if self.deadline_s is not None else self._default_deadline_s()
        self._end_s = now_s + budget
        self.phase = Phase.WAIT_FIRST
        return self._send(out, now_s, wait_s)

    def _send(self, out: list[MissionEvent], now_s: float, wait_s: float) -> list[MissionEvent]:
        self._last = list(out)
        self._resend_s = now_s + wait_s
        self._set_wakeup()
        return out

    def _set_wakeup(self) -> None:
        self.wakeup_s = min(self._resend_s, self._end_s, self._heard_s + self.silence_s)

    def _fail(self, error: MavlinkError, *, cancel: bool) -> list[MissionEvent]:
        _log.info("%s of %s failed: %s", self._what, MissionType(self.mission_type).name, error)
        self.phase = Phase.DONE
        self._error = error
        self.wakeup_s = math.inf
        if cancel:
            return [Ack(result=MissionResult.OPERATION_CANCELLED, mission_type=self.mission_type)]
        return []

    def _finish(self) -> None:
        self.phase = Phase.DONE
        self.wakeup_s = math.inf

    def _wait_s(self) -> float:
        if self.phase is Phase.WAIT_FIRST:
            return self.timeout_s
        if self.phase is Phase.ITEMS:
            return self.exchange_timeout_s
        return self.item_timeout_s

    @property
    def exchange_timeout_s(self) -> float:
        """The current wait for an answer while items flow (see "Per-exchange timeout")."""
        if not self.adaptive_timeout or not self._rtts:
            return self.item_timeout_s
        ordered = sorted(self._rtts)
        median = ordered[len(ordered) // 2]
        return min(self.item_timeout_s, self.min_item_timeout_s + 2.0 * median)

    def _note_sent(self, seq: int, now_s: float) -> None:
        self._first_sent[seq] = now_s if seq not in self._first_sent else None

    def _sample(self, answered_seq: int, now_s: float) -> None:
        """An answer to message ``answered_seq`` came: one RTT sample if it was sent only once."""
        sent = self._first_sent.get(answered_seq)
        if sent is None:
            return
        self._first_sent[answered_seq] = None  # one sample per send
        self._rtts.append(max(0.0, now_s - sent))
        del self._rtts[:-RTT_WINDOW]

    def _mine(self, event: MissionEvent, now_s: float) -> bool:
        """Whether ``event`` belongs to this transfer (by mission type); notes that we heard it."""
        if self.phase in (Phase.IDLE, Phase.DONE):
            return False
        kind = _event_type(event)
        if kind != self.mission_type and not (
            isinstance(self, MissionClear) and kind == MissionType.ALL
        ):
            return False
        self._heard_s = now_s
        self.heard = True
        return True

    def cancel(self, now_s: float) -> list[MissionEvent]:
        """Abandon the transfer: the vehicle is told OPERATION_CANCELLED; outcome() raises."""
        del now_s  # uniform with start/receive/poll
        if self.done:
            return []
        name = result_name(MissionResult.OPERATION_CANCELLED)
        error = MissionRejected(
            f"{self._what} cancelled by the caller",
            result=MissionResult.OPERATION_CANCELLED,
            result_name=name,
        )
        return self._fail(error, cancel=self.phase is not Phase.IDLE)

    def poll(self, now_s: float) -> list[MissionEvent]:
        """Resend what is unanswered if its timeout passed; fail at the deadline or on silence."""
        if self.done or now_s < self.wakeup_s:
            return []
        if now_s >= self._end_s:
            return self._fail(
                MissionTimeout(
                    f"{self._what} of {MissionType(self.mission_type).name} did not finish within "
                    f"{self._end_s - self._started_s:.1f} s ({self.retries} resends)"
                ),
                cancel=True,
            )
        if now_s - self._heard_s >= self.silence_s:
            return self._fail(
                MissionTimeout(
                    f"vehicle silent for {self.silence_s:.1f} s during {self._what} "
                    f"({self.retries} resends)"
                ),
                cancel=True,
            )
        if now_s < self._resend_s:
            self._set_wakeup()
            return []
        self.retries += 1
        return self._send(self._resend(), now_s, self._wait_s())

    def _resend(self) -> list[MissionEvent]:
        return list(self._last)

    def _error_ack(self, event: MissionEvent) -> list[MissionEvent] | None:
        """End on an error ACK (the vehicle went idle: no cancel needed); None if not one."""
        if isinstance(event, Ack) and event.result != MissionResult.ACCEPTED:
            return self._fail(rejected(event.result, self._what), cancel=False)
        return None


@dataclass(kw_only=True)
class UploadOutcome:
    """A completed upload: ``plan_id`` is the vehicle's opaque_id from the ACK (0 = none)."""

    count: int
    plan_id: int
    retries: int
    duration_s: float


@dataclass(kw_only=True)
class MissionUpload(_Transfer):
    """Upload ``items`` (seq 0..n-1, all of ``mission_type``); count 0 clears the plan.

    The vehicle drives: it requests each item, we answer every request (duplicates included). We
    resend COUNT until the first request, the item last sent while items flow, and the last item
    while waiting for the final ACK. An ACCEPTED ACK counts only once the last item was sent (an
    earlier one is stale or bogus and is ignored). ``all_items_sent`` tells a failed caller that
    the vehicle may have accepted the plan with its ACK lost: verify by downloading.

    Attributes:
        final_ack_retries: Resends of the last item while waiting for the ACK before giving up.
        lookahead: On an item timeout, also send the item after the one last requested. The
            vehicle either lost our item (the resend fixes it) or we lost its next request (the
            next item fixes it; the spec's in-order rule makes an early one harmless: it is taken
            if expected, else ignored and the expected one re-requested). Vehicles that cancel
            after a few re-requests of one item (the spec's 5) then survive lossy links.
            ``False`` answers requests only, as MAVSDK and QGC do.
    """

    items: Sequence[MissionItem] = ()
    final_ack_retries: int = 5
    lookahead: bool = True

    all_items_sent: bool = field(default=False, init=False)
    #: The vehicle sent ACCEPTED before our last item: it took a plan of other items (late
    #: duplicates of an earlier transfer, or a COUNT of one). Ignored here; the read-back tells.
    early_accept: bool = field(default=False, init=False)
    _outcome: UploadOutcome | None = field(default=None, init=False)
    _ack_waits: int = field(default=0, init=False)
    _last_seq: int = field(default=-1, init=False)
    _what = "upload"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.items = tuple(self.items)
        if self.mission_type == MissionType.ALL:
            raise ConfigError("cannot upload mission_type ALL", field="mission_type")
        for index, item in enumerate(self.items):
            if item.seq != index or item.mission_type != self.mission_type:
                raise ConfigError(
                    f"item {index} has seq {item.seq} and mission_type {item.mission_type}; "
                    f"expected seq {index} and mission_type {self.mission_type}",
                    field="items",
                )

    def _default_deadline_s(self) -> float:
        # Generous: a lossy link needs ~ a few item timeouts per item; the spec sets no total.
        return 15.0 + 1.0 * len(self.items)

    def start(self, now_s: float) -> list[MissionEvent]:
        self.all_items_sent = not self.items  # COUNT(0) is the whole plan (a clear)
        self._note_sent(-1, now_s)
        return self._begin(
            now_s, [Count(count=len(self.items), mission_type=self.mission_type)], self.timeout_s
        )

    def receive(self, event: MissionEvent, now_s: float) -> list[MissionEvent]:
        if not self._mine(event, now_s):
            return []
        if (out := self._error_ack(event)) is not None:
            return out
        if isinstance(event, Ack):  # ACCEPTED
            if self.all_items_sent or not self.items:
                self._outcome = UploadOutcome(
                    count=len(self.items),
                    plan_id=event.opaque_id,
                    retries=self.retries,
                    duration_s=now_s - self._started_s,
                )
                self._finish()
            else:
                _log.info("ignoring an ACCEPTED before the last item was sent (stale or early)")
                self.early_accept = True
            return []
        if isinstance(event, RequestInt):
            if not 0 <= event.seq < len(self.items):
                error = rejected(MissionResult.INVALID_SEQUENCE, "upload")
                error.args = (
                    f"vehicle requested item {event.seq} of a {len(self.items)}-item plan",
                )
                return self._fail(error, cancel=True)
            if event.seq == len(self.items) - 1:
                self.all_items_sent = True
            self._sample(event.seq - 1, now_s)  # the request for seq answers our seq - 1
            self.phase = Phase.WAIT_ACK if self.all_items_sent else Phase.ITEMS
            self._ack_waits = 0
            self._last_seq = event.seq
            self._note_sent(event.seq, now_s)
            wait_s = self.item_timeout_s if self.phase is Phase.WAIT_ACK else self._wait_s()
            return self._send([ItemInt(item=self.items[event.seq])], now_s, wait_s)
        return []  # COUNT / ITEM / REQUEST_LIST from a vehicle: not part of an upload

    def poll(self, now_s: float) -> list[MissionEvent]:
        if self.phase is Phase.WAIT_ACK and not self.done and now_s >= self.wakeup_s:
            self._ack_waits += 1
            if self._ack_waits > self.final_ack_retries and now_s < self._end_s:
                return self._fail(
                    MissionTimeout(
                        f"no MISSION_ACK after the last of {len(self.items)} items "
                        f"({self.final_ack_retries} resends): the vehicle may hold the plan"
                    ),
                    # The cancel leaves no ambiguity: a vehicle that accepted is idle and ignores
                    # it; one still waiting for the last item drops the transfer, keeping its plan.
                    cancel=True,
                )
        return super().poll(now_s)

    def _resend(self) -> list[MissionEvent]:
        nxt = self._last_seq + 1
        self._first_sent[self._last_seq] = None  # Karn: no sample from a resent message
        if self.lookahead and self.phase is Phase.ITEMS and 0 < nxt < len(self.items):
            self.all_items_sent = self.all_items_sent or nxt == len(self.items) - 1
            self._first_sent[nxt] = None
            return [ItemInt(item=self.items[self._last_seq]), ItemInt(item=self.items[nxt])]
        return super()._resend()

    def outcome(self) -> UploadOutcome:
        """The completed upload; raises the transfer's error (or RuntimeError if not done)."""
        if self._error is not None:
            raise self._error
        if self._outcome is None:
            raise RuntimeError("upload not finished")
        return self._outcome


@dataclass(kw_only=True)
class DownloadOutcome:
    """A completed download."""

    items: tuple[MissionItem, ...]
    plan_id: int
    retries: int
    duration_s: float


@dataclass(kw_only=True)
class MissionDownload(_Transfer):
    """Download the vehicle's plan of ``mission_type``: REQUEST_LIST, COUNT, items, final ACK.

    Attributes:
        expect_plan_id: The plan id we expect (0: any). Within ``timeout_s`` of the start, a COUNT
            with another non-zero opaque_id is taken for a stale duplicate of an earlier answer
            and ignored; after that any COUNT is accepted (the plan may really have changed).
    """

    expect_plan_id: int = 0

    _count: int | None = field(default=None, init=False)
    _plan_id: int = field(default=0, init=False)
    _items: list[MissionItem] = field(default_factory=list, init=False)
    _outcome: DownloadOutcome | None = field(default=None, init=False)
    _what = "download"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.mission_type == MissionType.ALL:
            raise ConfigError("cannot download mission_type ALL", field="mission_type")

    def _default_deadline_s(self) -> float:
        return 60.0

    def start(self, now_s: float) -> list[MissionEvent]:
        self._note_sent(-1, now_s)
        return self._begin(now_s, [RequestList(mission_type=self.mission_type)], self.timeout_s)

    def _complete(self, now_s: float) -> list[MissionEvent]:
        self._outcome = DownloadOutcome(
            items=tuple(self._items),
            plan_id=self._plan_id,
            retries=self.retries,
            duration_s=now_s - self._started_s,
        )
        self._finish()
        return [
            Ack(
                result=MissionResult.ACCEPTED,
                mission_type=self.mission_type,
                opaque_id=self._plan_id,
            )
        ]

    def _request_next(self, now_s: float) -> list[MissionEvent]:
        seq = len(self._items)
        out: list[MissionEvent] = [RequestInt(seq=seq, mission_type=self.mission_type)]
        self._note_sent(seq, now_s)
        return self._send(out, now_s, self._wait_s())

    def _resend(self) -> list[MissionEvent]:
        self._first_sent[len(self._items) if self._count is not None else -1] = None  # Karn
        return super()._resend()

    def receive(self, event: MissionEvent, now_s: float) -> list[MissionEvent]:
        if not self._mine(event, now_s):
            return []
        if (out := self._error_ack(event)) is not None:
            return out
        if isinstance(event, Count):
            if self._count is not None:
                return []  # a duplicate answer to a resent REQUEST_LIST
            if (
                self.expect_plan_id
                and event.opaque_id
                and event.opaque_id != self.expect_plan_id
                and now_s - self._started_s < self.timeout_s
            ):
                _log.info("ignoring a COUNT of plan %d (stale?)", event.opaque_id)
                return []
            self._count, self._plan_id = event.count, event.opaque_id
            self._sample(-1, now_s)
            self.phase = Phase.ITEMS
            if event.count == 0:
                return self._complete(now_s)
            return self._request_next(now_s)
        if isinstance(event, ItemInt) and self._count is not None:
            if event.item.seq != len(self._items):
                return []  # duplicate or out of order: ignored; the timeout re-requests
            self._sample(event.item.seq, now_s)
            self._items.append(event.item)
            if len(self._items) == self._count:
                return self._complete(now_s)
            return self._request_next(now_s)
        return []

    def outcome(self) -> DownloadOutcome:
        """The downloaded plan; raises the transfer's error (or RuntimeError if not done)."""
        if self._error is not None:
            raise self._error
        if self._outcome is None:
            raise RuntimeError("download not finished")
        return self._outcome


@dataclass(kw_only=True)
class MissionClear(_Transfer):
    """Clear the plan of ``mission_type`` (ALL clears every type): CLEAR_ALL, then ACK."""

    _plan_id: int | None = field(default=None, init=False)
    _what = "clear"

    def _default_deadline_s(self) -> float:
        return 10.0

    def start(self, now_s: float) -> list[MissionEvent]:
        return self._begin(now_s, [ClearAll(mission_type=self.mission_type)], self.timeout_s)

    def receive(self, event: MissionEvent, now_s: float) -> list[MissionEvent]:
        if not self._mine(event, now_s):
            return []
        if (out := self._error_ack(event)) is not None:
            return out
        if isinstance(event, Ack):
            self._plan_id = event.opaque_id
            self._finish()
        return []

    def outcome(self) -> int:
        """The plan id the vehicle reported for its now empty plan (0 = none); raises on error."""
        if self._error is not None:
            raise self._error
        if self._plan_id is None:
            raise RuntimeError("clear not finished")
        return self._plan_id


Transfer = MissionUpload | MissionDownload | MissionClear


# --- the current item --------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class SetCurrent:
    """COMMAND_LONG MAV_CMD_DO_SET_MISSION_CURRENT: param1 the item (param2 0: no reset)."""

    seq: int
    confirmation: int = 0


@dataclass(frozen=True, slots=True, kw_only=True)
class CommandAck:
    """COMMAND_ACK of a command (``result`` a MAV_RESULT)."""

    command: int
    result: int


@dataclass(frozen=True, slots=True, kw_only=True)
class Current:
    """MISSION_CURRENT: the item the vehicle flies to, its plan's state and the plan ids.

    Attributes:
        seq: The current item.
        total: The mission's item count (UINT16_MAX: no mission; 0 from vehicles that predate it).
        mission_state, mission_mode: MISSION_STATE, and 1 when the vehicle flies its mission.
        mission_id, fence_id, rally_points_id: The plan ids (0: none, or not reported).
    """

    seq: int
    total: int = 0
    mission_state: int = 0
    mission_mode: int = 0
    mission_id: int = 0
    fence_id: int = 0
    rally_points_id: int = 0


CurrentEvent = CommandAck | Current


@dataclass(kw_only=True)
class CurrentOutcome:
    """A current item set: the item the vehicle reports (``seq`` or one after it: it may have
    flown on), its mission's plan id, the resends and the time it took."""

    seq: int
    mission_id: int
    retries: int
    duration_s: float


@dataclass(kw_only=True)
class MissionSetCurrent:
    """Set the vehicle's current mission item (mavlink.io "Set Current Mission Item"): send
    DO_SET_MISSION_CURRENT until COMMAND_ACK (resent with confirmation + 1 every ``timeout_s``,
    ``attempts`` sends at most), then wait ``timeout_s`` for the MISSION_CURRENT the vehicle
    broadcasts on success with an item at or after ``seq``.

    A rejecting ACK ends it with :class:`MissionRejected` (``result`` the MAV_RESULT); no ACK or
    no MISSION_CURRENT in time, with :class:`MissionTimeout`.
    """

    seq: int
    timeout_s: float = 1.0
    attempts: int = 3

    done: bool = field(default=False, init=False)
    wakeup_s: float = field(default=math.inf, init=False)
    retries: int = field(default=0, init=False)
    _sent: int = field(default=0, init=False)
    _acked: bool = field(default=False, init=False)
    _started_s: float = field(default=0.0, init=False)
    _error: MavlinkError | None = field(default=None, init=False)
    _outcome: CurrentOutcome | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if not 0 <= self.seq <= 0xFFFF:
            raise ConfigError(f"item {self.seq} is not in 0..65535", field="seq")
        if self.attempts < 1 or not self.timeout_s > 0:
            raise ConfigError("attempts must be >= 1 and timeout_s > 0", field="attempts")

    def start(self, now_s: float) -> list[SetCurrent]:
        self._started_s = now_s
        return self._send(now_s)

    def _send(self, now_s: float) -> list[SetCurrent]:
        out = [SetCurrent(seq=self.seq, confirmation=self._sent)]
        self._sent += 1
        self.wakeup_s = now_s + self.timeout_s
        return out

    def _finish(self, error: MavlinkError | None, outcome: CurrentOutcome | None) -> None:
        self.done, self.wakeup_s = True, math.inf
        self._error, self._outcome = error, outcome

    def receive(self, event: CurrentEvent, now_s: float) -> list[SetCurrent]:
        if self.done:
            return []
        if isinstance(event, CommandAck):
            if event.command != MavCmd.DO_SET_MISSION_CURRENT:
                return []
            if event.result == MavResult.IN_PROGRESS:
                return []
            if event.result != MavResult.ACCEPTED:
                name = command_result_name(event.result)
                self._finish(
                    MissionRejected(
                        f"setting item {self.seq} current ended with {name} ({event.result})",
                        result=event.result,
                        result_name=name,
                    ),
                    None,
                )
                return []
            if not self._acked:
                self._acked = True
                self.wakeup_s = now_s + self.timeout_s
        elif self._acked and event.seq >= self.seq:
            self._finish(
                None,
                CurrentOutcome(
                    seq=event.seq,
                    mission_id=event.mission_id,
                    retries=self.retries,
                    duration_s=now_s - self._started_s,
                ),
            )
        return []

    def poll(self, now_s: float) -> list[SetCurrent]:
        if self.done or now_s < self.wakeup_s:
            return []
        if self._acked:
            self._finish(
                MissionTimeout(
                    f"item {self.seq} acknowledged but no MISSION_CURRENT "
                    f"reported it within {self.timeout_s:.1f} s"
                ),
                None,
            )
            return []
        if self._sent >= self.attempts:
            self._finish(
                MissionTimeout(
                    f"no COMMAND_ACK to setting item {self.seq} current after {self._sent} sends"
                ),
                None,
            )
            return []
        self.retries += 1
        return self._send(now_s)

    def outcome(self) -> CurrentOutcome:
        """The item set; raises its error (or RuntimeError if not done)."""
        if self._error is not None:
            raise self._error
        if self._outcome is None:
            raise RuntimeError("set current not finished")
        return self._outcome


__all__ = [
    "DEFAULT_TIMEOUT_S",
    "ITEM_TIMEOUT_S",
    "Ack",
    "ClearAll",
    "CommandAck",
    "Count",
    "Current",
    "CurrentEvent",
    "CurrentOutcome",
    "DownloadOutcome",
    "ItemInt",
    "MissionClear",
    "MissionDownload",
    "MissionEvent",
    "MissionSetCurrent",
    "MissionUpload",
    "Phase",
    "RequestInt",
    "RequestList",
    "SetCurrent",
    "Transfer",
    "UploadOutcome",
    "command_result_name",
    "rejected",
    "result_name",
]
