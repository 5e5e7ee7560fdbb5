"""Converted missions flown by the simulated multicopter (sim_vehicle, sans-IO, accelerating at
3 m/s^2): with the acceleration in the timing model every slot's position is held during its slot.
Also the validator accepts every accelerated conversion it produces."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcqap_mission.errors import LimitViolation
from gcqap_mission.mission.convert import trajectory_to_mission
from gcqap_mission.mission.geo import geodetic_to_local
from gcqap_mission.mission.limits import FlightLimits, check_mission
from gcqap_mission.model.scenario import Scenario
from tests.support.conversion_cases import Case, cases

sim = pytest.importorskip("sim_vehicle.vehicle")
sim_config = pytest.importorskip("sim_vehicle.config")

ACCEL_M_S2 = 3.0  # the simulated vehicle's default, PX4's MPC_ACC_HOR


def _fly(mission, scenario: Scenario, *, duration_s: float):
    home = mission.mission[0]
    vehicle = sim.SimVehicle(
        sim_config.VehicleConfig(
            home_lat_deg=home.x / 1e7,
            home_lon_deg=home.y / 1e7,
            home_alt_m=scenario.origin.alt_m,
            max_speed_m_s=scenario.v_max_m_s,
            max_accel_m_s2=ACCEL_M_S2,
        )
    )
    vehicle.set_mission(mission.mission)
    vehicle.set_fence(mission.fence)
    assert vehicle.arm() and vehicle.start_mission()
    dt_s = 0.05
    for _ in range(int(duration_s / dt_s)):
        vehicle.step(dt_s)
    log = vehicle.flight_log
    t = np.array([e.t_s for e in log])
    x, y = geodetic_to_local(
        np.array([e.lat_deg for e in log]),
        np.array([e.lon_deg for e in log]),
        origin=scenario.origin,
    )
    return t, x, y, np.array([e.seq for e in log]), vehicle


def _slot_hold_fractions(positions_m, slot_s, t, x, y, first_seq, seq, radius_m):
    # the schedule starts when the first waypoint is reached (its hold starts)
    d0 = np.hypot(x - positions_m[0, 0], y - positions_m[0, 1])
    start = t[np.flatnonzero((seq == first_seq) & (d0 <= radius_m))[0]]
    fractions = []
    for k, p in enumerate(positions_m):
        window = (t >= start + k * slot_s) & (t < start + (k + 1) * slot_s)
        near = np.hypot(x[window] - p[0], y[window] - p[1]) <= radius_m
        fractions.append(float(near.mean()))
    return np.array(fractions)


def test_accelerating_vehicle_holds_every_slot_position_when_the_model_knows_it() -> None:
    sc = Scenario()
    pos = np.array(
        [
            [150, 50],
            [150, 50],
            [350, 50],
            [350, 50],
            [350, 250],
            [350, 250],
            [550, 250],
            [550, 400],
        ],
        dtype=float,
    )
    radius = sc.mission.acceptance_radius_m
    timed = trajectory_to_mission(pos, scenario=sc, uav=0, max_accel_m_s2=ACCEL_M_S2)
    t, x, y, seq, vehicle = _fly(timed, sc, duration_s=450.0)
    assert vehicle.complete
    speeds = np.hypot(np.diff(x), np.diff(y)) / np.diff(t)
    assert speeds.max() <= sc.v_max_m_s * 1.01  # the sim's flat earth vs WGS84: < 1 %
    frac = _slot_hold_fractions(pos, sc.slot_s, t, x, y, timed.waypoints[0].seq, seq, radius)
    moved = np.r_[False, np.any(np.diff(pos, axis=0) != 0, axis=1)]
    # a stay slot is held throughout; a move slot from arrival on (200 m: 18.3 s of 20)
    assert np.all(frac[~moved] >= 0.99), frac
    assert np.all(frac[moved] >= (20.0 - (200 / 15 + 15 / 3)) / 20.0 - 0.03), frac
    # the constant-speed model ignores ~5 s of acceleration per move: slots drift and are missed
    naive = trajectory_to_mission(pos, scenario=sc, uav=0)
    t, x, y, seq, _ = _fly(naive, sc, duration_s=450.0)
    frac_naive = _slot_hold_fractions(pos, sc.slot_s, t, x, y, naive.waypoints[0].seq, seq, radius)
    # measured: naive [1, 1, .18, 1, .005, 1, 0, 0], timed [1, 1, .18, 1, .18, 1, .18, .35]
    assert frac_naive.min() < 0.05 and frac.min() > 0.15


@settings(max_examples=80, deadline=None)
@given(case=cases(), accel=st.floats(0.3, 10.0))
def test_every_accelerated_conversion_passes_the_validator(case: Case, accel: float) -> None:
    try:
        m = trajectory_to_mission(
            case.positions_m, scenario=case.scenario, uav=case.uav, max_accel_m_s2=accel
        )
    except LimitViolation as exc:
        # only a move that no speed up to v_max flies within one slot at this acceleration
        assert exc.reason == "speed"
        legs = np.hypot(*np.diff(case.positions_m, axis=0).T)
        v, slot = case.scenario.v_max_m_s, case.scenario.slot_s
        need = np.where(legs >= v * v / accel, legs / v + v / accel, 2 * np.sqrt(legs / accel))
        assert need.max() > slot - 0.05
        return
    limits = FlightLimits.from_scenario(case.scenario, max_accel_m_s2=accel)
    assert check_mission(m.mission, limits=limits, origin=case.scenario.origin) == []
