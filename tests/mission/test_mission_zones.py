"""No-fly zones in missions: exclusion fences beside the area's inclusion fence, in .plan and GeoJSON
exports, and a validator that refuses an item or a leg inside a zone."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from gcqap_mission.errors import LimitViolation
from gcqap_mission.mission.convert import fence_items, trajectory_to_mission
from gcqap_mission.mission.geo import E7, geodetic_to_local, local_to_e7
from gcqap_mission.mission.geojson import missions_geojson, place_features
from gcqap_mission.mission.items import MavCmd, MissionItem
from gcqap_mission.mission.limits import FlightLimits, check_mission
from gcqap_mission.mission.qgc_plan import dumps_qgc_plan, loads_qgc_plan
from gcqap_mission.model.scenario import Scenario, scenario_from_dict

PLACE = Path(__file__).parents[1] / "fixtures" / "place.json"
# in the fixture's frame: the helipad zone spans about x 339-527 m, y 333-500 m
CLEAR = np.array([[240.0, 150.0], [250.0, 250.0], [250.0, 250.0]])


def _raw() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(PLACE.read_text())
    return data


def _place() -> Scenario:
    return scenario_from_dict(_raw())


def _polygons(items: tuple[MissionItem, ...], kind: MavCmd) -> list[Polygon]:
    out, i = [], 0
    while i < len(items):
        n = int(items[i].param1)
        if items[i].command == kind:
            out.append(Polygon([(it.y / E7, it.x / E7) for it in items[i : i + n]]))
        i += n
    return out


def test_the_fence_is_the_area_and_an_exclusion_polygon_per_zone() -> None:
    sc = _place()
    fence = fence_items(sc)
    assert [it.seq for it in fence] == list(range(len(fence)))
    assert sum(it.current for it in fence) == 1 and fence[0].current == 1
    (area,) = _polygons(fence, MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION)
    zones = _polygons(fence, MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
    raw = _raw()
    given_area = Polygon(raw["area"]["coordinates"][0])
    # rounded outward: the vehicle's fence holds the whole area, its exclusions each whole zone
    assert area.buffer(1e-9).contains(given_area) and len(zones) == 2
    for zone, given in zip(zones, raw["no_fly_zones"], strict=True):
        assert zone.buffer(1e-9).contains(Polygon(given["coordinates"][0]))
        assert zone.area == pytest.approx(Polygon(given["coordinates"][0]).area, rel=1e-3)


def test_a_zone_above_the_corridor_is_no_exclusion_fence() -> None:
    raw = _raw()
    raw["no_fly_zones"][1]["floor_m"] = 130.0  # the corridor tops out at 120 m
    fence = fence_items(scenario_from_dict(raw))
    assert len(_polygons(fence, MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)) == 1


def test_the_plan_export_carries_every_zone_with_inclusion_false() -> None:
    sc = _place()
    m = trajectory_to_mission(CLEAR, scenario=sc, uav=0)
    data = json.loads(dumps_qgc_plan(m))
    polygons = data["geoFence"]["polygons"]
    assert [p["inclusion"] for p in polygons] == [True, False, False]
    assert len(polygons[1]["polygon"]) == len(_raw()["no_fly_zones"][0]["coordinates"][0]) - 1
    assert loads_qgc_plan(json.dumps(data)).fence == m.fence


@pytest.mark.parametrize(
    ("positions", "where"),
    [
        (np.array([[240.0, 150.0], [300.0, 300.0], [430.0, 420.0]]), "is inside no-fly zone 0"),
        (np.array([[240.0, 150.0], [300.0, 420.0], [560.0, 420.0]]), "crosses no-fly zone 0"),
    ],
)
def test_the_validator_refuses_an_item_or_a_leg_in_a_zone(positions: Any, where: str) -> None:
    sc = _place().with_updates(v_max_m_s=30.0)
    with pytest.raises(LimitViolation, match=where) as info:
        trajectory_to_mission(positions, scenario=sc, uav=0)
    assert info.value.reason == "zone"
    # the same mission against limits without the zones passes: the zones are what refuse it
    m = trajectory_to_mission(positions, scenario=sc.with_updates(no_fly_zones=[]), uav=0)
    limits = FlightLimits.from_scenario(sc)
    found = check_mission(m.mission, limits=limits, origin=sc.origin)
    assert {v.reason for v in found} == {"zone"} and where in found[0].message


def test_a_leg_along_a_zone_within_the_rounding_tolerance_passes() -> None:
    sc = _place()
    zone = sc.local_zones()[0].vertices_m
    limits = FlightLimits.from_scenario(sc)
    # two points 1 cm outside the zone's first edge, on its outside
    (x0, y0), (x1, y1) = zone[0], zone[1]
    nx, ny = y1 - y0, -(x1 - x0)
    scale = 0.01 / np.hypot(nx, ny)
    out = 1.0 if not Polygon(zone).contains(shapely.Point(x0 + nx, y0 + ny)) else -1.0
    a = (x0 + 0.25 * (x1 - x0) + out * nx * scale, y0 + 0.25 * (y1 - y0) + out * ny * scale)
    b = (x0 + 0.75 * (x1 - x0) + out * nx * scale, y0 + 0.75 * (y1 - y0) + out * ny * scale)
    assert limits.zone_at(*a) is None and limits.zone_crossed(a, b) is None
    assert limits.zone_crossed(a, ((x0 + x1) / 2 - out * nx, (y0 + y1) / 2 - out * ny)) == 0


def test_the_geojson_export_holds_the_place_and_an_independent_check_passes() -> None:
    sc = _place()
    xy, priority = sc.user_layout()
    missions = [trajectory_to_mission(CLEAR, scenario=sc, uav=0)]
    data = missions_geojson(missions, place=place_features(sc, user_xy_m=xy, is_priority=priority))
    by_kind: dict[str, list[dict[str, Any]]] = {}
    for f in data["features"]:
        by_kind.setdefault(f["properties"]["kind"], []).append(f)
    raw = _raw()
    assert by_kind["area"][0]["geometry"] == raw["area"]
    assert [f["properties"]["name"] for f in by_kind["no_fly_zone"]] == ["helipad", "crowd"]
    assert [f["properties"]["priority"] for f in by_kind["user"]] == priority.tolist()
    users = np.array([f["geometry"]["coordinates"] for f in by_kind["user"]])
    given = np.array([f["geometry"]["coordinates"] for f in raw["users"]["features"]])
    assert np.abs(users - given).max() < 1e-9
    # shapely on the export alone: every waypoint and track inside the area, none in a zone
    area = shapely.geometry.shape(by_kind["area"][0]["geometry"])
    zones = [shapely.geometry.shape(f["geometry"]) for f in by_kind["no_fly_zone"]]
    for f in by_kind["trajectory"]:
        track = LineString([c[:2] for c in f["geometry"]["coordinates"]])
        assert area.contains(track) and not any(z.intersects(track) for z in zones)
    for f in by_kind["waypoint"]:
        p = shapely.Point(f["geometry"]["coordinates"][:2])
        assert area.contains(p) and not any(z.contains(p) for z in zones)


def test_rectangle_scenarios_keep_their_one_fence_polygon() -> None:
    sc = Scenario()
    fence = fence_items(sc)
    assert len(fence) == 4 and {it.command for it in fence} == {
        MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION
    }
    lat_e7, lon_e7 = local_to_e7(np.array([0.0, 1000.0]), np.array([0.0, 1000.0]), origin=sc.origin)
    x, _y = geodetic_to_local(fence[0].x / E7, fence[0].y / E7, origin=sc.origin)
    assert fence[0].x <= lat_e7[0] and fence[2].x >= lat_e7[1] and float(x) <= 0.0
    assert fence[0].y <= lon_e7[0]


def test_a_return_to_launch_across_a_zone_is_refused_and_a_landing_is_not() -> None:
    # home is the launch point south-west of the helipad; the last waypoint lies north-east of it
    sc = _place().with_updates(v_max_m_s=30.0)
    positions = np.array([[240.0, 150.0], [240.0, 560.0], [560.0, 560.0]])
    with pytest.raises(LimitViolation, match="return to launch crosses no-fly zone 0") as info:
        trajectory_to_mission(positions, scenario=sc, uav=0)
    assert info.value.reason == "zone" and "end_action land" in str(info.value)
    landing = sc.with_updates(mission={**sc.mission.model_dump(), "end_action": "land"})
    m = trajectory_to_mission(positions, scenario=landing, uav=0)
    assert m.mission[-1].command == MavCmd.NAV_LAND
