"""GeoJSON (RFC 7946) of converted missions: trajectories, waypoints, the fence and rally points.

A ``FeatureCollection`` with, per UAV, one ``LineString`` through its positional mission items
(takeoff, waypoints, landing point) and one ``Point`` per waypoint; then the fence polygon(s) and the
rally points (once, from the first mission that has them). Coordinates are ``[lon, lat, alt]``
with ``alt`` in metres above home (the mission's frame; GeoJSON does not fix the altitude
reference, so ``properties.altitude_reference`` says it), exactly the items' 1e-7 degree values.
Polygon rings are closed and counter-clockwise, as RFC 7946 asks for exterior rings.

Given the plan's scenario and users, the place comes first: the area (``kind`` ``"area"``, the
scenario's GeoJSON area as given, or the rectangle's corners), every no-fly zone (``"no_fly_zone"``,
as given, with its name, floor, ceiling and whether it meets the altitude corridor) and every
user (``"user"``, ``priority``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray
from gcqap_mission.mission.convert import UavMission
from gcqap_mission.mission.geo import E7, local_to_geodetic
from gcqap_mission.mission.items import MavCmd, MissionItem
from gcqap_mission.model.scenario import Scenario

_POSITIONAL = (MavCmd.NAV_TAKEOFF, MavCmd.NAV_WAYPOINT, MavCmd.NAV_LAND)


def _lonlat(it: MissionItem) -> list[float]:
    return [it.y / E7, it.x / E7]


def _ring_ccw(ring: list[list[float]]) -> list[list[float]]:
    area2 = sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:] + ring[:1], strict=True))
    ring = ring if area2 > 0 else ring[::-1]
    return ring + [ring[0]]


def _fence_features(fence: Sequence[MissionItem]) -> list[dict[str, Any]]:
    out = []
    i = 0
    while i < len(fence):
        it = fence[i]
        if it.command in (
            MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        ):
            n = max(1, int(it.param1))
            ring = [_lonlat(g) for g in fence[i : i + n]]
            out.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Polygon", "coordinates": [_ring_ccw(ring)]},
                    "properties": {
                        "kind": "fence",
                        "inclusion": it.command == MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                        "first_seq": it.seq,
                    },
                }
            )
            i += n
        else:
            out.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": _lonlat(it)},
                    "properties": {
                        "kind": "fence_circle"
                        if it.command
                        in (MavCmd.NAV_FENCE_CIRCLE_INCLUSION, MavCmd.NAV_FENCE_CIRCLE_EXCLUSION)
                        else "fence_point",
                        "command": int(it.command),
                        "radius_m": it.param1,
                        "seq": it.seq,
                    },
                }
            )
            i += 1
    return out


def place_features(
    scenario: Scenario, *, user_xy_m: FloatArray, is_priority: BoolArray
) -> list[dict[str, Any]]:
    """The area, the no-fly zones and the users of a plan's scenario as GeoJSON Features."""
    if scenario.area is not None:
        area = [[list(p) for p in ring] for ring in scenario.area.coordinates]
    else:
        corners = np.array(scenario.area_m())
        lat, lon = local_to_geodetic(corners[:, 0], corners[:, 1], origin=scenario.origin)
        area = [_ring_ccw([[float(a), float(b)] for a, b in zip(lon, lat, strict=True)])]
    out: list[dict[str, Any]] = [
        {
            "type": "Feature",
            "geometry": {"type": "Polygon", "coordinates": area},
            "properties": {"kind": "area"},
        }
    ]
    for i, zone in enumerate(scenario.no_fly_zones):
        out.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [[list(p) for p in ring] for ring in zone.coordinates],
                },
                "properties": {
                    "kind": "no_fly_zone",
                    "index": i,
                    "name": zone.name,
                    "floor_m": zone.floor_m,
                    "ceiling_m": zone.ceiling_m,
                    "constrains_plan": zone.overlaps(scenario.min_alt_m, scenario.max_alt_m),
                },
            }
        )
    xy = np.asarray(user_xy_m, dtype=np.float64).reshape(-1, 2)
    lat, lon = local_to_geodetic(xy[:, 0], xy[:, 1], origin=scenario.origin)
    for k in range(xy.shape[0]):
        out.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [float(lon[k]), float(lat[k])]},
                "properties": {"kind": "user", "index": k, "priority": bool(is_priority[k])},
            }
        )
    return out


def missions_geojson(
    missions: Sequence[UavMission],
    *,
    properties: dict[str, Any] | None = None,
    place: Sequence[dict[str, Any]] = (),
) -> dict[str, Any]:
    """The FeatureCollection of ``missions``; ``properties`` are added to every trajectory;
    ``place`` (:func:`place_features`) goes first."""
    features: list[dict[str, Any]] = list(place)
    for m in missions:
        path = [it for it in m.mission if it.command in _POSITIONAL]
        features.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "LineString",
                    "coordinates": [[*_lonlat(it), it.z] for it in path],
                },
                "properties": {
                    "kind": "trajectory",
                    "uav": m.uav,
                    "speed_m_s": m.speed_m_s,
                    "slot_s": m.slot_s,
                    "waypoints": len(m.waypoints),
                    "end_action": "land"
                    if m.mission and m.mission[-1].command == MavCmd.NAV_LAND
                    else "rtl",
                    "altitude_reference": "home",
                    **(properties or {}),
                },
            }
        )
        for it in m.waypoints:
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [*_lonlat(it), it.z]},
                    "properties": {
                        "kind": "waypoint",
                        "uav": m.uav,
                        "seq": it.seq,
                        "hold_s": it.param1,
                        "acceptance_radius_m": it.param2,
                    },
                }
            )
    fence = next((m.fence for m in missions if m.fence), ())
    features.extend(_fence_features(fence))
    rally = next((m.rally for m in missions if m.rally), ())
    for it in rally:
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [*_lonlat(it), it.z]},
                "properties": {"kind": "rally", "seq": it.seq},
            }
        )
    return {"type": "FeatureCollection", "features": features}


def dumps_geojson(missions: Sequence[UavMission], **options: Any) -> str:
    data = missions_geojson(missions, **options)
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


def write_geojson(path: str | Path, missions: Sequence[UavMission], **options: Any) -> None:
    Path(path).write_text(dumps_geojson(missions, **options))


__all__ = ["dumps_geojson", "missions_geojson", "place_features", "write_geojson"]
