"""A minimal vehicle side of the mission protocol and a fake-clock link, for sans-IO tests.

Not the simulated vehicle (sim_vehicle/ is the real one): just enough of the spec's vehicle role
to drive the ground-side state machines through every failure case on a fake clock.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from gcqap_mission.mavlink.codec import Signing
from gcqap_mission.mavlink.protocol import (
    Ack,
    ClearAll,
    Count,
    ItemInt,
    MissionEvent,
    RequestInt,
    RequestList,
    Transfer,
)
from gcqap_mission.mission.items import MavCmd, MissionItem, MissionResult, MissionType


@dataclass(kw_only=True)
class PeerVehicle:
    """Vehicle role: double-buffered plans (a new plan replaces the old only when complete)."""

    request_timeout_s: float = 0.25
    give_up_s: float = 3.0
    reject_count_with: int | None = None  # answer COUNT with this error ACK
    reject_item_with: tuple[int, int] | None = None  # (seq, result): answer that item with error
    early_ack_after: int | None = None  # send ACCEPTED after this many items (and go idle)
    request_out_of_range: bool = False
    answer_items_after_done: bool = False
    max_retries: int | None = None  # cancel the upload after this many re-requests of one item
    rerequest_on_duplicate: bool = True
    stall_after: int | None = None  # stop requesting after this many items (a hung vehicle)
    # called with each event before the vehicle handles it (and before its answer is sent), so a
    # test can act at an exact point of a transfer instead of sleeping and hoping
    on_receive: Callable[[MissionEvent], None] | None = None

    plans: dict[int, tuple[MissionItem, ...]] = field(default_factory=dict)
    plan_ids: dict[int, int] = field(default_factory=dict)
    wakeup_s: float = math.inf
    received: list[MissionEvent] = field(default_factory=list)
    _ids: itertools.count[int] = field(default_factory=lambda: itertools.count(1000))
    _rx_type: int | None = None
    _rx_count: int = 0
    _rx_items: list[MissionItem] = field(default_factory=list)
    _rx_heard_s: float = 0.0
    _rx_retries: int = 0
    _tx_type: int | None = None

    def receive(self, event: MissionEvent, now_s: float) -> list[MissionEvent]:
        self.received.append(event)
        if self.on_receive is not None:
            self.on_receive(event)
        if isinstance(event, Count):
            if self.reject_count_with is not None:
                return [Ack(result=self.reject_count_with, mission_type=event.mission_type)]
            if event.count == 0:
                return self._commit(event.mission_type, ())
            self._rx_type, self._rx_count, self._rx_items = event.mission_type, event.count, []
            self._rx_retries = 0
            return self._request(now_s)
        if isinstance(event, ItemInt) and self._rx_type == event.item.mission_type:
            item = event.item
            if self.reject_item_with is not None and item.seq == self.reject_item_with[0]:
                self._rx_type = None
                self.wakeup_s = math.inf
                return [Ack(result=self.reject_item_with[1], mission_type=item.mission_type)]
            if item.seq < len(self._rx_items) and not self.rerequest_on_duplicate:
                return []
            if item.seq != len(self._rx_items):
                return self._request(now_s)  # out of order / duplicate: ignore, re-request
            self._rx_items.append(item)
            self._rx_retries = 0
            if self.stall_after is not None and len(self._rx_items) >= self.stall_after:
                self.wakeup_s = math.inf
                return []
            if self.early_ack_after is not None and len(self._rx_items) == self.early_ack_after:
                self._rx_type = None
                self.wakeup_s = math.inf
                return [Ack(result=MissionResult.ACCEPTED, mission_type=item.mission_type)]
            if len(self._rx_items) == self._rx_count:
                kind = self._rx_type
                self._rx_type = None
                self.wakeup_s = math.inf
                return self._commit(kind, tuple(self._rx_items))
            return self._request(now_s)
        if isinstance(event, ItemInt) and self.answer_items_after_done:
            kind = event.item.mission_type
            if self.plans.get(kind, ())[-1:] == (event.item,):
                return [
                    Ack(
                        result=MissionResult.ACCEPTED,
                        mission_type=kind,
                        opaque_id=self.plan_ids[kind],
                    )
                ]
        if isinstance(event, Ack):
            if self._rx_type == event.mission_type:
                self._rx_type = None  # cancelled
                self.wakeup_s = math.inf
            return []
        if isinstance(event, RequestList):
            items = self.plans.get(event.mission_type, ())
            return [
                Count(
                    count=len(items),
                    mission_type=event.mission_type,
                    opaque_id=self.plan_ids.get(event.mission_type, 0),
                )
            ]
        if isinstance(event, RequestInt):
            items = self.plans.get(event.mission_type, ())
            if event.seq < len(items):
                return [ItemInt(item=items[event.seq])]
            return [Ack(result=MissionResult.INVALID_SEQUENCE, mission_type=event.mission_type)]
        if isinstance(event, ClearAll):
            kinds = (0, 1, 2) if event.mission_type == 255 else (event.mission_type,)
            for kind in kinds:
                self.plans[kind] = ()
                self.plan_ids[kind] = next(self._ids)
            return [Ack(result=MissionResult.ACCEPTED, mission_type=event.mission_type)]
        return []

    def _commit(self, kind: int, items: tuple[MissionItem, ...]) -> list[MissionEvent]:
        self.plans[kind] = items
        self.plan_ids[kind] = next(self._ids)
        return [
            Ack(result=MissionResult.ACCEPTED, mission_type=kind, opaque_id=self.plan_ids[kind])
        ]

    def _request(self, now_s: float) -> list[MissionEvent]:
        assert self._rx_type is not None
        self._rx_heard_s = now_s
        self.wakeup_s = now_s + self.request_timeout_s
        seq = self._rx_count + 3 if self.request_out_of_range else len(self._rx_items)
        return [RequestInt(seq=seq, mission_type=self._rx_type)]

    def poll(self, now_s: float) -> list[MissionEvent]:
        if self._rx_type is None or now_s < self.wakeup_s:
            return []
        if now_s - self._rx_heard_s > self.give_up_s:
            self._rx_type = None  # the GCS vanished: drop the transfer, keep the old plan
            self.wakeup_s = math.inf
            return []
        if self.max_retries is not None and self._rx_retries >= self.max_retries:
            kind, self._rx_type = self._rx_type, None
            self.wakeup_s = math.inf
            return [Ack(result=MissionResult.OPERATION_CANCELLED, mission_type=kind)]
        self._rx_retries += 1
        self.wakeup_s = now_s + self.request_timeout_s
        return [RequestInt(seq=len(self._rx_items), mission_type=self._rx_type)]


Drop = Callable[[str, MissionEvent, int], bool]  # (direction "up"/"down", event, index) -> drop?
# (direction, event, index) -> delivery delays [s]: [] drops, two entries duplicate, varied reorder
Fate = Callable[[str, MissionEvent, int], list[float]]


@dataclass(kw_only=True)
class FakeLink:
    """Deliver events between a ground state machine and a PeerVehicle on a fake clock."""

    vehicle: PeerVehicle
    latency_s: float = 0.002
    drop: Drop = lambda direction, event, index: False
    fate: Fate | None = None  # overrides drop/latency when given
    sent_up: list[MissionEvent] = field(default_factory=list)  # ground -> vehicle
    sent_down: list[MissionEvent] = field(default_factory=list)  # vehicle -> ground
    now_s: float = 100.0
    _queue: list[tuple[float, int, str, MissionEvent]] = field(default_factory=list)
    _order: itertools.count[int] = field(default_factory=itertools.count)

    def _push(self, direction: str, events: list[MissionEvent]) -> None:
        log = self.sent_up if direction == "up" else self.sent_down
        for event in events:
            index = len(log)
            log.append(event)
            if self.fate is not None:
                delays = self.fate(direction, event, index)
            else:
                delays = [] if self.drop(direction, event, index) else [self.latency_s]
            for delay_s in delays:
                heapq.heappush(
                    self._queue, (self.now_s + delay_s, next(self._order), direction, event)
                )

    def inject(self, event: MissionEvent, *, at_s: float | None = None) -> None:
        """Deliver ``event`` to the ground side (a stale or foreign message)."""
        when = self.now_s if at_s is None else at_s
        heapq.heappush(self._queue, (when, next(self._order), "down", event))

    def run(self, sm: Transfer, *, limit_s: float = 600.0) -> Transfer:
        self._push("up", sm.start(self.now_s))
        end = self.now_s + limit_s
        while not sm.done:
            next_s = min(
                self._queue[0][0] if self._queue else math.inf, sm.wakeup_s, self.vehicle.wakeup_s
            )
            assert next_s < end, "transfer never finished"
            self.now_s = max(self.now_s, next_s)
            if self._queue and self._queue[0][0] <= self.now_s:
                _, _, direction, event = heapq.heappop(self._queue)
                if direction == "up":
                    self._push("down", self.vehicle.receive(event, self.now_s))
                else:
                    self._push("up", sm.receive(event, self.now_s))
            self._push("up", sm.poll(self.now_s))
            self._push("down", self.vehicle.poll(self.now_s))
        # let what is in flight land (e.g. the final ACK of a download, a cancel)
        while self._queue:
            when, _, direction, event = heapq.heappop(self._queue)
            self.now_s = max(self.now_s, when)
            if direction == "up":
                self._push("down", self.vehicle.receive(event, self.now_s))
        return sm


async def serve(
    transport,
    vehicle: PeerVehicle,
    *,
    system_id: int = 1,
    signing: Signing | None = None,
    drop: Callable[[], bool] = lambda: False,
) -> None:
    """Run ``vehicle`` behind ``transport`` (asyncio, monotonic clock) until cancelled."""
    import asyncio
    import time

    from gcqap_mission.mavlink.codec import Codec

    codec = Codec(system_id=system_id, component_id=1, signing=signing)
    gcs: tuple[int, int] | None = None

    def send(events: list[MissionEvent]) -> None:
        for event in events:
            if gcs is not None and not drop():
                transport.send(codec.encode(event, target_system=gcs[0], target_component=gcs[1]))

    last_beat = 0.0
    while True:
        now = time.monotonic()
        if now - last_beat >= 0.5:
            transport.send(codec.heartbeat())
            last_beat = now
        wait = max(0.0, min(vehicle.wakeup_s, last_beat + 0.5) - now)
        try:
            data = await asyncio.wait_for(transport.recv(), wait)
        except TimeoutError:
            data = b""
        for received in codec.decode(data) if data else []:
            if received.target_system not in (None, 0, system_id) or drop():
                continue
            gcs = (received.src_system, received.src_component)
            if isinstance(
                received.event, Count | RequestInt | ItemInt | Ack | RequestList | ClearAll
            ):
                send(vehicle.receive(received.event, time.monotonic()))
        send(vehicle.poll(time.monotonic()))


def plan(n: int, *, kind: int = MissionType.MISSION, base: int = 0) -> tuple[MissionItem, ...]:
    return tuple(
        MissionItem(
            seq=i,
            command=MavCmd.NAV_WAYPOINT,
            param1=float(i),
            param4=float("nan"),
            x=473_977_420 + 100 * i + base,
            y=85_455_940 - 50 * i,
            z=30.0 + i * 0.1,
            mission_type=kind,
        )
        for i in range(n)
    )


OLD = plan(4, base=7)


def vehicle(**kwargs: object) -> PeerVehicle:
    v = PeerVehicle(**kwargs)  # type: ignore[arg-type]
    v.plans[MissionType.MISSION] = OLD
    v.plan_ids[MissionType.MISSION] = 1
    return v
