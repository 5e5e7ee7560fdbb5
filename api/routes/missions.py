"""A done plan's MAVLink missions, and their upload to vehicles."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from api.deps import SettingsDep, StoreDep
from api.schemas import (
    MissionsOut,
    UavMissionOut,
    UploadIn,
    UploadOut,
    VehicleIn,
    VehicleReportOut,
    client_options,
)
from api.store import PlanNotReady, PlanStore
from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.client import upload_fleet
from gcqap_mission.mission.convert import UavMission, plan_to_missions
from gcqap_mission.planner import Plan

router = APIRouter(prefix="/plans", tags=["missions"])


def load_missions(store: PlanStore, plan_id: str) -> tuple[UavMission, ...]:
    """Convert a stored plan to its missions; each passes the validator (else LimitViolation)."""
    text = store.plan_json(plan_id)
    if text is None:
        raise PlanNotReady(plan_id, store.get_plan(plan_id).status)
    return plan_to_missions(Plan.from_json(text))


@router.get("/{plan_id}/missions")
def get_missions(plan_id: str, store: StoreDep) -> MissionsOut:
    """Mission, fence and rally items per UAV, checked against the flight limits."""
    missions = load_missions(store, plan_id)
    return MissionsOut(
        plan_id=plan_id, validated=True, uavs=[UavMissionOut.from_domain(m) for m in missions]
    )


def _vehicles(body: UploadIn, default_urls: list[str]) -> list[VehicleIn]:
    if body.vehicles is not None:
        return body.vehicles
    if not default_urls:
        raise ConfigError(
            "no vehicles given and the service has no GCQAP_VEHICLE_URLS", field="vehicles"
        )
    return [VehicleIn(uav=i, url=u, system_id=i + 1) for i, u in enumerate(default_urls)]


@router.post("/{plan_id}/upload")
async def upload_plan(
    plan_id: str, body: UploadIn, store: StoreDep, settings: SettingsDep
) -> UploadOut:
    """Upload each listed UAV's mission (and fence, rally) to its vehicle, in parallel.

    Each vehicle's outcome is reported (and stored) separately: a vehicle that does not answer
    gets an error in its report (``status`` 504 / 502), the others are unaffected.
    """
    vehicles = _vehicles(body, settings.vehicle_urls)
    missions = {m.uav: m for m in await run_in_threadpool(load_missions, store, plan_id)}
    for i, v in enumerate(vehicles):
        if v.uav not in missions:
            raise ConfigError(
                f"the plan has no UAV {v.uav} (it has {', '.join(map(str, missions))})",
                field=f"vehicles.{i}.uav",
            )
    options = client_options(
        upload_timeout_s=settings.upload_timeout_s, signing_key=settings.signing_key
    )
    report = await upload_fleet(body.to_domain(missions, vehicles), options=options)
    out = UploadOut(
        plan_id=plan_id,
        accepted=report.accepted,
        duration_s=report.duration_s,
        vehicles=[VehicleReportOut.from_domain(v) for v in report.vehicles],
    )
    await run_in_threadpool(
        store.add_uploads, plan_id, [v.model_dump(mode="json") for v in out.vehicles]
    )
    return out


@router.get("/{plan_id}/uploads")
def list_uploads(plan_id: str, store: StoreDep) -> list[VehicleReportOut]:
    """Every stored per-vehicle upload report of a plan, oldest first."""
    return [VehicleReportOut.model_validate(r) for r in store.uploads(plan_id)]
