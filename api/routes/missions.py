"""A done plan's MAVLink missions and ground-station files."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import Response

from api.core.auth import ViewerKey
from api.db.plans import PlanStore
from api.deps import StoreDep
from api.routes import AUTH_RESPONSES, CONFLICT, NOT_FOUND
from api.schemas.missions import (
    MissionsOut,
    UavMissionOut,
)
from api.services.errors import PlanNotReady
from gcqap_mission.errors import ConfigError
from gcqap_mission.mission.convert import UavMission, plan_to_missions
from gcqap_mission.mission.geojson import dumps_geojson, place_features
from gcqap_mission.mission.qgc_plan import dumps_qgc_plan
from gcqap_mission.mission.wpl import dumps_wpl
from gcqap_mission.planner import Plan

router = APIRouter(prefix="/plans", tags=["missions"], responses={**AUTH_RESPONSES, **NOT_FOUND})


def load_plan(store: PlanStore, plan_id: str) -> Plan:
    """A done plan from the store (else PlanNotReady)."""
    text = store.plan_json(plan_id)
    if text is None:
        raise PlanNotReady(plan_id, store.get_plan(plan_id).status)
    return Plan.from_json(text)


def load_missions(store: PlanStore, plan_id: str) -> tuple[UavMission, ...]:
    """Convert a stored plan to its missions; each passes the validator (else LimitViolation)."""
    return plan_to_missions(load_plan(store, plan_id))


@router.get("/{plan_id}/missions", responses=CONFLICT)
def get_missions(plan_id: str, _key: ViewerKey, store: StoreDep) -> MissionsOut:
    """Mission, fence and rally items per UAV, checked against the flight limits."""
    missions = load_missions(store, plan_id)
    return MissionsOut(
        plan_id=plan_id, validated=True, uavs=[UavMissionOut.from_domain(m) for m in missions]
    )


class ExportFormat(StrEnum):
    qgc_plan = "qgc-plan"
    wpl = "wpl"
    geojson = "geojson"


_MEDIA = {
    ExportFormat.qgc_plan: ("application/json", "plan"),
    ExportFormat.wpl: ("text/plain", "waypoints"),
    ExportFormat.geojson: ("application/geo+json", "geojson"),
}


@router.get(
    "/{plan_id}/export",
    responses={
        **CONFLICT,
        200: {"content": {"application/json": {}, "text/plain": {}, "application/geo+json": {}}},
    },
)
def export_plan(
    plan_id: str,
    _key: ViewerKey,
    store: StoreDep,
    fmt: Annotated[ExportFormat, Query(alias="format")],
    uav: Annotated[int | None, Query(ge=0)] = None,
) -> Response:
    """One UAV's mission as QGroundControl .plan or QGC WPL 110 (``uav`` required), or the GeoJSON
    of the place (area, no-fly zones, users) and every UAV (or ``uav``), exactly what
    ``gcqap-mission export`` writes (PX4 convention)."""
    p = load_plan(store, plan_id)
    missions = plan_to_missions(p)
    if uav is not None:
        chosen = [m for m in missions if m.uav == uav]
        if not chosen:
            have = ", ".join(str(m.uav) for m in missions)
            raise ConfigError(f"the plan has no UAV {uav} (it has {have})", field="uav")
        missions = tuple(chosen)
    elif fmt is not ExportFormat.geojson:
        raise ConfigError(f"{fmt.value} holds one UAV per file: give uav", field="uav")
    if fmt is ExportFormat.geojson:
        place = place_features(p.scenario, user_xy_m=p.user_xy_m, is_priority=p.is_priority)
        body = dumps_geojson(missions, properties={"scheme": p.scheme, "seed": p.seed}, place=place)
    elif fmt is ExportFormat.qgc_plan:
        body = dumps_qgc_plan(missions[0])
    else:
        body = dumps_wpl(missions[0].mission)
    media, suffix = _MEDIA[fmt]
    name = f"{plan_id}{'' if uav is None else f'_uav{uav}'}.{suffix}"
    return Response(
        body, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"'}
    )
