"""Registered vehicles (their links and state) and uploads of plans to them."""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Query, Request, Response, status

from api.core.auth import OperatorKey, ViewerKey, audit_context
from api.db.fleet import VehicleRecord
from api.deps import FleetDep, FlightsDep
from api.routes import AUTH_RESPONSES, CONFLICT, NOT_FOUND
from api.schemas.vehicles import UploadIn, UploadOut, VehicleIn, VehicleOut
from api.services.errors import Conflict
from api.services.fleet import Assignment

router = APIRouter(tags=["vehicles"], responses=AUTH_RESPONSES)


async def _out(fleet: FleetDep, v: VehicleRecord) -> VehicleOut:
    return VehicleOut.build(v, fleet.links.get(v.id), await fleet.in_sync(v))


@router.post("/vehicles", status_code=status.HTTP_201_CREATED, responses={**CONFLICT})
async def register_vehicle(
    body: VehicleIn, _key: OperatorKey, fleet: FleetDep, http: Request, response: Response
) -> VehicleOut:
    """Register a vehicle; the service opens its link at once and keeps it.

    The URL's host must be on ``GCQAP_VEHICLE_HOSTS`` (loopback only by default); wildcard
    (``udpin:0.0.0.0``), multicast and broadcast addresses are refused (422 naming ``url``);
    a name or URL + system id already registered is a 409."""
    v = await fleet.register(
        name=body.name, url=body.url, system_id=body.system_id, signing=body.signing
    )
    audit_context(http)["target"] = v.id
    response.headers["Location"] = f"/v1/vehicles/{v.id}"
    return await _out(fleet, v)


@router.get("/vehicles")
async def list_vehicles(_key: ViewerKey, fleet: FleetDep) -> list[VehicleOut]:
    """Every registered vehicle: link, telemetry, the plan it holds and ``in_sync``."""
    records = await fleet.vehicles()
    return list(await asyncio.gather(*(_out(fleet, v) for v in records)))


@router.get("/vehicles/{vehicle_id}", responses=NOT_FOUND)
async def get_vehicle(vehicle_id: str, _key: ViewerKey, fleet: FleetDep) -> VehicleOut:
    """One vehicle's link, telemetry, held plan and ``in_sync``."""
    return await _out(fleet, await fleet.vehicle(vehicle_id))


@router.delete(
    "/vehicles/{vehicle_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    responses={**NOT_FOUND, **CONFLICT},
)
async def remove_vehicle(vehicle_id: str, _key: OperatorKey, fleet: FleetDep) -> Response:
    """Forget a vehicle and close its link (409 while it is busy)."""
    await fleet.remove(vehicle_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post(
    "/plans/{plan_id}/uploads",
    status_code=status.HTTP_202_ACCEPTED,
    responses={**NOT_FOUND, **CONFLICT},
)
async def upload_plan(
    plan_id: str,
    body: UploadIn,
    key: OperatorKey,
    fleet: FleetDep,
    flights: FlightsDep,
    http: Request,
    response: Response,
) -> UploadOut:
    """Upload UAVs of a done plan to registered vehicles, as a job (202; follow it with
    ``GET /v1/uploads/{id}`` or the events). Each vehicle gets its mission, then fence, then
    rally points (``fence``/``rally`` false leave them); each plan counts only if read back
    equal, and a vehicle stops at its first plan not accepted. A vehicle not registered is a
    422 naming its ``assignments`` field (404 is for the plan of the path). A vehicle in a
    flight is refused (409): a plain upload would send it back to its first item; a new version
    reaches it through ``POST /v1/flights/{id}/swap``."""
    for i, a in enumerate(body.assignments):
        flight_id = flights.flying(a.vehicle_id)
        if flight_id is not None:
            raise Conflict(
                f"vehicle {a.vehicle_id} is in flight {flight_id}: switch plans in flight with "
                f"POST /v1/flights/{flight_id}/swap",
                field=f"assignments.{i}.vehicle_id",
            )
    job = await fleet.start_upload(
        plan_id,
        [Assignment(a.uav, a.vehicle_id) for a in body.assignments],
        fence=body.fence,
        rally=body.rally,
        submitted_by=key.name,
    )
    audit_context(http)["target"] = job.id
    response.headers["Location"] = f"/v1/uploads/{job.id}"
    return UploadOut.from_domain(job)


@router.get("/plans/{plan_id}/uploads", responses=NOT_FOUND)
async def list_plan_uploads(
    plan_id: str,
    _key: ViewerKey,
    fleet: FleetDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> list[UploadOut]:
    """A plan's upload jobs, newest first."""
    jobs = await fleet.uploads(plan_id, limit)  # 404 for an unknown plan
    return [UploadOut.from_domain(j) for j in jobs]


@router.get("/uploads/{upload_id}", responses=NOT_FOUND)
async def get_upload(upload_id: str, _key: ViewerKey, fleet: FleetDep) -> UploadOut:
    """An upload job: its status and every vehicle's progress and results."""
    return UploadOut.from_domain(await fleet.upload(upload_id))
