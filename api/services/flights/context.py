"""What the parts of the flights service share: the fleet, the events, the plan jobs, the flights
followed now, and the plans and versions they fly."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

from api.core.config import Limits
from api.core.events import EventBus
from api.db.tables import FlightStatus
from api.services.errors import Conflict, PlanNotReady
from api.services.fleet import Fleet
from api.services.flights.record import DescribeError, Flight, PostedUsers, Version
from api.services.jobs import PlanJobs
from gcqap_mission.planner import Plan


@dataclass(kw_only=True)
class FlightsContext:
    fleet: Fleet
    bus: EventBus
    jobs: PlanJobs | None  # None: a service that plans no jobs (no periodic re-planning)
    limits: Limits
    describe_error: DescribeError
    active: dict[str, Flight] = field(default_factory=dict)  # flight id -> followed now
    plans: dict[str, Plan] = field(default_factory=dict)  # plan id -> its plan, parsed once
    users: dict[str, PostedUsers] = field(default_factory=dict)  # lineage (root plan id) ->

    async def plan(self, plan_id: str) -> Plan:
        plan = self.plans.get(plan_id)
        if plan is None:
            text = await asyncio.to_thread(self.fleet.plans.plan_json, plan_id)
            if text is None:
                await self.fleet.missions(plan_id)  # raises PlanNotReady
                raise AssertionError("unreachable")
            plan = await asyncio.to_thread(Plan.from_json, text)
            self.plans[plan_id] = plan
        return plan

    async def version(self, plan_id: str) -> Version:
        """A done plan as a version (404 unknown, 409 not done)."""
        record = await asyncio.to_thread(self.fleet.plans.get_plan, plan_id)
        if record.status != "done":
            raise PlanNotReady(plan_id, record.status)
        plan = await self.plan(plan_id)
        missions = {m.uav: m for m in await self.fleet.missions(plan_id)}
        return Version(
            id=plan_id,
            root_id=record.root_id,
            number=record.version,
            start_slot=record.start_slot,
            plan=plan,
            missions=missions,
        )

    def flying(self, vehicle_id: str) -> str | None:
        """The id of the flight the vehicle is in (None: none)."""
        for f in self.active.values():
            if vehicle_id in f.vehicles:
                return f.id
        return None

    async def flying_flight(self, flight_id: str, what: str) -> Flight:
        """The flight, flying; Conflict (409) when it is not, UnknownResource (404) unknown."""
        f = self.active.get(flight_id)
        if f is None or f.status != "flying":
            job = await asyncio.to_thread(self.fleet.store.flight, flight_id)  # 404 if unknown
            status = job.status if f is None else f.status
            raise Conflict(f"flight {flight_id} is {status}: no {what}")
        return f

    async def save(
        self, f: Flight, *, status: FlightStatus | None = None, finished: bool = False
    ) -> None:
        """Store the flight's record (and its status, ``f.status`` unless given)."""
        await asyncio.to_thread(
            self.fleet.store.set_flight,
            f.id,
            status=f.status if status is None else status,
            doc=f.doc.model_dump(),
            finished=finished,
        )


__all__ = ["FlightsContext"]
