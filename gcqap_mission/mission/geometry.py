"""Planar geometry of fences: point in polygon, distances, crossings, and FENCE plan polygons.

The one home of these computations: the mission validator (:mod:`gcqap_mission.mission.limits`)
applies them to local metres (x east, y north), the simulated vehicles (``sim_vehicle.vehicle``) to
longitude/latitude degrees, which is fine for fences far from the poles and the date line. A polygon
is a sequence of (x, y) vertices in order, closed implicitly (the last vertex joins the first).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from gcqap_mission.mission.items import MavCmd, MissionItem

Point = tuple[float, float]


def point_in_polygon(poly: Sequence[Point], x: float, y: float) -> bool:
    """True if (x, y) is inside ``poly`` by even-odd ray casting (a ray towards +x).

    Points on the boundary may fall either way; use :func:`distance_to_boundary` for a tolerance.
    """
    inside = False
    n = len(poly)
    for k in range(n):
        (x1, y1), (x2, y2) = poly[k], poly[(k + 1) % n]
        if (y1 > y) != (y2 > y):
            x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < x_cross:
                inside = not inside
    return inside


def point_segment_distance(px: float, py: float, a: Point, b: Point) -> float:
    """Euclidean distance from (px, py) to the closed segment a-b."""
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / length2))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))


def distance_to_boundary(poly: Sequence[Point], x: float, y: float) -> float:
    """Distance from (x, y) to the nearest edge of ``poly``."""
    n = len(poly)
    return min(point_segment_distance(x, y, poly[k], poly[(k + 1) % n]) for k in range(n))


def orient(a: Point, b: Point, c: Point) -> float:
    """Twice the signed area of the triangle a, b, c: > 0 when c lies left of a->b."""
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def proper_cross(p1: Point, p2: Point, q1: Point, q2: Point) -> bool:
    """True if the open segments p1p2 and q1q2 cross at a single interior point."""
    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return d1 * d2 < 0 and d3 * d4 < 0


def edge_crossings(poly: Sequence[Point], a: Point, b: Point) -> list[float]:
    """Parameters t in (0, 1) along a-b where it properly crosses an edge of ``poly``, edge order."""
    n = len(poly)
    ts = []
    for k in range(n):
        q1, q2 = poly[k], poly[(k + 1) % n]
        if proper_cross(a, b, q1, q2):
            denom = orient(q1, q2, a) - orient(q1, q2, b)
            ts.append(orient(q1, q2, a) / denom)
    return ts


def polygon_self_intersects(poly: Sequence[Point]) -> bool:
    """True if two non-adjacent edges of ``poly`` cross."""
    n = len(poly)
    for i in range(n):
        for j in range(i + 1, n):
            if abs(i - j) in (1, n - 1):
                continue
            if proper_cross(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]):
                return True
    return False


def fence_polygons(items: Sequence[MissionItem], kind: MavCmd) -> list[tuple[MissionItem, ...]]:
    """The vertex items of every polygon of ``kind`` in a FENCE plan, in plan order.

    A polygon starts at an item of ``kind`` whose vertex count (``param1``) is at least 3 and holds
    that many items; other items (circles, return points) are skipped. Checking that a group's
    items agree is the validator's job (:func:`gcqap_mission.mission.limits.check_fence`).
    """
    polys: list[tuple[MissionItem, ...]] = []
    i = 0
    while i < len(items):
        it = items[i]
        if it.command == kind and it.param1 >= 3:
            count = int(it.param1)
            polys.append(tuple(items[i : i + count]))
            i += count
        else:
            i += 1
    return polys


__all__ = [
    "Point",
    "distance_to_boundary",
    "edge_crossings",
    "fence_polygons",
    "orient",
    "point_in_polygon",
    "point_segment_distance",
    "polygon_self_intersects",
    "proper_cross",
]
