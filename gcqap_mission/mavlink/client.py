"""The async mission client: protocol state machines + codec + transport, on a monotonic clock.

One vehicle per client; uploading to a fleet is :mod:`gcqap_mission.mavlink.fleet`.

:class:`MissionClient` uploads, downloads and clears MISSION, FENCE and RALLY plans of one vehicle
and sends a ground-station HEARTBEAT at 1 Hz while open; :meth:`MissionClient.set_current` moves
the vehicle to an item of the mission it holds. Every upload is *verified*: afterwards the
plan is downloaded and compared item by item (and by plan id), so ``UploadResult.accepted`` means
the vehicle holds exactly what was planned; a failed upload reports what the vehicle still holds.

Retries: within one transfer the state machine resends on the spec's timeouts. Across transfers,
an upload the vehicle cancelled (its own retries ran out), DENIED (it was busy) or that hit a stale
sequence is started again from MISSION_COUNT while the overall deadline allows. A rejection that a
retry cannot fix (NO_SPACE, UNSUPPORTED, INVALID_PARAMn, ...) ends at once.

Late duplicates: the mission protocol has no transfer id, so a vehicle takes any item whose seq it
expects from our system and component -- also a late duplicate of an earlier upload's item that a
lossy, duplicating or multi-path link delivers during the next upload of the same plan type (PX4
and ArduPilot alike). The vehicle then accepts a plan mixed from two. The read-back catches it;
an upload whose vehicle accepted (ACKed, even early, or went silent after our last item) and
whose read-back is not the plan sent is uploaded again, whole, up to :data:`MAX_UPLOAD_ROUNDS`
rounds within the deadline, so the vehicle is not left holding a plan no one planned.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol, TypeVar

from gcqap_mission.errors import (
    ConfigError,
    MavlinkError,
    MissionMismatch,
    MissionRejected,
    MissionTimeout,
)
from gcqap_mission.mavlink.codec import (
    AUTOPILOT_COMPONENT_ID,
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    Codec,
    Other,
    Signing,
)
from gcqap_mission.mavlink.messages import (
    ExtendedSysState,
    GlobalPosition,
    Heartbeat,
    ItemReached,
    StatusText,
)
from gcqap_mission.mavlink.params import (
    LIMIT_PARAM_GROUPS,
    LIMIT_PARAM_NAMES,
    ParamRead,
    ParamRequestRead,
    ParamValue,
    VehicleLimits,
    vehicle_limits,
)
from gcqap_mission.mavlink.protocol import (
    DEFAULT_TIMEOUT_S,
    ITEM_TIMEOUT_S,
    CommandAck,
    Current,
    CurrentEvent,
    CurrentOutcome,
    MissionClear,
    MissionDownload,
    MissionEvent,
    MissionSetCurrent,
    MissionUpload,
    SetCurrent,
    Transfer,
)
from gcqap_mission.mavlink.transport import Transport, UdpTransport
from gcqap_mission.mission.items import MissionItem, MissionResult, MissionType

_log = logging.getLogger(__name__)

_In = TypeVar("_In", contravariant=True)
_Out = TypeVar("_Out", bound="MissionEvent | SetCurrent | ParamRequestRead", covariant=True)


class _Exchange(Protocol[_In, _Out]):
    """A sans-IO command exchange (:class:`MissionSetCurrent`, :class:`ParamRead`)."""

    done: bool
    wakeup_s: float

    def start(self, now_s: float) -> Sequence[_Out]: ...

    def receive(self, event: _In, now_s: float) -> Sequence[_Out]: ...

    def poll(self, now_s: float) -> Sequence[_Out]: ...


#: Rejections a fresh transfer can fix: the vehicle gave up (its retries), was busy, or saw a
#: stale item of an earlier transfer.
RETRYABLE_RESULTS = frozenset(
    {
        MissionResult.OPERATION_CANCELLED,
        MissionResult.DENIED,
        MissionResult.INVALID_SEQUENCE,
        MissionResult.ERROR,
    }
)


#: Share of an upload's deadline kept for reading the plan back (the transfer gets the rest).
VERIFY_SHARE = 0.25
#: A read-back is not started with less than this left before the deadline.
MIN_TRANSFER_S = 0.2
#: Transfer-and-read-back rounds of one upload: a vehicle that took a plan other than the one sent
#: (late duplicates of an earlier transfer mixed in) gets the whole plan again, this often at most.
MAX_UPLOAD_ROUNDS = 3


@dataclass(frozen=True, slots=True, kw_only=True)
class DownloadResult:
    """A downloaded plan: its items and the vehicle's plan id (0 = the vehicle reports none)."""

    mission_type: int
    items: tuple[MissionItem, ...]
    plan_id: int
    retries: int
    duration_s: float


@dataclass(frozen=True, slots=True, kw_only=True)
class UploadResult:
    """The verified outcome of one upload.

    Attributes:
        mission_type: The plan type uploaded.
        accepted: The vehicle ACKed (or its ACK was lost) *and* the read-back equals ``items``.
        items: What was uploaded.
        plan_id: The vehicle's plan id of the new plan (0 if it reports none, or not accepted).
        duration_s: Wall time of upload plus verification.
        transfer_s: Wall time from the start to the end of the last transfer (its ACK or
            give-up).
        retries: Messages resent on timeout, over all attempts.
        attempts: Transfers started (more than 1 after a vehicle cancel or DENIED).
        rounds: Transfer-and-read-back rounds (more than 1 when the vehicle accepted a plan
            whose read-back was not the one sent, and it was uploaded again).
        ack_lost: The final ACK never arrived; the read-back decided.
        error: Why it was not accepted (None when accepted).
        vehicle_items: What the vehicle holds afterwards (None if it could not be read back).
        vehicle_plan_id: Its plan id (None if it could not be read back).
    """

    mission_type: int
    accepted: bool
    items: tuple[MissionItem, ...]
    plan_id: int
    duration_s: float
    retries: int
    attempts: int
    rounds: int = 1
    transfer_s: float = 0.0
    ack_lost: bool = False
    error: MavlinkError | None = None
    vehicle_items: tuple[MissionItem, ...] | None = None
    vehicle_plan_id: int | None = None

    def raise_for_error(self) -> UploadResult:
        """Raise :attr:`error` if the upload was not accepted; else return self."""
        if self.error is not None:
            raise self.error
        return self


def compare_plans(expected: Sequence[MissionItem], held: Sequence[MissionItem]) -> None:
    """Raise MissionMismatch (with the first differing seq) unless ``held`` equals ``expected``."""
    for index, (want, got) in enumerate(zip(expected, held, strict=False)):
        if want != got:
            raise MissionMismatch(
                f"item {index} differs in {', '.join(want.differences(got))}", seq=index
            )
    if len(expected) != len(held):
        raise MissionMismatch(
            f"vehicle holds {len(held)} items, {len(expected)} were uploaded",
            seq=min(len(expected), len(held)),
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class ClientOptions:
    """Settings of a :class:`MissionClient` (the same for every vehicle of a fleet upload).

    Attributes:
        system_id: Our system id (255, a GCS by convention).
        component_id: Our component id (190, mission planner).
        signing: MAVLink 2 signing; None = unsigned.
        timeout_s: Spec default timeout (COUNT / REQUEST_LIST / CLEAR_ALL resend).
        item_timeout_s: Spec timeout while items flow.
        silence_s: A transfer attempt ends when the vehicle sent nothing for it this long; a
            new attempt starts if the vehicle is alive (HEARTBEAT) and the deadline allows.
        deadline_s: Overall budget of one upload (all attempts and the read-back) or download;
            None = by size.
        heartbeat_period_s: GCS HEARTBEAT period (1 Hz); 0 disables.
        vehicle_timeout_s: A vehicle not heard from (any message) for this long is gone: a
            silent transfer is then not started again.
        lookahead: See :class:`MissionUpload`.
        adaptive_timeout: Uploads and downloads resend when an answer is late by the link's
            measured round trip rather than the spec's fixed 250 ms (see
            :mod:`gcqap_mission.mavlink.protocol`, "Per-exchange timeout").
        min_item_timeout_s: Floor of that per-exchange timeout.
    """

    system_id: int = GCS_SYSTEM_ID
    component_id: int = GCS_COMPONENT_ID
    signing: Signing | None = None
    timeout_s: float = DEFAULT_TIMEOUT_S
    item_timeout_s: float = ITEM_TIMEOUT_S
    silence_s: float = 5.0
    deadline_s: float | None = None
    heartbeat_period_s: float = 1.0
    vehicle_timeout_s: float = 5.0
    lookahead: bool = True
    adaptive_timeout: bool = True
    min_item_timeout_s: float = 0.02

    def __post_init__(self) -> None:
        for name in (
            "timeout_s",
            "item_timeout_s",
            "silence_s",
            "vehicle_timeout_s",
            "min_item_timeout_s",
        ):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0", field=name)
        if self.deadline_s is not None and not self.deadline_s > 0:
            raise ConfigError("deadline_s must be > 0", field="deadline_s")


def _mismatch(
    plan: Sequence[MissionItem], held: DownloadResult, ack_plan_id: int
) -> MissionMismatch | None:
    try:
        compare_plans(plan, held.items)
    except MissionMismatch as exc:
        return exc
    if ack_plan_id and held.plan_id and ack_plan_id != held.plan_id:
        return MissionMismatch(
            f"vehicle reports plan id {held.plan_id}, its ACK said {ack_plan_id}"
        )
    return None


class MissionClient:
    """Ground side of the mission protocol towards one vehicle (``target_system``).

    Use as ``async with MissionClient(transport, target_system=1) as client:`` or
    ``async with await MissionClient.connect("udpout:127.0.0.1:14550") as client:``.

    Args:
        transport: The datagram link (owned: closed with the client).
        target_system: The vehicle's system id.
        target_component: Its autopilot component (1).
        options: Ids, signing, timeouts (:class:`ClientOptions`).
        clock: Monotonic clock (seconds).
    """

    def __init__(
        self,
        transport: Transport,
        *,
        target_system: int = 1,
        target_component: int = AUTOPILOT_COMPONENT_ID,
        options: ClientOptions | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        opts = options if options is not None else ClientOptions()
        self.options = opts
        self._transport = transport
        self._codec = Codec(
            system_id=opts.system_id, component_id=opts.component_id, signing=opts.signing
        )
        self.target_system = target_system
        self.target_component = target_component
        self._clock = clock
        self._lock = asyncio.Lock()
        self._inbox: asyncio.Queue[MissionEvent] | None = None
        self._current_lock = asyncio.Lock()
        self._current_inbox: asyncio.Queue[CurrentEvent] | None = None
        self._param_lock = asyncio.Lock()
        self._param_inbox: asyncio.Queue[ParamValue] | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._heartbeat_seen = asyncio.Event()
        self._heard_s = -math.inf  # when anything last came from the vehicle
        self._ever_heard = False
        self._datagrams = 0  # datagrams received on the link, from anyone
        self._other_systems: set[int] = set()  # systems heard that are not the target
        self.link_error: BaseException | None = None
        #: The vehicle signs its messages while we have no key (it will ignore ours).
        self.vehicle_signs = False

    @classmethod
    async def connect(
        cls,
        url: str,
        *,
        target_system: int = 1,
        target_component: int = AUTOPILOT_COMPONENT_ID,
        options: ClientOptions | None = None,
    ) -> MissionClient:
        """A client over a fresh :class:`UdpTransport` for ``url``."""
        return cls(
            await UdpTransport.open(url),
            target_system=target_system,
            target_component=target_component,
            options=options,
        )

    # --- lifecycle ---------------------------------------------------------------------------

    async def __aenter__(self) -> MissionClient:
        self.start()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.aclose()

    def start(self) -> None:
        """Start the receive loop and the heartbeat (idempotent)."""
        if self._tasks:
            return
        self._tasks.append(asyncio.create_task(self._receive_loop()))
        if self.options.heartbeat_period_s > 0:
            self._tasks.append(asyncio.create_task(self._heartbeat_loop()))

    async def aclose(self) -> None:
        """Stop the tasks and close the transport."""
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks.clear()
        self._transport.close()

    @property
    def signing_rejected(self) -> int:
        """Frames dropped by the codec (bad/missing signature, MAVLink 1, bad CRC)."""
        return self._codec.rejected

    async def wait_heartbeat(self, timeout_s: float) -> None:
        """Wait for the vehicle's HEARTBEAT; MissionTimeout if none comes within ``timeout_s``."""
        try:
            await asyncio.wait_for(self._heartbeat_seen.wait(), timeout_s)
        except TimeoutError as exc:
            raise MissionTimeout(
                f"no HEARTBEAT from system {self.target_system} within {timeout_s:.1f} s; {self.heard()}"
            ) from exc

    async def _heartbeat_loop(self) -> None:
        while True:
            self._send_raw(self._codec.heartbeat())
            await asyncio.sleep(self.options.heartbeat_period_s)

    async def _receive_loop(self) -> None:
        while True:
            data = await self._transport.recv()
            self._datagrams += 1
            for received in self._codec.decode(data):
                if received.src_system != self.target_system:
                    self._other_systems.add(received.src_system)
                    continue
                if self.target_component and received.src_component != self.target_component:
                    continue
                if received.target_system not in (None, 0, self._codec.system_id):
                    continue  # addressed to another GCS
                self._ever_heard = True
                self._heard_s = self._clock()
                if received.signed and self.options.signing is None:
                    self.vehicle_signs = True
                if isinstance(received.event, Heartbeat):
                    self._heartbeat_seen.set()
                elif isinstance(
                    received.event,
                    Other | GlobalPosition | ItemReached | StatusText | ExtendedSysState,
                ):
                    continue  # telemetry: the link's reader takes it, not a transfer
                elif isinstance(received.event, CommandAck | Current):
                    if self._current_inbox is not None:
                        self._current_inbox.put_nowait(received.event)
                elif isinstance(received.event, ParamValue):
                    if self._param_inbox is not None:
                        self._param_inbox.put_nowait(received.event)
                elif self._inbox is not None:
                    self._inbox.put_nowait(received.event)

    def heard(self) -> str:
        """What the link has heard of the vehicle, in words, for an error that says why a
        transfer got no answer: nothing at all, only other systems, only frames it had to drop,
        or the vehicle itself (and how long ago)."""
        t = self.target_system
        if self._ever_heard:
            age_s = self._clock() - self._heard_s
            return f"system {t} was last heard {age_s:.1f} s ago"
        if self._other_systems:
            others = ", ".join(str(n) for n in sorted(self._other_systems))
            return f"heard nothing from system {t}, only from system(s) {others}"
        if self._datagrams:
            return (
                f"heard nothing from system {t}: {self._datagrams} datagram(s) came, none a "
                f"frame we could accept ({self._codec.rejected} dropped: unsigned or wrongly "
                "signed, MAVLink 1 or a bad CRC)"
            )
        return (
            "heard nothing at all (no HEARTBEAT, no reply): no vehicle answers at that address, "
            "or its answers do not reach us"
        )

    def _send_raw(self, data: bytes) -> None:
        try:
            self._transport.send(data)
        except OSError as exc:  # LinkError is an OSError too
            self.link_error = exc
            _log.warning("send failed: %s", exc)

    def _send(self, events: Sequence[MissionEvent | SetCurrent | ParamRequestRead]) -> None:
        for event in events:
            self._send_raw(
                self._codec.encode(
                    event, target_system=self.target_system, target_component=self.target_component
                )
            )

    # --- transfers ---------------------------------------------------------------------------

    async def _run(self, sm: Transfer) -> Transfer:
        """Drive ``sm`` to its end. Messages from before the start are not delivered to it."""
        self.start()
        async with self._lock:
            inbox: asyncio.Queue[MissionEvent] = asyncio.Queue()
            self._inbox = inbox
            try:
                self._send(sm.start(self._clock()))
                while not sm.done:
                    wait_s = max(0.0, sm.wakeup_s - self._clock())
                    try:
                        event = inbox.get_nowait()
                    except asyncio.QueueEmpty:
                        try:
                            event = await asyncio.wait_for(inbox.get(), wait_s)
                        except TimeoutError:
                            event = None
                    if event is not None:
                        self._send(sm.receive(event, self._clock()))
                    self._send(sm.poll(self._clock()))
            except asyncio.CancelledError:
                self._send(sm.cancel(self._clock()))
                raise
            finally:
                self._inbox = None
        return sm

    async def _retrying(
        self, make: Callable[[float], MissionDownload | MissionClear], budget_s: float
    ) -> MissionDownload | MissionClear:
        """Run transfers made by ``make(remaining_s)`` until one succeeds or may not be retried."""
        end_s = self._clock() + budget_s
        retries = 0
        while True:
            sm = make(max(0.0, end_s - self._clock()))
            await self._run(sm)
            retries += sm.retries
            if sm.error is None or not self._may_retry(sm, end_s):
                sm.retries = retries
                return sm
            await asyncio.sleep(self._backoff_s(sm.error))

    async def download(
        self,
        mission_type: int = MissionType.MISSION,
        *,
        expect_plan_id: int = 0,
        deadline_s: float | None = None,
    ) -> DownloadResult:
        """Read the vehicle's plan of ``mission_type``; raises MissionTimeout / MissionRejected.

        Args:
            mission_type: MISSION, FENCE or RALLY.
            expect_plan_id: The plan id we expect (e.g. from an upload's ACK); early COUNTs with
                another non-zero id are taken for stale duplicates (see MissionDownload).
            deadline_s: Budget of the whole download (all attempts); None = the options'
                ``deadline_s`` or 60 s.
        """
        start_s = self._clock()
        if deadline_s is None:
            deadline_s = self.options.deadline_s if self.options.deadline_s is not None else 60.0
        sm = await self._retrying(
            lambda remaining_s: MissionDownload(
                mission_type=mission_type,
                expect_plan_id=expect_plan_id,
                deadline_s=remaining_s,
                timeout_s=self.options.timeout_s,
                item_timeout_s=self.options.item_timeout_s,
                silence_s=self.options.silence_s,
                adaptive_timeout=self.options.adaptive_timeout,
                min_item_timeout_s=self.options.min_item_timeout_s,
            ),
            deadline_s,
        )
        assert isinstance(sm, MissionDownload)
        outcome = sm.outcome()  # raises the last attempt's error
        return DownloadResult(
            mission_type=mission_type,
            items=outcome.items,
            plan_id=outcome.plan_id,
            retries=sm.retries,
            duration_s=self._clock() - start_s,
        )

    async def clear(self, mission_type: int = MissionType.MISSION) -> int:
        """Clear the plan of ``mission_type`` (ALL: every type) and verify it is empty.

        Returns:
            The plan id the vehicle reports afterwards (0 = none).
        """
        sm = await self._retrying(
            lambda remaining_s: MissionClear(
                mission_type=mission_type,
                deadline_s=remaining_s,
                timeout_s=self.options.timeout_s,
                item_timeout_s=self.options.item_timeout_s,
                silence_s=self.options.silence_s,
            ),
            self.options.deadline_s if self.options.deadline_s is not None else 10.0,
        )
        sm.outcome()
        kinds = (
            (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)
            if mission_type == MissionType.ALL
            else (mission_type,)
        )
        plan_id = 0
        for kind in kinds:
            held = await self.download(kind)
            compare_plans((), held.items)
            plan_id = held.plan_id
        return plan_id

    def _left(self, final_s: float) -> float:
        """Seconds left until ``final_s``; MissionTimeout when too little is left to try."""
        left = final_s - self._clock()
        if left < MIN_TRANSFER_S:
            raise MissionTimeout("no time left to read the plan back within the deadline")
        return left

    def _may_retry(self, sm: Transfer, end_s: float) -> bool:
        error = sm.error
        if self._clock() + self.options.timeout_s >= end_s:
            return False
        if isinstance(error, MissionRejected):
            return error.result in RETRYABLE_RESULTS
        if isinstance(error, MissionTimeout):
            # The vehicle answered this transfer, or is alive (heartbeat, telemetry): it dropped
            # the transfer or we lost its cancel. A vehicle that says nothing at all is gone.
            return sm.heard or self._clock() - self._heard_s < self.options.vehicle_timeout_s
        return False

    def _backoff_s(self, error: MavlinkError | None) -> float:
        if isinstance(error, MissionRejected) and error.result == MissionResult.DENIED:
            return self.options.timeout_s  # busy with another transfer: give it time to end
        return self.options.item_timeout_s

    async def _drive(self, sm: _Exchange[_In, _Out], inbox: asyncio.Queue[_In]) -> None:
        """Run a short command exchange (set current, parameter read) to its end: what it
        sends at the start, on every event from ``inbox`` and whenever it wakes up."""
        self._send(sm.start(self._clock()))
        while not sm.done:
            try:
                event = await asyncio.wait_for(inbox.get(), max(0.0, sm.wakeup_s - self._clock()))
                self._send(sm.receive(event, self._clock()))
            except TimeoutError:
                pass
            self._send(sm.poll(self._clock()))

    async def set_current(
        self, seq: int, *, timeout_s: float = 1.0, attempts: int = 3
    ) -> CurrentOutcome:
        """Make item ``seq`` of the vehicle's mission its current one (DO_SET_MISSION_CURRENT):
        acknowledged, then reported in MISSION_CURRENT (at ``seq`` or after it: the vehicle may
        have flown on). The way to move a vehicle within a mission it flies, e.g. after a mission
        uploaded in flight with the item to continue at flagged ``current``.

        Raises:
            MissionRejected: The vehicle refused (``result`` the MAV_RESULT, e.g. 2 DENIED for an
                item it does not have). MissionTimeout: no acknowledgement after ``attempts``
                sends ``timeout_s`` apart, or no MISSION_CURRENT for the item ``timeout_s`` after it.
        """
        sm = MissionSetCurrent(seq=seq, timeout_s=timeout_s, attempts=attempts)
        self.start()
        async with self._current_lock:
            inbox: asyncio.Queue[CurrentEvent] = asyncio.Queue()
            self._current_inbox = inbox
            try:
                await self._drive(sm, inbox)
            finally:
                self._current_inbox = None
        return sm.outcome()

    async def read_params(
        self,
        names: Sequence[str],
        *,
        timeout_s: float = 0.5,
        attempts: int = 3,
        enough: Sequence[Sequence[str]] = (),
    ) -> dict[str, float]:
        """The vehicle's values of the parameters ``names`` (PARAM_REQUEST_READ by name, each
        unanswered name asked again every ``timeout_s``, ``attempts`` sends at most; done early
        once one group of ``enough`` has answered). A name the vehicle does not have is left
        out: vehicles stay silent about those."""
        sm = ParamRead(names=names, timeout_s=timeout_s, attempts=attempts, enough=enough)
        self.start()
        async with self._param_lock:
            inbox: asyncio.Queue[ParamValue] = asyncio.Queue()
            self._param_inbox = inbox
            try:
                await self._drive(sm, inbox)
            finally:
                self._param_inbox = None
        return dict(sm.values)

    async def read_limits(self, *, timeout_s: float = 0.5, attempts: int = 3) -> VehicleLimits:
        """What the vehicle's parameters say it can fly (speed, acceleration, ceiling): PX4's and
        ArduPilot's names asked at once (:data:`~gcqap_mission.mavlink.params.LIMIT_PARAMS`);
        an empty :class:`VehicleLimits` if none answered."""
        values = await self.read_params(
            LIMIT_PARAM_NAMES, timeout_s=timeout_s, attempts=attempts, enough=LIMIT_PARAM_GROUPS
        )
        return vehicle_limits(values)

    async def _verify(
        self,
        plan: tuple[MissionItem, ...],
        mission_type: int,
        ack_plan_id: int,
        error: MavlinkError | None,
        *,
        ack_lost: bool,
        final_s: float,
    ) -> tuple[DownloadResult | None, bool, MavlinkError | None]:
        """Read the plan back: (what the vehicle holds or None, accepted, the upload's error).
        Only a read-back equal to the plan makes it "accepted" -- whatever the ACKs said."""
        held: DownloadResult | None = None
        try:
            if not self._ever_heard:
                raise MissionTimeout(f"nothing heard from system {self.target_system}")
            held = await self.download(
                mission_type, expect_plan_id=ack_plan_id, deadline_s=self._left(final_s)
            )
            if error is None and _mismatch(plan, held, ack_plan_id) is not None:
                # A stale duplicate (an item of an earlier download) can spoil one read; a
                # second, independent read tells a real difference from link noise.
                first = held
                held = await self.download(
                    mission_type, expect_plan_id=ack_plan_id, deadline_s=self._left(final_s)
                )
                held = dataclasses.replace(held, retries=held.retries + first.retries)
        except MavlinkError as exc:
            if error is None or ack_lost:
                error = exc
            else:
                error.add_note(f"the vehicle's plan could not be read back: {exc}")
        if held is None:
            return None, False, error
        mismatch = _mismatch(plan, held, ack_plan_id)
        if mismatch is None:
            return held, True, None
        if error is None:
            return held, False, mismatch
        error.add_note(f"read-back: {mismatch}")
        return held, False, error

    async def upload(
        self,
        items: Sequence[MissionItem],
        mission_type: int = MissionType.MISSION,
        *,
        deadline_s: float | None = None,
    ) -> UploadResult:
        """Upload ``items`` as the plan of ``mission_type``, then verify by reading it back.

        ``accepted`` only if the read-back equals ``items`` (and the plan ids agree). Never raises
        for a failed transfer (see :attr:`UploadResult.error` and ``vehicle_items``); raises
        ConfigError for items that do not form a plan of ``mission_type`` (seq 0..n-1).

        Args:
            items: The plan.
            mission_type: MISSION, FENCE or RALLY.
            deadline_s: Budget of the whole call, transfer *and* read-back (None: the options'
                ``deadline_s``, else 15 s + 1 s per item). The transfer may use all but
                :data:`VERIFY_SHARE` of it; the read-back gets what is left. A second round
                (see the module docstring, "Late duplicates") shares the same budget.
        """
        plan = tuple(items)
        MissionUpload(items=plan, mission_type=mission_type)  # validate before any traffic
        start_s = self._clock()
        if deadline_s is None:
            deadline_s = self.options.deadline_s
        budget_s = deadline_s if deadline_s is not None else 15.0 + 1.0 * len(plan)
        final_s = start_s + budget_s  # nothing of this call runs past it
        retries = attempts = rounds = 0
        while True:
            rounds += 1
            # The transfers' share of what is left; the read-back gets the rest.
            end_s = self._clock() + (final_s - self._clock()) * (1.0 - VERIFY_SHARE)
            ack_plan_id = 0
            ack_lost = committed = False
            error: MavlinkError | None = None
            while True:
                attempts += 1
                sm = MissionUpload(
                    items=plan,
                    mission_type=mission_type,
                    deadline_s=max(0.0, end_s - self._clock()),
                    lookahead=self.options.lookahead,
                    adaptive_timeout=self.options.adaptive_timeout,
                    min_item_timeout_s=self.options.min_item_timeout_s,
                    timeout_s=self.options.timeout_s,
                    item_timeout_s=self.options.item_timeout_s,
                    silence_s=self.options.silence_s,
                )
                await self._run(sm)
                retries += sm.retries
                committed = committed or sm.early_accept
                if sm.error is None:
                    ack_plan_id, error, committed = sm.outcome().plan_id, None, True
                    break
                error = sm.error
                if isinstance(error, MissionTimeout) and sm.all_items_sent:
                    ack_lost = committed = True  # the vehicle may hold the plan: read it back
                    break
                if not self._may_retry(sm, end_s):
                    break
                _log.info("upload attempt %d failed (%s); starting again", attempts, error)
                await asyncio.sleep(self._backoff_s(error))

            transfer_s = self._clock() - start_s
            if isinstance(error, MissionTimeout) and not ack_lost:
                hint = (
                    "; the vehicle signs its messages and we have no signing key"
                    if self.vehicle_signs
                    else f"; {self.heard()}"
                )
                error = MissionTimeout(
                    f"upload of {MissionType(mission_type).name} did not finish within "
                    f"{transfer_s:.1f} s ({attempts} attempt(s), {retries} resends){hint}"
                )
            held, accepted, error = await self._verify(
                plan, mission_type, ack_plan_id, error, ack_lost=ack_lost, final_s=final_s
            )
            if held is not None:
                retries += held.retries
            if accepted or held is None or not committed or rounds >= MAX_UPLOAD_ROUNDS:
                break
            if final_s - self._clock() < MIN_TRANSFER_S + self.options.timeout_s:
                break
            # The vehicle took a plan (it ACKed) and holds something else: items of an earlier
            # transfer by us (a late duplicate: the protocol has no transfer id) mixed into ours.
            # Never leave that on the vehicle: upload the whole plan again.
            _log.warning(
                "vehicle %d accepted a %s plan that is not the one sent (%s); uploading it again",
                self.target_system,
                MissionType(mission_type).name,
                error,
            )
        return UploadResult(
            mission_type=mission_type,
            accepted=accepted,
            items=plan,
            plan_id=(held.plan_id if held is not None else ack_plan_id) if accepted else 0,
            duration_s=self._clock() - start_s,
            retries=retries,
            attempts=attempts,
            rounds=rounds,
            transfer_s=transfer_s,
            ack_lost=ack_lost,
            error=error,
            vehicle_items=held.items if held is not None else None,
            vehicle_plan_id=held.plan_id if held is not None else None,
        )


__all__ = [
    "MAX_UPLOAD_ROUNDS",
    "MIN_TRANSFER_S",
    "RETRYABLE_RESULTS",
    "VERIFY_SHARE",
    "ClientOptions",
    "DownloadResult",
    "MissionClient",
    "UploadResult",
    "compare_plans",
]
