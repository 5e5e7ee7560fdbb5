"""Hypothesis strategies shared by the mission tests: random scenarios and feasible trajectories."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from gcqap_mission.model.scenario import GeneratedUsers, GeoOrigin, MissionParams, Scenario


@dataclass(frozen=True)
class Case:
    scenario: Scenario
    uav: int
    positions_m: np.ndarray  # (T + 1, 2)
    speed_m_s: float | None


@st.composite
def scenarios(draw: st.DrawFn) -> Scenario:
    width = draw(st.floats(200.0, 5000.0).map(lambda v: round(v, 1)))
    height = draw(st.floats(200.0, 5000.0).map(lambda v: round(v, 1)))
    min_alt = draw(st.floats(0.0, 100.0))
    max_alt = min_alt + draw(st.floats(5.0, 200.0))
    altitude = draw(st.sampled_from([min_alt, max_alt, None]))
    if altitude is None:
        altitude = draw(st.floats(min_alt, max_alt))
    if altitude <= 0:
        altitude = min(max_alt, 1.0)
    origin = GeoOrigin(
        lat_deg=draw(st.floats(-70.0, 70.0)),
        lon_deg=draw(st.floats(-179.0, 179.0)),
        alt_m=draw(st.floats(-100.0, 3000.0)),
    )
    return Scenario(
        width_m=width,
        height_m=height,
        num_uavs=draw(st.integers(1, 4)),
        users=GeneratedUsers(count=5),
        altitude_m=altitude,
        min_alt_m=min_alt,
        max_alt_m=max_alt,
        v_max_m_s=draw(st.floats(1.0, 30.0)),
        slot_s=draw(st.floats(1.0, 60.0)),
        origin=origin,
        mission=MissionParams(
            end_action=draw(st.sampled_from(["rtl", "land"])),
            acceptance_radius_m=draw(st.floats(0.5, 20.0)),
            include_fence=draw(st.booleans()),
            include_rally=draw(st.booleans()),
        ),
    )


@st.composite
def cases(draw: st.DrawFn, *, min_slots: int = 1, max_slots: int = 25) -> Case:
    """A scenario and a trajectory on a random waypoint graph (edges <= v_max * slot_s)."""
    sc = draw(scenarios())
    step = sc.v_max_m_s * sc.slot_s
    frac = st.sampled_from([0.0, 0.25, 0.5, 0.75, 1.0]) | st.floats(0.0, 1.0)
    n_nodes = draw(st.integers(1, 12))
    nodes = np.array([(draw(frac) * sc.width_m, draw(frac) * sc.height_m) for _ in range(n_nodes)])
    # every node gets a neighbour within reach, so walks do move: add a point on the way
    t_len = draw(st.integers(min_slots, max_slots))
    current = draw(st.integers(0, n_nodes - 1))
    path = [nodes[current]]
    for _ in range(t_len - 1):
        here = path[-1]
        d = np.hypot(*(nodes - here).T)
        reachable = np.flatnonzero(d <= step)
        if len(reachable) == 0 or draw(st.booleans()):
            # a move of a random fraction of the step limit, clipped into the area
            ang = draw(st.floats(0.0, 2 * math.pi))
            r = draw(st.sampled_from([1.0, 0.0]) | st.floats(0.0, 1.0)) * step
            p = here + r * np.array([math.cos(ang), math.sin(ang)])
            p = np.clip(p, (0.0, 0.0), (sc.width_m, sc.height_m))
            path.append(p)
        else:
            path.append(nodes[draw(st.sampled_from(list(reachable)))])
    positions = np.array(path, dtype=np.float64)
    legs = np.hypot(*np.diff(positions, axis=0).T) if len(positions) > 1 else np.zeros(0)
    need = float(legs.max()) / sc.slot_s if len(legs) else 0.0
    low = max(need * (1 + 1e-6) + 1e-3, 1e-3)
    speed = draw(st.none() | st.floats(low, sc.v_max_m_s)) if low < sc.v_max_m_s else None
    return Case(
        scenario=sc,
        uav=draw(st.integers(0, sc.num_uavs - 1)),
        positions_m=positions,
        speed_m_s=speed,
    )
