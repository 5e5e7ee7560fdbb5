"""The waypoint graph: an edge between two waypoints iff they are at most v_max * Delta_t apart
and the straight leg between them meets no no-fly zone (the UAV flies the straight leg)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray, IntArray
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.places import LocalZone, legs_meet

# Rounding slack on the edge test: a pair exactly v_max * Delta_t apart is an edge.
_EDGE_SLACK_M = 1e-9


@dataclass(frozen=True, slots=True)
class WaypointGraph:
    """Waypoints and the moves between them ("stay" is always a move).

    Attributes:
        points_m: (M, 2) waypoint positions.
        adjacency: (M, M) bool, True where a move is allowed; the diagonal (stay) is True.
        step_limit_m: v_max * Delta_t used to build it.
    """

    points_m: FloatArray
    adjacency: BoolArray
    step_limit_m: float

    @property
    def size(self) -> int:
        return int(self.points_m.shape[0])

    def neighbours(self, node: int) -> IntArray:
        """Feasible next waypoints of ``node`` (including itself), ascending."""
        return np.flatnonzero(self.adjacency[node])

    def edges(self) -> list[tuple[int, int]]:
        """Undirected edges (i < j)."""
        i, j = np.nonzero(np.triu(self.adjacency, k=1))
        return [(int(a), int(b)) for a, b in zip(i, j, strict=True)]

    def edge_length_m(self, a: int, b: int) -> float:
        return float(np.hypot(*(self.points_m[a] - self.points_m[b])))

    def nearest(self, xy_m: FloatArray) -> int:
        return int(np.argmin(np.hypot(*(self.points_m - np.asarray(xy_m)).T)))


def build_graph(
    points_m: FloatArray, *, step_limit_m: float, zones: Sequence[LocalZone] = ()
) -> WaypointGraph:
    """Connect waypoints within ``step_limit_m`` whose leg meets no zone (docs/MODEL.md (M16),
    (M26)); raise if the graph is disconnected.

    Args:
        points_m: (M, 2) waypoints [m].
        step_limit_m: The longest leg of one slot.
        zones: No-fly zones in the same frame (``Scenario.local_zones()``); a leg that touches
            one (crosses it, or runs along its boundary) is no edge.

    Raises:
        ConfigError: naming the zone (and what to change) when zones cut the graph apart, else
            ``v_max_m_s`` when some waypoint cannot reach another.
    """
    pts = np.asarray(points_m, dtype=np.float64)
    dist = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    adjacency = dist <= step_limit_m + _EDGE_SLACK_M
    if zones:
        _cut_zone_legs(adjacency, pts, zones, step_limit_m=step_limit_m)
    # imported here: scipy.sparse takes about a third of the package's import, which every
    # command line start (``gcqap-mission keys list`` included) would pay for a graph it never builds
    from scipy.sparse.csgraph import connected_components

    n_comp, labels = connected_components(adjacency, directed=False)
    if n_comp > 1:
        sizes = sorted(np.bincount(labels).tolist(), reverse=True)
        shown = ", ".join(map(str, sizes[:5])) + (", ..." if len(sizes) > 5 else "")
        raise ConfigError(
            f"the waypoint graph falls into {n_comp} parts (sizes {shown}) "
            f"under a step limit of {step_limit_m:g} m per slot (v_max_m_s * slot_s, less the "
            "speed-up and slow-down time when max_accel_m_s2 is set): raise v_max_m_s or slot_s, "
            "or raise num_waypoints so that waypoints lie closer together",
            field="v_max_m_s",
        )
    return WaypointGraph(points_m=pts.copy(), adjacency=adjacency, step_limit_m=step_limit_m)


def _cut_zone_legs(
    adjacency: BoolArray, pts: FloatArray, zones: Sequence[LocalZone], *, step_limit_m: float
) -> None:
    """Remove (in place) every edge whose leg meets a zone; raise naming the zones when that
    splits a graph that was connected without them."""
    from scipy.sparse.csgraph import connected_components

    before, _ = connected_components(adjacency, directed=False)
    i, j = np.nonzero(np.triu(adjacency, k=1))
    hits = [legs_meet(zone.vertices_m, pts[i], pts[j]) for zone in zones]
    for hit in hits:
        adjacency[i[hit], j[hit]] = adjacency[j[hit], i[hit]] = False
    after, labels = connected_components(adjacency, directed=False)
    if before == 1 and after > 1:
        # the zones that took an edge between two of the parts left
        cutting = [
            zone
            for zone, hit in zip(zones, hits, strict=True)
            if (labels[i[hit]] != labels[j[hit]]).any()
        ]
        names = ", ".join(z.label for z in cutting)
        sizes = sorted(np.bincount(labels).tolist(), reverse=True)
        raise ConfigError(
            f"no-fly zone{'s' if len(cutting) > 1 else ''} {names} cut the waypoint graph into "
            f"{after} parts (sizes {', '.join(map(str, sizes[:5]))}): no leg of at most "
            f"{step_limit_m:g} m goes around {'them' if len(cutting) > 1 else 'it'}; shrink or "
            "move the zone, raise num_waypoints so that waypoints lie closer around it, or raise "
            "v_max_m_s or slot_s for longer legs",
            field=cutting[0].field,
        )


__all__ = ["WaypointGraph", "build_graph"]
