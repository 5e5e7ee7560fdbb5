"""Setting the current mission item: the sans-IO MissionSetCurrent on a fake clock, its frames
through the codec (checked against pymavlink), and MissionClient.set_current against a simulated
vehicle flying a mission."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import MissionRejected, MissionTimeout
from gcqap_mission.mavlink.client import ClientOptions, MissionClient
from gcqap_mission.mavlink.codec import Codec, MissionCurrentMsg
from gcqap_mission.mavlink.protocol import (
    CommandAck,
    Current,
    MissionSetCurrent,
    SetCurrent,
)
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionType
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from sim_vehicle.vehicle import MissionState

ACK = CommandAck(command=MavCmd.DO_SET_MISSION_CURRENT, result=0)


def test_acknowledged_then_reported() -> None:
    sm = MissionSetCurrent(seq=4, timeout_s=1.0)
    assert sm.start(0.0) == [SetCurrent(seq=4, confirmation=0)] and sm.wakeup_s == 1.0
    assert sm.receive(Current(seq=3, mission_id=9), 0.1) == [] and not sm.done  # before the ACK
    sm.receive(CommandAck(command=400, result=0), 0.2)  # another command's ACK
    sm.receive(CommandAck(command=MavCmd.DO_SET_MISSION_CURRENT, result=5), 0.2)  # in progress
    assert not sm.done
    sm.receive(ACK, 0.3)
    sm.receive(Current(seq=3, mission_id=9), 0.35)  # still the old item: not yet
    assert not sm.done
    sm.receive(Current(seq=5, mission_id=9), 0.4)  # flew on past it: set
    out = sm.outcome()
    assert (out.seq, out.mission_id, out.retries) == (5, 9, 0) and math.isclose(out.duration_s, 0.4)


def test_resent_with_confirmation_then_times_out() -> None:
    sm = MissionSetCurrent(seq=2, timeout_s=0.5, attempts=3)
    sm.start(0.0)
    assert sm.poll(0.4) == []
    assert sm.poll(0.5) == [SetCurrent(seq=2, confirmation=1)]
    assert sm.poll(1.0) == [SetCurrent(seq=2, confirmation=2)]
    assert sm.poll(1.5) == [] and sm.done and sm.retries == 2
    with pytest.raises(MissionTimeout, match="no COMMAND_ACK"):
        sm.outcome()
    acked = MissionSetCurrent(seq=2, timeout_s=0.5)
    acked.start(0.0)
    acked.receive(ACK, 0.1)
    acked.poll(0.59)
    assert not acked.done
    acked.poll(0.6)
    with pytest.raises(MissionTimeout, match="no MISSION_CURRENT"):
        acked.outcome()


def test_a_refusal_names_the_result() -> None:
    sm = MissionSetCurrent(seq=99)
    sm.start(0.0)
    sm.receive(CommandAck(command=MavCmd.DO_SET_MISSION_CURRENT, result=2), 0.1)
    with pytest.raises(MissionRejected) as err:
        sm.outcome()
    assert err.value.result == 2 and err.value.result_name == "MAV_RESULT_DENIED"


def test_frames_against_pymavlink() -> None:
    gcs, vehicle = Codec(), Codec(system_id=1, component_id=1)
    frame = gcs.encode(SetCurrent(seq=7, confirmation=2), target_system=1, target_component=1)
    (msg,) = mav2.MAVLink(None).parse_buffer(frame)
    assert msg.get_type() == "COMMAND_LONG" and msg.command == MavCmd.DO_SET_MISSION_CURRENT
    assert (msg.param1, msg.param2, msg.confirmation, msg.target_system) == (7.0, 0.0, 2, 1)
    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    current = MissionCurrentMsg(5, 12, 3, 1, 0xDEADBEEF, 7, 8).pack(mav)
    ack = mav2.MAVLink_command_ack_message(224, 2, 0, 0, 255, 190).pack(mav)
    got = [r.event for r in vehicle.decode(bytes(current)) + vehicle.decode(bytes(ack))]
    assert got == [
        Current(
            seq=5,
            total=12,
            mission_state=3,
            mission_mode=1,
            mission_id=0xDEADBEEF,
            fence_id=7,
            rally_points_id=8,
        ),
        CommandAck(command=224, result=2),
    ]
    plain = mav2.MAVLink_mission_current_message(4).pack(mav)  # no extensions: no plan id
    assert [r.event for r in vehicle.decode(bytes(plain))] == [Current(seq=4, mission_id=0)]


def _mission() -> tuple[MissionItem, ...]:
    items = [
        MissionItem(
            seq=0,
            command=MavCmd.NAV_TAKEOFF,
            frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
            param4=math.nan,
            z=20.0,
            current=1,
        ),
    ]
    for j in range(1, 6):
        items.append(
            MissionItem(
                seq=j,
                command=MavCmd.NAV_WAYPOINT,
                frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
                param1=30.0,
                param2=2.0,
                param4=math.nan,
                x=473_977_420 + 4000 * j,
                y=85_455_940,
                z=20.0,
            )
        )
    return tuple(items)


@pytest.mark.integration
@pytest.mark.timeout(60)
async def test_client_sets_the_item_of_a_vehicle_in_flight() -> None:
    async with SimFleet(1, config=VehicleConfig(speedup=20.0)) as fleet:
        v = fleet.vehicles[0]
        options = ClientOptions(timeout_s=0.3, item_timeout_s=0.05, heartbeat_period_s=0.2)
        async with await MissionClient.connect(v.pymavlink_url, options=options) as client:
            assert (await client.upload(_mission(), MissionType.MISSION)).accepted
            with pytest.raises(MissionRejected):  # no item 9
                await client.set_current(9)
            got = await client.set_current(3)  # on the ground: the mission starts there
            assert got.seq == 3 == v.current_seq and got.mission_id == v.plan_id(
                MissionType.MISSION
            )
            # in flight: it turns to item 4 at once
            vehicle = v.autopilot.vehicle  # arming is no part of the mission client
            assert vehicle.arm() and vehicle.start_mission()
            assert v.current_seq == 3 and v.mission_state is MissionState.ACTIVE
            got = await client.set_current(4)
            assert got.seq >= 4 and v.current_seq >= 4 and v.mission_state is MissionState.ACTIVE
