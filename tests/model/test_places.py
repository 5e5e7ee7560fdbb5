"""Scenarios in WGS84: a GeoJSON area sets the frame, zones and user points are read and checked."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from gcqap_mission.errors import ConfigError
from gcqap_mission.model.places import local_to_geodetic, users_from_csv
from gcqap_mission.model.scenario import Scenario, scenario_from_dict

PLACE = Path(__file__).parents[1] / "fixtures" / "place.json"


def place() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(PLACE.read_text())
    return data


def test_an_area_sets_the_frame_at_its_south_west_corner_and_round_trips() -> None:
    sc = scenario_from_dict(place())
    xy = np.array(sc.area_m())
    assert xy.min(axis=0) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert xy.max(axis=0) == pytest.approx((sc.width_m, sc.height_m), abs=1e-6)
    # the vertices map back to the GeoJSON positions (lon, lat) to float rounding
    lat, lon = local_to_geodetic(xy[:, 0], xy[:, 1], origin=sc.origin)
    given = np.array(sc.area.positions() if sc.area else ())
    assert np.abs(np.column_stack([lon, lat]) - given).max() < 1e-10
    assert Scenario.from_json(sc.to_json()) == sc
    # the frame is derived once: a copy with other updates keeps it
    assert sc.with_updates(num_uavs=3).origin == sc.origin


def test_geojson_users_are_placed_in_the_area_with_their_priority() -> None:
    sc = scenario_from_dict(place())
    xy, priority = sc.user_layout()
    feats = place()["users"]["features"]
    assert priority.tolist() == [bool(f["properties"].get("priority", False)) for f in feats]
    lat, lon = local_to_geodetic(xy[:, 0], xy[:, 1], origin=sc.origin)
    given = np.array([f["geometry"]["coordinates"] for f in feats])
    assert np.abs(np.column_stack([lon, lat]) - given).max() < 1e-10
    assert Polygon(sc.area_m()).contains(shapely.points(xy)).all()


def test_generated_users_are_drawn_inside_an_irregular_area() -> None:
    data = place()
    data["users"] = {"count": 400, "priority_fraction": 0.25, "seed": 3}
    sc = scenario_from_dict(data)
    xy, priority = sc.user_layout()
    assert xy.shape == (400, 2) and priority.sum() == 100
    assert Polygon(sc.area_m()).buffer(1e-6).contains(shapely.points(xy)).all()
    assert np.array_equal(xy, scenario_from_dict(data).user_layout()[0])  # same seed, same users


def test_launch_points_default_inside_the_area_and_clear_of_zones() -> None:
    data = place()
    # a zone over where the rectangle form would launch the first UAV (x = w / 4, y = 50 m)
    sc = scenario_from_dict(data)
    lat, lon = local_to_geodetic(
        np.array([150.0, 330.0, 330.0, 150.0, 150.0]),
        np.array([0.0, 0.0, 120.0, 120.0, 0.0]),
        origin=sc.origin,
    )
    zone = {"type": "Polygon", "coordinates": [[[a, b] for a, b in zip(lon, lat, strict=True)]]}
    data["no_fly_zones"] = [*data["no_fly_zones"], zone]
    sc = scenario_from_dict(data)
    pts = sc.launch_points()
    assert sc.allowed_mask(pts).all()
    assert (
        not Polygon(sc.local_zones()[-1].vertices_m).buffer(5.0).contains(shapely.points(pts)).any()
    )


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (lambda d: d["area"]["coordinates"][0].pop(), "area", "not closed"),
        (
            lambda d: d["area"]["coordinates"][0].__setitem__(1, [47.39, 8.55]),
            None,
            "positions are [longitude, latitude]",
        ),
        (lambda d: d.__setitem__("width_m", 500.0), None, "leave width_m out"),
        (
            lambda d: d["no_fly_zones"][1].__setitem__("floor_m", 200.0),
            "no_fly_zones.1",
            "is not below ceiling_m",
        ),
        (
            lambda d: d["no_fly_zones"][0].__setitem__("ceiling", 90.0),
            "no_fly_zones.0.ceiling",
            "did you mean 'ceiling_m'",
        ),
        (
            lambda d: d["users"]["features"][0]["geometry"].__setitem__(
                "coordinates", [8.60, 47.40]
            ),
            None,
            "user 0",
        ),
    ],
)
def test_a_wrong_place_names_its_field_and_what_to_do(
    change: Any, field: str | None, words: str
) -> None:
    data = place()
    change(data)
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data)
    text = " ".join(m for _f, m in info.value.problems)
    fields = [f for f, _m in info.value.problems]
    assert words in text, text
    if field is not None:
        assert any(f is not None and f.startswith(field) for f in fields), fields


def test_a_misspelt_feature_names_its_place_in_the_collection_only() -> None:
    data = place()
    data["users"]["features"][1]["geometry"]["type"] = "Pont"
    data["users"]["features"][2]["propertys"] = {}
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data)
    assert info.value.problems == (
        ("users.features.1.geometry.type", "Input should be 'Point'"),
        ("users.features.2.propertys", "unknown field (did you mean 'properties'?)"),
    )


def test_zones_outside_the_corridor_do_not_constrain_the_plan() -> None:
    data = place()
    data["no_fly_zones"][0]["floor_m"] = 150.0  # above max_alt_m 120: the fleet flies under it
    sc = scenario_from_dict(data)
    assert [z.index for z in sc.local_zones()] == [1]


def test_users_from_csv_read_lat_lon_priority_and_name_a_bad_line() -> None:
    users = users_from_csv("lat,lon,priority,name\n47.3960,8.5420,true,shelter\n47.401,8.548,\n")
    feats = users["features"]
    assert [f["geometry"]["coordinates"] for f in feats] == [[8.542, 47.396], [8.548, 47.401]]
    assert [f["properties"]["priority"] for f in feats] == [True, False]
    assert feats[0]["properties"]["name"] == "shelter"
    with pytest.raises(ValueError, match="line 3: priority 'maybe'"):
        users_from_csv("lat,lon,priority\n47.3,8.5,1\n47.3,8.5,maybe\n")
    with pytest.raises(ValueError, match="lacks lon"):
        users_from_csv("lat,long\n47.3,8.5\n")


def test_a_geojson_scenario_applies_on_a_preset() -> None:
    # presets merge a scenario onto the defaults: the generated users' defaults must not stick
    from gcqap_mission.presets import preset_scenario

    sc = preset_scenario("operational", place())
    assert sc.num_users == len(place()["users"]["features"]) and sc.area is not None
    with pytest.raises(ConfigError, match="users.count"):
        preset_scenario("operational", {**place(), "users": {**place()["users"], "count": 7}})


def test_random_waypoint_users_walk_inside_an_irregular_area() -> None:
    data = place()
    # a concave area: the pentagon with a notch cut in from its north-west edge
    ring = data["area"]["coordinates"][0]
    notch = [
        (ring[3][0] + ring[4][0]) / 2 - 0.0005,
        (ring[3][1] + ring[4][1]) / 2 - 0.0025,
    ]
    data["area"]["coordinates"] = [[*ring[:4], notch, *ring[4:]]]
    data["no_fly_zones"] = []
    data["users"] = {"count": 30, "seed": 2}
    data["mobility"] = {"model": "random_waypoint", "speed_m_s": 12.0, "seed": 5}
    sc = scenario_from_dict(data)
    area = Polygon(sc.area_m())
    assert not area.equals(area.convex_hull)  # concave: straight walks could leave it
    xy = sc.user_positions(120)  # 121 slots x 30 users, 40 minutes at 12 m/s
    assert area.buffer(1e-2).contains(shapely.points(xy.reshape(-1, 2))).all()
