"""GeoJSON of missions: RFC 7946 shapes, [lon, lat, alt] order, closed counter-clockwise fence."""

from __future__ import annotations

import json

import numpy as np

from gcqap_mission.mission.convert import trajectory_to_mission
from gcqap_mission.mission.geojson import dumps_geojson, missions_geojson
from gcqap_mission.model.scenario import Scenario


def test_geojson_holds_trajectories_waypoints_fence_and_rally() -> None:
    sc = Scenario()
    missions = [
        trajectory_to_mission(
            np.array([[150.0, 50.0], [300.0, 50.0], [300.0, 300.0]]), scenario=sc, uav=0
        ),
        trajectory_to_mission(np.array([[500.0, 50.0], [500.0, 50.0]]), scenario=sc, uav=1),
    ]
    data = json.loads(dumps_geojson(missions, properties={"scheme": "qap"}))
    assert data == missions_geojson(missions, properties={"scheme": "qap"})
    assert data["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in data["features"]]
    assert kinds.count("trajectory") == 2 and kinds.count("fence") == 1
    assert kinds.count("waypoint") == 3 + 1 and kinds.count("rally") == 3
    line = data["features"][0]
    assert line["geometry"]["type"] == "LineString" and line["properties"]["uav"] == 0
    assert line["properties"]["scheme"] == "qap"
    takeoff = missions[0].mission[0]
    # [lon, lat, alt]: longitude first
    assert line["geometry"]["coordinates"][0] == [takeoff.y / 1e7, takeoff.x / 1e7, 100.0]
    assert (
        len(line["geometry"]["coordinates"]) == 1 + 3
    )  # takeoff + waypoints (RTL has no position)
    wp = next(f for f in data["features"] if f["properties"]["kind"] == "waypoint")
    assert wp["properties"]["hold_s"] == missions[0].waypoints[0].param1
    fence = next(f for f in data["features"] if f["properties"]["kind"] == "fence")
    ring = fence["geometry"]["coordinates"][0]
    assert fence["geometry"]["type"] == "Polygon" and ring[0] == ring[-1] and len(ring) == 5
    area2 = sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:], strict=False))
    assert area2 > 0  # counter-clockwise exterior ring (RFC 7946 section 3.1.6)
    lons = [c[0] for c in ring]
    assert min(lons) < sc.origin.lon_deg + 1e-6 and max(lons) > sc.origin.lon_deg + 0.01
