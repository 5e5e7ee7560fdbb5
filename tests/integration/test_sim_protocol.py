"""A live vehicle driven message by message by a raw pymavlink GCS: MAVSDK/QGC failure cases,
commands, streams and target filtering. Every failed or abandoned upload must leave the stored
plan and its id as they were."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import MissionTimeout
from gcqap_mission.mavlink.codec import item_to_message, mission_current_ids, opaque_id_of
from gcqap_mission.mission.items import MavCmd, MissionItem, MissionResult, MissionType
from sim_vehicle import RawGcs, SimFleet, VehicleConfig, VehicleLink, wait_until
from sim_vehicle.autopilot import CAPABILITIES, custom_mode_of
from sim_vehicle.vehicle import FlightMode

pytestmark = pytest.mark.integration

# No final-ACK repeats here (they are unit-tested): each test reads exactly the ACKs it caused.
# The item timeout is long enough that a test GCS slowed by a loaded machine is not taken for a
# lost message (a re-request it did not provoke would break the exact sequences asserted).
CFG = VehicleConfig(
    sysid=3,
    mission_item_timeout_s=0.5,
    mission_max_retries=3,
    max_items=50,
    mission_final_ack_repeats=0,
)


@pytest.fixture
def vehicle() -> Iterator[VehicleLink]:
    with SimFleet([CFG]).running() as fleet:
        yield fleet.vehicles[0]


@pytest.fixture
def gcs(vehicle: VehicleLink) -> Iterator[RawGcs]:
    with RawGcs(vehicle.port) as g:
        g.heartbeat()
        g.expect("HEARTBEAT")
        yield g


def _items(n: int, *, shift: int = 0) -> list[MissionItem]:
    return [
        MissionItem(
            seq=i,
            command=MavCmd.NAV_WAYPOINT,
            param1=0.5,
            param2=2.0,
            param4=math.nan,
            x=473_977_420 + 50 * i + shift,
            y=85_455_940 + shift,
            z=20.0 + i,
        )
        for i in range(n)
    ]


def _wire(it: MissionItem, *, seq: int | None = None) -> mav2.MAVLink_message:
    item = it if seq is None else replace(it, seq=seq)
    return item_to_message(item, target_system=CFG.sysid, target_component=1)


def _request(gcs: RawGcs, *, timeout_s: float = 5.0) -> int:
    return int(gcs.expect("MISSION_REQUEST_INT", timeout_s=timeout_s).seq)


def _upload(
    gcs: RawGcs, items: list[MissionItem], *, timeout_s: float = 5.0
) -> mav2.MAVLink_message:
    """Answer the vehicle's requests until its ACK (a well-behaved GCS)."""
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, len(items), 0))
    msg = gcs.expect("MISSION_REQUEST_INT", timeout_s=timeout_s) if items else None
    while msg is not None:
        gcs.send(_wire(items[msg.seq]))
        msg = None
        for m in gcs.recv(1.0):
            if m.get_type() == "MISSION_ACK":
                return m
            if m.get_type() == "MISSION_REQUEST_INT":
                msg = m
    return gcs.expect("MISSION_ACK")


@pytest.fixture
def stored(vehicle: VehicleLink, gcs: RawGcs) -> tuple[tuple[MissionItem, ...], int]:
    """A first plan on the vehicle, and its id."""
    ack = _upload(gcs, _items(4))
    assert ack.type == MissionResult.ACCEPTED
    assert opaque_id_of(ack) == vehicle.plan_id(MissionType.MISSION) != 0
    return vehicle.plan(MissionType.MISSION), vehicle.plan_id(MissionType.MISSION)


def _unchanged(vehicle: VehicleLink, stored: tuple[tuple[MissionItem, ...], int]) -> bool:
    return (vehicle.plan(MissionType.MISSION), vehicle.plan_id(MissionType.MISSION)) == stored


def test_first_response_lost_vehicle_re_requests(vehicle: VehicleLink, gcs: RawGcs, stored) -> None:
    new = _items(3, shift=7)
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, 3, 0))
    assert _request(gcs) == 0  # "lost": not answered
    assert _request(gcs) == 0  # the vehicle asks again on its own timeout
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, 3, 0))  # GCS resends COUNT
    assert _request(gcs) == 0  # answered, not restarted
    for it in new:
        gcs.send(_wire(it))
        if it.seq < 2:
            assert _request(gcs) == it.seq + 1
    ack = gcs.expect("MISSION_ACK")
    assert ack.type == MissionResult.ACCEPTED and vehicle.plan(MissionType.MISSION) == tuple(new)
    assert opaque_id_of(ack) == vehicle.plan_id(MissionType.MISSION) not in (0, stored[1])


def test_wrong_sequence_is_re_requested_then_beyond_count_rejected(vehicle, gcs, stored) -> None:
    new = _items(3, shift=9)
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, 3, 0))
    assert _request(gcs) == 0
    gcs.send(_wire(new[1]))  # wrong sequence: ignored, 0 asked again
    assert _request(gcs) == 0
    assert _unchanged(vehicle, stored)
    gcs.send(_wire(new[0]))
    assert _request(gcs) == 1
    gcs.send(_wire(new[2], seq=5))  # beyond the count
    assert gcs.expect("MISSION_ACK").type == MissionResult.INVALID_SEQUENCE
    assert _unchanged(vehicle, stored)


@pytest.mark.parametrize(
    "result", [MissionResult.ERROR, MissionResult.OPERATION_CANCELLED, MissionResult.ACCEPTED]
)
def test_error_cancel_or_early_ack_from_gcs_keeps_the_plan(vehicle, gcs, stored, result) -> None:
    new = _items(5, shift=3)
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, 5, 0))
    for it in new[:2]:
        assert _request(gcs) == it.seq
        gcs.send(_wire(it))
    assert _request(gcs) == 2
    gcs.send(mav2.MAVLink_mission_ack_message(CFG.sysid, 1, result, 0))
    # The vehicle has stopped: no more requests, nothing stored.
    quiet = gcs.collect(2 * CFG.mission_item_timeout_s)
    assert not [m for m in quiet if m.get_type() == "MISSION_REQUEST_INT"]
    assert _unchanged(vehicle, stored)


def test_items_stop_coming_vehicle_cancels_after_bounded_retries(vehicle, gcs, stored) -> None:
    # "Wrong count": the GCS announces 5 items but has only 2.
    new = _items(2, shift=4)
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, 5, 0))
    for it in new:
        assert _request(gcs) == it.seq
        gcs.send(_wire(it))
    msgs = gcs.collect_until(
        "MISSION_ACK", timeout_s=CFG.mission_item_timeout_s * (CFG.mission_max_retries + 1) + 10.0
    )
    requests = [m.seq for m in msgs if m.get_type() == "MISSION_REQUEST_INT"]
    acks = [m.type for m in msgs if m.get_type() == "MISSION_ACK"]
    assert requests == [2] * (1 + CFG.mission_max_retries)
    assert acks == [MissionResult.OPERATION_CANCELLED]
    assert _unchanged(vehicle, stored)


def test_duplicate_items_are_tolerated(vehicle: VehicleLink, gcs: RawGcs, stored) -> None:
    new = _items(6, shift=2)
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, len(new), 0))
    for it in new:
        assert _request(gcs) == it.seq
        gcs.send(_wire(it))
        gcs.send(_wire(it))  # every item twice
    assert wait_until(lambda: vehicle.plan(MissionType.MISSION) == tuple(new), timeout_s=2.0)
    acks = [m for m in gcs.collect(0.3) if m.get_type() == "MISSION_ACK"]
    assert acks and all(a.type == MissionResult.ACCEPTED for a in acks)


def test_too_many_items_and_count_zero(vehicle: VehicleLink, gcs: RawGcs, stored) -> None:
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, CFG.max_items + 1, 0))
    assert gcs.expect("MISSION_ACK").type == MissionResult.NO_SPACE
    assert _unchanged(vehicle, stored)
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, 0, 0))
    assert gcs.expect("MISSION_ACK").type == MissionResult.ACCEPTED
    assert vehicle.plan(MissionType.MISSION) == () and vehicle.plan_id(MissionType.MISSION) == 0


def test_unsupported_command_in_an_item_is_rejected(vehicle, gcs, stored) -> None:
    bad = _items(2, shift=1)
    bad[1] = bad[1].replace(command=31010)
    ack = _upload(gcs, bad)
    assert ack.type == MissionResult.UNSUPPORTED and _unchanged(vehicle, stored)


def test_second_gcs_is_denied_while_the_first_uploads(
    vehicle: VehicleLink, gcs: RawGcs, stored
) -> None:
    new = _items(3, shift=5)
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, 3, 0))
    assert _request(gcs) == 0
    with RawGcs(vehicle.port, sysid=254) as other:
        other.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, 2, 0))
        assert other.expect("MISSION_ACK").type == MissionResult.DENIED
    for it in new:
        gcs.send(_wire(it))
    assert gcs.expect("MISSION_ACK").type == MissionResult.ACCEPTED
    assert vehicle.plan(MissionType.MISSION) == tuple(new)


def test_download_without_final_ack_then_cancel(vehicle: VehicleLink, gcs: RawGcs, stored) -> None:
    gcs.send(mav2.MAVLink_mission_request_list_message(CFG.sysid, 1, 0))
    count = gcs.expect("MISSION_COUNT")
    assert count.count == 4 and opaque_id_of(count) == stored[1]
    gcs.send(mav2.MAVLink_mission_request_int_message(CFG.sysid, 1, 0, 0))
    assert gcs.expect("MISSION_ITEM_INT").seq == 0
    # No final ACK: the next upload still works.
    new = _items(2, shift=8)
    assert _upload(gcs, new).type == MissionResult.ACCEPTED
    gcs.send(mav2.MAVLink_mission_request_list_message(CFG.sysid, 1, 0))
    assert gcs.expect("MISSION_COUNT").count == 2
    gcs.send(mav2.MAVLink_mission_ack_message(CFG.sysid, 1, MissionResult.OPERATION_CANCELLED, 0))
    assert vehicle.plan(MissionType.MISSION) == tuple(new)


def test_messages_for_other_systems_are_ignored(vehicle: VehicleLink, gcs: RawGcs, stored) -> None:
    gcs.send(mav2.MAVLink_mission_clear_all_message(CFG.sysid + 1, 1, 0))
    gcs.send(mav2.MAVLink_command_long_message(CFG.sysid + 1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    msgs = gcs.collect(0.3)
    assert not [m for m in msgs if m.get_type() in ("MISSION_ACK", "COMMAND_ACK")]
    assert _unchanged(vehicle, stored) and not vehicle.armed


def _command(gcs: RawGcs, command: int, *params: float) -> int:
    p = [*params, *[0.0] * (7 - len(params))]
    gcs.send(mav2.MAVLink_command_long_message(CFG.sysid, 1, command, 0, *p))
    return int(gcs.expect("COMMAND_ACK", where=lambda m: m.command == command).result)


def test_commands_and_heartbeat_state(vehicle: VehicleLink, gcs: RawGcs, stored) -> None:
    gcs.send(mav2.MAVLink_command_long_message(CFG.sysid, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
    version = gcs.expect("AUTOPILOT_VERSION")
    assert version.capabilities & CAPABILITIES == CAPABILITIES
    for bit in (4, 8192, 16384, 32768):
        assert version.capabilities & bit
    assert _command(gcs, 512, 242) == mav2.MAV_RESULT_ACCEPTED
    home = gcs.expect("HOME_POSITION")
    assert home.latitude == round(CFG.home_lat_deg * 1e7)
    assert _command(gcs, 31999) == mav2.MAV_RESULT_UNSUPPORTED
    assert _command(gcs, 511, 33, 50_000) == mav2.MAV_RESULT_ACCEPTED  # position at 20 Hz
    gpi = [m for m in gcs.collect(1.0) if m.get_type() == "GLOBAL_POSITION_INT"]
    assert len(gpi) >= 15
    assert _command(gcs, 224, 2) == mav2.MAV_RESULT_ACCEPTED
    assert wait_until(lambda: vehicle.current_seq == 2, timeout_s=1.0)
    assert _command(gcs, 224, 9) == mav2.MAV_RESULT_DENIED
    current = gcs.expect("MISSION_CURRENT", where=lambda m: m.seq == 2)
    assert current.total == 4 and mission_current_ids(current).mission_id == stored[1]
    assert _command(gcs, 400, 1) == mav2.MAV_RESULT_ACCEPTED
    hb = gcs.expect("HEARTBEAT", where=lambda m: m.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.system_status == mav2.MAV_STATE_ACTIVE and hb.get_srcComponent() == 1
    assert hb.custom_mode == custom_mode_of(FlightMode.HOLD)
    # DO_SET_MODE with PX4 main/sub modes: AUTO (4) / MISSION (4).
    assert (
        _command(gcs, 176, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4) == mav2.MAV_RESULT_ACCEPTED
    )
    hb = gcs.expect(
        "HEARTBEAT", where=lambda m: m.custom_mode == custom_mode_of(FlightMode.MISSION)
    )
    assert hb.base_mode & mav2.MAV_MODE_FLAG_AUTO_ENABLED
    assert gcs.expect("MISSION_CURRENT", where=lambda m: m.mission_state == 3).mission_mode == 1
    assert (
        _command(gcs, 176, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 5) == mav2.MAV_RESULT_ACCEPTED
    )
    assert wait_until(lambda: vehicle.mode is FlightMode.RTL, timeout_s=1.0)
    assert (
        _command(gcs, 176, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 7, 0)
        == mav2.MAV_RESULT_UNSUPPORTED
    )
    assert _command(gcs, 400, 0) == mav2.MAV_RESULT_DENIED  # in the air
    assert _command(gcs, 400, 0, 21196) == mav2.MAV_RESULT_ACCEPTED  # forced
    assert not vehicle.armed


def test_fence_breach_in_flight_sends_statustext_and_rtl() -> None:
    with SimFleet([dataclasses.replace(CFG, speedup=20.0)]).running() as fleet:
        vehicle = fleet.vehicles[0]
        with RawGcs(vehicle.port) as gcs:
            _fly_out_of_fence(vehicle, gcs)


def _fly_out_of_fence(vehicle: VehicleLink, gcs: RawGcs) -> None:
    d = 300  # ~3 m in 1e-7 degrees: a tiny fence the takeoff point is inside of
    corners = [(-d, -d), (d, -d), (d, d), (-d, d)]
    fence = [
        MissionItem(
            seq=i,
            command=MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            param1=4.0,
            x=round(CFG.home_lat_deg * 1e7) + a,
            y=round(CFG.home_lon_deg * 1e7) + b,
            mission_type=MissionType.FENCE,
        )
        for i, (a, b) in enumerate(corners)
    ]
    gcs.send(mav2.MAVLink_mission_count_message(CFG.sysid, 1, 4, MissionType.FENCE))
    for it in fence:
        assert _request(gcs) == it.seq
        gcs.send(_wire(it))
    assert gcs.expect("MISSION_ACK").type == MissionResult.ACCEPTED
    assert vehicle.plan(MissionType.FENCE) == tuple(fence)
    assert _upload(gcs, _items(2, shift=3000)).type == MissionResult.ACCEPTED  # 33 m north-east
    assert _command(gcs, 400, 1) == mav2.MAV_RESULT_ACCEPTED
    assert _command(gcs, 300) == mav2.MAV_RESULT_ACCEPTED
    text = gcs.expect("STATUSTEXT", timeout_s=10.0)
    assert "fence" in text.text.lower() and text.severity <= mav2.MAV_SEVERITY_CRITICAL
    assert vehicle.mode is FlightMode.RTL


def test_silent_gcs_gets_nothing(vehicle: VehicleLink) -> None:
    with RawGcs(vehicle.port) as g, pytest.raises(MissionTimeout):
        g.expect("HEARTBEAT", timeout_s=1.5)  # the vehicle only answers who talks to it
