"""Planned trajectories -> MAVLink missions (mission, geofence, rally) that pass the validator.

Per UAV (see :mod:`gcqap_mission.mission.limits` for the timing model the validator checks)::

    0    NAV_TAKEOFF       at the launch point, to the flight altitude (frame 6; p4 yaw NaN)
    1    DO_CHANGE_SPEED   p1 = 1 ground speed, p2 = v, p3 = -1 (throttle unchanged)
    2..  NAV_WAYPOINT      one per run of equal consecutive planned positions (frame 6):
                           p1 hold [s], p2 acceptance radius [m], p3 0, p4 yaw NaN
    last NAV_RETURN_TO_LAUNCH, or NAV_LAND at the last planned position (scenario.mission)

Timing. Slot t of the plan lasts Delta = ``slot_s`` and the plan puts the UAV at
``positions_m[t]`` during it. Consecutive equal positions form a run of k slots and become one
waypoint. The schedule starts when the first waypoint is reached. A move between runs is flown at
the start of the destination's first slot; the waypoint is *reached* (inside its acceptance
radius, where autopilots start the hold) ``reach(d)`` seconds after the previous one is left, and
its hold time is the rest of its slots, ``k * Delta - reach(d)`` (``k * Delta`` for the first
waypoint). So the vehicle leaves every waypoint on a slot boundary and sits at the planned
position of every slot from its arrival (``leg(d) <= Delta`` after the slot starts) to the slot's
end. ``leg``/``reach`` are :func:`~gcqap_mission.mission.limits.leg_time_s` and
:func:`~gcqap_mission.mission.limits.reach_time_s`: constant speed by default, or a trapezoidal
profile with ``max_accel_m_s2``. The default v is v_max: for either profile the fastest allowed
speed leaves the most time on station.

Leg lengths are measured between the *rounded* (1e-7 degree) positions the vehicle will fly to,
the same numbers the validator measures, so holds and validator agree to float32 rounding.

Integer conventions follow QGroundControl (and MAVSDK's .plan importer), so that an exported
``.plan`` reads back to exactly these items: the first item of each plan has ``current = 1``;
non-positional commands use frame MISSION (2); fence vertices use frame GLOBAL (0) and rally points
GLOBAL_RELATIVE_ALT (3), both with ``autocontinue = 0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcqap_mission._typing import FloatArray, IntArray
from gcqap_mission.errors import ConfigError
from gcqap_mission.mission.geo import E7, e7_to_local, local_to_e7, local_to_geodetic
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionType, to_float32
from gcqap_mission.mission.limits import (
    GROUND_SPEED,
    FlightLimits,
    leg_time_s,
    reach_time_s,
    validate_mission,
)
from gcqap_mission.model.scenario import Scenario

_NAN = float("nan")


@dataclass(frozen=True, slots=True, kw_only=True)
class Run:
    """A run of consecutive slots at one planned position."""

    first_slot: int
    num_slots: int
    x_m: float
    y_m: float


@dataclass(frozen=True, slots=True, kw_only=True)
class UavMission:
    """The three plans of one UAV, plus what a ground station file needs besides the items.

    Attributes:
        uav: UAV index in the plan.
        mission: MISSION items (takeoff, speed, waypoints, RTL/LAND).
        fence: FENCE items (the area as an inclusion polygon, each no-fly zone as an exclusion
            polygon), empty if not included.
        rally: RALLY items (the launch points), empty if not included.
        home_lat_e7, home_lon_e7: The UAV's launch point (its home).
        home_amsl_m: Home altitude above mean sea level (the scenario origin's altitude).
        speed_m_s: The commanded ground speed.
        slot_s: The plan's slot length.
    """

    uav: int
    mission: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()
    home_lat_e7: int = 0
    home_lon_e7: int = 0
    home_amsl_m: float = 0.0
    speed_m_s: float = 0.0
    slot_s: float = 0.0

    @property
    def waypoints(self) -> tuple[MissionItem, ...]:
        return tuple(it for it in self.mission if it.command == MavCmd.NAV_WAYPOINT)


def slot_runs(positions_m: FloatArray) -> list[Run]:
    """Runs of equal consecutive rows of ``positions_m`` (T + 1, 2), in slot order."""
    runs: list[Run] = []
    start = 0
    for t in range(1, len(positions_m) + 1):
        if t == len(positions_m) or not np.array_equal(positions_m[t], positions_m[start]):
            runs.append(
                Run(
                    first_slot=start,
                    num_slots=t - start,
                    x_m=float(positions_m[start, 0]),
                    y_m=float(positions_m[start, 1]),
                )
            )
            start = t
    return runs


def trajectory_to_mission(
    positions_m: FloatArray | Sequence[Sequence[float]],
    *,
    scenario: Scenario,
    uav: int,
    speed_m_s: float | None = None,
    max_accel_m_s2: float | None = None,
) -> UavMission:
    """Convert one UAV's planned positions to its MISSION, FENCE and RALLY items.

    Args:
        positions_m: (T + 1, 2) local positions [m]; slot t is held at row t for ``slot_s``.
        scenario: Area, origin, altitude, corridor, v_max, slot length and mission options.
        uav: UAV index (selects the launch point).
        speed_m_s: Commanded ground speed; default v_max. Must meet the schedule
            (the longest move flown within one slot) and not exceed v_max.
        max_accel_m_s2: Horizontal acceleration assumed for leg times (None: the commanded speed
            is reached at once). Give the vehicle's (PX4 MPC_ACC_HOR, 3 m/s^2 by default) so that
            holds absorb acceleration and braking; see :mod:`gcqap_mission.mission.limits`.

    Returns:
        A :class:`UavMission` whose mission, fence and rally pass the validator.

    Raises:
        ConfigError: Bad positions, UAV index, altitude or speed.
        LimitViolation: The trajectory leaves the fence or moves faster than v_max allows.
    """
    pos = np.array(positions_m, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2 or len(pos) < 1:
        raise ConfigError(
            f"positions_m must have shape (T + 1, 2), not {pos.shape}", field="positions_m"
        )
    if not np.all(np.isfinite(pos)):
        raise ConfigError("positions_m holds a non-finite value", field="positions_m")
    launch_all = scenario.launch_points()
    if not 0 <= uav < len(launch_all):
        raise ConfigError(f"UAV {uav} does not exist (0..{len(launch_all) - 1})", field="uav")
    scenario.check_altitude()
    origin = scenario.origin
    slot_s = scenario.slot_s
    runs = slot_runs(pos)

    # The positions the vehicle will really fly to, rounded to 1e-7 degrees, and back in metres.
    lat_e7, lon_e7 = local_to_e7(
        np.array([r.x_m for r in runs]), np.array([r.y_m for r in runs]), origin=origin
    )
    xq, yq = e7_to_local(lat_e7, lon_e7, origin=origin)
    legs_m = np.hypot(np.diff(xq), np.diff(yq))  # (len(runs) - 1,)
    longest_m = float(legs_m.max()) if len(legs_m) else 0.0

    v_max = scenario.v_max_m_s
    speed = v_max if speed_m_s is None else float(speed_m_s)
    if not 0 < speed <= v_max:
        raise ConfigError(
            f"speed {speed} m/s must lie in (0, v_max = {v_max}] m/s", field="speed_m_s"
        )
    speed = _float32_at_most(speed)  # the wire carries float32: never round above v_max
    limits = FlightLimits.from_scenario(scenario, max_accel_m_s2=max_accel_m_s2)
    max_accel_m_s2 = limits.max_accel_m_s2  # the scenario's when not given
    slack_s = limits.time_tolerance_s + limits.position_tolerance_m / speed

    def fits(v: float) -> bool:
        return leg_time_s(longest_m, speed_m_s=v, accel_m_s2=max_accel_m_s2) <= slot_s + slack_s

    # a plan that is too fast even at v_max is left to the validator (LimitViolation "speed")
    if fits(_float32_at_most(v_max)) and not fits(speed):
        raise ConfigError(
            f"a move of {longest_m:.1f} m does not fit in one {slot_s} s slot at {speed} m/s; "
            "raise the speed (v_max fits)",
            field="speed_m_s",
        )

    alt = scenario.altitude_m
    radius = scenario.mission.acceptance_radius_m
    home_lat, home_lon = local_to_e7(launch_all[uav, 0], launch_all[uav, 1], origin=origin)
    items: list[MissionItem] = [
        MissionItem(
            seq=0,
            command=MavCmd.NAV_TAKEOFF,
            frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
            param4=_NAN,
            x=int(home_lat),
            y=int(home_lon),
            z=alt,
            current=1,
        ),
        MissionItem(
            seq=1,
            command=MavCmd.DO_CHANGE_SPEED,
            frame=MavFrame.MISSION,
            param1=GROUND_SPEED,
            param2=speed,
            param3=-1.0,
        ),
    ]
    radius = to_float32(radius)  # what the item carries, and what the validator reads back
    for j, run in enumerate(runs):
        reach_s = (
            0.0
            if j == 0
            else reach_time_s(
                float(legs_m[j - 1]), speed_m_s=speed, accel_m_s2=max_accel_m_s2, radius_m=radius
            )
        )
        hold_s = max(0.0, run.num_slots * slot_s - reach_s)
        items.append(
            MissionItem(
                seq=len(items),
                command=MavCmd.NAV_WAYPOINT,
                frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
                param1=hold_s,
                param2=radius,
                param4=_NAN,
                x=int(lat_e7[j]),
                y=int(lon_e7[j]),
                z=alt,
            )
        )
    if scenario.mission.end_action == "land":
        items.append(
            MissionItem(
                seq=len(items),
                command=MavCmd.NAV_LAND,
                frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
                param4=_NAN,
                x=int(lat_e7[-1]),
                y=int(lon_e7[-1]),
                z=0.0,
            )
        )
    else:
        items.append(
            MissionItem(seq=len(items), command=MavCmd.NAV_RETURN_TO_LAUNCH, frame=MavFrame.MISSION)
        )

    mission = tuple(items)
    validate_mission(mission, limits=limits, origin=origin)
    return UavMission(
        uav=uav,
        mission=mission,
        fence=fence_items(scenario) if scenario.mission.include_fence else (),
        rally=rally_items(scenario) if scenario.mission.include_rally else (),
        home_lat_e7=int(home_lat),
        home_lon_e7=int(home_lon),
        home_amsl_m=origin.alt_m,
        speed_m_s=float(mission[1].param2),
        slot_s=slot_s,
    )


def _float32_at_most(value: float) -> float:
    f32 = np.float32(value)
    if float(f32) > value:
        f32 = np.nextafter(f32, np.float32(0.0))
    return float(f32)


def fence_items(scenario: Scenario) -> tuple[MissionItem, ...]:
    """The area as one inclusion polygon, then every no-fly zone that meets the altitude corridor
    as an exclusion polygon (``NAV_FENCE_POLYGON_VERTEX_EXCLUSION``), in ``no_fly_zones`` order;
    p1 = the polygon's vertex count on every vertex. The rectangle form's area is counter-clockwise
    from the SW corner (SW, SE, NE, NW); a GeoJSON area and zones keep their ring's order.

    Vertices are rounded to 1e-7 degrees away from their polygon's centre: the vehicle's inclusion
    fence contains the whole area and each exclusion fence the whole zone."""
    polygons: list[tuple[MavCmd, FloatArray]] = [
        (MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, np.array(scenario.area_m()))
    ]
    polygons += [
        (MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION, np.array(zone.vertices_m))
        for zone in scenario.local_zones()
    ]
    items: list[MissionItem] = []
    for command, corners in polygons:
        lat_deg, lon_deg = local_to_geodetic(corners[:, 0], corners[:, 1], origin=scenario.origin)
        lat = _round_outward(lat_deg * E7)
        lon = _round_outward(lon_deg * E7)
        n = len(corners)
        items += [
            MissionItem(
                seq=len(items) + i,
                command=command,
                frame=MavFrame.GLOBAL,
                param1=n,
                x=int(lat[i]),
                y=int(lon[i]),
                mission_type=MissionType.FENCE,
                current=1 if not items and i == 0 else 0,
                autocontinue=0,
            )
            for i in range(n)
        ]
    return tuple(items)


def _round_outward(values_e7: FloatArray) -> IntArray:
    centre = values_e7.mean()
    return np.where(values_e7 < centre, np.floor(values_e7), np.ceil(values_e7)).astype(np.int64)


def rally_items(scenario: Scenario) -> tuple[MissionItem, ...]:
    """One rally point per launch point, at the flight altitude above home."""
    pts = scenario.launch_points()
    lat, lon = local_to_e7(pts[:, 0], pts[:, 1], origin=scenario.origin)
    return tuple(
        MissionItem(
            seq=i,
            command=MavCmd.NAV_RALLY_POINT,
            frame=MavFrame.GLOBAL_RELATIVE_ALT,
            x=int(lat[i]),
            y=int(lon[i]),
            z=scenario.altitude_m,
            mission_type=MissionType.RALLY,
            current=1 if i == 0 else 0,
            autocontinue=0,
        )
        for i in range(len(pts))
    )


def plan_to_missions(
    plan: Any, *, speed_m_s: float | None = None, max_accel_m_s2: float | None = None
) -> tuple[UavMission, ...]:
    """The :class:`UavMission` of every trajectory of a plan (anything with ``.scenario`` and
    ``.trajectories``, each with ``.uav`` and ``.positions_m``), in trajectory order."""
    return tuple(
        trajectory_to_mission(
            traj.positions_m,
            scenario=plan.scenario,
            uav=int(traj.uav),
            speed_m_s=speed_m_s,
            max_accel_m_s2=max_accel_m_s2,
        )
        for traj in plan.trajectories
    )


def mission_for_uav(
    plan: Any, uav: int, *, speed_m_s: float | None = None, max_accel_m_s2: float | None = None
) -> UavMission:
    """The :class:`UavMission` of one UAV of a plan; ConfigError(field="uav") if it has none."""
    for traj in plan.trajectories:
        if int(traj.uav) == uav:
            return trajectory_to_mission(
                traj.positions_m,
                scenario=plan.scenario,
                uav=uav,
                speed_m_s=speed_m_s,
                max_accel_m_s2=max_accel_m_s2,
            )
    have = ", ".join(str(int(t.uav)) for t in plan.trajectories)
    raise ConfigError(f"the plan has no UAV {uav} (it has {have})", field="uav")


__all__ = [
    "Run",
    "UavMission",
    "fence_items",
    "mission_for_uav",
    "plan_to_missions",
    "rally_items",
    "slot_runs",
    "trajectory_to_mission",
]
