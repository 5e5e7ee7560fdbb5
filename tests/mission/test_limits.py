"""The validator catches every hand-broken mission, naming the item and the reason."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from gcqap_mission.errors import ConfigError, LimitViolation
from gcqap_mission.mission.convert import trajectory_to_mission
from gcqap_mission.mission.geo import e7_to_local, local_to_e7
from gcqap_mission.mission.items import MavCmd, MissionItem, MissionType
from gcqap_mission.mission.limits import (
    FlightLimits,
    check_fence,
    check_mission,
    check_rally,
    fence_from_items,
    validate_mission,
)
from gcqap_mission.model.scenario import Scenario
from tests.support.conversion_cases import Case, cases


def _setup(case: Case):
    m = trajectory_to_mission(
        case.positions_m, scenario=case.scenario, uav=case.uav, speed_m_s=case.speed_m_s
    )
    return m, FlightLimits.from_scenario(case.scenario), case.scenario.origin


def _first(items, limits, origin) -> LimitViolation:
    with pytest.raises(LimitViolation) as err:
        validate_mission(items, limits=limits, origin=origin)
    return err.value


def _positional_seqs(items) -> list[int]:
    return [it.seq for it in items if it.command in (MavCmd.NAV_TAKEOFF, MavCmd.NAV_WAYPOINT)]


@settings(max_examples=80, deadline=None)
@given(case=cases(), data=st.data())
def test_altitude_outside_the_corridor_is_caught(case: Case, data: st.DataObject) -> None:
    m, limits, origin = _setup(case)
    seq = data.draw(st.sampled_from(_positional_seqs(m.mission)))
    above = data.draw(st.booleans())
    delta = data.draw(st.floats(0.01, 100.0))
    z = limits.max_alt_m + delta if above else limits.min_alt_m - delta
    items = list(m.mission)
    items[seq] = items[seq].replace(z=z)
    err = _first(items, limits, origin)
    assert (err.seq, err.reason) == (seq, "altitude")


@settings(max_examples=80, deadline=None)
@given(case=cases(), data=st.data())
def test_a_point_moved_outside_the_fence_is_caught(case: Case, data: st.DataObject) -> None:
    m, limits, origin = _setup(case)
    seq = data.draw(st.sampled_from(_positional_seqs(m.mission)))
    sc = case.scenario
    out = data.draw(st.floats(0.1, 500.0))
    along = data.draw(st.floats(0.0, 1.0))
    side = data.draw(st.integers(0, 3))
    x, y = [
        (-out, along * sc.height_m),
        (sc.width_m + out, along * sc.height_m),
        (along * sc.width_m, -out),
        (along * sc.width_m, sc.height_m + out),
    ][side]
    lat, lon = local_to_e7(x, y, origin=origin)
    items = list(m.mission)
    items[seq] = items[seq].replace(x=int(lat), y=int(lon))
    err = _first(items, limits, origin)
    assert (err.seq, err.reason) == (seq, "fence")


def _legs(m, origin):
    wps = m.waypoints
    xs, ys = e7_to_local(np.array([w.x for w in wps]), np.array([w.y for w in wps]), origin=origin)
    return [w.seq for w in wps], np.hypot(np.diff(xs), np.diff(ys))


@settings(max_examples=80, deadline=None)
@given(case=cases(min_slots=2), data=st.data())
def test_a_point_moved_too_far_for_its_slot_is_caught(case: Case, data: st.DataObject) -> None:
    m, limits, origin = _setup(case)
    seqs, _ = _legs(m, origin)
    assume(len(seqs) >= 2)
    i = data.draw(st.integers(1, len(seqs) - 1))
    prev = m.mission[seqs[i - 1]]
    px, py = (float(v) for v in e7_to_local(prev.x, prev.y, origin=origin))
    sc = case.scenario
    reach = m.speed_m_s * sc.slot_s
    # the farthest corner of the area, if it is out of reach in one slot
    corners = [(0.0, 0.0), (sc.width_m, 0.0), (0.0, sc.height_m), (sc.width_m, sc.height_m)]
    cx, cy = max(corners, key=lambda c: math.hypot(c[0] - px, c[1] - py))
    assume(math.hypot(cx - px, cy - py) > reach + 1.0)
    lat, lon = local_to_e7(cx, cy, origin=origin)
    items = list(m.mission)
    items[seqs[i]] = items[seqs[i]].replace(x=int(lat), y=int(lon))
    err = _first(items, limits, origin)
    assert (err.seq, err.reason) == (seqs[i], "speed")


@settings(max_examples=80, deadline=None)
@given(case=cases(min_slots=2), data=st.data())
def test_a_commanded_speed_too_slow_for_a_leg_is_caught(case: Case, data: st.DataObject) -> None:
    m, limits, origin = _setup(case)
    seqs, legs = _legs(m, origin)
    assume(len(legs) and legs.max() > 1.0)
    slow = (
        data.draw(st.floats(0.05, 0.9))
        * (legs.max() - limits.position_tolerance_m)
        / case.scenario.slot_s
    )
    items = list(m.mission)
    items[1] = items[1].replace(param2=slow)
    slow = items[1].param2  # float32
    # the validator's rule: d / v > slot + time tolerance + position tolerance / v
    limit_m = slow * (case.scenario.slot_s + limits.time_tolerance_s) + limits.position_tolerance_m
    assume(np.all(np.abs(legs - limit_m) > 1e-6))  # not on the boundary itself
    too_long = legs > limit_m
    expected = {seqs[j + 1] for j in np.flatnonzero(too_long)}
    assert expected
    # a new speed also moves every arrival, so the holds no longer fit the slots ("schedule"
    # on other waypoints); the speed violations are exactly the legs the slow speed cannot fly
    found = check_mission(items, limits=limits, origin=origin)
    assert {v.seq for v in found if v.reason == "speed"} == expected
    _first(items, limits, origin)


@settings(max_examples=60, deadline=None)
@given(case=cases(), factor=st.floats(1.001, 10.0))
def test_a_commanded_speed_above_v_max_is_caught(case: Case, factor: float) -> None:
    m, limits, origin = _setup(case)
    items = list(m.mission)
    items[1] = items[1].replace(param2=limits.max_speed_m_s * factor)
    err = _first(items, limits, origin)
    assert (err.seq, err.reason) == (1, "speed")


@settings(max_examples=80, deadline=None)
@given(case=cases(), data=st.data())
def test_a_hold_time_changed_off_the_slot_schedule_is_caught(
    case: Case, data: st.DataObject
) -> None:
    m, limits, origin = _setup(case)
    wp = data.draw(st.sampled_from(m.waypoints))
    slot_s = case.scenario.slot_s
    # shrink or grow by a part of a slot beyond the tolerance on both sides (never whole slots)
    tol_s = 2 * (limits.time_tolerance_s + limits.position_tolerance_m / m.speed_m_s)
    assume(slot_s > 2 * tol_s)
    change = data.draw(st.floats(tol_s, slot_s - tol_s))
    change += slot_s * data.draw(st.integers(0, 3))
    shrink = data.draw(st.booleans()) and wp.param1 > change
    hold = wp.param1 - change if shrink else wp.param1 + change
    items = list(m.mission)
    items[wp.seq] = wp.replace(param1=hold)
    err = _first(items, limits, origin)
    assert (err.seq, err.reason) == (wp.seq, "schedule")


@settings(max_examples=60, deadline=None)
@given(case=cases(), data=st.data())
def test_broken_sequence_numbers_are_caught(case: Case, data: st.DataObject) -> None:
    m, limits, origin = _setup(case)
    items = list(m.mission)
    k = data.draw(st.integers(0, len(items) - 1))
    how = data.draw(st.sampled_from(["bump", "drop", "swap"]))
    if how == "bump":
        items[k] = items[k].replace(seq=items[k].seq + data.draw(st.integers(1, 5)))
        expected = k
    elif how == "drop":
        assume(k < len(items) - 1)
        del items[k]
        expected = k
    else:
        assume(k < len(items) - 1)
        items[k], items[k + 1] = items[k + 1], items[k]
        expected = k
    err = _first(items, limits, origin)
    assert (err.seq, err.reason) == (expected, "sequence")


def test_structure_frame_command_and_mission_type_are_checked() -> None:
    sc = Scenario()
    m = trajectory_to_mission(np.array([[150.0, 50.0], [300.0, 50.0]]), scenario=sc, uav=0)
    limits, origin = FlightLimits.from_scenario(sc), sc.origin
    items = list(m.mission)

    def first(mutated):
        return (lambda e: (e.seq, e.reason))(_first(mutated, limits, origin))

    no_takeoff = [it.replace(seq=i) for i, it in enumerate(items[1:])]
    assert first(no_takeoff)[1] == "structure" and first(no_takeoff)[0] == 0
    no_end = items[:-1]
    assert first(no_end) == (len(no_end) - 1, "structure")
    assert first(items[:2] + [items[-1].replace(seq=2)]) == (None, "structure")  # no waypoint
    wrong_frame = items.copy()
    wrong_frame[2] = wrong_frame[2].replace(frame=0)  # GLOBAL: altitude AMSL, not relative
    assert first(wrong_frame) == (2, "frame")
    loiter = items.copy()
    loiter[2] = loiter[2].replace(command=MavCmd.NAV_LOITER_TIME)
    assert first(loiter) == (2, "command")
    fence_type = items.copy()
    fence_type[3] = fence_type[3].replace(mission_type=MissionType.FENCE)
    assert first(fence_type) == (3, "mission_type")
    air = items.copy()
    air[1] = air[1].replace(param1=0.0)  # airspeed, not ground speed
    assert first(air) == (1, "speed")
    no_change = items.copy()
    no_change[1] = no_change[1].replace(param2=-1.0)
    assert first(no_change) == (1, "speed")
    assert first([]) == (None, "structure")
    # all violations at once, sorted by seq
    both = items.copy()
    both[2] = both[2].replace(z=500.0)
    both[1] = both[1].replace(param2=99.0)
    reasons = [(v.seq, v.reason) for v in check_mission(both, limits=limits, origin=origin)]
    assert reasons[:2] == [(1, "speed"), (2, "altitude")]


def test_fence_and_rally_plans_are_checked() -> None:
    sc = Scenario()
    m = trajectory_to_mission(np.array([[150.0, 50.0]]), scenario=sc, uav=0)
    limits, origin = FlightLimits.from_scenario(sc), sc.origin
    assert check_fence(m.fence, limits=limits, origin=origin) == []
    bad_count = list(m.fence)
    bad_count[2] = bad_count[2].replace(param1=5.0)
    assert [(v.seq, v.reason) for v in check_fence(bad_count, limits=limits, origin=origin)] == [
        (0, "structure")
    ]
    lat, lon = local_to_e7(2000.0, 2000.0, origin=origin)
    wide = list(m.fence)
    wide[2] = wide[2].replace(x=int(lat), y=int(lon))
    assert [(v.seq, v.reason) for v in check_fence(wide, limits=limits, origin=origin)] == [
        (2, "fence")
    ]
    rally = list(m.rally)
    rally[1] = rally[1].replace(x=int(lat), y=int(lon))
    assert [(v.seq, v.reason) for v in check_rally(rally, limits=limits, origin=origin)] == [
        (1, "fence")
    ]
    wrong = [MissionItem(seq=0, command=MavCmd.NAV_WAYPOINT, mission_type=MissionType.RALLY)]
    assert check_rally(wrong, limits=limits, origin=origin)[0].reason == "command"


def test_a_leg_across_a_concave_fence_is_caught() -> None:
    sc = Scenario()
    # a U-shaped fence: the notch x in [400, 600], y > 300 is outside
    u_fence = (
        (0, 0),
        (1000, 0),
        (1000, 1000),
        (600, 1000),
        (600, 300),
        (400, 300),
        (400, 1000),
        (0, 1000),
    )
    limits = FlightLimits(min_alt_m=50, max_alt_m=120, max_speed_m_s=15, slot_s=20, fence_m=u_fence)
    m = trajectory_to_mission(
        np.array([[300.0, 800.0], [300.0, 800.0], [700.0, 800.0]]),
        scenario=sc.with_updates(v_max_m_s=25.0),
        uav=0,
        speed_m_s=25.0,
    )
    # the leg 300 -> 700 m east at y = 800 crosses the notch; both ends are inside
    limits25 = FlightLimits(
        min_alt_m=50, max_alt_m=120, max_speed_m_s=25, slot_s=20, fence_m=u_fence
    )
    err = _first(m.mission, limits25, sc.origin)
    assert (err.seq, err.reason) == (3, "fence")
    assert "crosses" in str(err)
    assert limits.contains(300.0, 800.0) and not limits.contains(500.0, 800.0)


def test_flight_limits_are_validated() -> None:
    with pytest.raises(ConfigError):
        FlightLimits(
            min_alt_m=100, max_alt_m=50, max_speed_m_s=1, slot_s=1, fence_m=((0, 0), (1, 0), (0, 1))
        )
    with pytest.raises(ConfigError):
        FlightLimits(
            min_alt_m=0, max_alt_m=50, max_speed_m_s=0, slot_s=1, fence_m=((0, 0), (1, 0), (0, 1))
        )
    with pytest.raises(ConfigError):
        FlightLimits(min_alt_m=0, max_alt_m=50, max_speed_m_s=1, slot_s=1, fence_m=((0, 0), (1, 0)))
    with pytest.raises(ConfigError):  # a bow tie
        FlightLimits(
            min_alt_m=0,
            max_alt_m=50,
            max_speed_m_s=1,
            slot_s=1,
            fence_m=((0, 0), (1, 1), (1, 0), (0, 1)),
        )


def test_a_fence_given_in_latitude_longitude_becomes_limits() -> None:
    sc = Scenario()
    m = trajectory_to_mission(np.array([[150.0, 50.0], [600.0 - 300.0, 50.0]]), scenario=sc, uav=0)
    fence_m = fence_from_items(m.fence, origin=sc.origin)
    # the vertices were rounded outward: the area corners, each within a centimetre outside
    for (x, y), (cx, cy) in zip(fence_m, [(0, 0), (1000, 0), (1000, 1000), (0, 1000)], strict=True):
        assert math.hypot(x - cx, y - cy) < 0.01
    assert not FlightLimits.from_scenario(sc).contains(-0.06, 500.0)
    limits = FlightLimits(min_alt_m=50, max_alt_m=120, max_speed_m_s=15, slot_s=20, fence_m=fence_m)
    validate_mission(m.mission, limits=limits, origin=sc.origin)
    with pytest.raises(ConfigError):
        fence_from_items(m.rally, origin=sc.origin)
