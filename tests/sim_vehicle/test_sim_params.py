"""The simulated vehicle's parameters: its speed and acceleration limits under PX4's or ArduPilot's
names, read by name, by index and as a list; and read by the library's client over 127.0.0.1."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.client import MissionClient
from sim_vehicle.autopilot import SimAutopilot
from sim_vehicle.cli import build_config
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from sim_vehicle.mission_server import Peer

GCS = Peer(255, 190)


def _ask(ap: SimAutopilot, msg: mav2.MAVLink_message) -> list[tuple[str, float, int, int]]:
    out = ap.receive(msg, peer=GCS, now_s=0.0)
    return [(m.param_id, m.param_value, m.param_count, m.param_index) for m in out]


def test_px4_names_by_name_index_and_list() -> None:
    ap = SimAutopilot(VehicleConfig(max_speed_m_s=12.0, max_accel_m_s2=2.5), now_s=0.0)
    read = mav2.MAVLink_param_request_read_message
    assert _ask(ap, read(1, 1, b"MPC_XY_VEL_MAX", -1)) == [("MPC_XY_VEL_MAX", 12.0, 6, 0)]
    assert _ask(ap, read(1, 1, b"MPC_ACC_HOR", -1)) == [("MPC_ACC_HOR", 2.5, 6, 2)]
    assert _ask(ap, read(1, 1, b"", 2)) == [("MPC_ACC_HOR", 2.5, 6, 2)]  # by index
    assert _ask(ap, read(1, 1, b"WPNAV_SPEED", -1)) == []  # not a PX4 name: no answer
    assert _ask(ap, read(1, 1, b"", 99)) == []
    listed = _ask(ap, mav2.MAVLink_param_request_list_message(1, 1))
    assert [p[0] for p in listed] == [
        "MPC_XY_VEL_MAX",
        "MPC_XY_CRUISE",
        "MPC_ACC_HOR",
        "MPC_Z_VEL_MAX_UP",
        "MPC_Z_VEL_MAX_DN",
        "GF_MAX_VER_DIST",
    ]
    assert [p[3] for p in listed] == list(range(6))


def test_ardupilot_names_in_centimetres() -> None:
    ap = SimAutopilot(VehicleConfig(param_names="ardupilot", max_speed_m_s=12.0), now_s=0.0)
    read = mav2.MAVLink_param_request_read_message
    assert _ask(ap, read(1, 1, b"WPNAV_SPEED", -1)) == [("WPNAV_SPEED", 1200.0, 4, 0)]
    assert _ask(ap, read(1, 1, b"WPNAV_ACCEL", -1)) == [("WPNAV_ACCEL", 300.0, 4, 1)]
    assert _ask(ap, read(1, 1, b"MPC_XY_VEL_MAX", -1)) == []


def test_the_default_max_speed_is_what_plans_command() -> None:
    from gcqap_mission.model.scenario import Scenario

    assert VehicleConfig().max_speed_m_s == Scenario().v_max_m_s


def test_param_names_flag_is_checked() -> None:
    args = dict(
        home=None,
        speedup=1.0,
        max_speed=15.0,
        cruise_speed=5.0,
        loss=0.0,
        duplicate=0.0,
        reorder=0.0,
        delay=0.0,
        delay_s=0.1,
        seed=None,
        signing_key=None,
        allow_unsigned="HEARTBEAT",
        max_items=10,
    )
    assert build_config(**args, param_names="ardupilot").param_names == "ardupilot"  # type: ignore[arg-type]
    with pytest.raises(ConfigError) as err:
        build_config(**args, param_names="betaflight")  # type: ignore[arg-type]
    assert err.value.field == "--param-names"


@pytest.mark.integration
async def test_the_client_reads_each_vehicles_limits_over_udp() -> None:
    configs = [
        VehicleConfig(sysid=1, max_speed_m_s=12.0),
        VehicleConfig(sysid=2, param_names="ardupilot", max_accel_m_s2=2.5),
    ]
    async with SimFleet(configs) as fleet:
        got = []
        for v in fleet.vehicles:
            async with await MissionClient.connect(v.pymavlink_url, target_system=v.sysid) as c:
                got.append(await c.read_limits())
    px4, ardupilot = got
    assert (px4.autopilot, px4.max_speed_m_s, px4.max_accel_m_s2, px4.max_alt_m) == (
        "px4",
        12.0,
        3.0,
        None,
    )
    assert (ardupilot.autopilot, ardupilot.max_speed_m_s, ardupilot.max_accel_m_s2) == (
        "ardupilot",
        15.0,
        2.5,
    )
    assert ardupilot.source("max_speed_m_s") == "WPNAV_SPEED 1500"


def test_sim_command_line_shows_and_checks_the_param_names(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from gcqap_mission.cli.app import run

    assert run(["sim", "--param-names", "betaflight"]) == 2
    assert "--param-names" in capsys.readouterr().err
    assert run(["sim", "--help"]) == 0
    assert "px4|ardupilot" in capsys.readouterr().out
