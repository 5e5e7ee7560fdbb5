"""The candidate grid and the waypoint graph of a real place: inside the area, clear of no-fly zones,
no leg across a zone, and a clear error when zones cut the graph apart. Checked with shapely on
the scenario's own GeoJSON, independently of the code under test."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from gcqap_mission.condensation import CandidateGrid, CondenseInput, build_graph
from gcqap_mission.condensation.registry import make_condenser
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.places import LocalZone, geodetic_to_local
from gcqap_mission.model.scenario import Scenario, scenario_from_dict

PLACE = Path(__file__).parents[1] / "fixtures" / "place.json"


def _place(**updates: Any) -> Scenario:
    data = json.loads(PLACE.read_text())
    data.update(updates)
    return scenario_from_dict(data)


def _local(sc: Scenario, ring: list[list[float]]) -> Polygon:
    """A GeoJSON ring in the scenario's frame, converted here from the raw positions."""
    pos = np.array(ring)
    x, y = geodetic_to_local(pos[:, 1], pos[:, 0], origin=sc.origin)
    return Polygon(np.column_stack([x, y]))


def _zones(sc: Scenario) -> list[Polygon]:
    raw = json.loads(PLACE.read_text())["no_fly_zones"]
    return [_local(sc, z["coordinates"][0]) for z in raw]


def _area(sc: Scenario) -> Polygon:
    return _local(sc, json.loads(PLACE.read_text())["area"]["coordinates"][0])


def test_no_candidate_lies_outside_the_area_or_within_the_acceptance_radius_of_a_zone() -> None:
    sc = _place()
    grid = CandidateGrid.for_scenario(sc)
    pts = shapely.points(grid.points_m)
    radius = sc.mission.acceptance_radius_m
    assert _area(sc).buffer(1e-6).contains(pts).all()
    for zone in _zones(sc):
        assert (shapely.distance(zone, pts) > radius).all()
    # the full grid over the bounding box had points there: the filter did the work
    nx, ny = sc.grid_shape()
    assert grid.size < nx * ny and (grid.nx, grid.ny) == (nx, ny)


@pytest.mark.parametrize("scheme", ["kmeans", "snrp", "qap"])
def test_every_scheme_condenses_to_waypoints_clear_of_the_zones(scheme: str) -> None:
    sc = _place(num_waypoints=40)
    xy, pr = sc.user_layout()
    data = CondenseInput(
        grid=CandidateGrid.for_scenario(sc), user_xy_m=xy, is_priority=pr, scenario=sc
    )
    condensed = make_condenser(scheme, sc).condense(
        data, budget=sc.num_waypoints, rng=np.random.default_rng(0)
    )
    pts = shapely.points(condensed.points_m)
    assert _area(sc).buffer(1e-6).contains(pts).all()
    for zone in _zones(sc):
        assert (shapely.distance(zone, pts) > sc.mission.acceptance_radius_m).all()


def test_no_graph_edge_crosses_a_zone() -> None:
    sc = _place()
    grid = CandidateGrid.for_scenario(sc)
    pts = grid.points_m[:: max(1, grid.size // 60)]
    free = build_graph(pts, step_limit_m=sc.step_limit_m)
    graph = build_graph(pts, step_limit_m=sc.step_limit_m, zones=sc.local_zones())
    zones = _zones(sc)
    crossing = [
        (a, b)
        for a, b in free.edges()
        if any(z.intersects(LineString([pts[a], pts[b]])) for z in zones)
    ]
    assert crossing  # without zones some legs would cross one
    assert set(graph.edges()) == set(free.edges()) - set(crossing)


def test_zones_that_cut_the_graph_apart_are_named_with_what_to_change() -> None:
    # two columns of waypoints 200 m apart and a 20 m wide strip between them, longer than both
    pts = np.array([[x, y] for x in (100.0, 300.0) for y in np.arange(0.0, 1001.0, 100.0)])
    strip = ((190.0, -50.0), (210.0, -50.0), (210.0, 1050.0), (190.0, 1050.0))
    zones = (LocalZone(index=2, label="no_fly_zones[2] ('runway')", vertices_m=strip),)
    connected = build_graph(pts, step_limit_m=250.0)
    with pytest.raises(ConfigError) as info:
        build_graph(pts, step_limit_m=250.0, zones=zones)
    assert info.value.field == "no_fly_zones[2]"
    text = str(info.value)
    assert "'runway'" in text and "2 parts" in text and "shrink or move the zone" in text
    # a zone that takes only some edges leaves the graph connected, without those edges
    short = ((190.0, 450.0), (210.0, 450.0), (210.0, 550.0), (190.0, 550.0))
    partial = (LocalZone(index=0, label="no_fly_zones[0]", vertices_m=short),)
    kept = build_graph(pts, step_limit_m=250.0, zones=partial)
    assert 0 < len(kept.edges()) < len(connected.edges())


def test_a_kmeans_centre_in_a_zone_moves_to_the_nearest_free_candidate() -> None:
    # one centre: the mean of the grid, the middle of the area, where the zone is
    sc = Scenario(num_waypoints=1, grid_spacing_m=50.0)
    ring = np.array(
        [(400.0, 400.0), (600.0, 400.0), (600.0, 600.0), (400.0, 600.0), (400.0, 400.0)]
    )
    from gcqap_mission.model.places import local_to_geodetic

    lat, lon = local_to_geodetic(ring[:, 0], ring[:, 1], origin=sc.origin)
    zone = {"type": "Polygon", "coordinates": [np.column_stack([lon, lat]).tolist()]}
    sc = sc.with_updates(no_fly_zones=[zone])
    xy, pr = sc.user_layout()
    grid = CandidateGrid.for_scenario(sc)
    data = CondenseInput(grid=grid, user_xy_m=xy, is_priority=pr, scenario=sc)
    condensed = make_condenser("kmeans", sc).condense(data, budget=1, rng=np.random.default_rng(0))
    (point,) = condensed.points_m
    assert Polygon(ring).exterior.distance(shapely.Point(point)) > sc.mission.acceptance_radius_m
    assert not Polygon(ring).contains(shapely.Point(point))
    # the nearest free grid point to the middle: a grid point just outside the zone
    assert any(np.allclose(point, g) for g in grid.points_m)
    assert np.hypot(*(point - 500.0)) < 100.0 + 50.0
