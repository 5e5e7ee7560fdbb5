"""SimVehicle kinematics and modes, stepped with explicit dt (no clock, no I/O)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionType, to_float32
from sim_vehicle.config import VehicleConfig
from sim_vehicle.vehicle import FlightMode, ItemReached, MissionState, SimVehicle, StatusText

CFG = VehicleConfig(max_speed_m_s=8.0, cruise_speed_m_s=5.0, max_accel_m_s2=2.0)
DT_S = 0.05


def _offset(cfg: VehicleConfig, north_m: float, east_m: float) -> tuple[int, int]:
    lat = cfg.home_lat_deg + math.degrees(north_m / 6_378_137.0)
    lon = cfg.home_lon_deg + math.degrees(
        east_m / (6_378_137.0 * math.cos(math.radians(cfg.home_lat_deg)))
    )
    return round(lat * 1e7), round(lon * 1e7)


def _wp(
    seq: int,
    north_m: float,
    east_m: float,
    alt_m: float,
    *,
    hold_s: float = 0.0,
    radius_m: float = 0.0,
    cfg: VehicleConfig = CFG,
) -> MissionItem:
    x, y = _offset(cfg, north_m, east_m)
    return MissionItem(
        seq=seq, command=MavCmd.NAV_WAYPOINT, param1=hold_s, param2=radius_m, x=x, y=y, z=alt_m
    )


def _takeoff(seq: int, alt_m: float) -> MissionItem:
    return MissionItem(seq=seq, command=MavCmd.NAV_TAKEOFF, param4=math.nan, z=alt_m)


def _speed(seq: int, speed_m_s: float) -> MissionItem:
    return MissionItem(
        seq=seq,
        command=MavCmd.DO_CHANGE_SPEED,
        frame=MavFrame.MISSION,
        param1=1.0,
        param2=speed_m_s,
        param3=-1.0,
    )


def _distance_m(v: SimVehicle, north_m: float, east_m: float) -> float:
    lat, lon, _ = v.position
    dn = math.radians(lat - v.config.home_lat_deg) * 6_378_137.0 - north_m
    de = (
        math.radians(lon - v.config.home_lon_deg)
        * 6_378_137.0
        * math.cos(math.radians(v.config.home_lat_deg))
        - east_m
    )
    return math.hypot(dn, de)


def _fly(v: SimVehicle, seconds: float, *, dt_s: float = DT_S) -> list[tuple[float, float, float]]:
    """Step and return the velocity after each step."""
    out = []
    for _ in range(round(seconds / dt_s)):
        v.step(dt_s)
        out.append(v.velocity_neu_m_s)
    return out


def _started(items: list[MissionItem], cfg: VehicleConfig = CFG) -> SimVehicle:
    v = SimVehicle(cfg)
    v.set_mission(tuple(items))
    assert v.mission_state is MissionState.NOT_STARTED
    assert v.arm() and v.start_mission()
    return v


def test_reaches_waypoints_in_order_and_completes() -> None:
    items = [
        _takeoff(0, 20.0),
        _wp(1, 150.0, 0.0, 20.0),
        _wp(2, 150.0, 120.0, 30.0),
        _wp(3, 0.0, 0.0, 25.0),
    ]
    v = _started(items)
    reached: list[int] = []
    for _ in range(3000):
        v.step(0.1)
        reached += [e.seq for e in v.drain_events() if isinstance(e, ItemReached)]
        if v.mission_state is MissionState.COMPLETE:
            break
    assert reached == [0, 1, 2, 3]
    assert v.mission_state is MissionState.COMPLETE and v.mode is FlightMode.HOLD
    assert _distance_m(v, 0.0, 0.0) <= CFG.acceptance_radius_m + 0.5
    seqs = [e.seq for e in v.flight_log]
    assert seqs == sorted(seqs) and set(seqs) == {0, 1, 2, 3}


def test_never_exceeds_max_speed_or_acceleration() -> None:
    fast = VehicleConfig(max_speed_m_s=10.0, cruise_speed_m_s=10.0, max_accel_m_s2=3.0)
    items = [
        _takeoff(0, 10.0),
        _wp(1, 400.0, -50.0, 40.0, cfg=fast),
        _speed(2, 25.0),
        _wp(3, -300.0, 200.0, 15.0, cfg=fast),
        _wp(4, 0.0, 0.0, 10.0, cfg=fast),
    ]
    v = _started(items, fast)
    velocities = _fly(v, 200.0)
    prev = (0.0, 0.0, 0.0)
    for vn, ve, vu in velocities:
        assert math.hypot(vn, ve) <= fast.max_speed_m_s + 1e-9
        assert math.hypot(vn - prev[0], ve - prev[1]) <= fast.max_accel_m_s2 * DT_S + 1e-9
        assert abs(vu - prev[2]) <= fast.max_vert_accel_m_s2 * DT_S + 1e-9
        assert -fast.max_descent_m_s - 1e-9 <= vu <= fast.max_climb_m_s + 1e-9
        prev = (vn, ve, vu)
    assert max(math.hypot(vn, ve) for vn, ve, _ in velocities) > 0.95 * fast.max_speed_m_s


@settings(max_examples=20, deadline=None)
@given(
    north=st.floats(-500, 500),
    east=st.floats(-500, 500),
    alt=st.floats(5, 100),
    speed=st.floats(0.5, 40),
    dt=st.sampled_from([0.05, 0.3, 1.0]),
)
def test_speed_bound_holds_for_any_leg_and_step(
    north: float, east: float, alt: float, speed: float, dt: float
) -> None:
    v = _started([_speed(0, speed), _wp(1, north, east, alt)])
    bound = min(to_float32(speed), CFG.max_speed_m_s)  # the item carries float32
    for _ in range(round(30 / dt)):
        v.step(dt)
        assert v.ground_speed_m_s <= bound + 1e-9


def test_hold_time_is_honoured() -> None:
    v = _started([_takeoff(0, 10.0), _wp(1, 30.0, 0.0, 10.0, hold_s=7.0), _wp(2, 60.0, 0.0, 10.0)])
    reached_at: dict[int, float] = {}
    left_at = None
    while v.t_s < 200 and left_at is None:
        v.step(0.1)
        for e in v.drain_events():
            if isinstance(e, ItemReached):
                reached_at[e.seq] = v.t_s
        if 1 in reached_at and v.current_seq == 2:
            left_at = v.t_s
    assert left_at is not None
    assert 7.0 - 1e-6 <= left_at - reached_at[1] <= 7.0 + 0.2
    # It stayed within the acceptance radius while holding.
    hold = [e for e in v.flight_log if reached_at[1] <= e.t_s < left_at]
    assert all(_distance_to(e.lat_deg, e.lon_deg, 30.0, 0.0) <= 2.5 for e in hold)


def _distance_to(lat: float, lon: float, north_m: float, east_m: float) -> float:
    x, y = _offset(CFG, north_m, east_m)
    dn = math.radians(lat - x * 1e-7) * 6_378_137.0
    de = math.radians(lon - y * 1e-7) * 6_378_137.0 * math.cos(math.radians(lat))
    return math.hypot(dn, de)


def test_acceptance_radius_from_param2() -> None:
    v = _started([_takeoff(0, 10.0), _wp(1, 100.0, 0.0, 10.0, radius_m=25.0)])
    while v.current_seq < 1 or not v.complete:
        v.step(0.1)
        assert v.t_s < 120
    assert 24.0 <= _distance_m(v, 100.0, 0.0) <= 25.0 + 0.6


def test_do_change_speed_is_respected_and_capped() -> None:
    v = _started([_takeoff(0, 10.0), _speed(1, 2.0), _wp(2, 300.0, 0.0, 10.0)])
    _fly(v, 60.0)
    assert v.speed_setpoint_m_s == 2.0
    assert abs(v.ground_speed_m_s - 2.0) < 1e-6
    over = _started([_speed(0, 99.0), _wp(1, 500.0, 0.0, 10.0)])
    _fly(over, 60.0)
    assert over.speed_setpoint_m_s == CFG.max_speed_m_s
    assert abs(over.ground_speed_m_s - CFG.max_speed_m_s) < 1e-6
    default = _started([_speed(0, 2.0), _speed(1, -2.0), _wp(2, 500.0, 0.0, 10.0)])
    _fly(default, 60.0)
    assert abs(default.ground_speed_m_s - CFG.cruise_speed_m_s) < 1e-6


def test_land_item_touches_down_disarms_and_completes() -> None:
    x, y = _offset(CFG, 40.0, 40.0)
    land = MissionItem(seq=2, command=MavCmd.NAV_LAND, param4=math.nan, x=x, y=y, z=0.0)
    v = _started([_takeoff(0, 15.0), _wp(1, 40.0, 0.0, 15.0), land])
    _fly(v, 120.0, dt_s=0.1)
    assert not v.armed and v.landed and v.mission_state is MissionState.COMPLETE
    assert _distance_m(v, 40.0, 40.0) < 1.5


def test_rtl_returns_home_climbing_to_rtl_altitude_and_lands() -> None:
    v = _started([_takeoff(0, 12.0), _wp(1, 200.0, 100.0, 12.0)])
    while v.current_seq < 1 or _distance_m(v, 200.0, 100.0) > 5:
        v.step(0.1)
    assert v.set_mode(FlightMode.RTL)
    _fly(v, 200.0, dt_s=0.1)
    assert not v.armed and v.landed and _distance_m(v, 0.0, 0.0) < 1.5
    assert max(e.alt_m for e in v.flight_log) >= CFG.rtl_alt_m - 1.0
    assert v.mission_state is MissionState.PAUSED


def test_fence_breach_switches_to_rtl_with_statustext() -> None:
    corners = [(-50.0, -50.0), (100.0, -50.0), (100.0, 100.0), (-50.0, 100.0)]
    fence = tuple(
        MissionItem(
            seq=i,
            command=MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            param1=4.0,
            x=_offset(CFG, n, e)[0],
            y=_offset(CFG, n, e)[1],
            mission_type=MissionType.FENCE,
        )
        for i, (n, e) in enumerate(corners)
    )
    v = _started([_takeoff(0, 10.0), _wp(1, 60.0, 0.0, 10.0), _wp(2, 300.0, 0.0, 10.0)])
    v.set_fence(fence)
    texts: list[StatusText] = []
    max_north = 0.0
    for _ in range(3000):
        v.step(0.1)
        texts += [e for e in v.drain_events() if isinstance(e, StatusText)]
        lat = v.position.lat_deg
        max_north = max(max_north, math.radians(lat - CFG.home_lat_deg) * 6_378_137.0)
        if not v.armed:
            break
    assert len(texts) == 1 and "fence" in texts[0].text.lower()
    assert 100.0 <= max_north < 100.0 + 15.0  # turned back right after crossing the edge
    assert not v.armed and _distance_m(v, 0.0, 0.0) < 1.5
    assert v.mission_state is MissionState.PAUSED


def _exclusion(corners_ne: list[tuple[float, float]]) -> tuple[MissionItem, ...]:
    return tuple(
        MissionItem(
            seq=i,
            command=MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
            param1=float(len(corners_ne)),
            x=_offset(CFG, n, e)[0],
            y=_offset(CFG, n, e)[1],
            mission_type=MissionType.FENCE,
        )
        for i, (n, e) in enumerate(corners_ne)
    )


@pytest.mark.parametrize(
    ("target_ne", "why"),
    [((200.0, 0.0), "crosses"), ((110.0, 0.0), "ends inside")],
)
def test_a_leg_into_an_exclusion_fence_is_refused_before_it_is_flown(
    target_ne: tuple[float, float], why: str
) -> None:
    # a zone 100-120 m north of home, across the leg: the vehicle holds at the waypoint before it
    zone = _exclusion([(100.0, -30.0), (120.0, -30.0), (120.0, 30.0), (100.0, 30.0)])
    v = _started([_takeoff(0, 10.0), _wp(1, 40.0, 0.0, 10.0), _wp(2, *target_ne, 10.0)])
    v.set_fence(zone)
    texts: list[StatusText] = []
    reached: list[int] = []
    max_north = 0.0
    for _ in range(1500):
        v.step(0.1)
        for event in v.drain_events():
            if isinstance(event, StatusText):
                texts.append(event)
            elif isinstance(event, ItemReached):
                reached.append(event.seq)
        lat = v.position.lat_deg
        max_north = max(max_north, math.radians(lat - CFG.home_lat_deg) * 6_378_137.0)
        if texts:
            break
    assert texts, why
    assert "item 2" in texts[0].text and "exclusion" in texts[0].text
    assert 1 in reached and 2 not in reached
    assert v.mode is FlightMode.HOLD
    _fly(v, 10.0)
    assert max_north < 45.0 and _distance_m(v, 40.0, 0.0) < 5.0  # it never set off toward the zone


def test_a_leg_beside_an_exclusion_fence_is_flown() -> None:
    zone = _exclusion([(100.0, 30.0), (120.0, 30.0), (120.0, 60.0), (100.0, 60.0)])
    v = _started([_takeoff(0, 10.0), _wp(1, 40.0, 0.0, 10.0), _wp(2, 200.0, 0.0, 10.0)])
    v.set_fence(zone)
    events = []
    for _ in range(1500):
        v.step(0.1)
        events += v.drain_events()
        if ItemReached(2) in events:
            break
    assert ItemReached(2) in events
    assert not [e for e in events if isinstance(e, StatusText)]


def test_disarmed_vehicle_does_not_move_and_cannot_disarm_in_air() -> None:
    v = SimVehicle(CFG)
    v.set_mission((_takeoff(0, 10.0), _wp(1, 50.0, 0.0, 10.0)))
    assert v.start_mission()
    _fly(v, 5.0)
    assert v.position.alt_m == 0.0 and v.mission_state is MissionState.ACTIVE
    assert v.arm()
    _fly(v, 20.0)
    assert v.position.alt_m > 5.0
    assert not v.disarm()
    assert v.disarm(force=True)


def test_takeoff_command_then_hold() -> None:
    v = SimVehicle(CFG)
    assert not v.takeoff(8.0)  # not armed
    assert v.arm() and v.takeoff(8.0)
    _fly(v, 30.0)
    assert v.mode is FlightMode.HOLD and abs(v.position.alt_m - 8.0) < 0.6


@pytest.mark.parametrize("seq", [1, 2])
def test_set_current_jumps(seq: int) -> None:
    v = _started([_takeoff(0, 10.0), _wp(1, 50.0, 0.0, 10.0), _wp(2, -50.0, 0.0, 10.0)])
    assert v.set_current(seq) and v.current_seq == seq
    assert not v.set_current(3)
