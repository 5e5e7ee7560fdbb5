"""The fence geometry against independent constructions: winding numbers, convex hulls, counts."""

from __future__ import annotations

import math

from hypothesis import assume, given
from hypothesis import strategies as st

from gcqap_mission.mission.geometry import (
    distance_to_boundary,
    edge_crossings,
    fence_polygons,
    point_in_polygon,
    polygon_self_intersects,
)
from gcqap_mission.mission.items import MavCmd, MissionItem, MissionType

coord = st.floats(-100.0, 100.0, allow_nan=False)


def _winding_number(poly: list[tuple[float, float]], x: float, y: float) -> int:
    """Sum of signed angles subtended by the edges, in turns (an independent inside test)."""
    total = 0.0
    n = len(poly)
    for k in range(n):
        ax, ay = poly[k][0] - x, poly[k][1] - y
        bx, by = poly[(k + 1) % n][0] - x, poly[(k + 1) % n][1] - y
        total += math.atan2(ax * by - ay * bx, ax * bx + ay * by)
    return round(total / (2 * math.pi))


@st.composite
def star_polygons(draw: st.DrawFn) -> list[tuple[float, float]]:
    """A simple polygon: vertices at increasing angles around the origin, random radii."""
    n = draw(st.integers(3, 12))
    angles = sorted(draw(st.lists(st.floats(0, 2 * math.pi), min_size=n, max_size=n, unique=True)))
    gaps = [b - a for a, b in zip(angles, [*angles[1:], angles[0] + 2 * math.pi], strict=True)]
    assume(min(gaps) > 0.05 and max(gaps) < math.pi)  # well apart, the origin strictly inside
    radii = draw(st.lists(st.floats(5.0, 50.0), min_size=n, max_size=n))
    return [(r * math.cos(a), r * math.sin(a)) for a, r in zip(angles, radii, strict=True)]


@given(star_polygons(), coord, coord)
def test_point_in_polygon_agrees_with_the_winding_number(poly, x, y) -> None:
    assume(distance_to_boundary(poly, x, y) > 1e-6)  # the boundary may fall either way
    assert not polygon_self_intersects(poly)
    assert point_in_polygon(poly, x, y) == (_winding_number(poly, x, y) != 0)


@given(star_polygons(), coord, coord)
def test_inside_is_the_same_whatever_the_axes(poly, x, y) -> None:
    """The vehicles test (lon, lat), the validator (x, y): swapping the axes changes nothing."""
    assume(distance_to_boundary(poly, x, y) > 1e-6)
    swapped = [(py, px) for px, py in poly]
    assert point_in_polygon(poly, x, y) == point_in_polygon(swapped, y, x)


def test_distance_to_boundary_of_a_square() -> None:
    square = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    assert distance_to_boundary(square, 5.0, 5.0) == 5.0
    assert distance_to_boundary(square, 13.0, 14.0) == 5.0  # to the corner (10, 10)
    assert distance_to_boundary(square, 5.0, -2.0) == 2.0


def test_a_bow_tie_intersects_itself_and_a_leg_crosses_where_expected() -> None:
    assert polygon_self_intersects([(0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 10.0)])
    u_shape = [(0, 0), (30, 0), (30, 30), (20, 30), (20, 10), (10, 10), (10, 30), (0, 30)]
    poly = [(float(x), float(y)) for x, y in u_shape]
    assert not polygon_self_intersects(poly)
    # a leg from one arm of the U to the other crosses the two inner edges at x = 10 and x = 20
    assert sorted(edge_crossings(poly, (5.0, 20.0), (25.0, 20.0))) == [0.25, 0.75]
    assert edge_crossings(poly, (5.0, 5.0), (25.0, 5.0)) == []


def _vertex(seq: int, command: MavCmd, count: float) -> MissionItem:
    return MissionItem(
        seq=seq, command=command, param1=count, x=seq, y=seq, mission_type=MissionType.FENCE
    )


def test_fence_polygons_groups_vertices_by_their_count_and_kind() -> None:
    inc, exc = MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    items = [
        *(_vertex(i, inc, 4) for i in range(4)),
        MissionItem(seq=4, command=MavCmd.NAV_FENCE_CIRCLE_INCLUSION, param1=30.0),
        *(_vertex(5 + i, exc, 3) for i in range(3)),
        _vertex(8, inc, 2),  # too few vertices: not a polygon
        *(_vertex(9 + i, inc, 3) for i in range(3)),
    ]
    assert [[v.seq for v in p] for p in fence_polygons(items, inc)] == [[0, 1, 2, 3], [9, 10, 11]]
    assert [[v.seq for v in p] for p in fence_polygons(items, exc)] == [[5, 6, 7]]
    assert fence_polygons(items[4:5], inc) == []
