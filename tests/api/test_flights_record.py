"""The flight record against the flight answers: what the record stores is what the response
models read back, and an aborted start stores only the steps it reached."""

from __future__ import annotations

import datetime as dt
from typing import get_args

from api.db.fleet import FlightRecord
from api.schemas.flights import CommandIn, FlightOut
from api.services.flights import COMMANDS
from api.services.flights.record import (
    AssignedVehicle,
    CommandOutcome,
    CommandRecord,
    FlightDoc,
    LagRow,
    ReachedItem,
    ReplanRecord,
    SegmentReport,
    SetCurrentRecord,
    StartReadiness,
    StartRecord,
    SwapRecord,
    SwapVehicleRecord,
    UploadSummary,
    VehicleReport,
)

T = "2026-01-02T03:04:05.123456Z"


def _vehicle(vehicle_id: str, uav: int) -> VehicleReport:
    return VehicleReport(
        vehicle_id=vehicle_id,
        uav=uav,
        state="flying",
        current_item=3,
        items=9,
        slot=4,
        slots=12,
        reached=[ReachedItem(seq=2, time=T)],
        schedule_lag=[
            LagRow(seq=2, plan_id="p1", version=1, planned_s=0.0, reached_s=0.5, lag_s=0.5),
            LagRow(seq=4, plan_id="p2", version=2, planned_s=40.0, reached_s=None, lag_s=None),
        ],
        max_lag_s=0.5,
        mean_lag_s=0.5,
        track_points=120,
        t0_s=17.25,
        plan_id="p2",
        version=2,
        segments=[
            SegmentReport(plan_id="p1", version=1, start_slot=0, item=None, since_s=None),
            SegmentReport(plan_id="p2", version=2, start_slot=3, item=4, since_s=52.5),
        ],
    )


def _doc() -> FlightDoc:
    start = StartRecord(
        arm={"a": "accepted", "b": "accepted"},
        readiness=[
            StartReadiness(vehicle_id="a", warnings=[], limits=None),
            StartReadiness(vehicle_id="b", warnings=["speed not reported"], limits=None),
        ],
        mission_start={"a": "accepted", "b": "accepted"},
        send_spread_s=0.001,
        start_spread_s=0.002,
        started=T,
    )
    done = SwapVehicleRecord(
        swap_id="s1",
        vehicle_id="a",
        uav=0,
        status="done",
        accepted=True,
        slot=3,
        item=4,
        upload=UploadSummary(
            accepted=True, plan_id=7, duration_s=0.2, transfer_s=0.1, retries=0, attempts=1
        ),
        set_current=SetCurrentRecord(item=4, slot=3, accepted=True, result="accepted", reported=4),
        time=T,
    )
    failed = SwapVehicleRecord(
        swap_id="s1",
        vehicle_id="b",
        uav=1,
        status="failed",
        error={"error": "MissionTimeout", "message": "no MISSION_ACK"},
    )
    return FlightDoc(
        assignments=[
            AssignedVehicle(uav=0, vehicle_id="a"),
            AssignedVehicle(uav=1, vehicle_id="b"),
        ],
        start=start,
        commands=[
            CommandRecord(
                time=T,
                command="pause",
                results=[
                    CommandOutcome(
                        vehicle_id="a", command="pause", accepted=True, result="accepted"
                    )
                ],
            )
        ],
        vehicles=[_vehicle("a", 0), _vehicle("b", 1)],
        replan_every_slots=3,
        current_plan_id="p2",
        current_version=2,
        swaps=[
            SwapRecord(
                id="s1",
                plan_id="p2",
                version=2,
                start_slot=3,
                by="periodic re-plan",
                requested=T,
                finished=T,
                status="partial",
                vehicles=[done, failed],
            )
        ],
        replans=[
            ReplanRecord(slot=3, parent_id="p1", plan_id="p2", requested=T, status="swap partial"),
            ReplanRecord(slot=6, parent_id="p2", requested=T),  # still planning
        ],
        result={"flown": {"network": 0.1}},
    )


def test_the_stored_record_is_what_the_answer_reads() -> None:
    doc = _doc()
    stored = doc.model_dump()
    job = FlightRecord(
        id="f1",
        plan_id="p1",
        created=dt.datetime(2026, 1, 2, tzinfo=dt.UTC),
        finished=None,
        status="flying",
        submitted_by="operator",
        doc=stored,
    )
    out = FlightOut.from_domain(job)
    assert out.current_plan_id == "p2" and out.current_version == 2
    assert out.start == stored["start"]
    assert [v.model_dump() for v in out.vehicles] == stored["vehicles"]
    assert out.commands == stored["commands"]
    swap = out.swaps[0]
    assert (swap.status, [v.status for v in swap.vehicles]) == ("partial", ["done", "failed"])
    assert swap.vehicles[0].set_current is not None and swap.vehicles[0].set_current.reported == 4
    assert swap.vehicles[0].upload == stored["swaps"][0]["vehicles"][0]["upload"]
    assert swap.vehicles[1].error == {"error": "MissionTimeout", "message": "no MISSION_ACK"}
    assert [(r.status, r.plan_id, r.finished) for r in out.replans] == [
        ("swap partial", "p2", None),
        ("planning", None, None),
    ]
    assert out.result == {"flown": {"network": 0.1}}


def test_an_aborted_start_stores_only_the_steps_it_reached() -> None:
    aborted = StartRecord(arm={"a": "denied"}, readiness=[]).model_dump()
    assert aborted == {"arm": {"a": "denied"}, "readiness": []}
    started = _doc().start.model_dump()
    assert set(started) == {
        "arm",
        "readiness",
        "mission_start",
        "send_spread_s",
        "start_spread_s",
        "started",
    }
    assert started["readiness"][1] == {
        "vehicle_id": "b",
        "warnings": ["speed not reported"],
        "limits": None,
    }


def test_the_commands_are_the_request_models() -> None:
    assert set(get_args(CommandIn.model_fields["command"].annotation)) == COMMANDS
