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


# ----------------------------------------------------------------- random mission items
def _f32(allow_nan: bool = True) -> st.SearchStrategy[float]:
    finite = st.floats(width=32, allow_nan=False, allow_infinity=False)
    return finite | st.just(float("nan")) if allow_nan else finite


_GLOBAL = (0, 3, 5, 6, 10, 11)


@st.composite
def mission_items_lists(draw: st.DrawFn, *, max_size: int = 20) -> tuple:
    """Random MISSION plans (current = 1 on seq 0 only, as ground stations write them)."""
    from gcqap_mission.mission.items import MissionItem, MissionType

    n = draw(st.integers(1, max_size))
    items = []
    for seq in range(n):
        frame = draw(st.sampled_from([6, 6, 2, 3, 0, 5, 10, 11, 1]))
        if frame in _GLOBAL:
            x = draw(st.integers(-900_000_000, 900_000_000))
            y = draw(st.integers(-1_800_000_000, 1_800_000_000))
        else:
            x = draw(st.integers(-100_000, 100_000))
            y = draw(st.integers(-100_000, 100_000))
        items.append(
            MissionItem(
                seq=seq,
                command=draw(
                    st.sampled_from([16, 19, 20, 21, 22, 178, 207]) | st.integers(0, 65535)
                ),
                frame=frame,
                param1=draw(_f32()),
                param2=draw(_f32()),
                param3=draw(_f32()),
                param4=draw(_f32()),
                x=x,
                y=y,
                z=draw(_f32()),
                mission_type=MissionType.MISSION,
                current=1 if seq == 0 else 0,
                autocontinue=draw(st.integers(0, 1)),
            )
        )
    return tuple(items)


@st.composite
def fence_lists(draw: st.DrawFn) -> tuple:
    """Random FENCE plans in QGC's layout: polygons first, then circles."""
    from gcqap_mission.mission.items import MavCmd, MissionItem, MissionType

    specs = []
    for _ in range(draw(st.integers(0, 3))):
        cmd = draw(st.sampled_from([5001, 5002]))
        count = draw(st.integers(3, 6))
        specs += [(cmd, float(count)) for _ in range(count)]
    for _ in range(draw(st.integers(0, 2))):
        specs.append((draw(st.sampled_from([5003, 5004])), draw(st.floats(0.0, 1e6, width=32))))
    items = [
        MissionItem(
            seq=i,
            command=MavCmd(cmd),
            frame=0,
            param1=p1,
            x=draw(st.integers(-900_000_000, 900_000_000)),
            y=draw(st.integers(-1_800_000_000, 1_800_000_000)),
            mission_type=MissionType.FENCE,
            current=1 if i == 0 else 0,
            autocontinue=0,
        )
        for i, (cmd, p1) in enumerate(specs)
    ]
    return tuple(items)


@st.composite
def rally_lists(draw: st.DrawFn) -> tuple:
    from gcqap_mission.mission.items import MavCmd, MissionItem, MissionType

    return tuple(
        MissionItem(
            seq=i,
            command=MavCmd.NAV_RALLY_POINT,
            frame=3,
            x=draw(st.integers(-900_000_000, 900_000_000)),
            y=draw(st.integers(-1_800_000_000, 1_800_000_000)),
            z=draw(st.floats(-1000, 10000, width=32)),
            mission_type=MissionType.RALLY,
            current=1 if i == 0 else 0,
            autocontinue=0,
        )
        for i in range(draw(st.integers(0, 4)))
    )
