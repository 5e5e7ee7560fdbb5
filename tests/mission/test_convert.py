"""Trajectories -> missions: structure, timing (simulated), fence and rally, and the validator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings

from gcqap_mission.errors import ConfigError, LimitViolation
from gcqap_mission.mission.convert import (
    fence_items,
    mission_for_uav,
    plan_to_missions,
    rally_items,
    slot_runs,
    trajectory_to_mission,
)
from gcqap_mission.mission.geo import e7_to_local, local_to_geodetic
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionType
from gcqap_mission.mission.limits import (
    FlightLimits,
    check_fence,
    check_mission,
    check_rally,
    validate_mission,
)
from gcqap_mission.model.scenario import MissionParams, Scenario
from tests.support.conversion_cases import Case, cases


def _convert(case: Case):
    return trajectory_to_mission(
        case.positions_m, scenario=case.scenario, uav=case.uav, speed_m_s=case.speed_m_s
    )


@settings(max_examples=150, deadline=None)
@given(case=cases())
def test_every_converted_mission_passes_the_validator(case: Case) -> None:
    m = _convert(case)
    limits = FlightLimits.from_scenario(case.scenario)
    origin = case.scenario.origin
    assert check_mission(m.mission, limits=limits, origin=origin) == []
    assert check_fence(m.fence, limits=limits, origin=origin) == []
    assert check_rally(m.rally, limits=limits, origin=origin) == []
    # structure: takeoff, speed, one waypoint per run, end action
    runs = slot_runs(case.positions_m)
    cmds = [it.command for it in m.mission]
    end = (
        MavCmd.NAV_LAND
        if case.scenario.mission.end_action == "land"
        else MavCmd.NAV_RETURN_TO_LAUNCH
    )
    assert cmds == [MavCmd.NAV_TAKEOFF, MavCmd.DO_CHANGE_SPEED] + [MavCmd.NAV_WAYPOINT] * len(
        runs
    ) + [end]
    assert [it.seq for it in m.mission] == list(range(len(m.mission)))
    speed = m.mission[1]
    assert (speed.param1, speed.param3) == (1.0, -1.0)
    assert 0 < speed.param2 <= case.scenario.v_max_m_s
    for it in m.mission:
        positional = it.command in (MavCmd.NAV_TAKEOFF, MavCmd.NAV_WAYPOINT, MavCmd.NAV_LAND)
        assert it.frame == (MavFrame.GLOBAL_RELATIVE_ALT_INT if positional else MavFrame.MISSION)
    for wp, run in zip(m.waypoints, runs, strict=True):
        assert wp.param2 == pytest.approx(case.scenario.mission.acceptance_radius_m, rel=1e-6)
        x, y = e7_to_local(wp.x, wp.y, origin=origin)
        assert math.hypot(float(x) - run.x_m, float(y) - run.y_m) < 0.01
    assert len(m.fence) == (4 if case.scenario.mission.include_fence else 0)
    assert len(m.rally) == (case.scenario.num_uavs if case.scenario.mission.include_rally else 0)


def _simulate(items, origin):
    """Independent kinematics: straight legs at the commanded speed; a waypoint counts as reached
    (its hold starts) inside its acceptance radius p2, and the vehicle goes on to the point.

    Returns the (time, x, y) breakpoints of the piecewise-linear path, with t = 0 when the first
    waypoint is reached, and the commanded speed.
    """
    speed = next(it.param2 for it in items if it.command == MavCmd.DO_CHANGE_SPEED)
    wps = [it for it in items if it.command == MavCmd.NAV_WAYPOINT]
    xs, ys = e7_to_local(np.array([w.x for w in wps]), np.array([w.y for w in wps]), origin=origin)
    reach = 0.0
    points = [(0.0, float(xs[0]), float(ys[0]))]
    for i, w in enumerate(wps):
        depart = reach + w.param1
        # the point itself is reached before the hold ends (up to 5 cm of 1e-7 degree rounding)
        assert depart >= points[-1][0] - (0.05 / speed + 0.01)
        depart = max(depart, points[-1][0])
        points.append((depart, float(xs[i]), float(ys[i])))
        if i + 1 < len(wps):
            d = math.hypot(xs[i + 1] - xs[i], ys[i + 1] - ys[i])
            points.append((depart + d / speed, float(xs[i + 1]), float(ys[i + 1])))
            reach = depart + max(0.0, d - wps[i + 1].param2) / speed
    return points, speed


def _where(points, t):
    for (t0, x0, y0), (t1, x1, y1) in zip(points, points[1:], strict=False):
        if t0 <= t <= t1:
            s = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            return x0 + s * (x1 - x0), y0 + s * (y1 - y0)
    raise AssertionError(f"time {t} outside the simulated mission")


@settings(max_examples=100, deadline=None)
@given(case=cases(min_slots=2))
def test_simulated_schedule_holds_each_slot_position_during_its_slot(case: Case) -> None:
    m = _convert(case)
    points, speed = _simulate(m.mission, case.scenario.origin)
    slot_s = case.scenario.slot_s
    pos = case.positions_m
    total_slots = len(pos)
    # the last waypoint is left when the last slot ends
    assert points[-1][0] == pytest.approx(total_slots * slot_s, abs=0.02)
    # legs are flown between 1e-7 degree rounded points: up to ~2 cm longer or shorter
    slack_s = 0.05 / speed + 0.01
    for t in range(total_slots):
        move_m = 0.0 if t == 0 else float(np.hypot(*(pos[t] - pos[t - 1])))
        arrive_s = t * slot_s + move_m / speed
        assert arrive_s <= (t + 1) * slot_s + slack_s  # arrives within its slot
        end_s = min((t + 1) * slot_s - 0.01, points[-1][0])
        if arrive_s + slack_s > end_s:
            continue  # a move that takes the whole slot: nothing to hold
        for tau in np.linspace(arrive_s + slack_s, end_s, 7):
            x, y = _where(points, tau)
            assert math.hypot(x - pos[t, 0], y - pos[t, 1]) < 0.05, (t, tau)


def test_stays_merge_into_one_waypoint_whose_hold_covers_them() -> None:
    sc = Scenario()
    pos = np.array([[150, 50], [150, 50], [150, 50], [450, 50], [450, 50], [450, 350]], float)
    m = trajectory_to_mission(pos, scenario=sc, uav=0)
    holds = [w.param1 for w in m.waypoints]
    # 3 slots at the start; then 300 m at 15 m/s: reached (5 m acceptance radius) after
    # 295 / 15 s, hold the rest of 2 slots; then 300 m more, reached 1/3 s before the slot ends
    assert holds[0] == pytest.approx(60.0)
    assert holds[1] == pytest.approx(40.0 - 295.0 / 15.0, abs=0.01)
    assert holds[2] == pytest.approx(20.0 - 295.0 / 15.0, abs=0.01)
    # with PX4's 3 m/s^2: 300 m take 300 / 15 + 15 / 3 = 25 s > 20 s, too fast for one slot
    with pytest.raises(LimitViolation) as too_fast:
        trajectory_to_mission(pos, scenario=sc, uav=0, max_accel_m_s2=3.0)
    assert (too_fast.value.seq, too_fast.value.reason) == (3, "speed")
    # 200 m legs fit: 200 / 15 + 5 = 18.3 s; reached braking, sqrt(2 * 5 / 3) = 1.83 s earlier
    short = pos.copy()
    short[3:5, 0] = 350.0
    short[5] = (350.0, 250.0)
    acc = trajectory_to_mission(short, scenario=sc, uav=0, max_accel_m_s2=3.0)
    expected = 40.0 - (200.0 / 15.0 + 5.0 - math.sqrt(2 * 5.0 / 3.0))
    assert acc.waypoints[1].param1 == pytest.approx(expected, abs=0.01)
    # a slower commanded speed leaves less time on station
    slow = trajectory_to_mission(pos[:5], scenario=sc, uav=0, speed_m_s=15.0 * 300 / 300)
    assert slow.mission[1].param2 == 15.0
    with pytest.raises(ConfigError) as err:
        trajectory_to_mission(pos, scenario=sc, uav=0, speed_m_s=10.0)  # 300 m needs 15 m/s
    assert err.value.field == "speed_m_s"
    with pytest.raises(ConfigError):
        trajectory_to_mission(pos, scenario=sc, uav=0, speed_m_s=16.0)


def test_end_action_land_lands_at_the_last_position_and_takeoff_is_at_launch() -> None:
    sc = Scenario(mission=MissionParams(end_action="land"))
    pos = np.array([[150, 50], [300, 200]], float)
    m = trajectory_to_mission(pos, scenario=sc, uav=1)
    land = m.mission[-1]
    assert land.command == MavCmd.NAV_LAND and land.z == 0.0
    assert (land.x, land.y) == (m.waypoints[-1].x, m.waypoints[-1].y)
    takeoff = m.mission[0]
    x, y = e7_to_local(takeoff.x, takeoff.y, origin=sc.origin)
    assert np.allclose([float(x), float(y)], sc.launch_points()[1], atol=0.01)
    assert takeoff.z == sc.altitude_m and takeoff.current == 1
    assert (m.home_lat_e7, m.home_lon_e7) == (takeoff.x, takeoff.y)


def test_bad_trajectories_are_refused() -> None:
    sc = Scenario()
    with pytest.raises(LimitViolation) as err:
        trajectory_to_mission(np.array([[100, 50], [100, 500]], float), scenario=sc, uav=0)
    assert (err.value.reason, err.value.seq) == ("speed", 3)  # 450 m in a 20 s slot at 15 m/s
    with pytest.raises(LimitViolation) as err:
        trajectory_to_mission(np.array([[100, 50], [100, 1200]], float), scenario=sc, uav=0)
    assert (err.value.reason, err.value.seq) == ("fence", 3)
    with pytest.raises(ConfigError) as cerr:
        trajectory_to_mission(np.array([[100, 50]]), scenario=sc, uav=3)
    assert cerr.value.field == "uav"
    with pytest.raises(ConfigError):
        trajectory_to_mission(np.zeros((3, 3)), scenario=sc, uav=0)
    with pytest.raises(ConfigError):
        trajectory_to_mission(np.array([[np.nan, 0.0]]), scenario=sc, uav=0)
    with pytest.raises(ConfigError) as aerr:
        trajectory_to_mission(
            np.array([[100, 50]], float), scenario=sc.with_updates(altitude_m=130.0), uav=0
        )
    assert aerr.value.field == "altitude_m"
    # a point outside the area, reachable in time: the validator names the fence
    with pytest.raises(LimitViolation) as ferr:
        trajectory_to_mission(np.array([[100, 50], [100, -100]], float), scenario=sc, uav=0)
    assert (ferr.value.reason, ferr.value.seq) == ("fence", 3)


def test_fence_contains_the_area_and_rally_are_the_launch_points() -> None:
    sc = Scenario()
    fence = fence_items(sc)
    assert [f.command for f in fence] == [MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4
    assert all(f.param1 == 4 and f.mission_type == MissionType.FENCE for f in fence)
    lat_c, lon_c = local_to_geodetic(
        np.array([0.0, 1000.0, 1000.0, 0.0]), np.array([0.0, 0.0, 1000.0, 1000.0]), origin=sc.origin
    )
    # rounded outward: SW floor/floor, SE floor-lat/ceil-lon, NE ceil/ceil, NW ceil-lat/floor-lon
    assert fence[0].x <= lat_c[0] * 1e7 and fence[0].y <= lon_c[0] * 1e7
    assert fence[2].x >= lat_c[2] * 1e7 and fence[2].y >= lon_c[2] * 1e7
    rally = rally_items(sc)
    xs, ys = e7_to_local(
        np.array([r.x for r in rally]), np.array([r.y for r in rally]), origin=sc.origin
    )
    assert np.allclose(np.column_stack([xs, ys]), sc.launch_points(), atol=0.01)
    assert all(r.mission_type == MissionType.RALLY and r.z == sc.altitude_m for r in rally)


class _Traj:
    def __init__(self, uav: int, positions: np.ndarray) -> None:
        self.uav = uav
        self.positions_m = positions


class _PlanLike:
    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.trajectories = (
            _Traj(0, np.array([[150.0, 50.0], [300.0, 50.0]])),
            _Traj(1, np.array([[500.0, 50.0], [500.0, 50.0]])),
        )


def test_plan_to_missions_duck_types_a_plan() -> None:
    plan = _PlanLike(Scenario())
    missions = plan_to_missions(plan)
    assert [m.uav for m in missions] == [0, 1]
    assert mission_for_uav(plan, 1) == missions[1]
    with pytest.raises(ConfigError) as err:
        mission_for_uav(plan, 7)
    assert err.value.field == "uav"
    limits = FlightLimits.from_scenario(plan.scenario)
    for m in missions:
        validate_mission(m.mission, limits=limits, origin=plan.scenario.origin)
