"""A vehicle with a state file, killed and restarted by the fleet, comes back with its plans."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import ConfigError
from gcqap_mission.mission.items import MissionItem, MissionType
from sim_vehicle import RawGcs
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


async def test_a_killed_vehicle_handles_no_datagram_still_in_its_fault_queues(
    tmp_path: Path,
) -> None:
    """A datagram held back by the delay fault when the vehicle is killed dies with it: the dead
    vehicle must not finish an upload with it and write that plan into the state file the
    restarted vehicle has already loaded (the next restart would come back with a plan neither
    the vehicle nor its operator ever saw accepted)."""
    delay_s = 0.3
    cfg = VehicleConfig(
        state_path=tmp_path / "v.json", delay=1.0, delay_s=delay_s, mission_item_timeout_s=5.0
    )
    item = mav2.MAVLink_mission_item_int_message(
        1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 20.0, MissionType.MISSION
    )
    loop = asyncio.get_running_loop()
    async with SimFleet([cfg]) as fleet:
        old = fleet.vehicles[0]
        with RawGcs(old.port) as gcs:
            gcs.send(mav2.MAVLink_mission_count_message(1, 1, 1, MissionType.MISSION))
            await loop.run_in_executor(
                None,
                lambda: gcs.expect(
                    "MISSION_REQUEST_INT", timeout_s=5.0, where=lambda m: m.seq == 0
                ),
            )
            gcs.send(item)  # held back delay_s by the vehicle's incoming faults...
            async with asyncio.timeout(5.0):
                while old.stats["rx_datagrams"] < 2:  # the item is in the vehicle's queue
                    await asyncio.sleep(0.001)
            new = await fleet.restart(0, kill=True)  # ...and the vehicle dies meanwhile
            # wait on the loop's own timer until past the moment the held datagram was due
            due = loop.create_future()
            loop.call_later(2 * delay_s, due.set_result, None)
            await due
        assert old.plan(MissionType.MISSION) == ()
        assert load_state(cfg.state_path).plans == {}
        assert new.plan(MissionType.MISSION) == ()
        again = await fleet.restart(0, kill=True)
        assert again.plan(MissionType.MISSION) == ()
