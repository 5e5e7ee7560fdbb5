"""Flights: readiness check and synchronised start, commands, state and flown-vs-planned;
switching plan versions in flight."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response, status

from api.core.auth import OperatorKey, ViewerKey, audit_context
from api.core.middleware import released_slot
from api.core.problems import ErrorOut
from api.deps import FlightsDep
from api.routes import AUTH_RESPONSES, CONFLICT, NOT_FOUND
from api.schemas.flights import CommandIn, CommandResultOut, FlightIn, FlightOut, SwapIn, SwapOut
from api.services.fleet import Assignment

router = APIRouter(prefix="/flights", tags=["flights"], responses=AUTH_RESPONSES)

NOT_READY: dict[int | str, dict[str, Any]] = {
    409: {
        "model": ErrorOut,
        "description": "a vehicle is not ready (`errors`: the reasons per vehicle); nothing "
        "was sent to any vehicle",
    }
}


@router.post("", status_code=status.HTTP_201_CREATED, responses={**NOT_FOUND, **NOT_READY})
async def start_flight(
    body: FlightIn, key: OperatorKey, flights: FlightsDep, http: Request, response: Response
) -> FlightOut:
    """Check every vehicle (link up, holds this plan's UAV in sync, disarmed, position known);
    all ready: arm them all, then start every mission back to back (``start.start_spread_s``:
    the spread of the acknowledged starts). Any not ready: 409, nothing sent. With
    ``replan_every_slots`` N the flight re-plans every N slots and switches to each new version
    (``replans`` and ``swaps`` in the flight record)."""
    async with released_slot(http.scope):  # the vehicles' answers are waits, not work
        job = await flights.start(
            body.plan_id,
            [Assignment(a.uav, a.vehicle_id) for a in body.assignments],
            submitted_by=key.name,
            replan_every_slots=body.replan_every_slots,
        )
    audit_context(http)["target"] = job.id
    response.headers["Location"] = f"/v1/flights/{job.id}"
    return FlightOut.from_domain(job)


@router.get("")
async def list_flights(
    _key: ViewerKey,
    flights: FlightsDep,
    plan_id: str | None = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> list[FlightOut]:
    """Flights, newest first (stored state; ``GET /v1/flights/{id}`` is live)."""
    jobs = await flights.stored(plan_id, limit)
    return [FlightOut.from_domain(j) for j in jobs]


@router.get("/{flight_id}", responses=NOT_FOUND)
async def get_flight(flight_id: str, _key: ViewerKey, flights: FlightsDep) -> FlightOut:
    """Each vehicle's state (current item, slot of the plan, reached items, schedule lag per
    waypoint) and flown against planned outage."""
    return FlightOut.from_domain(await flights.view(flight_id))


@router.post("/{flight_id}/commands", responses={**NOT_FOUND, **CONFLICT})
async def command_flight(
    flight_id: str, body: CommandIn, _key: OperatorKey, flights: FlightsDep, http: Request
) -> list[CommandResultOut]:
    """pause (hold), resume (the mission from its current item), rtl or land, for the whole
    flight or the listed vehicles; each acknowledged or reported failed per vehicle."""
    async with released_slot(http.scope):
        results = await flights.command(flight_id, body.command, body.vehicles)
    return [CommandResultOut.model_validate(r.model_dump()) for r in results]


@router.post("/{flight_id}/swap", responses={**NOT_FOUND, **CONFLICT})
async def swap_flight(
    flight_id: str, body: SwapIn, key: OperatorKey, flights: FlightsDep, http: Request
) -> SwapOut:
    """Switch the flight to another done version of its plan (``GET /v1/plans/{id}/versions``)
    now. Per vehicle, the new mission is uploaded whole (verified) with the item for the slot the
    vehicle is in flagged current, so that it flies its old mission until the new one is accepted
    and then goes on there (never from item 0), then DO_SET_MISSION_CURRENT sets the item of the
    slot it is in by then; each vehicle's outcome and acknowledgement is in the answer and in the
    flight record (``swaps``). A vehicle whose upload fails flies on its old mission. 404 unknown
    flight or plan; 409 flight not flying, plan not done, plan of another lineage, or a switch
    under way."""
    audit_context(http)["target"] = flight_id
    async with released_slot(http.scope):
        swapped = await flights.swap(flight_id, body.plan_id, by=key.name)
    return SwapOut.model_validate(swapped.model_dump())
