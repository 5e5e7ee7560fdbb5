"""Plan jobs: submit, list, status + progress + summary, cancel, re-run, the full plan JSON;
re-plans (new versions of a plan) and the versions of a lineage."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response, status

from api.core.auth import PlannerKey, ViewerKey, audit_context
from api.core.middleware import released_slot
from api.core.problems import ErrorOut
from api.db.plans import PlanRecord
from api.db.tables import PLAN_STATUSES, PlanStatus
from api.deps import FlightsDep, JobsDep, SettingsDep, StoreDep
from api.routes import AUTH_RESPONSES, CONFLICT, NOT_FOUND, Offset
from api.schemas.plans import PlanIn, PlanOut, ReplanIn, UsersIn, UsersOut
from api.services import plans
from api.services.errors import PlanNotReady
from gcqap_mission.errors import GcqapError

router = APIRouter(prefix="/plans", tags=["plans"], responses=AUTH_RESPONSES)


def _out(jobs: JobsDep, record: PlanRecord) -> PlanOut:
    return PlanOut.from_domain(record, jobs.progress(record.id))


async def _answer(
    record: PlanRecord, jobs: JobsDep, http: Request, response: Response, wait: bool
) -> PlanOut:
    audit_context(http)["target"] = record.id
    response.headers["Location"] = f"/v1/plans/{record.id}"
    if wait:
        try:
            async with released_slot(http.scope):  # waiting is not work: others may go first
                await jobs.wait(record.id)
        except GcqapError as exc:
            exc.plan_id = record.id  # type: ignore[attr-defined]  # named in the error body
            raise
        record = await plans.record(jobs, record.id)
        response.status_code = status.HTTP_200_OK
    return _out(jobs, record)


WAIT = Annotated[
    bool, Query(description="block until the job has finished (200): done, cancelled, interrupted")
]
SUBMIT_RESPONSES: dict[int | str, dict[str, object]] = {
    200: {"model": PlanOut, "description": "with `wait=true`: the finished job"},
    429: {
        "model": ErrorOut,
        "description": "too many queued jobs; see Retry-After",
        "headers": {"Retry-After": {"schema": {"type": "integer"}, "description": "seconds"}},
    },
}


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=PlanOut,
    responses=SUBMIT_RESPONSES,
)
async def submit_plan(
    body: PlanIn,
    key: PlannerKey,
    jobs: JobsDep,
    settings: SettingsDep,
    http: Request,
    response: Response,
    wait: WAIT = False,
) -> PlanOut:
    """Start planning; 202 with the job (queued), or with ``?wait=true`` the finished job (200).

    The scenario is the preset with ``scenario`` deep-merged onto it. A job over the service's
    limits is refused (422 naming the field); with too many queued jobs, 429 and Retry-After.
    A job that fails with ``wait`` answers like the error itself (422 naming the field); the
    failed job stays stored with its error.
    """
    record = await plans.submit(
        jobs, body.to_domain(), limits=settings.limits(), submitted_by=key.name
    )
    return await _answer(record, jobs, http, response, wait)


@router.get("")
def list_plans(
    _key: ViewerKey,
    jobs: JobsDep,
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Offset = 0,
    status: Annotated[
        PlanStatus | None, Query(description=f"one of {', '.join(PLAN_STATUSES)}")
    ] = None,
) -> list[PlanOut]:
    """Stored plan jobs, newest first."""
    return [_out(jobs, r) for r in store.list_plans(limit=limit, offset=offset, status=status)]


@router.get("/{plan_id}", responses=NOT_FOUND)
def get_plan(plan_id: str, _key: ViewerKey, jobs: JobsDep, store: StoreDep) -> PlanOut:
    """A job's status and progress, and its summary once done (outage per class, oracle,
    timings)."""
    return _out(jobs, store.get_plan(plan_id))


@router.post("/{plan_id}/cancel", responses={**NOT_FOUND, **CONFLICT})
def cancel_plan(plan_id: str, _key: PlannerKey, jobs: JobsDep) -> PlanOut:
    """Cancel a queued or running job; a running one stops within one training episode.

    409 if the job has finished already."""
    return _out(jobs, jobs.cancel(plan_id))


@router.post(
    "/{plan_id}/rerun",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=PlanOut,
    responses={**NOT_FOUND, **CONFLICT, **SUBMIT_RESPONSES},
)
async def rerun_plan(
    plan_id: str,
    key: PlannerKey,
    jobs: JobsDep,
    settings: SettingsDep,
    http: Request,
    response: Response,
    wait: WAIT = False,
) -> PlanOut:
    """A new job with the same preset, overrides, scheme, seed and oracle as ``plan_id`` (an
    interrupted, cancelled or failed one, typically)."""
    record = await plans.rerun(jobs, plan_id, limits=settings.limits(), submitted_by=key.name)
    return await _answer(record, jobs, http, response, wait)


@router.post(
    "/{plan_id}/replan",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=PlanOut,
    responses={**NOT_FOUND, **CONFLICT, **SUBMIT_RESPONSES},
)
async def replan_plan(
    plan_id: str,
    body: ReplanIn,
    key: PlannerKey,
    jobs: JobsDep,
    settings: SettingsDep,
    flights: FlightsDep,
    http: Request,
    response: Response,
    wait: WAIT = False,
) -> PlanOut:
    """A new version of a done plan (the next of its lineage, ``parent_id`` this plan), planned as
    a job like ``POST /v1/plans``: on the plan's waypoint graph, warm-started from its Q-tables,
    for the users where they are now, from slot ``from`` on (``"now"``: the current slot of the
    flight flying the plan, each UAV starting from its live position). Its ``replan.result``
    says per UAV what changed against the plan flown on, and the planning time saved against a
    cold plan of the same problem. 404 unknown plan; 409 plan not done (or, for ``"now"``, not
    being flown); 422 naming the body field."""
    record = await plans.replan(
        jobs,
        plan_id,
        body.to_domain(),
        live_start=flights.live_start,
        limits=settings.limits(),
        submitted_by=key.name,
    )
    return await _answer(record, jobs, http, response, wait)


@router.post("/{plan_id}/users", responses=NOT_FOUND)
async def post_users(
    plan_id: str, body: UsersIn, _key: PlannerKey, flights: FlightsDep
) -> UsersOut:
    """Where the users of the plan's lineage are now (each with its priority): the next periodic
    re-plan of a flight of the lineage (``replan_every_slots``) plans for them. 422 naming the
    field for a user outside the plan's area."""
    return UsersOut.model_validate(await flights.post_users(plan_id, body.to_domain()))


@router.get("/{plan_id}/versions", responses=NOT_FOUND)
def list_versions(plan_id: str, _key: ViewerKey, jobs: JobsDep, store: StoreDep) -> list[PlanOut]:
    """Every version of the plan's lineage (its first plan and every re-plan), version 1 first."""
    return [_out(jobs, r) for r in store.versions(plan_id)]


@router.get(
    "/{plan_id}/plan",
    responses={200: {"content": {"application/json": {}}}, **NOT_FOUND, **CONFLICT},
)
def get_plan_json(plan_id: str, _key: ViewerKey, store: StoreDep) -> Response:
    """The full plan in the ``gcqap-plan`` JSON format (``Plan.load`` reads it back)."""
    text = store.plan_json(plan_id)
    if text is None:
        raise PlanNotReady(plan_id, store.get_plan(plan_id).status)
    return Response(content=text, media_type="application/json")
