"""The mission-protocol state machines on a fake clock, through every failure case of MAVLINK.md."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcqap_mission.errors import ConfigError, MissionRejected, MissionTimeout
from gcqap_mission.mavlink.protocol import (
    ITEM_TIMEOUT_S,
    Ack,
    ClearAll,
    Count,
    ItemInt,
    MissionClear,
    MissionDownload,
    MissionUpload,
    RequestInt,
    RequestList,
    result_name,
)
from gcqap_mission.mission.items import MissionResult, MissionType
from tests.support.mission_peer import OLD, FakeLink, plan, vehicle


def drop_first(direction: str, kind: type, *, seq: int | None = None, result: int | None = None):
    dropped: list[bool] = []

    def drop(d: str, event: object, index: int) -> bool:
        if dropped or d != direction or not isinstance(event, kind):
            return False
        if (
            seq is not None
            and getattr(event, "seq", getattr(getattr(event, "item", None), "seq", None)) != seq
        ):
            return False
        if result is not None and getattr(event, "result", None) != result:
            return False
        dropped.append(True)
        return True

    return drop


# --- upload ----------------------------------------------------------------------------------


def test_upload_lossless_vehicle_holds_plan_and_reports_its_id() -> None:
    link = FakeLink(vehicle=vehicle())
    items = plan(10)
    up = link.run(MissionUpload(items=items))
    outcome = up.outcome()
    assert link.vehicle.plans[0] == items
    assert outcome.plan_id == link.vehicle.plan_ids[0] != 1
    assert outcome.retries == 0 and outcome.count == 10
    assert [type(e) for e in link.sent_up] == [Count] + [ItemInt] * 10


def test_upload_lost_first_response_recovers_by_vehicle_re_request() -> None:
    link = FakeLink(vehicle=vehicle(), drop=drop_first("down", RequestInt))
    up = link.run(MissionUpload(items=plan(5)))
    assert up.outcome().retries == 0 and up.outcome().duration_s < 0.5
    assert link.vehicle.plans[0] == plan(5)


def test_upload_lost_first_response_resends_count_after_default_timeout() -> None:
    # a vehicle that never re-requests on its own: only our COUNT resend can recover
    link = FakeLink(vehicle=vehicle(request_timeout_s=1e6), drop=drop_first("down", RequestInt))
    up = link.run(MissionUpload(items=plan(5)))
    assert up.outcome().retries == 1
    assert sum(isinstance(e, Count) for e in link.sent_up) == 2
    assert up.outcome().duration_s == pytest.approx(1.5, abs=0.1)  # spec default timeout
    assert link.vehicle.plans[0] == plan(5)


def test_upload_lost_count_is_resent() -> None:
    link = FakeLink(vehicle=vehicle(), drop=drop_first("up", Count))
    assert link.run(MissionUpload(items=plan(3))).outcome().retries == 1
    assert link.vehicle.plans[0] == plan(3)


@pytest.mark.parametrize("seq", [0, 4, 9])
def test_upload_lost_item_is_sent_again(seq: int) -> None:
    link = FakeLink(vehicle=vehicle(), drop=drop_first("up", ItemInt, seq=seq))
    up = link.run(MissionUpload(items=plan(10)))
    up.outcome()
    assert link.vehicle.plans[0] == plan(10)
    assert sum(isinstance(e, ItemInt) and e.item.seq == seq for e in link.sent_up) == 2


def test_upload_answers_duplicate_requests() -> None:
    up = MissionUpload(items=plan(3))
    up.start(0.0)
    first = up.receive(RequestInt(seq=0), 0.01)
    again = up.receive(RequestInt(seq=0), 0.02)
    assert first == again == [ItemInt(item=plan(3)[0])]
    assert up.receive(RequestInt(seq=1), 0.03) == [ItemInt(item=plan(3)[1])]
    assert up.receive(RequestInt(seq=0), 0.04) == [ItemInt(item=plan(3)[0])]  # late duplicate


def test_upload_lost_final_ack_ends_in_timeout_that_says_all_items_were_sent() -> None:
    link = FakeLink(vehicle=vehicle(), drop=drop_first("down", Ack, result=MissionResult.ACCEPTED))
    up = link.run(MissionUpload(items=plan(6)))
    assert up.all_items_sent
    with pytest.raises(MissionTimeout, match="may hold the plan"):
        up.outcome()
    assert link.vehicle.plans[0] == plan(6)  # the client then verifies by downloading
    assert isinstance(link.sent_up[-1], Ack) and link.sent_up[-1].result == 15


def test_upload_lost_final_ack_recovers_when_vehicle_acks_the_resent_last_item() -> None:
    link = FakeLink(
        vehicle=vehicle(answer_items_after_done=True),
        drop=drop_first("down", Ack, result=MissionResult.ACCEPTED),
    )
    up = link.run(MissionUpload(items=plan(6)))
    assert up.outcome().plan_id == link.vehicle.plan_ids[0]
    assert up.outcome().retries == 1


def test_upload_early_ack_is_not_success() -> None:
    link = FakeLink(vehicle=vehicle(early_ack_after=3))
    up = link.run(MissionUpload(items=plan(8), silence_s=2.0))
    with pytest.raises(MissionTimeout):
        up.outcome()
    assert not up.all_items_sent and up.early_accept  # the client's read-back then decides
    assert link.vehicle.plans[0] == OLD


def test_upload_ignores_stale_accepted_ack_and_finishes() -> None:
    link = FakeLink(vehicle=vehicle(), latency_s=0.01)
    link.inject(Ack(result=MissionResult.ACCEPTED, opaque_id=1), at_s=link.now_s + 0.035)
    up = link.run(MissionUpload(items=plan(8)))
    assert up.outcome().plan_id == link.vehicle.plan_ids[0] != 1
    assert link.vehicle.plans[0] == plan(8)
    assert up.early_accept  # noted: a vehicle that really accepted early holds other items


def test_upload_ignores_messages_of_other_mission_types() -> None:
    up = MissionUpload(items=plan(2))
    up.start(0.0)
    assert up.receive(RequestInt(seq=0, mission_type=MissionType.FENCE), 0.1) == []
    assert up.receive(Ack(result=MissionResult.DENIED, mission_type=MissionType.RALLY), 0.1) == []
    assert up.receive(Ack(result=MissionResult.ACCEPTED, mission_type=0), 0.1) == []
    assert not up.done
    assert up.receive(RequestInt(seq=0), 0.2) == [ItemInt(item=plan(2)[0])]


def test_upload_wrong_sequence_request_is_an_invalid_sequence_error() -> None:
    link = FakeLink(vehicle=vehicle(request_out_of_range=True))
    up = link.run(MissionUpload(items=plan(5)))
    with pytest.raises(MissionRejected) as info:
        up.outcome()
    assert info.value.result == MissionResult.INVALID_SEQUENCE
    assert link.sent_up[-1] == Ack(result=MissionResult.OPERATION_CANCELLED)
    assert link.vehicle.plans[0] == OLD


ERRORS = [r for r in MissionResult if r != MissionResult.ACCEPTED]


@pytest.mark.parametrize("code", ERRORS, ids=[r.name for r in ERRORS])
def test_upload_every_error_code_on_count_is_a_clear_rejection(code: MissionResult) -> None:
    link = FakeLink(vehicle=vehicle(reject_count_with=code))
    up = link.run(MissionUpload(items=plan(5)))
    with pytest.raises(MissionRejected) as info:
        up.outcome()
    assert info.value.result == code
    assert info.value.result_name == f"MAV_MISSION_{code.name}"
    assert f"MAV_MISSION_{code.name}" in str(info.value)
    assert link.vehicle.plans[0] == OLD
    assert up.retries == 0  # an error ACK is final: no resend


@pytest.mark.parametrize("code", ERRORS, ids=[r.name for r in ERRORS])
def test_upload_every_error_code_mid_transfer_keeps_previous_plan(code: MissionResult) -> None:
    link = FakeLink(vehicle=vehicle(reject_item_with=(3, code)))
    up = link.run(MissionUpload(items=plan(6)))
    with pytest.raises(MissionRejected) as info:
        up.outcome()
    assert info.value.result == code
    assert link.vehicle.plans[0] == OLD


def test_upload_denied_is_rejected_with_denied() -> None:
    link = FakeLink(vehicle=vehicle(reject_count_with=MissionResult.DENIED))
    with pytest.raises(MissionRejected, match="MAV_MISSION_DENIED") as info:
        link.run(MissionUpload(items=plan(2))).outcome()
    assert info.value.result == 14


def test_cancel_mid_upload_tells_vehicle_and_keeps_its_plan() -> None:
    v = vehicle()
    up = MissionUpload(items=plan(5))
    for event in up.start(0.0):
        v.receive(event, 0.0)
    request = RequestInt(seq=0)
    for event in up.receive(request, 0.01):
        v.receive(event, 0.01)
    out = up.cancel(0.02)
    assert out == [Ack(result=MissionResult.OPERATION_CANCELLED)]
    for event in out:
        v.receive(event, 0.02)
    assert up.done and v.plans[0] == OLD and v.poll(10.0) == []
    with pytest.raises(MissionRejected) as info:
        up.outcome()
    assert info.value.result == MissionResult.OPERATION_CANCELLED
    assert up.cancel(0.03) == [] and up.receive(RequestInt(seq=1), 0.04) == []


def test_vehicle_cancel_ack_ends_upload() -> None:
    up = MissionUpload(items=plan(3))
    up.start(0.0)
    up.receive(RequestInt(seq=0), 0.1)
    assert up.receive(Ack(result=MissionResult.OPERATION_CANCELLED), 0.2) == []
    with pytest.raises(MissionRejected, match="OPERATION_CANCELLED"):
        up.outcome()


def test_silent_vehicle_is_a_timeout_after_resending_count() -> None:
    up = MissionUpload(items=plan(3), silence_s=5.0)
    out = up.start(0.0)
    sent = list(out)
    t = 0.0
    while not up.done:
        t = up.wakeup_s
        sent += up.poll(t)
    with pytest.raises(MissionTimeout, match="silent"):
        up.outcome()
    assert t == pytest.approx(5.0)
    counts = [e for e in sent if isinstance(e, Count)]
    assert len(counts) == 4  # t = 0, 1.5, 3.0, 4.5
    assert sent[-1] == Ack(result=MissionResult.OPERATION_CANCELLED)


def test_overall_deadline_bounds_a_transfer_that_keeps_talking() -> None:
    up = MissionUpload(items=plan(3), deadline_s=2.0)
    up.start(0.0)
    t = 0.0
    while not up.done:
        t += 0.1
        up.receive(RequestInt(seq=0), t)  # a vehicle stuck on item 0
        up.poll(t)
    with pytest.raises(MissionTimeout, match="within 2.0 s"):
        up.outcome()
    assert t == pytest.approx(2.0, abs=0.11)


def test_no_per_item_give_up_item_resent_more_than_five_times() -> None:
    """MAVSDK fails after 5 resends of one item; we keep going until the overall deadline."""
    lost = {"n": 0}

    def drop(direction: str, event: object, index: int) -> bool:
        if direction == "up" and isinstance(event, ItemInt) and event.item.seq == 2:
            lost["n"] += 1
            return lost["n"] <= 8
        return False

    link = FakeLink(vehicle=vehicle(), drop=drop)
    up = link.run(MissionUpload(items=plan(5)))
    up.outcome()
    assert lost["n"] == 9 and link.vehicle.plans[0] == plan(5)


def test_upload_empty_plan_clears() -> None:
    link = FakeLink(vehicle=vehicle())
    link.run(MissionUpload(items=())).outcome()
    assert link.vehicle.plans[0] == ()


def test_upload_validates_items() -> None:
    with pytest.raises(ConfigError):
        MissionUpload(items=plan(3)[1:])
    with pytest.raises(ConfigError):
        MissionUpload(items=plan(2), mission_type=MissionType.FENCE)
    with pytest.raises(ConfigError):
        MissionUpload(items=(), mission_type=MissionType.ALL)
    up = MissionUpload(items=plan(1))
    up.start(0.0)
    with pytest.raises(RuntimeError):
        up.start(0.0)
    with pytest.raises(RuntimeError):
        up.outcome()


@pytest.mark.parametrize("loss", [0.2, 0.4])
def test_random_loss_and_duplication_never_leave_half_a_plan(loss: float) -> None:
    rng = random.Random(int(loss * 100))
    outcomes = {"ok": 0, "ack_lost": 0, "failed": 0}
    for trial in range(40):
        previous = plan(5, base=trial)
        v = vehicle()
        v.plans[0] = previous
        items = plan(20, base=1000 + trial)

        def drop(direction: str, event: object, index: int) -> bool:
            return rng.random() < loss

        link = FakeLink(vehicle=v, drop=drop)
        up = link.run(MissionUpload(items=items))
        if up.error is None:
            outcomes["ok"] += 1
            assert v.plans[0] == items
        elif up.all_items_sent:  # final ACK lost: the client's verifying download decides
            outcomes["ack_lost"] += 1
            assert v.plans[0] in (previous, items)
        else:
            outcomes["failed"] += 1
            assert v.plans[0] == previous
    assert outcomes["ok"] + outcomes["ack_lost"] >= 36, outcomes
    assert outcomes["ok"] >= 20, outcomes


def test_lookahead_survives_a_vehicle_that_cancels_after_five_re_requests() -> None:
    """With only request answers (MAVSDK's way) a 40 %-loss link loses most 60-item uploads."""
    wins = {True: 0, False: 0}
    for lookahead in (True, False):
        rng = random.Random(5)
        for _ in range(15):
            v = vehicle(max_retries=5, rerequest_on_duplicate=False)
            link = FakeLink(vehicle=v, drop=lambda d, e, i, rng=rng: rng.random() < 0.4)
            up = link.run(MissionUpload(items=plan(60), lookahead=lookahead))
            if v.plans[0] == plan(60):
                wins[lookahead] += 1
            else:
                assert v.plans[0] == OLD and up.error is not None
    assert wins[True] >= 11 and wins[False] <= 7, wins  # seeded: 12 vs 4


# --- download --------------------------------------------------------------------------------


def test_download_lossless() -> None:
    link = FakeLink(vehicle=vehicle())
    down = link.run(MissionDownload())
    assert down.outcome().items == OLD and down.outcome().plan_id == 1
    assert link.sent_up[0] == RequestList()
    assert link.sent_up[-1] == Ack(result=MissionResult.ACCEPTED, opaque_id=1)


def test_download_lost_count_and_lost_items_recover() -> None:
    dropped: set[object] = set()

    def drop(direction: str, event: object, index: int) -> bool:
        key = (direction, type(event), getattr(getattr(event, "item", None), "seq", None))
        if key in dropped or direction != "down":
            return False
        dropped.add(key)
        return True

    link = FakeLink(vehicle=vehicle(), drop=drop)
    down = link.run(MissionDownload())
    assert down.outcome().items == OLD
    assert down.outcome().retries == 1 + len(OLD)


def test_download_ignores_out_of_order_and_duplicate_items() -> None:
    down = MissionDownload()
    down.start(0.0)
    assert down.receive(Count(count=3, opaque_id=9), 0.1) == [RequestInt(seq=0)]
    assert down.receive(ItemInt(item=OLD[1]), 0.2) == []
    assert down.receive(ItemInt(item=OLD[0]), 0.3) == [RequestInt(seq=1)]
    assert down.receive(ItemInt(item=OLD[0]), 0.4) == []
    assert down.receive(Count(count=5, opaque_id=10), 0.45) == []  # duplicate/stale COUNT
    assert down.receive(ItemInt(item=OLD[1]), 0.5) == [RequestInt(seq=2)]
    assert down.receive(ItemInt(item=OLD[2].replace(mission_type=1)), 0.55) == []
    assert down.receive(ItemInt(item=OLD[2]), 0.6) == [Ack(result=0, opaque_id=9)]
    assert down.outcome().items == OLD[:3] and down.outcome().plan_id == 9


def test_download_empty_plan_and_fence_type() -> None:
    v = vehicle()
    fence = plan(4, kind=MissionType.FENCE)
    v.plans[MissionType.FENCE] = fence
    assert FakeLink(vehicle=v).run(MissionDownload(mission_type=1)).outcome().items == fence
    assert FakeLink(vehicle=v).run(MissionDownload(mission_type=2)).outcome().items == ()


def test_download_error_ack_and_timeout() -> None:
    down = MissionDownload()
    down.start(0.0)
    down.receive(Ack(result=MissionResult.DENIED), 0.1)
    with pytest.raises(MissionRejected, match="DENIED"):
        down.outcome()
    silent = MissionDownload(silence_s=3.0)
    sent = silent.start(0.0)
    while not silent.done:
        sent += silent.poll(silent.wakeup_s)
    with pytest.raises(MissionTimeout):
        silent.outcome()
    assert sent.count(RequestList()) == 2


def test_download_item_requests_resent_at_item_timeout() -> None:
    down = MissionDownload()
    down.start(0.0)
    down.receive(Count(count=2), 0.0)
    assert down.wakeup_s == pytest.approx(ITEM_TIMEOUT_S)
    assert down.poll(0.1) == []
    assert down.poll(0.25) == [RequestInt(seq=0)]


# --- clear -----------------------------------------------------------------------------------


def test_clear_and_clear_all() -> None:
    v = vehicle()
    v.plans[1] = plan(3, kind=1)
    link = FakeLink(vehicle=v)
    link.run(MissionClear(mission_type=1)).outcome()
    assert v.plans[1] == () and v.plans[0] == OLD
    FakeLink(vehicle=v).run(MissionClear(mission_type=MissionType.ALL)).outcome()
    assert v.plans[0] == ()


def test_clear_lost_ack_resends_and_error_is_rejected() -> None:
    link = FakeLink(vehicle=vehicle(), drop=drop_first("down", Ack))
    clear = link.run(MissionClear())
    clear.outcome()
    assert link.sent_up.count(ClearAll()) == 2
    bad = MissionClear()
    bad.start(0.0)
    bad.receive(Ack(result=MissionResult.UNSUPPORTED), 0.1)
    with pytest.raises(MissionRejected) as info:
        bad.outcome()
    assert info.value.result_name == "MAV_MISSION_UNSUPPORTED"


def test_result_names() -> None:
    assert result_name(14) == "MAV_MISSION_DENIED"
    assert result_name(99) == "MAV_MISSION_RESULT_99"


@settings(max_examples=150, deadline=None)
@given(
    n=st.integers(0, 25),
    loss=st.sampled_from([0.0, 0.2, 0.4, 0.6]),
    dup=st.sampled_from([0.0, 0.2]),
    jitter_s=st.sampled_from([0.0, 0.01, 0.3]),
    seed=st.integers(0, 2**32 - 1),
    vehicle_retries=st.sampled_from([None, 5]),
)
def test_any_loss_duplication_reordering_never_silent_partial_plan(
    n: int, loss: float, dup: float, jitter_s: float, seed: int, vehicle_retries: int | None
) -> None:
    """Whatever the link does: success means the vehicle holds the plan; failure means it holds
    the previous one, unless all items were sent (then only the read-back can tell)."""
    rng = random.Random(seed)

    def fate(direction: str, event: object, index: int) -> list[float]:
        copies = 2 if rng.random() < dup else 1
        return [0.002 + rng.random() * jitter_s for _ in range(copies) if rng.random() >= loss]

    v = vehicle(max_retries=vehicle_retries, rerequest_on_duplicate=False)
    items = plan(n, base=seed % 1000 + 1)
    link = FakeLink(vehicle=v, fate=fate)
    up = link.run(MissionUpload(items=items, deadline_s=20.0))
    if up.error is None:
        assert v.plans[0] == items
    elif up.all_items_sent:
        assert v.plans[0] in (OLD, items)
    else:
        assert v.plans[0] == OLD
        assert isinstance(up.error, MissionTimeout | MissionRejected)


def test_download_ignores_early_count_of_another_plan_id() -> None:
    down = MissionDownload(expect_plan_id=7)
    down.start(0.0)
    assert down.receive(Count(count=9, opaque_id=3), 0.1) == []  # stale answer of an old plan
    assert down.receive(Count(count=2, opaque_id=7), 0.2) == [RequestInt(seq=0)]
    late = MissionDownload(expect_plan_id=7)
    late.start(0.0)
    assert late.receive(Count(count=1, opaque_id=3), 2.0) == [RequestInt(seq=0)]  # plan changed


# --- per-exchange timeout ------------------------------------------------------------------------


def _resend_times(adaptive: bool, latency_s: float) -> tuple[list[float], MissionUpload]:
    """Times (after its first send) at which item 6 went up again when its first copy was lost."""
    first: dict[str, float] = {}
    times: list[float] = []
    link: FakeLink

    def drop(direction: str, event: object, index: int) -> bool:
        if direction == "up" and isinstance(event, ItemInt) and event.item.seq == 6:
            if "t" not in first:
                first["t"] = link.now_s
                return True
            times.append(link.now_s - first["t"])
        return False

    link = FakeLink(vehicle=vehicle(), drop=drop, latency_s=latency_s)
    up = link.run(MissionUpload(items=plan(12), adaptive_timeout=adaptive))
    up.outcome()
    assert link.vehicle.plans[0] == plan(12)
    return times, up


def test_adaptive_timeout_resends_after_a_few_round_trips_not_250_ms() -> None:
    fixed, _ = _resend_times(False, 0.002)
    adaptive, up = _resend_times(True, 0.002)
    assert fixed[0] == pytest.approx(ITEM_TIMEOUT_S)
    # 2 ms each way: the median round trip is 4 ms, so the item goes again after 20 + 8 ms.
    assert adaptive[0] == pytest.approx(up.min_item_timeout_s + 2 * 0.004, abs=1e-6)


def test_adaptive_timeout_never_exceeds_the_spec_timeout_on_a_slow_link() -> None:
    adaptive, up = _resend_times(True, 0.2)  # 400 ms round trips
    assert adaptive[0] == pytest.approx(ITEM_TIMEOUT_S)
    assert up.exchange_timeout_s == ITEM_TIMEOUT_S


def test_adaptive_timeout_keeps_the_protocol_order_under_loss() -> None:
    """Only the timing changes: every item sent answers a request or resends the last one
    (plus the lookahead), and no plan is ever half-stored."""
    rng = random.Random(3)
    for trial in range(20):
        v = vehicle()
        items = plan(30, base=trial)
        link = FakeLink(vehicle=v, drop=lambda d, e, i: rng.random() < 0.3)
        up = link.run(MissionUpload(items=items, adaptive_timeout=True))
        assert v.plans[0] in (OLD, items)
        if up.error is None:
            assert v.plans[0] == items
        requested = {e.seq for e in link.sent_down if isinstance(e, RequestInt)}
        sent = {e.item.seq for e in link.sent_up if isinstance(e, ItemInt)}
        # No item beyond the highest request plus the one lookahead is ever sent.
        assert max(sent, default=-1) <= max(requested, default=-1) + 1


def test_download_adaptive_timeout_re_requests_sooner() -> None:
    def run(adaptive: bool) -> float:
        lost: dict[str, float] = {}
        link: FakeLink

        def drop(direction: str, event: object, index: int) -> bool:
            hit = direction == "down" and isinstance(event, ItemInt) and event.item.seq == 3
            if hit and "t" not in lost:
                lost["t"] = link.now_s
                return True
            return False

        link = FakeLink(vehicle=vehicle(), drop=drop)
        down = link.run(MissionDownload(adaptive_timeout=adaptive))
        assert down.outcome().items == OLD
        return down.outcome().duration_s

    assert run(True) < run(False) - 0.15
