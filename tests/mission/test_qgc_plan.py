"""QGroundControl .plan export/import: exact round trips, MAVSDK reads our files, bad files."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings

from gcqap_mission.errors import FormatError
from gcqap_mission.mission.convert import UavMission, trajectory_to_mission
from gcqap_mission.mission.items import MavCmd
from gcqap_mission.mission.qgc_plan import (
    dumps_qgc_plan,
    loads_qgc_plan,
    qgc_plan_dict,
    read_qgc_plan,
    write_qgc_plan,
)
from gcqap_mission.model.scenario import MissionParams, Scenario
from tests.support.conversion_cases import fence_lists, mission_items_lists, rally_lists


def _example(end_action: str = "rtl") -> UavMission:
    sc = Scenario(mission=MissionParams(end_action=end_action))
    pos = np.array([[150.0, 50.0], [150.0, 50.0], [400.0, 50.0], [400.0, 300.0], [700.0, 300.0]])
    return trajectory_to_mission(pos, scenario=sc, uav=0)


@settings(max_examples=150, deadline=None)
@given(mission=mission_items_lists(), fence=fence_lists(), rally=rally_lists())
def test_plan_round_trip_is_exact(mission, fence, rally) -> None:
    m = UavMission(
        uav=0,
        mission=mission,
        fence=fence,
        rally=rally,
        home_lat_e7=473977420,
        home_lon_e7=85455940,
        home_amsl_m=488.0,
        speed_m_s=12.5,
        slot_s=20.0,
    )
    back = loads_qgc_plan(dumps_qgc_plan(m))
    assert back.mission == mission
    assert back.fence == fence
    assert back.rally == rally
    assert (back.home_lat_deg, back.home_lon_deg, back.home_amsl_m) == (47.397742, 8.545594, 488.0)
    assert back.cruise_speed_m_s == 12.5


def test_plan_has_the_qgc_fields(tmp_path: Path) -> None:
    m = _example()
    path = tmp_path / "uav0.plan"
    write_qgc_plan(path, m)
    data = json.loads(path.read_text())
    assert data["fileType"] == "Plan" and data["version"] == 1 and data["groundStation"]
    mission = data["mission"]
    assert mission["version"] == 2 and mission["globalPlanAltitudeMode"] == 1
    assert mission["plannedHomePosition"] == [m.home_lat_e7 / 1e7, m.home_lon_e7 / 1e7, 488.0]
    assert mission["cruiseSpeed"] == m.speed_m_s == mission["hoverSpeed"]
    first = mission["items"][0]
    assert set(first) == {
        "type",
        "autoContinue",
        "command",
        "doJumpId",
        "frame",
        "params",
        "Altitude",
        "AltitudeMode",
        "AMSLAltAboveTerrain",
    }
    assert [it["doJumpId"] for it in mission["items"]] == list(range(1, len(m.mission) + 1))
    assert first["params"][3] is None  # yaw NaN -> null
    assert first["params"][4:] == [m.mission[0].x / 1e7, m.mission[0].y / 1e7, 100.0]
    fence = data["geoFence"]
    assert fence["version"] == 2 and fence["circles"] == []
    assert fence["polygons"][0]["inclusion"] is True and fence["polygons"][0]["version"] == 1
    assert len(fence["polygons"][0]["polygon"]) == 4
    assert data["rallyPoints"]["version"] == 2 and len(data["rallyPoints"]["points"]) == 3
    back = read_qgc_plan(path)
    assert (back.mission, back.fence, back.rally) == (m.mission, m.fence, m.rally)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.update(fileType="Mission"), "fileType"),
        (lambda d: d.update(version=2), "version"),
        (lambda d: d["mission"].pop("items"), "items"),
        (lambda d: d["mission"]["items"][1].update(params=[1, 2]), "params"),
        (lambda d: d["mission"]["items"][1].update(type="ComplexItem"), "ComplexItem"),
        (lambda d: d["mission"]["items"][1].update(command="22"), "command"),
        (lambda d: d["mission"]["items"][1].update(doJumpId=7), "doJumpId"),
        (lambda d: d["mission"]["items"][0]["params"].__setitem__(4, 123.0), "latitude"),
        (lambda d: d["geoFence"]["polygons"][0].update(polygon=[[1, 2]]), "3 vertices"),
        (lambda d: d["rallyPoints"].update(points=[[1, 2]]), "rallyPoints"),
    ],
)
def test_bad_plan_files_raise_format_error(mutate, message: str) -> None:
    data = qgc_plan_dict(_example())
    mutate(data)
    with pytest.raises(FormatError, match=message):
        loads_qgc_plan(json.dumps(data))


def test_unreadable_plan_files_raise_format_error(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="invalid JSON"):
        loads_qgc_plan("{not json")
    with pytest.raises(FormatError, match="cannot read"):
        read_qgc_plan(tmp_path / "missing.plan")
    with pytest.raises(FormatError, match="infinite"):
        m = _example()
        dumps_qgc_plan(UavMission(uav=0, mission=(m.mission[0].replace(param1=float("inf")),)))


# ----------------------------------------------------------------- MAVSDK as an independent reader
@pytest.fixture(scope="module")
def mavsdk_mission_raw():
    """A MAVSDK MissionRaw plugin on a System discovered from one fed HEARTBEAT (no vehicle)."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw
    from pymavlink.dialects.v20 import common as mav2

    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection("raw://")

    class _Sink:
        def write(self, data: bytes) -> None:
            pass

    link = mav2.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    heartbeat = link.heartbeat_encode(
        mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_PX4, 0, 0, mav2.MAV_STATE_STANDBY
    ).pack(link)
    deadline = time.monotonic() + 5.0
    while not sdk.get_systems() and time.monotonic() < deadline:
        sdk.pass_received_raw_bytes(heartbeat)
        time.sleep(0.02)
    systems = sdk.get_systems()
    assert systems, "MAVSDK did not discover the fed heartbeat"
    plugin = MissionRaw(systems[0])
    yield plugin
    sdk.destroy()


def _as_tuple(it) -> tuple:
    import math

    def f(v: float) -> object:
        return "nan" if math.isnan(v) else v

    return (
        it.seq,
        it.frame,
        it.command,
        it.current,
        it.autocontinue,
        f(it.param1),
        f(it.param2),
        f(it.param3),
        f(it.param4),
        it.x,
        it.y,
        f(it.z),
        it.mission_type,
    )


@pytest.mark.parametrize("end_action", ["rtl", "land"])
def test_mavsdk_imports_our_plan_to_the_same_items(
    mavsdk_mission_raw, tmp_path: Path, end_action: str
) -> None:
    m = _example(end_action)
    path = tmp_path / "uav0.plan"
    write_qgc_plan(path, m)
    data = mavsdk_mission_raw.import_qgroundcontrol_mission(str(path))
    assert [_as_tuple(i) for i in data.mission_items] == [_as_tuple(i) for i in m.mission]
    assert [_as_tuple(i) for i in data.geofence_items] == [_as_tuple(i) for i in m.fence]
    assert [_as_tuple(i) for i in data.rally_items] == [_as_tuple(i) for i in m.rally]


@settings(max_examples=40, deadline=None)
@given(fence=fence_lists(), rally=rally_lists())
def test_mavsdk_reads_random_fences_and_rally_points_like_we_do(
    mavsdk_mission_raw, fence, rally
) -> None:
    m = _example()
    m = UavMission(uav=0, mission=m.mission, fence=fence, rally=rally, speed_m_s=15.0)
    data = mavsdk_mission_raw.import_qgroundcontrol_mission_from_string(dumps_qgc_plan(m))
    assert [_as_tuple(i) for i in data.geofence_items] == [_as_tuple(i) for i in fence]
    assert [_as_tuple(i) for i in data.rally_items] == [_as_tuple(i) for i in rally]


def test_mavsdk_reads_the_exclusion_fences_of_a_real_place(mavsdk_mission_raw) -> None:
    place = json.loads((Path(__file__).parents[1] / "fixtures" / "place.json").read_text())
    sc = Scenario.model_validate(place)
    m = trajectory_to_mission(np.array([[240.0, 150.0], [250.0, 250.0]]), scenario=sc, uav=0)
    data = mavsdk_mission_raw.import_qgroundcontrol_mission_from_string(dumps_qgc_plan(m))
    assert [_as_tuple(i) for i in data.geofence_items] == [_as_tuple(i) for i in m.fence]
    commands = [i.command for i in data.geofence_items]
    assert commands.count(int(MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)) == 4 + 3
