"""Plan jobs: submit, list, status + summary, the full plan JSON."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response, status
from fastapi.concurrency import run_in_threadpool

from api.deps import JobsDep, StoreDep
from api.schemas import PlanIn, PlanOut
from api.store import PlanNotReady
from gcqap_mission.errors import GcqapError

router = APIRouter(prefix="/plans", tags=["plans"])


@router.post("", status_code=status.HTTP_202_ACCEPTED, response_model=PlanOut)
async def submit_plan(
    body: PlanIn,
    jobs: JobsDep,
    response: Response,
    wait: Annotated[
        bool, Query(description="block until the plan is done (200) or failed")
    ] = False,
) -> PlanOut:
    """Start planning; 202 with the job's id, or with ``?wait=true`` the finished job (200).

    A job that fails with ``wait`` answers like the error itself (422 naming the field); the
    failed job stays stored with its error.
    """
    record = await run_in_threadpool(jobs.submit, body)
    response.headers["Location"] = f"/plans/{record.id}"
    if wait:
        try:
            await jobs.wait(record.id)
        except GcqapError as exc:
            exc.plan_id = record.id  # type: ignore[attr-defined]  # named in the error body
            raise
        record = await run_in_threadpool(jobs.store.get_plan, record.id)
        response.status_code = status.HTTP_200_OK
    return PlanOut.from_domain(record)


@router.get("")
def list_plans(
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0)] = 0,
) -> list[PlanOut]:
    """Stored plan jobs, newest first."""
    return [PlanOut.from_domain(r) for r in store.list_plans(limit=limit, offset=offset)]


@router.get("/{plan_id}")
def get_plan(plan_id: str, store: StoreDep) -> PlanOut:
    """A job's status, and its summary once done (outage per class, oracle, timings)."""
    return PlanOut.from_domain(store.get_plan(plan_id))


@router.get("/{plan_id}/plan", responses={200: {"content": {"application/json": {}}}})
def get_plan_json(plan_id: str, store: StoreDep) -> Response:
    """The full plan in the ``gcqap-plan`` JSON format (``Plan.load`` reads it back)."""
    text = store.plan_json(plan_id)
    if text is None:
        raise PlanNotReady(plan_id, store.get_plan(plan_id).status)
    return Response(content=text, media_type="application/json")
