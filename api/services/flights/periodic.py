"""Periodic re-planning: with ``replan_every_slots`` N, when every vehicle is past slot N, 2N, ...
(while within the first plan's slots) the flight re-plans the version it flies from the slot they
are in, each UAV from its live position, for the users last posted for the lineage or else where
the scenario's mobility model has them, and swaps the new version in once it is planned."""

from __future__ import annotations

import asyncio
import functools
import time
from collections.abc import Sequence
from typing import Any

from api.services.errors import Conflict, ServiceError
from api.services.flights.clock import base_slot, current_slot
from api.services.flights.context import FlightsContext
from api.services.flights.record import (
    POSITION_MAX_AGE_S,
    SWAPPABLE,
    Flight,
    PostedUsers,
    ReplanRecord,
    Version,
    utc_now_text,
)
from api.services.flights.swap import swap
from api.services.planning import ReplanRequest
from gcqap_mission.errors import ConfigError, GcqapError
from gcqap_mission.mission.geo import geodetic_to_local
from gcqap_mission.model.scenario import Scenario, User
from gcqap_mission.replan import StartPosition


def live_start(ctx: FlightsContext, plan_id: str) -> tuple[int, tuple[StartPosition, ...]]:
    """For a re-plan of ``plan_id`` "now": (its slot the flight flying it is in, each UAV's
    live position); Conflict when no flight flies it."""
    for f in ctx.active.values():
        if f.status == "flying" and f.current.id == plan_id:
            return _live(f, f.current)
    raise Conflict(
        f"plan {plan_id} is not being flown: give the slot to re-plan from", field="from"
    )


def _live(f: Flight, version: Version) -> tuple[int, tuple[StartPosition, ...]]:
    on = [v for v in f.vehicles.values() if v.version.id == version.id]
    slots = [s for s in (current_slot(f, v) for v in on) if s is not None]
    from_slot = max(0, (min(slots) if slots else version.start_slot) - version.start_slot)
    where: dict[int, StartPosition] = {}
    now = time.monotonic()
    origin = version.plan.scenario.origin
    for v in on:
        p = v.link.state.position
        if v.state in SWAPPABLE and p is not None and now - p.received_s <= POSITION_MAX_AGE_S:
            x, y = geodetic_to_local(p.lat_deg, p.lon_deg, origin=origin)
            where[v.uav] = (round(float(x), 3), round(float(y), 3))
    starts: list[StartPosition] = []
    for t in version.plan.trajectories:  # a UAV not flown (or not heard): where it is planned
        w = t.waypoint_indices
        starts.append(where.get(t.uav, int(w[min(from_slot, len(w) - 1)])))
    return from_slot, tuple(starts)


async def post_users(ctx: FlightsContext, plan_id: str, users: Sequence[User]) -> dict[str, Any]:
    """Where the users of ``plan_id``'s lineage are now, for its flights' next periodic
    re-plan; ConfigError(field="users") for users outside the plan's area."""
    record = await asyncio.to_thread(ctx.fleet.plans.get_plan, plan_id)
    scenario = Scenario.model_validate(record.scenario)
    try:
        scenario.with_updates(users=[u.model_dump() for u in users], mobility=None)
    except ConfigError as exc:
        raise ConfigError(str(exc), field="users") from None
    posted = utc_now_text()
    ctx.users[record.root_id] = PostedUsers(tuple(users), time.monotonic(), posted)
    flights = [f.id for f in ctx.active.values() if f.root_id == record.root_id]
    ctx.bus.publish(
        "plan.users",
        {"users": len(users), "root_id": record.root_id, "flights": flights},
        plan_id=plan_id,
    )
    return {"root_id": record.root_id, "users": len(users), "posted": posted, "flights": flights}


def maybe_replan(ctx: FlightsContext, f: Flight) -> None:
    """Start the periodic re-plan once every vehicle flying the current version is past the
    next multiple of ``replan_every_slots`` (within the first plan's slots)."""
    n, current = f.replan_every_slots, f.current
    if n is None or f.status != "flying" or f.replanning or f.swapping:
        return
    on = [v for v in f.vehicles.values() if v.state in SWAPPABLE and v.version.id == current.id]
    slots = [current_slot(f, v) for v in on]
    if not on or any(s is None for s in slots):
        return
    s = min(s for s in slots if s is not None)
    horizon = f.plan.scenario.learning.slots_per_episode + base_slot(on[0])
    if s < f.next_replan_slot or s >= horizon:
        return
    f.next_replan_slot = (s // n + 1) * n
    f.replanning = True
    ctx.fleet.spawn(_periodic(ctx, f, current, s))


async def _periodic(ctx: FlightsContext, f: Flight, parent: Version, slot: int) -> None:
    entry = ReplanRecord(slot=slot, parent_id=parent.id, requested=utc_now_text())
    f.doc.replans.append(entry)
    try:
        if ctx.jobs is None:  # start() refuses periodic flights without jobs
            raise AssertionError("a periodic flight in a service that plans no jobs")
        jobs = ctx.jobs
        from_slot, starts = _live(f, parent)
        posted = ctx.users.get(f.root_id)
        users = None
        if posted is not None and posted.received_s > f.users_used_s:
            users, f.users_used_s = posted.users, posted.received_s
            entry.users = f"posted {posted.posted}"
        request = ReplanRequest(
            parent_id=parent.id,
            from_slot=from_slot,
            users=users,
            start_positions=starts,
            compare_cold=False,
            asked={"periodic": True, "flight_id": f.id, "slot": slot},
        )

        record = await asyncio.to_thread(
            functools.partial(
                jobs.submit,
                request,
                limits=ctx.limits,
                submitted_by="periodic re-plan",
                parent_scenario=parent.plan.scenario,
            )
        )
        entry.plan_id = record.id
        ctx.bus.publish(
            "flight.replan",
            {"slot": slot, "parent_id": parent.id, "version": record.version},
            flight_id=f.id,
            plan_id=record.id,
        )
        await jobs.wait(record.id)
        record = await asyncio.to_thread(ctx.fleet.plans.get_plan, record.id)
        if record.status != "done":
            entry.status, entry.error = record.status, record.error
        elif f.status != "flying":
            entry.status = "planned after the flight"
        else:
            swapped = await swap(ctx, f.id, record.id, by="periodic re-plan")
            entry.status, entry.swap_id = f"swap {swapped.status}", swapped.id
    except (GcqapError, ServiceError) as exc:
        entry.status, entry.error = "failed", ctx.describe_error(exc)
    finally:
        f.replanning = False
        entry.finished = utc_now_text()
        ctx.bus.publish(
            "flight.replan_done",
            {"slot": entry.slot, "status": entry.status, "swap_id": entry.swap_id},
            flight_id=f.id,
            plan_id=entry.plan_id,
        )


__all__ = ["live_start", "maybe_replan", "post_users"]
