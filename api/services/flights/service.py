"""Flights: a plan flown by registered vehicles, started together and followed.

:meth:`Flights.start` checks every vehicle and, all ready, arms them at once and starts every
mission back to back (:mod:`.start`). A monitor follows each vehicle (positions on the vehicle's
clock, reached items, link lost) until every vehicle has landed or is lost (:mod:`.monitor`);
:meth:`Flights.view` adds the flown-against-planned outage and the schedule lag
(:mod:`api.services.flown`). :meth:`Flights.command` pauses, resumes, returns or lands vehicles
(:mod:`.commands`).

**Versions in flight.** The flight's clock is its first plan's (:mod:`.clock`): slot s starts
``s * slot_s`` after a vehicle reached its first waypoint, and a version of the lineage (a
re-plan, ``start_slot`` S) has its slot j at slot ``S + j``. :meth:`Flights.swap` makes a done
version take over at once, per vehicle (:mod:`.swap`). With ``replan_every_slots`` N the flight
re-plans every N slots and swaps each new version in (:mod:`.periodic`).
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any

from api.core.config import Limits
from api.core.events import EventBus
from api.db.fleet import FlightRecord
from api.services.fleet import Assignment, Fleet
from api.services.flights import commands, periodic, start, swap
from api.services.flights.context import FlightsContext
from api.services.flights.monitor import detach
from api.services.flights.record import (
    Command,
    CommandOutcome,
    DescribeError,
    Readiness,
    SwapRecord,
)
from api.services.flights.report import analysis, vehicle_reports
from api.services.jobs import PlanJobs
from gcqap_mission.model.scenario import User
from gcqap_mission.replan import StartPosition


class Flights:
    """The flights of this service: started, followed, commanded, switched and re-planned.

    Args:
        fleet: The registered vehicles and their links.
        bus: Where the flights' events are published.
        describe_error: How the record describes a failure it keeps (a vehicle's failed switch,
            a failed periodic re-plan): the error table's body of the exception.
        jobs: The plan jobs (None: no periodic re-planning).
        limits: Size limits of the re-plans' jobs.
    """

    def __init__(
        self,
        fleet: Fleet,
        *,
        bus: EventBus,
        describe_error: DescribeError,
        jobs: PlanJobs | None = None,
        limits: Limits | None = None,
    ) -> None:
        self._ctx = FlightsContext(
            fleet=fleet,
            bus=bus,
            jobs=jobs,
            limits=limits if limits is not None else Limits(),
            describe_error=describe_error,
        )

    async def close(self) -> None:
        """Stop following every flight; each is stored as interrupted."""
        active = self._ctx.active
        for f in list(active.values()):
            if f.task is not None:
                f.task.cancel()
        await asyncio.gather(*(f.task for f in active.values() if f.task), return_exceptions=True)
        for f in list(active.values()):
            detach(f)
            f.doc.vehicles = vehicle_reports(f)
            self._ctx.fleet.store.set_flight(
                f.id, status="interrupted", doc=f.doc.model_dump(), finished=True
            )
        active.clear()

    def flying(self, vehicle_id: str) -> str | None:
        """The id of the flight the vehicle is in (None: none)."""
        return self._ctx.flying(vehicle_id)

    async def readiness(self, plan_id: str, assignments: Sequence[Assignment]) -> list[Readiness]:
        return await start.readiness(self._ctx, plan_id, assignments)

    async def start(
        self,
        plan_id: str,
        assignments: Sequence[Assignment],
        *,
        submitted_by: str | None,
        replan_every_slots: int | None = None,
    ) -> FlightRecord:
        """Check every vehicle; all ready: arm them all, then start every mission back to back
        (NotReady: the reasons per vehicle, nothing sent)."""
        return await start.start(
            self._ctx,
            plan_id,
            assignments,
            submitted_by=submitted_by,
            replan_every_slots=replan_every_slots,
        )

    async def view(self, flight_id: str) -> FlightRecord:
        """The flight: live while it is followed, else as stored (UnknownResource: none)."""
        f = self._ctx.active.get(flight_id)
        store = self._ctx.fleet.store
        if f is None:
            return await asyncio.to_thread(store.flight, flight_id)
        f.doc.vehicles = vehicle_reports(f)
        f.doc.result = await asyncio.to_thread(analysis, f)
        job = await asyncio.to_thread(store.flight, flight_id)
        return FlightRecord(
            id=job.id,
            plan_id=job.plan_id,
            created=job.created,
            finished=job.finished,
            status=f.status,
            submitted_by=job.submitted_by,
            doc=f.doc.model_dump(),
        )

    async def stored(self, plan_id: str | None, limit: int) -> list[FlightRecord]:
        """Flights (of ``plan_id``, if given), newest first, as stored."""
        return await asyncio.to_thread(self._ctx.fleet.store.flights, plan_id, limit)

    async def command(
        self, flight_id: str, command: Command, vehicles: Sequence[str] | None
    ) -> list[CommandOutcome]:
        return await commands.command(self._ctx, flight_id, command, vehicles)

    async def swap(self, flight_id: str, plan_id: str, *, by: str | None) -> SwapRecord:
        """Make the done version ``plan_id`` of the flight's lineage take over (:mod:`.swap`)."""
        return await swap.swap(self._ctx, flight_id, plan_id, by=by)

    async def live_start(self, plan_id: str) -> tuple[int, tuple[StartPosition, ...]]:
        """For a re-plan of ``plan_id`` "now": (its slot the flight flying it is in, each UAV's
        live position); Conflict when no flight flies it."""
        return periodic.live_start(self._ctx, plan_id)

    async def post_users(self, plan_id: str, users: Sequence[User]) -> dict[str, Any]:
        """Where the users of ``plan_id``'s lineage are now, for its flights' next periodic
        re-plan."""
        return await periodic.post_users(self._ctx, plan_id, users)


__all__ = ["Flights"]
