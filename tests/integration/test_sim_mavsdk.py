"""sim_vehicle against a real client, MAVSDK 4.x (native binding), over 127.0.0.1."""

from __future__ import annotations

import ctypes
import math
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.mission_raw import MissionRaw, MissionRawError
from mavsdk.plugins.telemetry import FlightMode as SdkFlightMode
from mavsdk.plugins.telemetry import Telemetry

from gcqap_mission.bench.mavlink import mavsdk_items
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionType
from sim_vehicle import MissionState, SimFleet, VehicleConfig, wait_until

pytestmark = pytest.mark.integration

HOME = VehicleConfig()


def _item(
    seq: int,
    command: int,
    *,
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
    p1: float = 0.0,
    p2: float = 0.0,
    p3: float = 0.0,
    p4: float = 0.0,
    frame: int = MavFrame.GLOBAL_RELATIVE_ALT_INT,
    mission_type: int = MissionType.MISSION,
) -> MissionItem:
    return MissionItem(
        seq=seq,
        command=command,
        frame=frame,
        param1=p1,
        param2=p2,
        param3=p3,
        param4=p4,
        x=x,
        y=y,
        z=z,
        mission_type=mission_type,
        current=1 if seq == 0 and mission_type == MissionType.MISSION else 0,
    )


def _offset(north_m: float, east_m: float) -> tuple[int, int]:
    lat = HOME.home_lat_deg + math.degrees(north_m / 6_378_137.0)
    lon = HOME.home_lon_deg + math.degrees(
        east_m / (6_378_137.0 * math.cos(math.radians(HOME.home_lat_deg)))
    )
    return round(lat * 1e7), round(lon * 1e7)


def survey(n: int, *, seed: int = 0) -> list[MissionItem]:
    """A takeoff, a DO_CHANGE_SPEED and n - 2 waypoints with varied params (all fields differ)."""
    items = [
        _item(0, MavCmd.NAV_TAKEOFF, z=20.0, p4=math.nan),
        _item(1, MavCmd.DO_CHANGE_SPEED, frame=MavFrame.MISSION, p1=1.0, p2=7.5, p3=-1.0),
    ]
    for seq in range(2, n):
        x, y = _offset(3.0 * (seq % 40) + seed, 5.0 * (seq // 40))
        items.append(
            _item(
                seq,
                MavCmd.NAV_WAYPOINT,
                x=x,
                y=y,
                z=20.0 + (seq % 7) * 0.5,
                p1=(seq % 3) * 0.5,
                p2=1.0 + seq % 4,
                p4=math.nan if seq % 2 else 90.0,
            )
        )
    return items


def fence() -> list[MissionItem]:
    corners = [(-200.0, -200.0), (400.0, -200.0), (400.0, 400.0), (-200.0, 400.0)]
    items = [
        _item(
            i,
            MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            x=_offset(n, e)[0],
            y=_offset(n, e)[1],
            p1=4.0,
            frame=MavFrame.GLOBAL_INT,
            mission_type=MissionType.FENCE,
        )
        for i, (n, e) in enumerate(corners)
    ]
    cx, cy = _offset(100.0, 100.0)
    items.append(
        _item(
            4,
            MavCmd.NAV_FENCE_CIRCLE_EXCLUSION,
            x=cx,
            y=cy,
            p1=15.0,
            frame=MavFrame.GLOBAL_INT,
            mission_type=MissionType.FENCE,
        )
    )
    return items


def rally() -> list[MissionItem]:
    return [
        _item(
            i,
            MavCmd.NAV_RALLY_POINT,
            x=_offset(50.0 * i, -30.0)[0],
            y=_offset(50.0 * i, -30.0)[1],
            z=15.0 + i,
            mission_type=MissionType.RALLY,
        )
        for i in range(3)
    ]


def to_raw(items: list[MissionItem]) -> list[RawItem]:
    return mavsdk_items(items)


def from_raw(items: list[RawItem]) -> list[MissionItem]:
    return [
        MissionItem(
            seq=r.seq,
            frame=r.frame,
            command=r.command,
            current=r.current,
            autocontinue=r.autocontinue,
            param1=r.param1,
            param2=r.param2,
            param3=r.param3,
            param4=r.param4,
            x=r.x,
            y=r.y,
            z=r.z,
            mission_type=r.mission_type,
        )
        for r in items
    ]


def assert_same(got: list[MissionItem] | tuple[MissionItem, ...], want: list[MissionItem]) -> None:
    assert len(got) == len(want)
    diffs = [(w.seq, w.differences(g)) for g, w in zip(got, want, strict=True) if g != w]
    assert diffs == []


@contextmanager
def mavsdk_to(
    *urls: str, sysids: tuple[int, ...] = (1,)
) -> Iterator[tuple[Mavsdk, dict[int, object]]]:
    """One MAVSDK instance connected to ``urls``, with the systems of ``sysids`` discovered."""
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        for url in urls:
            assert sdk.add_any_connection(url).name == "SUCCESS"
        systems: dict[int, object] = {}
        deadline = time.monotonic() + 10.0
        while len(systems) < len(sysids) and time.monotonic() < deadline:
            for s in sdk.get_systems():
                if s.get_system_id() in sysids and s.has_autopilot():
                    systems[s.get_system_id()] = s
            time.sleep(0.02)
        assert sorted(systems) == sorted(sysids)
        yield sdk, systems
    finally:
        sdk.destroy()


def upload(raw: MissionRaw, items: list[MissionItem], mission_type: int) -> None:
    call = {
        MissionType.MISSION: raw.upload_mission,
        MissionType.FENCE: raw.upload_geofence,
        MissionType.RALLY: raw.upload_rally_points,
    }[mission_type]
    try:
        call(to_raw(items))
    except MissionRawError as exc:  # its str() lists every item: keep failures readable
        pytest.fail(f"MAVSDK upload failed: {exc.result.name}")


def download(raw: MissionRaw, mission_type: int) -> list[MissionItem]:
    call = {
        MissionType.MISSION: raw.download_mission,
        MissionType.FENCE: raw.download_geofence,
        MissionType.RALLY: raw.download_rallypoints,
    }[mission_type]
    try:
        return from_raw(call())
    except MissionRawError as exc:
        pytest.fail(f"MAVSDK download failed: {exc.result.name}")


def test_upload_download_clear_mission_fence_rally() -> None:
    plans = {
        MissionType.MISSION: survey(400),
        MissionType.FENCE: fence(),
        MissionType.RALLY: rally(),
    }
    with SimFleet(1).running() as fleet, mavsdk_to(fleet.vehicles[0].url) as (_, systems):
        v = fleet.vehicles[0]
        raw = MissionRaw(systems[1])
        for mission_type, items in plans.items():
            upload(raw, items, mission_type)
            assert_same(v.plan(mission_type), items)
            assert v.plan_id(mission_type) != 0
        ids = {t: v.plan_id(t) for t in plans}
        assert len(set(ids.values())) == 3
        for mission_type, items in plans.items():
            assert_same(download(raw, mission_type), items)
        raw.clear_mission()
        assert v.plan(MissionType.MISSION) == () and v.plan_id(MissionType.MISSION) == 0
        assert download(raw, MissionType.MISSION) == []
        # Clearing the mission leaves the other plans alone.
        assert_same(v.plan(MissionType.FENCE), plans[MissionType.FENCE])
        assert v.plan_id(MissionType.RALLY) == ids[MissionType.RALLY]


def test_arm_start_and_fly_the_mission_to_the_end() -> None:
    x1, y1 = _offset(120.0, 0.0)
    x2, y2 = _offset(120.0, 90.0)
    x3, y3 = _offset(0.0, 90.0)
    items = [
        _item(0, MavCmd.NAV_TAKEOFF, z=15.0, p4=math.nan),
        _item(1, MavCmd.NAV_WAYPOINT, x=x1, y=y1, z=15.0, p1=2.0),
        _item(2, MavCmd.DO_CHANGE_SPEED, frame=MavFrame.MISSION, p1=1.0, p2=10.0, p3=-1.0),
        _item(3, MavCmd.NAV_WAYPOINT, x=x2, y=y2, z=25.0),
        _item(4, MavCmd.NAV_WAYPOINT, x=x3, y=y3, z=25.0),
        _item(5, MavCmd.NAV_LAND, x=x3, y=y3, p4=math.nan),
    ]
    cfg = VehicleConfig(speedup=40.0)
    with (
        SimFleet(1, config=cfg).running() as fleet,
        mavsdk_to(fleet.vehicles[0].url) as (_, systems),
    ):
        v = fleet.vehicles[0]
        system = systems[1]
        raw, action, telemetry = MissionRaw(system), Action(system), Telemetry(system)
        positions: list[tuple[float, float, float]] = []
        progress: list[tuple[int, int]] = []
        modes: set[SdkFlightMode] = set()
        lock = threading.Lock()

        def on_position(p: object, _: object) -> None:
            with lock:
                positions.append((p.latitude_deg, p.longitude_deg, p.relative_altitude_m))  # type: ignore[attr-defined]

        def on_progress(p: object, _: object) -> None:
            with lock:
                progress.append((p.current, p.total))  # type: ignore[attr-defined]

        telemetry.subscribe_position(on_position)
        raw.subscribe_mission_progress(on_progress)
        telemetry.subscribe_flight_mode(lambda m, _: modes.add(m))
        upload(raw, items, MissionType.MISSION)
        action.arm()
        assert wait_until(lambda: telemetry.armed(), timeout_s=5.0)
        raw.start_mission()
        assert wait_until(lambda: v.mission_state is MissionState.COMPLETE, timeout_s=60.0)
        assert wait_until(lambda: not v.armed, timeout_s=10.0)
        assert wait_until(lambda: not telemetry.armed(), timeout_s=5.0)

        def reported_last_item() -> bool:  # MAVSDK reports current == total at the last item
            with lock:
                return bool(progress) and progress[-1][0] == len(items)

        assert wait_until(reported_last_item, timeout_s=10.0), progress
        with lock:
            seen_positions, seen_progress = list(positions), list(progress)
        assert SdkFlightMode.MISSION in modes
        # Telemetry moved: it went up to mission altitude and out to the far corner.
        assert max(p[2] for p in seen_positions) > 20.0
        far = [
            p
            for p in seen_positions
            if abs(p[0] - x2 * 1e-7) < 2e-5 and abs(p[1] - y2 * 1e-7) < 3e-5
        ]
        assert far
        # Mission progress advanced in order, up to the last item.
        currents = [c for c, _ in seen_progress]
        # ... through every item; MAVSDK reports current == total once the last one is reached.
        assert currents == sorted(currents) and currents[-1] == len(items)
        assert set(range(len(items) + 1)) - {2} <= set(currents)
        assert {t for _, t in seen_progress} == {len(items)}
        log_seqs = {e.seq for e in v.flight_log}
        assert {0, 1, 3, 4, 5} <= log_seqs
        last = v.flight_log[-1]
        assert last.alt_m == 0.0 and abs(last.lat_deg - x3 * 1e-7) < 2e-5


def test_two_vehicles_from_one_mavsdk_instance() -> None:
    with SimFleet(3).running() as fleet:
        urls = [v.url for v in fleet.vehicles]
        with mavsdk_to(*urls, sysids=(1, 2, 3)) as (_, systems):
            plans = {sysid: survey(20 + 10 * sysid, seed=sysid) for sysid in systems}
            for sysid, system in systems.items():
                upload(MissionRaw(system), plans[sysid], MissionType.MISSION)
            for i, v in enumerate(fleet.vehicles):
                assert v.sysid == i + 1
                assert_same(v.plan(MissionType.MISSION), plans[v.sysid])
            for sysid, system in systems.items():
                assert_same(download(MissionRaw(system), MissionType.MISSION), plans[sysid])
            assert len({v.plan_id(MissionType.MISSION) for v in fleet.vehicles}) == 3


def _set_mavsdk_timeout(sdk: Mavsdk, timeout_s: float) -> None:
    """MAVSDK's own message timeout (C API ``mavsdk_set_timeout_s``; the Python binding lacks it).

    MAVSDK drives downloads and re-requests an item only after this timeout (default 0.5 s), so on
    a lossy link it, not the vehicle, sets the download time.
    """
    fn = sdk._lib.mavsdk_set_timeout_s  # noqa: SLF001 - public C API, unwrapped in Python
    fn.argtypes = [ctypes.c_void_p, ctypes.c_double]
    fn.restype = None
    fn(sdk._handle, timeout_s)  # noqa: SLF001


@pytest.mark.parametrize("seed", [1, 2])
def test_uploads_survive_20_percent_loss_both_ways(seed: int) -> None:
    # With loss p both ways one re-request cycle fails with 1 - (1 - p)^2 = 0.36; the spec's 5
    # retries would cancel ~20% of 100-item uploads (0.36^6 per item), so this vehicle allows 12.
    # Loopback answers in well under a millisecond, so re-requesting after 50 ms (not the spec's
    # 250 ms) keeps the test short without re-requesting items that are merely slow.
    cfg = VehicleConfig(
        loss_in=0.2,
        loss_out=0.2,
        fault_seed=seed,
        mission_max_retries=12,
        mission_item_timeout_s=0.05,
    )
    with (
        SimFleet(1, config=cfg).running() as fleet,
        mavsdk_to(fleet.vehicles[0].url) as (sdk, systems),
    ):
        _set_mavsdk_timeout(sdk, 0.1)
        v = fleet.vehicles[0]
        raw = MissionRaw(systems[1])
        items = survey(100, seed=seed)
        # MAVSDK itself gives up after 5 timeouts in a row on one step of the transfer
        # (mavlink_mission_transfer_client.cpp); measured, about a third of these 100-item uploads
        # give up. Like a user, try again: 12 attempts all fail with ~2e-6. A failed attempt must
        # not have touched the stored (empty) plan.
        for _attempt in range(12):
            try:
                raw.upload_mission(to_raw(items))
                break
            except MissionRawError:
                assert v.plan(MissionType.MISSION) == () and v.plan_id(MissionType.MISSION) == 0
        else:
            pytest.fail("12 uploads failed")
        assert_same(v.plan(MissionType.MISSION), items)
        assert v.stats["rx_datagrams"] > 100
        # MAVSDK gives up a download after 5 re-requests of one item (0.36 per cycle, 0.36^6 per
        # item) or of the count; measured, 35-40 % of these 100-item downloads give up, quiet or
        # loaded alike. Like a user, retry the whole download: 15 attempts all fail with ~1e-6.
        for _attempt in range(15):
            try:
                got = from_raw(raw.download_mission())
                break
            except MissionRawError:
                continue
        else:
            pytest.fail("15 downloads failed")
        assert_same(got, items)


def test_upload_with_duplication_reordering_and_delay() -> None:
    # Duplicated or reordered requests make MAVSDK resend items (and count them as retries), so
    # the probabilities stay moderate; the plan must still arrive exactly, in order.
    cfg = VehicleConfig(
        duplicate=0.1,
        reorder=0.1,
        delay=0.1,
        delay_s=0.02,
        fault_seed=7,
        mission_item_timeout_s=0.1,
        mission_max_retries=12,
    )
    with (
        SimFleet(1, config=cfg).running() as fleet,
        mavsdk_to(fleet.vehicles[0].url) as (_, systems),
    ):
        v = fleet.vehicles[0]
        raw = MissionRaw(systems[1])
        items = survey(60, seed=3)
        # Measured, about one upload in seven gives up (MAVSDK's own retry limit): try up to 8.
        for _attempt in range(8):
            try:
                raw.upload_mission(to_raw(items))
                break
            except MissionRawError:
                assert v.plan(MissionType.MISSION) == ()
        else:
            pytest.fail("8 uploads failed")
        assert_same(v.plan(MissionType.MISSION), items)


@pytest.mark.slow
def test_soak_500_items_at_20_percent_loss() -> None:
    cfg = VehicleConfig(
        loss_in=0.2,
        loss_out=0.2,
        fault_seed=11,
        mission_max_retries=12,
        mission_item_timeout_s=0.05,
    )
    with (
        SimFleet(1, config=cfg).running() as fleet,
        mavsdk_to(fleet.vehicles[0].url) as (_, systems),
    ):
        v = fleet.vehicles[0]
        items = survey(500)
        for _attempt in range(4):  # MAVSDK gives up on ~15% of 500-item uploads at this loss
            try:
                MissionRaw(systems[1]).upload_mission(to_raw(items))
                break
            except MissionRawError:
                assert v.plan(MissionType.MISSION) == ()
        else:
            pytest.fail("four uploads failed")
        assert_same(v.plan(MissionType.MISSION), items)


@pytest.mark.slow
def test_soak_five_vehicles_fly_their_missions_at_once() -> None:
    with (
        SimFleet(5, config=VehicleConfig(speedup=30.0)).running() as fleet,
        mavsdk_to(*[v.url for v in fleet.vehicles], sysids=(1, 2, 3, 4, 5)) as (_, systems),
    ):
        for sysid, system in systems.items():
            legs = [
                (_offset(60.0 * sysid * math.cos(k), 60.0 * sysid * math.sin(k))) for k in range(6)
            ]
            items = [_item(0, MavCmd.NAV_TAKEOFF, z=10.0 + sysid, p4=math.nan)]
            items += [
                _item(i + 1, MavCmd.NAV_WAYPOINT, x=x, y=y, z=10.0 + sysid)
                for i, (x, y) in enumerate(legs)
            ]
            items.append(_item(len(items), MavCmd.NAV_RETURN_TO_LAUNCH))
            raw = MissionRaw(system)
            raw.upload_mission(to_raw(items))
            Action(system).arm()
            raw.start_mission()
        assert wait_until(
            lambda: all(
                v.mission_state is MissionState.COMPLETE and not v.armed for v in fleet.vehicles
            ),
            timeout_s=120.0,
        )
        for v in fleet.vehicles:
            assert max(e.alt_m for e in v.flight_log) >= 10.0 + v.sysid - 1.0
            last = v.flight_log[-1]
            assert last.alt_m == 0.0
