"""MissionClient against the simulated vehicles (sim_vehicle.SimFleet) over 127.0.0.1 UDP."""

from __future__ import annotations

import asyncio
import dataclasses

import pytest

from gcqap_mission.errors import MissionRejected, MissionTimeout
from gcqap_mission.mavlink.client import ClientOptions, MissionClient, UploadResult
from gcqap_mission.mavlink.codec import Signing
from gcqap_mission.mavlink.fleet import VehicleTarget, upload_fleet
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionResult, MissionType
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

LAT0, LON0 = 473_977_420, 85_455_940
KEY = bytes(range(32))

# Short protocol timeouts on both sides keep 50-upload loops fast; the logic is the spec's.
FAST_VEHICLE = VehicleConfig(mission_item_timeout_s=0.05)
FAST = ClientOptions(
    timeout_s=0.3, item_timeout_s=0.05, silence_s=1.0, heartbeat_period_s=0.5, deadline_s=30.0
)


def mission(n: int, *, tag: int = 0) -> tuple[MissionItem, ...]:
    items = [
        MissionItem(seq=0, command=MavCmd.NAV_TAKEOFF, param4=float("nan"), x=LAT0, y=LON0, z=30.0),
        MissionItem(
            seq=1,
            command=MavCmd.DO_CHANGE_SPEED,
            frame=MavFrame.MISSION,
            param1=1,
            param2=5.0,
            param3=-1,
        ),
    ]
    for i in range(2, n - 1):
        items.append(
            MissionItem(
                seq=i,
                command=MavCmd.NAV_WAYPOINT,
                param1=float(tag % 7),
                param2=2.0,
                param4=float("nan"),
                x=LAT0 + 90 * i + tag,
                y=LON0 - 40 * i,
                z=30 + i % 5,
            )
        )
    items.append(
        MissionItem(seq=n - 1, command=MavCmd.NAV_RETURN_TO_LAUNCH, frame=MavFrame.MISSION)
    )
    return tuple(items)


def fence() -> tuple[MissionItem, ...]:
    corners = [(-1, -1), (-1, 1), (1, 1), (1, -1)]
    return tuple(
        MissionItem(
            seq=i,
            command=MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            frame=MavFrame.GLOBAL_INT,
            param1=4,
            x=LAT0 + 20_000 * a,
            y=LON0 + 30_000 * b,
            mission_type=MissionType.FENCE,
        )
        for i, (a, b) in enumerate(corners)
    )


def rally() -> tuple[MissionItem, ...]:
    return tuple(
        MissionItem(
            seq=i,
            command=MavCmd.NAV_RALLY_POINT,
            x=LAT0 + 500 * i,
            y=LON0,
            z=20.0,
            mission_type=MissionType.RALLY,
        )
        for i in range(3)
    )


def url(fleet: SimFleet, i: int) -> str:
    return fleet.vehicles[i].pymavlink_url


async def test_round_trip_mission_fence_rally() -> None:
    async with SimFleet(1, config=FAST_VEHICLE) as fleet:
        v = fleet.vehicles[0]
        async with await MissionClient.connect(
            url(fleet, 0), target_system=v.sysid, options=FAST
        ) as client:
            await client.wait_heartbeat(3.0)
            for kind, items in ((0, mission(25)), (1, fence()), (2, rally())):
                result = await client.upload(items, kind)
                assert result.accepted, result.error
                assert v.plan(kind) == items == result.vehicle_items
                assert result.plan_id == v.plan_id(kind) != 0
                down = await client.download(kind)
                assert down.items == items and down.plan_id == v.plan_id(kind)
            assert v.plan(0) == mission(25)  # fence and rally did not touch the mission
            await client.clear(MissionType.FENCE)
            assert v.plan(1) == () and v.plan(0) == mission(25)
            await client.clear(MissionType.ALL)
            assert v.plan(0) == v.plan(2) == ()


def check_clean(
    result: UploadResult,
    before: tuple[MissionItem, ...],
    held: tuple[MissionItem, ...],
    our_download: tuple[MissionItem, ...],
) -> None:
    """Either the vehicle holds exactly the plan (and we say so) or its previous plan (and we say
    we failed): via the sim's accessor and via our own download. Never anything else."""
    assert held == our_download
    if result.accepted:
        assert held == result.items == result.vehicle_items
    else:
        assert result.error is not None
        assert held == before, f"failed upload left {len(held)} items: {result.error!r}"
        assert result.vehicle_items in (None, before)


@pytest.mark.parametrize("loss", [0.0, 0.2, 0.4])
async def test_fifty_uploads_with_loss_duplication_reordering(loss: float) -> None:
    vehicles, per_vehicle = 5, 10
    faults = dict(
        loss_in=loss,
        loss_out=loss,
        duplicate=loss / 2,
        reorder=loss / 2,
        delay=loss / 4,
        delay_s=0.03,
    )
    configs = [
        dataclasses.replace(
            FAST_VEHICLE, sysid=i + 1, fault_seed=1000 * i + int(loss * 100), **faults
        )  # type: ignore[arg-type]
        for i in range(vehicles)
    ]
    outcomes: list[bool] = []
    failures: list[str] = []
    async with SimFleet(configs) as fleet:

        async def run(i: int) -> None:
            v = fleet.vehicles[i]
            async with await MissionClient.connect(
                url(fleet, i), target_system=v.sysid, options=FAST
            ) as client:
                for k in range(per_vehicle):
                    items = mission(10 + (k % 3) * 5, tag=100 * i + k)
                    before = v.plan(0)
                    result = await client.upload(items)
                    held = v.plan(0)
                    ours = (await client.download()).items
                    check_clean(result, before, held, ours)
                    if result.accepted:
                        assert result.plan_id == v.plan_id(0)
                    outcomes.append(result.accepted)
                    if not result.accepted:
                        failures.append(
                            f"{i}/{k}: {result.error!r} {getattr(result.error, '__notes__', '')}"
                            f" attempts={result.attempts} t={result.duration_s:.1f}"
                        )

        await asyncio.gather(*(run(i) for i in range(vehicles)))
    assert len(outcomes) == vehicles * per_vehicle
    rate = sum(outcomes) / len(outcomes)
    # Every upload above was checked to end clean (exactly the plan, or the previous plan). The
    # success rate depends on scheduling as well as on the seeded faults, so its floor leaves room
    # for a loaded 2-core machine (measured here: 1.0 / 0.96-1.0 / 0.9-1.0).
    assert rate >= {0.0: 1.0, 0.2: 0.92, 0.4: 0.8}[loss], (rate, failures)


async def test_signing_right_key_wrong_key_and_unsigned() -> None:
    config = dataclasses.replace(FAST_VEHICLE, signing_key=KEY)
    async with SimFleet(1, config=config) as fleet:
        v = fleet.vehicles[0]
        signed = dataclasses.replace(FAST, signing=Signing(key=KEY, link_id=2))
        async with await MissionClient.connect(url(fleet, 0), options=signed) as client:
            result = await client.upload(mission(8))
        assert result.accepted and v.plan(0) == mission(8)
        short = dataclasses.replace(FAST, deadline_s=3.0)
        for options in (dataclasses.replace(short, signing=Signing(key=bytes(32))), short):
            async with await MissionClient.connect(url(fleet, 0), options=options) as client:
                result = await client.upload(mission(12, tag=5))
            assert not result.accepted and isinstance(result.error, MissionTimeout)
            assert v.plan(0) == mission(8)


async def test_second_gcs_is_denied_then_succeeds_after_retry() -> None:
    async with SimFleet(1, config=FAST_VEHICLE) as fleet:
        v = fleet.vehicles[0]
        other = dataclasses.replace(FAST, system_id=254)
        async with (
            await MissionClient.connect(url(fleet, 0), options=FAST) as first,
            await MissionClient.connect(url(fleet, 0), options=other) as second,
        ):
            a, b = await asyncio.gather(
                first.upload(mission(60)), second.upload(mission(20, tag=9))
            )
        assert a.accepted and b.accepted
        assert a.attempts + b.attempts >= 3  # one of them was DENIED at least once, then retried
        assert v.plan(0) in (mission(60), mission(20, tag=9))


async def test_rejected_plan_reports_previous_plan() -> None:
    async with SimFleet(1, config=dataclasses.replace(FAST_VEHICLE, max_items=30)) as fleet:
        v = fleet.vehicles[0]
        async with await MissionClient.connect(url(fleet, 0), options=FAST) as client:
            assert (await client.upload(mission(10))).accepted
            result = await client.upload(mission(31))
        assert not result.accepted and isinstance(result.error, MissionRejected)
        assert result.error.result == MissionResult.NO_SPACE and result.attempts == 1
        assert result.vehicle_items == mission(10) == v.plan(0)
        assert result.vehicle_plan_id == v.plan_id(0)


async def test_fleet_upload_each_vehicle_reported_separately() -> None:
    async with SimFleet(3, config=FAST_VEHICLE) as fleet:
        targets = [
            VehicleTarget(
                uav=i,
                url=url(fleet, i),
                system_id=i + 1,
                mission=mission(12, tag=i),
                fence=fence(),
                rally=rally(),
            )
            for i in range(3)
        ]
        # a fourth UAV whose vehicle is not there (port of vehicle 0, wrong system id)
        targets.append(VehicleTarget(uav=3, url=url(fleet, 0), system_id=42, mission=mission(5)))
        report = await upload_fleet(targets, options=FAST)
        assert not report.accepted
        for i in range(3):
            r = report.vehicles[i]
            assert r.accepted and r.uav == i and len(r.results) == 3
            assert [x.mission_type for x in r.results] == [0, 1, 2]
            assert fleet.vehicles[i].plan(0) == mission(12, tag=i)
            assert fleet.vehicles[i].plan(1) == fence() and fleet.vehicles[i].plan(2) == rally()
            assert r.results[0].plan_id == fleet.vehicles[i].plan_id(0)
        dead = report.vehicles[3]
        assert not dead.accepted and isinstance(dead.results[0].error, MissionTimeout)


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize(("loss", "size", "count"), [(0.0, 500, 3), (0.4, 100, 10)])
async def test_large_plans_on_lossy_links(loss: float, size: int, count: int) -> None:
    config = dataclasses.replace(
        FAST_VEHICLE,
        loss_in=loss,
        loss_out=loss,
        duplicate=loss / 4,
        reorder=loss / 4,
        fault_seed=99,
    )
    options = dataclasses.replace(FAST, deadline_s=None)
    async with SimFleet(1, config=config) as fleet:
        v = fleet.vehicles[0]
        async with await MissionClient.connect(url(fleet, 0), options=options) as client:
            for k in range(count):
                items = mission(size, tag=k)
                before = v.plan(0)
                result = await client.upload(items)
                check_clean(result, before, v.plan(0), (await client.download()).items)
                assert result.accepted, result.error
