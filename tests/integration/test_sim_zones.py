"""A real place's fence on a simulated vehicle over 127.0.0.1: the upload puts the area's inclusion
fence and the zones' exclusion fences on the vehicle, which then refuses a leg into a zone."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gcqap_mission.mavlink.client import ClientOptions, MissionClient
from gcqap_mission.mission.convert import trajectory_to_mission
from gcqap_mission.mission.geo import local_to_e7, local_to_geodetic
from gcqap_mission.mission.items import MavCmd, MissionItem, MissionType
from gcqap_mission.model.scenario import scenario_from_dict
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from sim_vehicle.vehicle import FlightMode

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

PLACE = Path(__file__).parents[1] / "fixtures" / "place.json"
FAST = ClientOptions(timeout_s=0.3, item_timeout_s=0.05, silence_s=1.0, deadline_s=30.0)
HELIPAD_CENTRE_M = (430.0, 420.0)  # inside the fixture's first zone


async def _until(predicate: Callable[[], bool], *, timeout_s: float) -> bool:
    """Wait until ``predicate`` holds (checked as the fleet ticks), at most ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        await asyncio.sleep(0.02)
    return predicate()


async def test_the_uploaded_exclusion_fence_makes_the_vehicle_refuse_a_leg_into_the_zone() -> None:
    sc = scenario_from_dict(json.loads(PLACE.read_text()))
    m = trajectory_to_mission(np.array([[240.0, 150.0], [250.0, 250.0]]), scenario=sc, uav=0)
    home = sc.launch_points()[0]
    lat, lon = local_to_geodetic(home[0], home[1], origin=sc.origin)
    config = VehicleConfig(
        home_lat_deg=float(lat),
        home_lon_deg=float(lon),
        home_alt_m=sc.origin.alt_m,
        speedup=20.0,
        mission_item_timeout_s=0.05,
    )
    # the planned mission with one more waypoint, in the zone: what a hand-edited file could hold
    x_e7, y_e7 = local_to_e7(*HELIPAD_CENTRE_M, origin=sc.origin)
    last_wp = m.waypoints[-1]
    into_zone = last_wp.replace(seq=last_wp.seq + 1, x=int(x_e7), y=int(y_e7))
    tail = tuple(it.replace(seq=it.seq + 1) for it in m.mission[last_wp.seq + 1 :])
    items: tuple[MissionItem, ...] = (*m.mission[: last_wp.seq + 1], into_zone, *tail)
    async with SimFleet([config], config=None) as fleet:
        v = fleet.vehicles[0]
        async with await MissionClient.connect(
            v.pymavlink_url, target_system=v.sysid, options=FAST
        ) as client:
            await client.wait_heartbeat(3.0)
            fence = await client.upload(m.fence, MissionType.FENCE)
            assert fence.accepted, fence.error
            mission = await client.upload(items, MissionType.MISSION)
            assert mission.accepted, mission.error
        assert v.plan(MissionType.FENCE) == m.fence
        kinds = [it.command for it in v.plan(MissionType.FENCE)]
        assert kinds.count(MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION) == 4 + 3
        vehicle = v.autopilot.vehicle
        assert vehicle.arm() and vehicle.start_mission()
        refused = await _until(
            lambda: vehicle.current_seq == into_zone.seq and vehicle.mode is FlightMode.HOLD,
            timeout_s=60.0,
        )
        assert refused, (vehicle.current_seq, vehicle.mode)
        # it holds at the last planned waypoint, far from the zone
        lat_deg, lon_deg, _alt = vehicle.position
        assert abs(lat_deg - last_wp.x / 1e7) < 5e-5 and abs(lon_deg - last_wp.y / 1e7) < 5e-5


def test_the_readme_example_place_leaves_the_simulators_home_outside_its_zones() -> None:
    """`gcqap-mission sim` starts its vehicles at PX4's default home (Zurich): the README's example
    place must not put a no-fly zone there, or its vehicles would start inside one and refuse
    their first leg."""
    from shapely.geometry import Point, shape

    example = Path(__file__).parents[2] / "docs" / "examples" / "zurich-place.json"
    place = json.loads(example.read_text())
    home = VehicleConfig()
    point = Point(home.home_lon_deg, home.home_lat_deg)
    assert shape(place["area"]).contains(point)
    for zone in place["no_fly_zones"]:
        assert not shape(zone).buffer(0.0002).contains(point), zone.get("name")
