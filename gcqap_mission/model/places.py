"""Real places: the WGS84 origin of the local frame, GeoJSON areas, no-fly zones and user points.

The local frame of a plan: x east, y north of the area's south-west corner, in metres. It is the
ENU tangent plane at the origin (``origin.lat_deg``, ``origin.lon_deg``, ``origin.alt_m``): the
local point (x, y) is the ENU point (e=x, n=y, u=0), and its latitude/longitude are those of that
point (pymap3d ``enu2geodetic``). The inverse finds the geodetic height at which a latitude/longitude
lies on the tangent plane (u = 0) by Newton's method on ``geodetic2enu`` (du/dh is the cosine of the
angle between the two verticals, ~1), so the round trip is exact to float rounding at any distance.

GeoJSON (RFC 7946) gives positions as ``[longitude, latitude]`` (an optional third number, a height,
is ignored). A scenario's ``area`` is a Polygon; its frame's origin is the south-west corner of the
area's bounding box in the tangent plane, so the area lies in ``[0, width_m] x [0, height_m]``
(:func:`area_frame`). A no-fly zone is a Polygon with optional foreign members ``name``,
``floor_m`` and ``ceiling_m`` (metres above home); users may be a FeatureCollection of Points with
the property ``priority``. Polygons are single rings: a hole of an area is a no-fly zone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, Self

import numpy as np
from pydantic import ConfigDict, Field, model_validator
from pydantic_core import PydanticKnownError

from gcqap_mission._typing import BoolArray, FloatArray
from gcqap_mission.model.params import Frozen

_NEWTON_STEPS = 3  # |u| after 2 steps is ~1e-12 m for 100 km; 3 for margin
_FRAME_STEPS = 3  # re-centring the origin on the bounding box's corner: ~1e-9 m after 3

Position = tuple[float, float]  # (lon_deg, lat_deg) as GeoJSON orders them
PointM = tuple[float, float]  # (x_m, y_m) in the local frame


class GeoOrigin(Frozen):
    """WGS84 position of the local frame's origin (the area's south-west corner) and home altitude.

    Default: PX4 SITL's default home (Zurich), a well-known empty test location.
    """

    lat_deg: float = Field(47.397742, ge=-90, le=90)
    lon_deg: float = Field(8.545594, ge=-180, le=180)
    alt_m: float = Field(
        488.0, ge=-500, le=9000, description="home altitude above the ellipsoid (AMSL)"
    )


def local_to_geodetic(
    x_m: FloatArray | float, y_m: FloatArray | float, *, origin: GeoOrigin
) -> tuple[FloatArray, FloatArray]:
    """Latitude and longitude [deg] of local points (x east, y north) [m], same shape as ``x_m``."""
    import pymap3d  # imported here: a scenario without a place never needs it

    lat, lon, _h = pymap3d.enu2geodetic(
        np.asarray(x_m, dtype=np.float64),
        np.asarray(y_m, dtype=np.float64),
        0.0,
        origin.lat_deg,
        origin.lon_deg,
        origin.alt_m,
    )
    return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)


def geodetic_to_local(
    lat_deg: FloatArray | float, lon_deg: FloatArray | float, *, origin: GeoOrigin
) -> tuple[FloatArray, FloatArray]:
    """Local (x east, y north) [m] of latitude/longitude points, the inverse of
    :func:`local_to_geodetic`."""
    import pymap3d

    lat = np.asarray(lat_deg, dtype=np.float64)
    lon = np.asarray(lon_deg, dtype=np.float64)
    h = np.full(np.broadcast(lat, lon).shape, origin.alt_m, dtype=np.float64)
    e = n = np.zeros_like(h)
    for _ in range(_NEWTON_STEPS):
        e, n, u = pymap3d.geodetic2enu(lat, lon, h, origin.lat_deg, origin.lon_deg, origin.alt_m)
        h = h - np.asarray(u)
    return np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64)


def _check_ring(coordinates: Sequence[Sequence[Sequence[float]]]) -> None:
    """RFC 7946 section 3.1.6 for one-ring polygons, in the user's words (ValueError)."""
    if len(coordinates) != 1:
        raise ValueError(
            f"a polygon of {len(coordinates)} rings: give one ring (the boundary); "
            "a hole is a no-fly zone of its own"
        )
    ring = coordinates[0]
    for i, pos in enumerate(ring):
        if len(pos) not in (2, 3):
            raise ValueError(f"position {i} has {len(pos)} numbers: [longitude, latitude]")
        lon, lat = pos[0], pos[1]
        if not (-180 <= lon <= 180 and -90 <= lat <= 90):
            raise ValueError(
                f"position {i} [{lon}, {lat}] is not [longitude, latitude] in degrees "
                "(GeoJSON puts the longitude first)"
            )
    if len(ring) < 4:
        raise ValueError(
            f"a ring needs at least 4 positions (3 corners and the first again), not {len(ring)}"
        )
    if tuple(ring[0][:2]) != tuple(ring[-1][:2]):
        raise ValueError("the ring is not closed: its last position must repeat its first")
    from shapely.geometry import Polygon
    from shapely.validation import explain_validity

    poly = Polygon([(p[0], p[1]) for p in ring])
    if not poly.is_valid:
        raise ValueError(f"not a simple polygon: {explain_validity(poly)}")
    if poly.area == 0:
        raise ValueError("the polygon has no area")


class GeoPolygon(Frozen):
    """A GeoJSON Polygon of one ring: ``[[lon, lat], ...]`` closed (the last repeats the first)."""

    type: Literal["Polygon"]
    coordinates: tuple[tuple[tuple[float, ...], ...], ...]

    @model_validator(mode="after")
    def _check(self) -> Self:
        _check_ring(self.coordinates)
        return self

    def positions(self) -> tuple[Position, ...]:
        """The ring's (lon, lat) vertices without the closing repeat."""
        return tuple((p[0], p[1]) for p in self.coordinates[0][:-1])

    def local_m(self, *, origin: GeoOrigin) -> tuple[PointM, ...]:
        """The ring's vertices in the local frame of ``origin``, without the closing repeat."""
        pos = np.array(self.positions(), dtype=np.float64)
        x, y = geodetic_to_local(pos[:, 1], pos[:, 0], origin=origin)
        return tuple((float(a), float(b)) for a, b in zip(x, y, strict=True))


class NoFlyZone(GeoPolygon):
    """Airspace the UAVs may not enter: a GeoJSON Polygon, between ``floor_m`` and ``ceiling_m``
    above home (None: from the ground, without top). A zone whose band misses the scenario's
    altitude corridor does not constrain the plan."""

    name: str | None = Field(None, max_length=200, description="named in messages and exports")
    floor_m: float | None = Field(None, ge=0, le=10_000)
    ceiling_m: float | None = Field(None, gt=0, le=100_000)

    @model_validator(mode="after")
    def _check_band(self) -> Self:
        floor, ceiling = self.floor_m, self.ceiling_m
        if floor is not None and ceiling is not None and floor >= ceiling:
            raise ValueError(f"floor_m {self.floor_m} is not below ceiling_m {self.ceiling_m}")
        return self

    def overlaps(self, low_m: float, high_m: float) -> bool:
        """True if the zone's band meets the altitudes ``[low_m, high_m]`` above home."""
        floor = 0.0 if self.floor_m is None else self.floor_m
        ceiling = math.inf if self.ceiling_m is None else self.ceiling_m
        return floor <= high_m and low_m <= ceiling


class GeoPoint(Frozen):
    type: Literal["Point"]
    coordinates: tuple[float, ...]

    @model_validator(mode="after")
    def _check(self) -> Self:
        if len(self.coordinates) not in (2, 3):
            raise ValueError("a Point is [longitude, latitude]")
        lon, lat = self.coordinates[0], self.coordinates[1]
        if not (-180 <= lon <= 180 and -90 <= lat <= 90):
            raise ValueError(
                f"[{lon}, {lat}] is not [longitude, latitude] in degrees "
                "(GeoJSON puts the longitude first)"
            )
        return self


class UserProperties(Frozen):
    """A user point's properties: ``priority`` counts; any other property is kept as given."""

    model_config = ConfigDict(frozen=True, extra="allow", allow_inf_nan=False)

    priority: bool = False


class UserFeature(Frozen):
    type: Literal["Feature"]
    geometry: GeoPoint
    properties: UserProperties = UserProperties()

    @property
    def lon_lat_deg(self) -> Position:
        return (self.geometry.coordinates[0], self.geometry.coordinates[1])


def is_feature_collection(data: object) -> bool:
    """True if ``data`` (the input of a scenario's ``users``) is meant as GeoJSON."""
    return isinstance(data, GeoUsers) or (
        isinstance(data, dict) and (data.get("type") == "FeatureCollection" or "features" in data)
    )


class GeoUsers(Frozen):
    """Users as a GeoJSON FeatureCollection of Points (property ``priority``: true or false)."""

    type: Literal["FeatureCollection"]
    features: tuple[UserFeature, ...] = Field(min_length=1, max_length=100_000)

    @model_validator(mode="before")
    @classmethod
    def _is_geojson(cls, data: object) -> object:
        # any other object is generated users: this member is not what the input meant
        if isinstance(data, dict) and not is_feature_collection(data):
            raise PydanticKnownError("model_type", {"class_name": cls.__name__})
        return data

    def local_m(self, *, origin: GeoOrigin) -> tuple[FloatArray, FloatArray]:
        """Local (x, y) [m] of every user, in feature order."""
        pos = np.array([f.lon_lat_deg for f in self.features], dtype=np.float64)
        return geodetic_to_local(pos[:, 1], pos[:, 0], origin=origin)


@dataclass(frozen=True, slots=True)
class LocalZone:
    """A no-fly zone in the local frame: where it is in the scenario, how messages name it, and its
    vertices [m] (without the closing repeat)."""

    index: int
    label: str  # e.g. "no_fly_zones[1] ('helipad')"
    vertices_m: tuple[PointM, ...]

    @property
    def field(self) -> str:
        return f"no_fly_zones[{self.index}]"


def inside_mask(
    vertices_m: Sequence[PointM], points_m: FloatArray, *, tolerance_m: float
) -> BoolArray:
    """(P,) True where a point lies inside the polygon or within ``tolerance_m`` of it."""
    import shapely
    from shapely.geometry import Polygon

    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    poly = Polygon(vertices_m)
    return np.asarray(shapely.dwithin(poly, shapely.points(pts), tolerance_m), dtype=bool)


def legs_meet(vertices_m: Sequence[PointM], starts_m: FloatArray, ends_m: FloatArray) -> BoolArray:
    """(L,) True where the straight leg start-end touches the polygon (its inside or boundary)."""
    import shapely
    from shapely.geometry import Polygon

    a = np.asarray(starts_m, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(ends_m, dtype=np.float64).reshape(-1, 2)
    if a.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    return np.asarray(shapely.intersects(Polygon(vertices_m), lines), dtype=bool)


_TRUE = frozenset({"true", "1", "yes", "y"})
_FALSE = frozenset({"false", "0", "no", "n", ""})


def users_from_csv(text: str, *, source: str = "users") -> dict[str, Any]:
    """Users from CSV text with a header naming the columns ``lat``, ``lon`` and, optionally,
    ``priority`` (true/false, 1/0, yes/no; empty is false), as the GeoJSON FeatureCollection a
    scenario's ``users`` takes (validated with the scenario); other columns are kept as
    properties. Raises ValueError naming ``source``, the line and the column."""
    import csv
    import io

    rows = csv.DictReader(io.StringIO(text))
    header = [h.strip() for h in (rows.fieldnames or [])]
    missing = [c for c in ("lat", "lon") if c not in header]
    if missing:
        raise ValueError(
            f"{source}: the CSV header {','.join(header) or '(none)'} lacks "
            f"{' and '.join(missing)}: columns lat, lon and optionally priority"
        )
    features = []
    for line, raw in enumerate(rows, start=2):
        row = {k.strip(): (v or "").strip() for k, v in raw.items() if k is not None}
        try:
            lat, lon = float(row["lat"]), float(row["lon"])
        except ValueError:
            raise ValueError(
                f"{source}: line {line}: lat {row['lat']!r} and lon {row['lon']!r} must be numbers"
            ) from None
        flag = row.get("priority", "").lower()
        if flag not in _TRUE | _FALSE:
            raise ValueError(
                f"{source}: line {line}: priority {row['priority']!r} is not true or false"
            )
        extra = {k: v for k, v in row.items() if k not in ("lat", "lon", "priority")}
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [lon, lat]},
                "properties": {**extra, "priority": flag in _TRUE},
            }
        )
    if not features:
        raise ValueError(f"{source}: the CSV has no users (one row per user after the header)")
    return {"type": "FeatureCollection", "features": features}


def area_frame(area: GeoPolygon, *, alt_m: float) -> tuple[GeoOrigin, float, float]:
    """The local frame an area is planned in (docs/MODEL.md (M24)): the origin at the south-west
    corner of the area's bounding box in the tangent plane there, and the box's width and height
    [m].

    The origin is re-centred on the box's corner a few times (the tangent plane tilts with it),
    so every vertex lies in ``[0, width] x [0, height]`` to a few nanometres.
    """
    pos = np.array(area.positions(), dtype=np.float64)
    origin = GeoOrigin(lat_deg=float(pos[:, 1].min()), lon_deg=float(pos[:, 0].min()), alt_m=alt_m)
    for _ in range(_FRAME_STEPS):
        x, y = geodetic_to_local(pos[:, 1], pos[:, 0], origin=origin)
        lat, lon = local_to_geodetic(float(x.min()), float(y.min()), origin=origin)
        origin = GeoOrigin(lat_deg=float(lat), lon_deg=float(lon), alt_m=alt_m)
    x, y = geodetic_to_local(pos[:, 1], pos[:, 0], origin=origin)
    return origin, float(x.max() - min(0.0, x.min())), float(y.max() - min(0.0, y.min()))


__all__ = [
    "GeoOrigin",
    "GeoPoint",
    "GeoPolygon",
    "GeoUsers",
    "LocalZone",
    "NoFlyZone",
    "PointM",
    "UserFeature",
    "UserProperties",
    "area_frame",
    "geodetic_to_local",
    "inside_mask",
    "is_feature_collection",
    "legs_meet",
    "local_to_geodetic",
    "users_from_csv",
]
