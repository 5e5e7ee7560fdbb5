"""Local plan metres <-> WGS84 around a :class:`GeoOrigin`, with pymap3d (no flat-earth formula).

The local frame of a plan: x east, y north of the area's south-west corner, in metres. It is the
ENU tangent plane at the origin (``origin.lat_deg``, ``origin.lon_deg``, ``origin.alt_m``): the
local point (x, y) is the ENU point (e=x, n=y, u=0), and its latitude/longitude are those of that
point (pymap3d ``enu2geodetic``). Mission altitudes are relative to home, so the geodetic height of
the tangent-plane point (a few cm above the origin's height 1 km away) is not used. The two
conversions live with the scenario's places (:mod:`gcqap_mission.model.places`, which derives a
frame from a GeoJSON area with them) and are re-exported here beside MAVLink's integer degrees.

The inverse takes a latitude/longitude and finds the geodetic height at which the point lies on the
tangent plane (u = 0) by Newton's method on ``geodetic2enu`` (du/dh is the cosine of the angle
between the two verticals, ~1), so the round trip is exact to float rounding at any distance, not
only near the origin.

MAVLink carries latitude/longitude as int32 degrees * 1e7 (``_e7``). :func:`deg_to_e7` rounds to
the nearest integer, so an e7 round trip moves a point by at most half a step on each axis:
``0.5e-7 deg`` = 5.6 mm north and at most 5.6 mm east (< 8 mm horizontally).
"""

from __future__ import annotations

from typing import overload

import numpy as np

from gcqap_mission._typing import FloatArray, IntArray
from gcqap_mission.model.places import GeoOrigin, geodetic_to_local, local_to_geodetic

E7 = 10_000_000  # MAVLink integer degrees per degree


@overload
def deg_to_e7(deg: float) -> int: ...
@overload
def deg_to_e7(deg: FloatArray) -> IntArray: ...
def deg_to_e7(deg: float | FloatArray) -> int | IntArray:
    """Degrees as MAVLink int32 degrees * 1e7, rounded to the nearest integer (ties to even)."""
    arr = np.rint(np.asarray(deg, dtype=np.float64) * E7).astype(np.int64)
    if arr.ndim == 0:
        return int(arr)
    return arr


@overload
def e7_to_deg(value_e7: int) -> float: ...
@overload
def e7_to_deg(value_e7: IntArray) -> FloatArray: ...
def e7_to_deg(value_e7: int | IntArray) -> float | FloatArray:
    """MAVLink integer degrees * 1e7 back to degrees (a correctly rounded division)."""
    arr = np.asarray(value_e7, dtype=np.float64) / E7
    if arr.ndim == 0:
        return float(arr)
    return arr


def local_to_e7(
    x_m: FloatArray | float, y_m: FloatArray | float, *, origin: GeoOrigin
) -> tuple[IntArray, IntArray]:
    """(lat_e7, lon_e7) of local points, as int64 arrays shaped like ``x_m``."""
    lat, lon = local_to_geodetic(x_m, y_m, origin=origin)
    return (
        np.rint(lat * E7).astype(np.int64),
        np.rint(lon * E7).astype(np.int64),
    )


def e7_to_local(
    lat_e7: IntArray | int, lon_e7: IntArray | int, *, origin: GeoOrigin
) -> tuple[FloatArray, FloatArray]:
    """Local (x, y) [m] of integer latitude/longitude points."""
    return geodetic_to_local(
        np.asarray(lat_e7, dtype=np.float64) / E7,
        np.asarray(lon_e7, dtype=np.float64) / E7,
        origin=origin,
    )


def e7_step_m(*, origin: GeoOrigin) -> tuple[float, float]:
    """Ground length [m] of one 1e-7 degree step (north, east) at the origin's latitude."""
    x0, y0 = geodetic_to_local(origin.lat_deg, origin.lon_deg, origin=origin)
    xn, yn = geodetic_to_local(origin.lat_deg + 1e-7, origin.lon_deg, origin=origin)
    xe, ye = geodetic_to_local(origin.lat_deg, origin.lon_deg + 1e-7, origin=origin)
    return float(np.hypot(xn - x0, yn - y0)), float(np.hypot(xe - x0, ye - y0))


__all__ = [
    "E7",
    "deg_to_e7",
    "e7_step_m",
    "e7_to_deg",
    "e7_to_local",
    "geodetic_to_local",
    "local_to_e7",
    "local_to_geodetic",
]
