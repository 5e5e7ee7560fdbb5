"""Safety properties of the mission conversion and validator on random scenarios.

Planning 10,000 full plans (condensation + Q-learning) would take hours, so each scenario draws
what the planner's graphs look like instead: a random area, altitude corridor, flight altitude,
v_max, slot length, acceleration (or none), fleet size and UAV, and a random condensed waypoint set
(the nodes) whose graph joins nodes at most one slot's flight apart (the planner's
``step_limit_m``). A random feasible trajectory is a random walk on that graph (with holds).
:func:`gcqap_mission.mission.convert.trajectory_to_mission` converts it; then, checked *without*
the validator (our own arithmetic on the items):

* every positional item lies inside the area fence and inside the altitude corridor;
* the commanded speed is at most v_max and every leg is flown within one slot at it;

and a hand-broken copy of every mission (a waypoint moved out of the fence, an altitude outside
the corridor, a speed above v_max, a leg too long for its slot, a broken sequence) must be refused
by :func:`gcqap_mission.mission.limits.validate_mission` (a miss is a failure).
"""

from __future__ import annotations

import dataclasses
import math
import random
import time

import numpy as np

from gcqap_mission.errors import ConfigError, LimitViolation
from gcqap_mission.mission.convert import trajectory_to_mission
from gcqap_mission.mission.geo import e7_to_local, local_to_e7
from gcqap_mission.mission.items import MavCmd, MissionItem
from gcqap_mission.mission.limits import FlightLimits, leg_time_s, validate_mission
from gcqap_mission.model.scenario import Scenario
from tests.soak.report import Row

BREAKS = ("outside_fence", "altitude", "speed", "long_leg", "sequence")
TOL_M = 0.05


def _scenario(rng: random.Random) -> Scenario:
    w, h = rng.uniform(200, 5000), rng.uniform(200, 5000)
    lo = rng.uniform(10, 80)
    hi = lo + rng.uniform(10, 100)
    uavs = rng.randint(1, 8)
    return Scenario(
        width_m=w,
        height_m=h,
        num_uavs=uavs,
        launch_points_m=tuple((rng.uniform(0, w), rng.uniform(0, h)) for _ in range(uavs)),
        min_alt_m=lo,
        max_alt_m=hi,
        altitude_m=rng.uniform(lo, hi),
        v_max_m_s=rng.uniform(3, 30),
        slot_s=rng.uniform(5, 60),
        max_accel_m_s2=rng.choice((None, rng.uniform(1, 8))),
    )


def _trajectory(rng: random.Random, sc: Scenario) -> np.ndarray:
    """A random walk on a random condensed graph (edges at most one slot's flight)."""
    m = rng.randint(4, 40)
    nodes = np.array([(rng.uniform(0, sc.width_m), rng.uniform(0, sc.height_m)) for _ in range(m)])
    step = sc.step_limit_m * 0.999
    dist = np.hypot(*(nodes[:, None, :] - nodes[None, :, :]).transpose(2, 0, 1))
    here = rng.randrange(m)
    path = [here]
    for _ in range(rng.randint(1, 60)):
        options = np.flatnonzero(dist[here] <= step)  # includes staying (a hold)
        here = int(rng.choice(list(options)))
        path.append(here)
    return nodes[path]


def _independent_check(items: tuple[MissionItem, ...], sc: Scenario, accel: float | None) -> int:
    """Violations found by our own arithmetic (0 expected)."""
    bad = 0
    speed = next(it.param2 for it in items if it.command == MavCmd.DO_CHANGE_SPEED)
    if not 0 < speed <= sc.v_max_m_s:
        bad += 1
    pts = [it for it in items if it.command in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_TAKEOFF)]
    x, y = e7_to_local(np.array([p.x for p in pts]), np.array([p.y for p in pts]), origin=sc.origin)
    for xi, yi, p in zip(x, y, pts, strict=True):
        if not (-TOL_M <= xi <= sc.width_m + TOL_M and -TOL_M <= yi <= sc.height_m + TOL_M):
            bad += 1
        if not sc.min_alt_m - 1e-3 <= p.z <= sc.max_alt_m + 1e-3:
            bad += 1
    wp = [i for i, p in enumerate(pts) if p.command == MavCmd.NAV_WAYPOINT]
    for a, b in zip(wp, wp[1:], strict=False):
        d = math.hypot(x[b] - x[a], y[b] - y[a])
        if leg_time_s(d, speed_m_s=speed, accel_m_s2=accel) > sc.slot_s + 1e-3 + TOL_M / speed:
            bad += 1
    return bad


def _broken(
    rng: random.Random, kind: str, items: tuple[MissionItem, ...], sc: Scenario
) -> tuple[MissionItem, ...]:
    out = list(items)
    wps = [i for i, it in enumerate(out) if it.command == MavCmd.NAV_WAYPOINT]
    j = rng.choice(wps)
    if kind == "outside_fence":
        lat, lon = local_to_e7(
            np.array([sc.width_m + rng.uniform(5, 500)]),
            np.array([rng.uniform(0, sc.height_m)]),
            origin=sc.origin,
        )
        out[j] = dataclasses.replace(out[j], x=int(lat[0]), y=int(lon[0]))
    elif kind == "altitude":
        z = rng.choice(
            (sc.max_alt_m + rng.uniform(1, 50), max(0.0, sc.min_alt_m - rng.uniform(1, 9)))
        )
        out[j] = dataclasses.replace(out[j], z=z)
    elif kind == "speed":
        out[1] = dataclasses.replace(out[1], param2=sc.v_max_m_s * rng.uniform(1.01, 3.0))
    elif kind == "long_leg":
        k = wps[-1] if len(wps) > 1 else wps[0]
        far = sc.step_limit_m * rng.uniform(1.5, 3.0) + 10.0
        prev = out[k - 1] if k - 1 in wps else out[k]
        px, py = e7_to_local(np.array([prev.x]), np.array([prev.y]), origin=sc.origin)
        ang = rng.uniform(0, 2 * math.pi)
        nx = float(np.clip(px[0] + far * math.cos(ang), 0, sc.width_m))
        ny = float(np.clip(py[0] + far * math.sin(ang), 0, sc.height_m))
        if math.hypot(nx - px[0], ny - py[0]) < sc.step_limit_m * 1.2:  # clipped: go the other way
            nx = float(np.clip(px[0] - far * math.cos(ang), 0, sc.width_m))
            ny = float(np.clip(py[0] - far * math.sin(ang), 0, sc.height_m))
        lat, lon = local_to_e7(np.array([nx]), np.array([ny]), origin=sc.origin)
        out[k] = dataclasses.replace(out[k], x=int(lat[0]), y=int(lon[0]))
        if math.hypot(nx - px[0], ny - py[0]) < sc.step_limit_m * 1.2 or len(wps) < 2:
            return ()  # the area is too small to break this way: not a case
    else:  # sequence
        out[j] = dataclasses.replace(out[j], seq=out[j].seq + rng.randint(1, 5))
    return tuple(out)


def run_safety(*, scenarios: int, seed: int) -> list[Row]:
    """``scenarios`` random scenarios, one mission and one broken copy per break kind each."""
    rng = random.Random(seed)
    outside = converted = refused = 0
    misses = {k: 0 for k in BREAKS}
    tried = {k: 0 for k in BREAKS}
    start = time.monotonic()
    for _ in range(scenarios):
        sc = _scenario(rng)
        uav = rng.randrange(sc.num_uavs)
        traj = _trajectory(rng, sc)
        # Take off from the trajectory's first node (the launch leg is not in the slot schedule).
        try:
            um = trajectory_to_mission(traj, scenario=sc, uav=uav)
        except (ConfigError, LimitViolation):
            refused += 1  # a feasible walk must convert: counted as a failure below
            continue
        converted += 1
        outside += _independent_check(um.mission, sc, sc.max_accel_m_s2)
        limits = FlightLimits.from_scenario(sc)
        for kind in BREAKS:
            broken = _broken(rng, kind, um.mission, sc)
            if not broken:
                continue
            tried[kind] += 1
            try:
                validate_mission(broken, limits=limits, origin=sc.origin)
            except LimitViolation:
                continue
            misses[kind] += 1
    took = time.monotonic() - start
    rows = [
        Row(
            part="safety",
            check="items outside fence/corridor, legs above v_max",
            cases=scenarios,
            failures=outside + refused,
            note=f"{converted} converted, {refused} feasible walks refused; "
            f"{scenarios / took:,.0f} scenarios/s",
        ),
    ]
    rows += [
        Row(
            part="safety",
            check=f"validator misses: {kind}",
            cases=tried[kind],
            failures=misses[kind],
        )
        for kind in BREAKS
    ]
    return rows


__all__ = ["BREAKS", "run_safety"]
