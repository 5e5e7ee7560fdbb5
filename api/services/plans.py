"""Plan jobs as the service's clients ask for them: a new plan, a re-run, a re-plan, a job's record.

Every job goes the one way :meth:`api.services.jobs.PlanJobs.submit` takes (build the scenario,
check it against the service's limits, store it queued, start it), off the event loop: building a
scenario and the store's writes take milliseconds the event loop does not have.
"""

from __future__ import annotations

import asyncio
import functools
from collections.abc import Awaitable, Callable

from api.core.config import Limits
from api.db.plans import PlanRecord
from api.services.errors import Conflict, PlanNotReady
from api.services.jobs import PlanJobs
from api.services.planning import PlanRequest, ReplanAsk, ReplanRequest, mobility_users
from gcqap_mission.condensation.registry import scheme_spec
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.replan import StartPosition

#: Where a plan being flown is now: (its current slot, per UAV its live position).
LiveStart = Callable[[str], Awaitable[tuple[int, tuple[StartPosition, ...]]]]


async def submit(
    jobs: PlanJobs,
    request: PlanRequest | ReplanRequest,
    *,
    limits: Limits,
    submitted_by: str | None,
    parent_scenario: Scenario | None = None,
) -> PlanRecord:
    """Submit a plan or re-plan job (:meth:`PlanJobs.submit`); returns its stored record."""
    return await asyncio.to_thread(
        functools.partial(
            jobs.submit,
            request,
            limits=limits,
            submitted_by=submitted_by,
            parent_scenario=parent_scenario,
        )
    )


async def record(jobs: PlanJobs, plan_id: str) -> PlanRecord:
    """The stored job ``plan_id`` (UnknownPlan if there is none)."""
    return await asyncio.to_thread(jobs.store.get_plan, plan_id)


async def rerun(
    jobs: PlanJobs, plan_id: str, *, limits: Limits, submitted_by: str | None
) -> PlanRecord:
    """A new job with the same preset, overrides, scheme, seed and oracle as ``plan_id``.

    Raises:
        Conflict: ``plan_id`` is queued or running.
    """
    old = await record(jobs, plan_id)
    if old.status in ("queued", "running"):
        raise Conflict(f"plan {plan_id} is {old.status}: wait for it or cancel it first")
    request = PlanRequest(
        preset=old.preset or "letter",
        overrides=old.overrides if old.overrides is not None else old.scenario,
        scheme=scheme_spec(old.scheme).id,
        seed=old.seed,
        oracle=old.oracle,
    )
    return await submit(jobs, request, limits=limits, submitted_by=submitted_by)


async def replan(
    jobs: PlanJobs,
    plan_id: str,
    ask: ReplanAsk,
    *,
    live_start: LiveStart,
    limits: Limits,
    submitted_by: str | None,
) -> PlanRecord:
    """A new version of the done plan ``plan_id``, as ``ask`` asks for it.

    Raises:
        UnknownPlan: No such plan. PlanNotReady: It is not done. ConfigError: ``from`` past the
            plan's slots, users outside its area, or no mobility model to take users from.
        Conflict: ``"now"`` for a plan no flight flies.
    """
    parent = await record(jobs, plan_id)
    if parent.status != "done":
        raise PlanNotReady(parent.id, parent.status)
    scenario = Scenario.model_validate(parent.scenario)
    starts: tuple[StartPosition, ...] | None = None
    if ask.from_slot == "now":
        from_slot, starts = await live_start(plan_id)
    else:
        from_slot = ask.from_slot
        slots = scenario.learning.slots_per_episode
        if from_slot > slots:
            raise ConfigError(f"the plan has slots 0..{slots}", field="from")
    users = ask.users
    if ask.users_at_slot is not None:
        users = mobility_users(scenario, at_slot=ask.users_at_slot, from_slot=from_slot)
    request = ReplanRequest(
        parent_id=plan_id,
        from_slot=from_slot,
        users=users,
        start_positions=starts,
        seed=ask.seed,
        warm_start=ask.warm_start,
        compare_cold=ask.compare_cold,
        oracle=ask.oracle,
        asked=ask.asked,
    )
    return await submit(
        jobs, request, limits=limits, submitted_by=submitted_by, parent_scenario=scenario
    )


__all__ = ["LiveStart", "record", "replan", "rerun", "submit"]
