"""MissionClient over the in-memory transport against the test peer (real codec, real asyncio)."""

from __future__ import annotations

import asyncio
import random
import time
from collections.abc import AsyncIterator, Callable

import pytest

from gcqap_mission.errors import ConfigError, MissionMismatch, MissionRejected, MissionTimeout
from gcqap_mission.mavlink.client import (
    ClientOptions,
    MissionClient,
    UploadResult,
    compare_plans,
)
from gcqap_mission.mavlink.codec import Codec, Signing
from gcqap_mission.mavlink.protocol import Ack, Count, ItemInt, MissionEvent
from gcqap_mission.mavlink.transport import MemoryTransport, UdpUrl, memory_pair
from gcqap_mission.mission.items import MissionItem, MissionResult, MissionType
from tests.support.mission_peer import OLD, PeerVehicle, plan, serve, vehicle

FAST = ClientOptions(timeout_s=0.3, item_timeout_s=0.05, silence_s=1.0, heartbeat_period_s=0.2)


class FrozenClock:
    """A client clock that stands still: no timeout of the client can fire, so every resend or
    new attempt in a test run on it comes from what the vehicle sent, never from machine load."""

    def __init__(self, now_s: float = 1000.0) -> None:
        self.now_s = now_s

    def __call__(self) -> float:
        return self.now_s


class Rig:
    def __init__(
        self,
        v: PeerVehicle,
        options: ClientOptions = FAST,
        *,
        clock: Callable[[], float] = time.monotonic,
        **serve_kw: object,
    ) -> None:
        self.vehicle = v
        ground, air = memory_pair()
        self.ground, self.air = ground, air
        self.client = MissionClient(ground, target_system=1, options=options, clock=clock)
        self.task = asyncio.create_task(serve(air, v, **serve_kw))  # type: ignore[arg-type]


@pytest.fixture
async def rig() -> AsyncIterator[Rig]:
    r = Rig(vehicle())
    async with r.client:
        yield r
    r.task.cancel()


async def test_upload_download_clear_round_trip(rig: Rig) -> None:
    items = plan(12)
    result = await rig.client.upload(items)
    assert result.accepted and result.error is None
    assert result.vehicle_items == items == rig.vehicle.plans[0]
    assert result.plan_id == rig.vehicle.plan_ids[0] == result.vehicle_plan_id
    assert result.attempts == 1
    down = await rig.client.download()
    assert down.items == items and down.plan_id == result.plan_id
    fence = plan(5, kind=MissionType.FENCE)
    assert (await rig.client.upload(fence, MissionType.FENCE)).accepted
    assert rig.vehicle.plans[1] == fence and rig.vehicle.plans[0] == items
    await rig.client.clear(MissionType.FENCE)
    assert rig.vehicle.plans[1] == () and rig.vehicle.plans[0] == items
    await rig.client.clear(MissionType.ALL)
    assert rig.vehicle.plans[0] == ()


async def test_rejected_upload_reports_what_vehicle_still_holds() -> None:
    r = Rig(vehicle(reject_item_with=(2, MissionResult.NO_SPACE)))
    async with r.client:
        result = await r.client.upload(plan(6))
    r.task.cancel()
    assert not result.accepted
    assert isinstance(result.error, MissionRejected) and result.error.result == 4
    assert result.vehicle_items == OLD and result.vehicle_plan_id == 1
    assert result.attempts == 1  # NO_SPACE: a retry cannot help
    with pytest.raises(MissionRejected):
        result.raise_for_error()


async def test_vehicle_cancel_is_retried_with_a_new_transfer() -> None:
    v = vehicle(reject_item_with=(2, MissionResult.OPERATION_CANCELLED))

    def heal(event: MissionEvent) -> None:
        """The COUNT of a new transfer after the cancelled one: this time, accept the plan."""
        if isinstance(event, Count) and any(isinstance(e, ItemInt) for e in v.received):
            v.reject_item_with = None

    v.on_receive = heal
    r = Rig(v, clock=FrozenClock())
    async with r.client:
        result = await r.client.upload(plan(6))
    r.task.cancel()
    assert result.accepted and result.attempts == 2 and r.vehicle.plans[0] == plan(6)
    assert result.retries == 0  # the frozen clock: the new attempt came from the cancel alone


async def test_lossy_link_uploads_verified_or_clean_failure() -> None:
    rng = random.Random(3)
    r = Rig(vehicle(request_timeout_s=0.05), drop=lambda: rng.random() < 0.3)
    accepted = 0
    async with r.client:
        for trial in range(5):
            items = plan(8, base=trial)
            before = r.vehicle.plans[0]
            result = await r.client.upload(items)
            if result.accepted:
                accepted += 1
                assert r.vehicle.plans[0] == items
            else:
                assert r.vehicle.plans[0] == before
    r.task.cancel()
    assert accepted >= 4


async def test_silent_vehicle_fails_with_timeout() -> None:
    ground, _air = memory_pair()
    async with MissionClient(ground, options=FAST) as client:
        result = await client.upload(plan(3))
        with pytest.raises(MissionTimeout):
            await client.download()
    assert isinstance(result.error, MissionTimeout) and not result.accepted
    assert result.vehicle_items is None and result.attempts == 1
    assert "heard nothing at all" in str(result.error), result.error


async def test_a_timeout_says_which_systems_were_heard_instead() -> None:
    """Only another system's HEARTBEAT comes (a wrong system id): the timeout says so."""
    ground, air = memory_pair()
    other = Codec(system_id=7, component_id=1)
    async with MissionClient(ground, options=FAST) as client:
        air.send(other.heartbeat())
        await _settle(ground)
        result = await client.upload(plan(3))
        with pytest.raises(MissionTimeout, match=r"only from system\(s\) 7"):
            await client.wait_heartbeat(0.01)
    assert isinstance(result.error, MissionTimeout)
    assert "heard nothing from system 1, only from system(s) 7" in str(result.error)


async def test_a_timeout_counts_the_frames_it_had_to_drop() -> None:
    """The vehicle's frames all fail our signature check: heard, but nothing accepted."""
    ground, air = memory_pair()
    signed = ClientOptions(
        timeout_s=0.3,
        item_timeout_s=0.05,
        silence_s=1.0,
        heartbeat_period_s=0.2,
        signing=Signing(key=bytes(range(32)), link_id=0),
    )
    async with MissionClient(ground, options=signed) as client:
        air.send(Codec(system_id=1, component_id=1).heartbeat())  # unsigned
        await _settle(ground)
        result = await client.upload(plan(3))
    assert "heard nothing from system 1: 1 datagram(s) came" in str(result.error), result.error
    assert "1 dropped" in str(result.error)


async def _settle(transport: MemoryTransport) -> None:
    """Until the client's receive loop has read (and so handled) everything sent to it."""
    while transport.pending:
        await asyncio.sleep(0)


def _inject_at_item(v: PeerVehicle, seq: int, send: Callable[[], None]) -> list[int]:
    """Call ``send`` when the vehicle receives item ``seq``: mid-transfer, before its next REQUEST
    (the link is in order, so the client reads what ``send`` sent first). Returns a log of it."""
    sent: list[int] = []

    def tap(event: MissionEvent) -> None:
        if isinstance(event, ItemInt) and event.item.seq == seq and not sent:
            send()
            sent.append(seq)

    v.on_receive = tap
    return sent


def _denied(codec: Codec, *, target_system: int) -> bytes:
    return codec.encode(
        Ack(result=MissionResult.DENIED), target_system=target_system, target_component=190
    )


async def test_messages_from_other_systems_and_stale_ones_are_ignored() -> None:
    """A DENIED from another system, one addressed to another GCS (both mid-transfer) and a stale
    one from before the transfer all leave the upload alone: one attempt, no resend (the client's
    clock stands still, so nothing but such an ACK could start a second attempt)."""
    other, same = Codec(system_id=9, component_id=1), Codec(system_id=1, component_id=1)
    v = vehicle()
    r = Rig(v, clock=FrozenClock())

    def foreign() -> None:
        r.air.send(_denied(other, target_system=255))
        r.air.send(_denied(same, target_system=77))  # for another GCS

    injected = _inject_at_item(v, 3, foreign)
    async with r.client:
        r.air.send(_denied(same, target_system=255))  # before the transfer: never delivered
        await _settle(r.ground)
        result = await r.client.upload(plan(8))
    r.task.cancel()
    assert injected == [3]
    assert result.accepted and result.attempts == 1 and result.retries == 0


async def test_a_denied_ack_mid_transfer_is_acted_on() -> None:
    """The control for the test above: the same injection, but from the vehicle to us, ends the
    first attempt (DENIED is retried with a new transfer)."""
    same = Codec(system_id=1, component_id=1)
    v = vehicle()
    r = Rig(v, clock=FrozenClock())
    injected = _inject_at_item(v, 3, lambda: r.air.send(_denied(same, target_system=255)))
    async with r.client:
        result = await r.client.upload(plan(8))
    r.task.cancel()
    assert injected == [3]
    assert result.accepted and result.attempts == 2 and result.retries == 0


async def _upload_with_late_duplicates(
    at_item: int, late: Callable[[tuple[MissionItem, ...]], list[MissionEvent]], **rig_kw: object
) -> tuple[PeerVehicle, UploadResult]:
    """Upload a 6-item plan; when the vehicle receives its item ``at_item``, the events
    ``late(earlier_plan)`` reach the vehicle as if sent by us: late copies of an earlier upload."""
    v = vehicle()
    r = Rig(v, **rig_kw)  # type: ignore[arg-type]
    ours = Codec(system_id=255, component_id=190)
    earlier = plan(6, base=5_000)

    def send() -> None:
        for event in late(earlier):
            r.ground.send(ours.encode(event, target_system=1, target_component=1))

    injected = _inject_at_item(v, at_item, send)
    async with r.client:
        result = await r.client.upload(plan(6))
    r.task.cancel()
    assert injected == [at_item]
    return v, result


async def test_a_plan_mixed_with_late_duplicates_of_an_earlier_upload_is_uploaded_again() -> None:
    """The protocol has no transfer id: an item of our previous upload of the same plan type,
    delivered late (a duplicating or delaying link) while the next upload runs, is taken by the
    vehicle when its seq is the one expected, and the vehicle accepts a plan mixed from the two.
    The read-back sees it; the plan goes up again, whole, and the vehicle ends with it exactly."""
    v, result = await _upload_with_late_duplicates(
        3, lambda earlier: [ItemInt(item=earlier[4])], clock=FrozenClock()
    )
    assert result.accepted and result.error is None and result.rounds == 2
    assert v.plans[0] == plan(6) == result.vehicle_items
    # Two plans were accepted: the mixed one (id 1000), then ours (1001).
    assert result.plan_id == v.plan_ids[0] == 1001


async def test_a_plan_cut_short_by_a_late_count_and_acked_early_is_replaced() -> None:
    """A late COUNT of an earlier, shorter upload restarts the vehicle's transfer with that
    count: it accepts the first 4 of our 6 items and ACKs before our last one. The transfer
    ignores the early ACK and, the vehicle asking for nothing more, starts again (or, short of
    time for that, the read-back finds the cut-short plan and the round is repeated): either way
    the vehicle ends with our plan."""
    v, result = await _upload_with_late_duplicates(
        2, lambda earlier: [Count(count=4, mission_type=MissionType.MISSION)]
    )
    assert result.accepted and v.plans[0] == plan(6) == result.vehicle_items
    assert result.attempts + result.rounds == 3  # one more transfer, in the round or in a new one
    assert v.plan_ids[0] == 1001  # the cut-short plan (1000) was accepted, then ours


async def test_a_vehicle_that_kept_its_previous_plan_is_not_uploaded_again() -> None:
    """The control: a transfer the vehicle refused leaves its previous plan; that is a clean
    failure, reported, and not a reason for another round."""
    r = Rig(vehicle(reject_item_with=(2, MissionResult.NO_SPACE)), clock=FrozenClock())
    async with r.client:
        result = await r.client.upload(plan(6))
    r.task.cancel()
    assert not result.accepted and result.rounds == 1 and result.vehicle_items == OLD


async def test_cancel_of_the_task_cancels_on_the_wire() -> None:
    v = vehicle(stall_after=20)
    r = Rig(v, clock=FrozenClock())
    stalled, cancel_seen = asyncio.Event(), asyncio.Event()

    def tap(event: MissionEvent) -> None:
        if isinstance(event, ItemInt) and event.item.seq == 19:
            stalled.set()  # the vehicle holds 20 items and will request no more
        if isinstance(event, Ack):
            cancel_seen.set()

    v.on_receive = tap
    async with r.client:
        task = asyncio.create_task(r.client.upload(plan(40)))
        await stalled.wait()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        await asyncio.wait_for(cancel_seen.wait(), 10.0)
    r.task.cancel()
    assert v.received[-1] == Ack(result=MissionResult.OPERATION_CANCELLED)
    assert v.plans[0] == OLD


async def test_heartbeats_flow_both_ways(rig: Rig) -> None:
    await rig.client.wait_heartbeat(2.0)


async def test_signed_link() -> None:
    key = bytes(range(32))
    options = ClientOptions(
        timeout_s=0.3, item_timeout_s=0.05, silence_s=1.0, signing=Signing(key=key)
    )
    r = Rig(vehicle(), options, signing=Signing(key=key))
    async with r.client:
        assert (await r.client.upload(plan(4))).accepted
    r.task.cancel()
    wrong = Rig(vehicle(), options, signing=Signing(key=bytes(32)))
    async with wrong.client:
        result = await wrong.client.upload(plan(4))
    wrong.task.cancel()
    assert not result.accepted and isinstance(result.error, MissionTimeout)
    assert wrong.vehicle.plans[0] == OLD and wrong.client.signing_rejected > 0


def test_compare_plans_and_options() -> None:
    compare_plans(plan(3), plan(3))
    with pytest.raises(MissionMismatch) as info:
        compare_plans(plan(3), plan(3)[:1] + (plan(3)[1].replace(z=99.0),) + plan(3)[2:])
    assert info.value.seq == 1 and "z" in str(info.value)
    with pytest.raises(MissionMismatch):
        compare_plans(plan(3), plan(2))
    with pytest.raises(ConfigError):
        ClientOptions(timeout_s=0)


@pytest.mark.parametrize(
    "url",
    [
        "tcp:127.0.0.1:1",
        "udpout:127.0.0.1",
        "udpout:example.com:14550",
        "udpout:0.0.0.0:5",
        "udpout:127.0.0.1:70000",
        "udpout:127.0.0.1:x",
        "udpin::14550",
    ],
)
def test_bad_urls(url: str) -> None:
    with pytest.raises(ConfigError) as info:
        UdpUrl.parse(url)
    assert info.value.field == "--url"


def test_good_urls() -> None:
    assert UdpUrl.parse("udpout:127.0.0.1:14550") == UdpUrl(
        mode="udpout", host="127.0.0.1", port=14550
    )
    assert UdpUrl.parse("udpin://localhost:9").host == "127.0.0.1"
