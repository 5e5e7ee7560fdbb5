"""MissionServer on a fake clock: upload, download, clear, cancel, retries, errors, atomicity."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.mavlink.codec import item_to_message, opaque_id_of
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionResult, MissionType
from sim_vehicle.mission_server import MissionServer, Peer

GCS = Peer(255, 190)
OTHER_GCS = Peer(254, 190)
TYPES = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)


def _items(mission_type: int, n: int, *, shift: int = 0) -> list[MissionItem]:
    if mission_type == MissionType.FENCE:
        command, p1 = MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, float(n)
    elif mission_type == MissionType.RALLY:
        command, p1 = MavCmd.NAV_RALLY_POINT, 0.0
    else:
        command, p1 = MavCmd.NAV_WAYPOINT, 1.5
    return [
        MissionItem(
            seq=i,
            command=command,
            param1=p1,
            param2=2.0,
            param4=math.nan,
            x=473_977_000 + 100 * i + shift,
            y=85_456_000 - 37 * i,
            z=30.0 + 0.25 * i,
            mission_type=mission_type,
        )
        for i in range(n)
    ]


def _wire(it: MissionItem, *, seq: int | None = None) -> mav2.MAVLink_message:
    item = it if seq is None else replace(it, seq=seq)
    return item_to_message(item, target_system=1, target_component=1)


def _count(n: int, mission_type: int) -> mav2.MAVLink_message:
    return mav2.MAVLink_mission_count_message(1, 1, n, mission_type)


def _one(out: list[mav2.MAVLink_message], kind: str) -> mav2.MAVLink_message:
    assert len(out) == 1, out
    assert out[0].get_type() == kind, out
    return out[0]


def _upload(
    srv: MissionServer, items: list[MissionItem], mission_type: int, *, now_s: float = 0.0
) -> mav2.MAVLink_message:
    out = srv.receive(_count(len(items), mission_type), peer=GCS, now_s=now_s)
    for it in items:
        req = _one(out, "MISSION_REQUEST_INT")
        assert req.seq == it.seq and req.mission_type == mission_type
        assert (req.target_system, req.target_component) == GCS
        out = srv.receive(_wire(it), peer=GCS, now_s=now_s)
    return _one(out, "MISSION_ACK")


def _download(srv: MissionServer, mission_type: int) -> tuple[list[MissionItem], int]:
    count = _one(
        srv.receive(
            mav2.MAVLink_mission_request_list_message(1, 1, mission_type), peer=GCS, now_s=0
        ),
        "MISSION_COUNT",
    )
    got = []
    for seq in range(count.count):
        msg = _one(
            srv.receive(
                mav2.MAVLink_mission_request_int_message(1, 1, seq, mission_type), peer=GCS, now_s=0
            ),
            "MISSION_ITEM_INT",
        )
        got.append(
            MissionItem(
                seq=msg.seq,
                command=msg.command,
                frame=msg.frame,
                param1=msg.param1,
                param2=msg.param2,
                param3=msg.param3,
                param4=msg.param4,
                x=msg.x,
                y=msg.y,
                z=msg.z,
                mission_type=msg.mission_type,
                current=msg.current,
                autocontinue=msg.autocontinue,
            )
        )
    srv.receive(mav2.MAVLink_mission_ack_message(1, 1, 0, mission_type), peer=GCS, now_s=0)
    return got, opaque_id_of(count)


@pytest.mark.parametrize("mission_type", TYPES)
def test_upload_then_download_round_trips_with_plan_id(mission_type: int) -> None:
    srv = MissionServer()
    items = _items(mission_type, 7)
    ack = _upload(srv, items, mission_type)
    assert ack.type == MissionResult.ACCEPTED and ack.mission_type == mission_type
    assert srv.plan(mission_type) == tuple(items)
    plan_id = srv.plan_id(mission_type)
    assert plan_id != 0 and opaque_id_of(ack) == plan_id
    got, count_id = _download(srv, mission_type)
    assert got == items and count_id == plan_id
    for other in TYPES:
        if other != mission_type:
            assert srv.plan(other) == () and srv.plan_id(other) == 0


def test_each_accepted_plan_gets_a_new_id_even_for_the_same_items() -> None:
    srv = MissionServer()
    ids = set()
    for mission_type in TYPES:
        for _ in range(2):
            ids.add(opaque_id_of(_upload(srv, _items(mission_type, 4), mission_type)))
    assert len(ids) == 6 and 0 not in ids


@pytest.mark.parametrize("mission_type", TYPES)
def test_count_zero_and_clear_all_empty_the_plan(mission_type: int) -> None:
    srv = MissionServer()
    _upload(srv, _items(mission_type, 4), mission_type)
    ack = _one(srv.receive(_count(0, mission_type), peer=GCS, now_s=0), "MISSION_ACK")
    assert ack.type == MissionResult.ACCEPTED and srv.plan(mission_type) == ()
    assert srv.plan_id(mission_type) == 0 and opaque_id_of(ack) == 0
    _upload(srv, _items(mission_type, 4), mission_type)
    clear = mav2.MAVLink_mission_clear_all_message(1, 1, mission_type)
    ack = _one(srv.receive(clear, peer=GCS, now_s=0), "MISSION_ACK")
    assert ack.type == MissionResult.ACCEPTED and srv.plan(mission_type) == ()
    got, plan_id = _download(srv, mission_type)
    assert got == [] and plan_id == 0


def test_clear_all_types_with_255() -> None:
    srv = MissionServer()
    for t in TYPES:
        _upload(srv, _items(t, 3), t)
    clear = mav2.MAVLink_mission_clear_all_message(1, 1, MissionType.ALL)
    assert _one(srv.receive(clear, peer=GCS, now_s=0), "MISSION_ACK").type == MissionResult.ACCEPTED
    assert all(srv.plan(t) == () for t in TYPES)


@pytest.mark.parametrize("mission_type", TYPES)
def test_cancel_by_gcs_keeps_the_previous_plan_and_id(mission_type: int) -> None:
    srv = MissionServer()
    old = _items(mission_type, 5)
    _upload(srv, old, mission_type)
    old_id = srv.plan_id(mission_type)
    new = _items(mission_type, 5, shift=9)
    srv.receive(_count(5, mission_type), peer=GCS, now_s=0)
    srv.receive(_wire(new[0]), peer=GCS, now_s=0)
    srv.receive(_wire(new[1]), peer=GCS, now_s=0)
    cancel = mav2.MAVLink_mission_ack_message(1, 1, MissionResult.OPERATION_CANCELLED, mission_type)
    assert srv.receive(cancel, peer=GCS, now_s=0) == []
    assert not srv.busy
    assert srv.plan(mission_type) == tuple(old) and srv.plan_id(mission_type) == old_id
    # Late items of the cancelled transfer are ignored, and nothing is re-requested.
    assert srv.receive(_wire(new[2]), peer=GCS, now_s=0) == []
    assert srv.poll(10.0) == []


def test_early_accepted_ack_from_gcs_does_not_commit_a_partial_plan() -> None:
    srv = MissionServer()
    old = _items(MissionType.MISSION, 3)
    _upload(srv, old, MissionType.MISSION)
    new = _items(MissionType.MISSION, 6, shift=1)
    srv.receive(_count(6, MissionType.MISSION), peer=GCS, now_s=0)
    for it in new[:3]:
        srv.receive(_wire(it), peer=GCS, now_s=0)
    srv.receive(mav2.MAVLink_mission_ack_message(1, 1, 0, 0), peer=GCS, now_s=0)
    assert srv.plan(MissionType.MISSION) == tuple(old)


def test_duplicates_are_ignored_and_out_of_order_re_requests_expected() -> None:
    srv = MissionServer()
    items = _items(MissionType.MISSION, 4)
    srv.receive(_count(4, 0), peer=GCS, now_s=0)
    assert _one(srv.receive(_wire(items[0]), peer=GCS, now_s=0), "MISSION_REQUEST_INT").seq == 1
    assert srv.receive(_wire(items[0]), peer=GCS, now_s=0) == []  # duplicate: ignored
    assert _one(srv.receive(_wire(items[2]), peer=GCS, now_s=0), "MISSION_REQUEST_INT").seq == 1
    for it in items[1:]:
        out = srv.receive(_wire(it), peer=GCS, now_s=0)
    assert _one(out, "MISSION_ACK").type == MissionResult.ACCEPTED
    assert srv.plan(0) == tuple(items)


def test_resent_count_re_requests_then_restarts_once_items_came() -> None:
    srv = MissionServer()
    items = _items(MissionType.MISSION, 3)
    assert _one(srv.receive(_count(3, 0), peer=GCS, now_s=0), "MISSION_REQUEST_INT").seq == 0
    # First response lost: the GCS resends COUNT and must get the request again.
    assert _one(srv.receive(_count(3, 0), peer=GCS, now_s=0.5), "MISSION_REQUEST_INT").seq == 0
    srv.receive(_wire(items[0]), peer=GCS, now_s=0.6)
    # COUNT again after items came: the GCS started over (MAVSDK retrying an upload).
    assert _one(srv.receive(_count(3, 0), peer=GCS, now_s=0.7), "MISSION_REQUEST_INT").seq == 0
    for it in items:
        out = srv.receive(_wire(it), peer=GCS, now_s=0.8)
    assert _one(out, "MISSION_ACK").type == MissionResult.ACCEPTED and srv.plan(0) == tuple(items)


def test_item_beyond_count_is_invalid_sequence_and_keeps_old_plan() -> None:
    srv = MissionServer()
    old = _items(MissionType.MISSION, 2)
    _upload(srv, old, MissionType.MISSION)
    srv.receive(_count(2, 0), peer=GCS, now_s=0)
    bad = _wire(_items(MissionType.MISSION, 1, shift=5)[0], seq=7)
    assert (
        _one(srv.receive(bad, peer=GCS, now_s=0), "MISSION_ACK").type
        == MissionResult.INVALID_SEQUENCE
    )
    assert not srv.busy and srv.plan(0) == tuple(old)


def test_re_request_on_timeout_then_cancel_after_bounded_retries() -> None:
    srv = MissionServer(item_timeout_s=0.25, max_retries=3)
    old = _items(MissionType.RALLY, 2)
    _upload(srv, old, MissionType.RALLY)
    old_id = srv.plan_id(MissionType.RALLY)
    new = _items(MissionType.RALLY, 3, shift=3)
    srv.receive(_count(3, MissionType.RALLY), peer=GCS, now_s=10.0)
    srv.receive(_wire(new[0]), peer=GCS, now_s=10.1)
    assert srv.poll(10.2) == []  # not yet due
    for k in range(3):
        req = _one(srv.poll(10.1 + 0.25 * (k + 1) + 1e-6), "MISSION_REQUEST_INT")
        assert req.seq == 1 and req.mission_type == MissionType.RALLY
    ack = _one(srv.poll(11.5), "MISSION_ACK")
    assert ack.type == MissionResult.OPERATION_CANCELLED and ack.mission_type == MissionType.RALLY
    assert not srv.busy and srv.poll(20.0) == []
    assert srv.plan(MissionType.RALLY) == tuple(old) and srv.plan_id(MissionType.RALLY) == old_id


def test_progress_resets_the_retry_budget() -> None:
    srv = MissionServer(item_timeout_s=0.25, max_retries=2)
    items = _items(MissionType.MISSION, 3)
    now = 0.0
    srv.receive(_count(3, 0), peer=GCS, now_s=now)
    for it in items:
        for _ in range(2):
            now += 0.3
            assert _one(srv.poll(now), "MISSION_REQUEST_INT").seq == it.seq
        out = srv.receive(_wire(it), peer=GCS, now_s=now)
    assert _one(out, "MISSION_ACK").type == MissionResult.ACCEPTED


def test_second_gcs_is_denied_during_a_transfer_which_goes_on() -> None:
    srv = MissionServer()
    items = _items(MissionType.MISSION, 3)
    srv.receive(_count(3, 0), peer=GCS, now_s=0)
    denied = _one(srv.receive(_count(5, 0), peer=OTHER_GCS, now_s=0), "MISSION_ACK")
    assert denied.type == MissionResult.DENIED
    assert (denied.target_system, denied.target_component) == OTHER_GCS
    clear = mav2.MAVLink_mission_clear_all_message(1, 1, 0)
    assert (
        _one(srv.receive(clear, peer=OTHER_GCS, now_s=0), "MISSION_ACK").type
        == MissionResult.DENIED
    )
    # Items and ACKs from the other GCS do not disturb the transfer.
    assert srv.receive(_wire(items[0]), peer=OTHER_GCS, now_s=0) == []
    srv.receive(mav2.MAVLink_mission_ack_message(1, 1, 15, 0), peer=OTHER_GCS, now_s=0)
    for it in items:
        out = srv.receive(_wire(it), peer=GCS, now_s=0)
    assert _one(out, "MISSION_ACK").type == MissionResult.ACCEPTED
    assert srv.plan(0) == tuple(items)


def _reject(
    srv: MissionServer, items: list[MissionItem], bad: MissionItem, mission_type: int = 0
) -> int:
    srv.receive(_count(len(items), mission_type), peer=GCS, now_s=0)
    out: list[mav2.MAVLink_message] = []
    for it in items:
        out = srv.receive(_wire(bad if it.seq == bad.seq else it), peer=GCS, now_s=0)
        if out and out[0].get_type() == "MISSION_ACK":
            break
    return int(_one(out, "MISSION_ACK").type)


@pytest.mark.parametrize(
    ("change", "result"),
    [
        ({"frame": 1}, MissionResult.UNSUPPORTED_FRAME),  # MAV_FRAME_LOCAL_NED
        ({"command": 31000}, MissionResult.UNSUPPORTED),
        ({"command": int(MavCmd.NAV_RALLY_POINT)}, MissionResult.UNSUPPORTED),  # wrong plan type
        ({"x": 950_000_000}, MissionResult.INVALID_PARAM5_X),
        ({"y": -1_900_000_000}, MissionResult.INVALID_PARAM6_Y),
    ],
)
def test_error_acks_keep_the_previous_plan(change: dict[str, int], result: MissionResult) -> None:
    srv = MissionServer()
    old = _items(MissionType.MISSION, 3)
    _upload(srv, old, MissionType.MISSION)
    old_id = srv.plan_id(0)
    new = _items(MissionType.MISSION, 4, shift=2)
    assert _reject(srv, new, new[2].replace(**change)) == result
    assert not srv.busy and srv.plan(0) == tuple(old) and srv.plan_id(0) == old_id


def test_too_many_items_is_no_space() -> None:
    srv = MissionServer(max_items=10)
    ack = _one(srv.receive(_count(11, 0), peer=GCS, now_s=0), "MISSION_ACK")
    assert ack.type == MissionResult.NO_SPACE and not srv.busy
    assert _upload(srv, _items(0, 10), 0).type == MissionResult.ACCEPTED


def test_upload_of_type_all_is_unsupported() -> None:
    srv = MissionServer()
    ack = _one(srv.receive(_count(3, MissionType.ALL), peer=GCS, now_s=0), "MISSION_ACK")
    assert ack.type == MissionResult.UNSUPPORTED


def test_inconsistent_fence_polygon_is_rejected_after_the_last_item() -> None:
    srv = MissionServer()
    old = _items(MissionType.FENCE, 4)
    _upload(srv, old, MissionType.FENCE)
    bad = [it.replace(param1=5.0) for it in _items(MissionType.FENCE, 4, shift=1)]  # says 5, has 4
    assert _upload(srv, bad, MissionType.FENCE).type == MissionResult.INVALID_PARAM1
    assert srv.plan(MissionType.FENCE) == tuple(old)


def test_download_request_out_of_range_is_invalid_sequence() -> None:
    srv = MissionServer()
    _upload(srv, _items(0, 2), 0)
    req = mav2.MAVLink_mission_request_int_message(1, 1, 2, 0)
    assert (
        _one(srv.receive(req, peer=GCS, now_s=0), "MISSION_ACK").type
        == MissionResult.INVALID_SEQUENCE
    )


def test_legacy_request_and_item_are_answered_with_int_items() -> None:
    srv = MissionServer()
    srv.receive(_count(1, 0), peer=GCS, now_s=0)
    legacy = mav2.MAVLink_mission_item_message(
        1,
        1,
        0,
        MavFrame.GLOBAL_RELATIVE_ALT,
        MavCmd.NAV_WAYPOINT,
        0,
        1,
        0.0,
        2.0,
        0.0,
        0.0,
        47.3977123,
        8.5456789,
        40.0,
        0,
    )
    assert _one(srv.receive(legacy, peer=GCS, now_s=0), "MISSION_ACK").type == 0
    stored = srv.plan(0)[0]
    assert (stored.x, stored.y, stored.frame) == (473977123, 85456789, MavFrame.GLOBAL_RELATIVE_ALT)
    srv.receive(mav2.MAVLink_mission_request_list_message(1, 1, 0), peer=GCS, now_s=0)
    item = _one(
        srv.receive(mav2.MAVLink_mission_request_message(1, 1, 0, 0), peer=GCS, now_s=0),
        "MISSION_ITEM_INT",
    )
    assert (item.x, item.y, item.z) == (473977123, 85456789, 40.0)


def test_download_is_served_from_a_snapshot_while_a_new_plan_lands() -> None:
    srv = MissionServer()
    old = _items(0, 3)
    _upload(srv, old, 0)
    srv.receive(mav2.MAVLink_mission_request_list_message(1, 1, 0), peer=GCS, now_s=0)
    new = _items(0, 3, shift=4)
    srv.receive(_count(3, 0), peer=OTHER_GCS, now_s=0)
    for it in new:
        srv.receive(_wire(it), peer=OTHER_GCS, now_s=0)
    assert srv.plan(0) == tuple(new)
    got = [
        _one(
            srv.receive(mav2.MAVLink_mission_request_int_message(1, 1, s, 0), peer=GCS, now_s=0),
            "MISSION_ITEM_INT",
        ).x
        for s in range(3)
    ]
    assert got == [it.x for it in old]


def test_on_plan_changed_is_called_only_for_accepted_changes() -> None:
    changed: list[int] = []
    srv = MissionServer(on_plan_changed=changed.append)
    _upload(srv, _items(MissionType.FENCE, 3), MissionType.FENCE)
    srv.receive(_count(2, 0), peer=GCS, now_s=0)
    srv.receive(mav2.MAVLink_mission_ack_message(1, 1, 15, 0), peer=GCS, now_s=0)
    assert changed == [MissionType.FENCE]


def test_last_item_resent_after_completion_gets_the_ack_again() -> None:
    srv = MissionServer()
    items = _items(MissionType.MISSION, 3)
    first = _upload(srv, items, MissionType.MISSION)
    again = _one(srv.receive(_wire(items[-1]), peer=GCS, now_s=1.0), "MISSION_ACK")
    assert again.type == MissionResult.ACCEPTED and opaque_id_of(again) == opaque_id_of(first)
    assert srv.receive(_wire(items[-1]), peer=OTHER_GCS, now_s=1.0) == []
    assert srv.receive(_wire(items[0]), peer=GCS, now_s=1.0) == []


def test_final_ack_is_repeated_until_the_gcs_is_heard_again() -> None:
    srv = MissionServer(item_timeout_s=0.25, final_ack_repeats=2)
    ack = _upload(srv, _items(MissionType.MISSION, 2), MissionType.MISSION, now_s=5.0)
    assert srv.poll(5.1) == []
    again = _one(srv.poll(5.26), "MISSION_ACK")
    assert again.type == ack.type and opaque_id_of(again) == opaque_id_of(ack)
    assert _one(srv.poll(5.52), "MISSION_ACK").type == MissionResult.ACCEPTED
    assert srv.poll(9.0) == []  # bounded
    _upload(srv, _items(MissionType.MISSION, 2), MissionType.MISSION, now_s=10.0)
    srv.receive(mav2.MAVLink_mission_request_list_message(1, 1, 0), peer=GCS, now_s=10.1)
    assert srv.poll(10.3) == []  # the GCS moved on: no more repeats
