"""A vehicle with a state file, killed and restarted by the fleet, comes back with its plans."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcqap_mission.errors import ConfigError
from gcqap_mission.mission.items import MissionItem, MissionType
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from sim_vehicle.store import VehicleState, load_state, save_state

pytestmark = pytest.mark.timeout(30)


def _plan(n: int) -> tuple[MissionItem, ...]:
    return tuple(MissionItem(seq=i, command=16, x=i, y=2 * i, z=float("nan")) for i in range(n))


async def test_killed_vehicle_restarts_on_its_port_with_its_plans(tmp_path: Path) -> None:
    cfg = VehicleConfig(state_path=tmp_path / "v.json")
    async with SimFleet([cfg]) as fleet:
        v = fleet.vehicles[0]
        plan_id = v.autopilot.mission.set_plan(MissionType.MISSION, _plan(4))
        port = v.port
        v2 = await fleet.restart(0, kill=True)
        assert v2 is fleet.vehicles[0] and v2 is not v and v2.port == port
        assert v2.plan(MissionType.MISSION) == _plan(4)
        assert v2.plan_id(MissionType.MISSION) == plan_id
        # The next plan gets a new id, not one handed out before the restart.
        assert v2.autopilot.mission.set_plan(MissionType.MISSION, _plan(2)) != plan_id


def test_state_file_round_trip_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "s.json"
    assert load_state(path) == VehicleState()
    state = VehicleState(plans={0: (7, _plan(3))}, next_plan_id=8, signing_streams={"1/255/190": 5})
    save_state(path, state)
    back = load_state(path)
    assert back.plans[0][0] == 7 and back.plans[0][1] == _plan(3)
    assert back.next_plan_id == 8 and back.signing_streams == {"1/255/190": 5}
    path.write_text("{not json")
    with pytest.raises(ConfigError, match="state_path"):
        load_state(path)
    with pytest.raises(ConfigError, match="state_path"):
        SimFleet(2, config=VehicleConfig(state_path=path))
