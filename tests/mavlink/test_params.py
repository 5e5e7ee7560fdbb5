"""The parameter protocol, sans-IO and through the codec; what a vehicle's limits say against what a
mission needs (check_needs' rule)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.codec import Codec
from gcqap_mission.mavlink.params import (
    LIMIT_PARAM_GROUPS,
    LIMIT_PARAM_NAMES,
    FlightNeeds,
    ParamRead,
    ParamRequestList,
    ParamRequestRead,
    ParamValue,
    VehicleLimits,
    check_needs,
    vehicle_limits,
)


def _value(name: str, value: float) -> ParamValue:
    return ParamValue(name=name, value=value, param_type=9, count=5, index=0)


def test_a_read_asks_again_what_is_unanswered_then_ends_with_what_came() -> None:
    sm = ParamRead(names=["A", "B", "A"], timeout_s=0.5, attempts=3)
    assert sm.start(0.0) == [ParamRequestRead(name="A"), ParamRequestRead(name="B")]
    assert sm.receive(_value("A", 1.5), 0.1) == [] and not sm.done
    assert sm.receive(_value("Z", 9.0), 0.2) == []  # not asked: ignored
    assert sm.poll(0.4) == []  # not yet due
    assert sm.poll(0.5) == [ParamRequestRead(name="B")] and sm.retries == 1
    assert sm.poll(1.0) == [ParamRequestRead(name="B")] and sm.retries == 2
    assert sm.poll(1.5) == [] and sm.done  # three sends: B is not on this vehicle
    assert sm.values == {"A": 1.5} and sm.missing == ("B",)


def test_a_read_ends_once_one_group_answered() -> None:
    sm = ParamRead(names=LIMIT_PARAM_NAMES, enough=LIMIT_PARAM_GROUPS)
    assert {e.name for e in sm.start(0.0)} == set(LIMIT_PARAM_NAMES)
    sm.receive(_value("WPNAV_SPEED", 1200.0), 0.01)
    assert not sm.done
    sm.receive(_value("WPNAV_ACCEL", 250.0), 0.02)
    assert sm.done and sm.wakeup_s == float("inf")


@pytest.mark.parametrize("names", [["X" * 17], [""], ["MPC_XY_VEL_MAX", "é"]])
def test_a_bad_parameter_id_is_a_config_error(names: list[str]) -> None:
    with pytest.raises(ConfigError) as err:
        ParamRead(names=names)
    assert err.value.field == "names"


def test_codec_round_trip_against_pymavlink() -> None:
    gcs = Codec()
    frame = gcs.encode(ParamRequestRead(name="MPC_XY_VEL_MAX"), target_system=1, target_component=1)
    msg = mav2.MAVLink(None).parse_buffer(frame)[0]
    assert msg.get_type() == "PARAM_REQUEST_READ"
    assert (msg.param_id, msg.param_index, msg.target_system) == ("MPC_XY_VEL_MAX", -1, 1)
    frame = gcs.encode(ParamRequestList(), target_system=1, target_component=1)
    assert mav2.MAVLink(None).parse_buffer(frame)[0].get_type() == "PARAM_REQUEST_LIST"
    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    raw = mav2.MAVLink_param_value_message(b"WPNAV_SPEED", 1250.0, 9, 4, 2).pack(mav)
    (got,) = gcs.decode(bytes(raw))
    assert got.event == ParamValue(name="WPNAV_SPEED", value=1250.0, param_type=9, count=4, index=2)


def test_limits_in_si_units_from_either_autopilot() -> None:
    px4 = vehicle_limits({"MPC_XY_VEL_MAX": 12.0, "MPC_ACC_HOR": 3.0, "GF_MAX_VER_DIST": 0.0})
    assert (px4.autopilot, px4.max_speed_m_s, px4.max_accel_m_s2, px4.max_alt_m) == (
        "px4",
        12.0,
        3.0,
        None,
    )
    assert px4.source("max_speed_m_s") == "MPC_XY_VEL_MAX 12"
    ardu = vehicle_limits({"WPNAV_SPEED": 1000.0, "WPNAV_ACCEL": 250.0})
    assert (ardu.autopilot, ardu.max_speed_m_s, ardu.max_accel_m_s2) == ("ardupilot", 10.0, 2.5)
    assert vehicle_limits({}) == VehicleLimits()
    # a non-finite or zero speed is not a limit
    assert vehicle_limits({"MPC_XY_VEL_MAX": float("nan")}).max_speed_m_s is None
    assert vehicle_limits({"MPC_XY_VEL_MAX": 0.0}).max_speed_m_s is None
    assert vehicle_limits({"GF_MAX_VER_DIST": 80.0}).max_alt_m == 80.0


NEEDS = FlightNeeds(speed_m_s=15.0, accel_m_s2=3.0, altitude_m=100.0)
FULL = vehicle_limits({"MPC_XY_VEL_MAX": 15.0, "MPC_ACC_HOR": 3.0, "GF_MAX_VER_DIST": 120.0})


def test_a_vehicle_that_can_fly_the_mission_passes_clean() -> None:
    assert check_needs(NEEDS, FULL).refusals == () == check_needs(NEEDS, FULL).warnings
    # float32 rounding of the commanded speed is no refusal
    assert (
        check_needs(FlightNeeds(speed_m_s=15.0004, accel_m_s2=3.0, altitude_m=100.0), FULL).refusals
        == ()
    )


@pytest.mark.parametrize(
    ("values", "needle"),
    [
        (
            {"MPC_XY_VEL_MAX": 12.0, "MPC_ACC_HOR": 3.0},
            "the plan commands 15 m/s, the vehicle flies at most 12 m/s (MPC_XY_VEL_MAX 12)",
        ),
        ({"WPNAV_SPEED": 1200.0, "WPNAV_ACCEL": 300.0}, "(WPNAV_SPEED 1200)"),
        (
            {"MPC_XY_VEL_MAX": 15.0, "MPC_ACC_HOR": 2.0},
            "assumes 3 m/s^2, the vehicle accelerates at most at 2 m/s^2 (MPC_ACC_HOR 2)",
        ),
        (
            {"MPC_XY_VEL_MAX": 15.0, "MPC_ACC_HOR": 3.0, "GF_MAX_VER_DIST": 80.0},
            "the vehicle's ceiling is 80 m (GF_MAX_VER_DIST 80)",
        ),
    ],
)
def test_a_limit_below_the_need_refuses(values: dict[str, float], needle: str) -> None:
    verdict = check_needs(NEEDS, vehicle_limits(values))
    assert len(verdict.refusals) == 1 and needle in verdict.refusals[0], verdict


def test_what_cannot_be_checked_is_a_warning() -> None:
    silent = check_needs(NEEDS, VehicleLimits())
    assert silent.refusals == ()
    assert "no MPC_XY_VEL_MAX or WPNAV_SPEED" in silent.warnings[0]
    assert "no MPC_ACC_HOR or WPNAV_ACCEL" in silent.warnings[1]
    instant = check_needs(FlightNeeds(speed_m_s=15.0, accel_m_s2=None, altitude_m=100.0), FULL)
    assert instant.refusals == ()
    (warning,) = instant.warnings
    assert "assumes speed changes at once" in warning and "5.0 s longer" in warning
