"""Versions in flight: a done version of the lineage takes over at once, per vehicle.

The version's mission item for the slot the vehicle is in (the waypoint of the run that holds
slot ``s - S``; its first waypoint for a version from a later slot, its end action past its end)
is flagged ``current`` and the whole mission uploaded (verified). A vehicle keeps flying its old
mission until the new one is accepted and then goes on at the flagged item, as PX4 does
(``sim_vehicle`` too), so after the switch every item flown is of the new version and none is
from its item 0; an upload that fails leaves the old mission flying. Then DO_SET_MISSION_CURRENT
sets the item of the slot it is in by now (the upload took time), acknowledged per vehicle. A
vehicle taken over mid-run holds that waypoint's whole hold from its arrival, so it runs late by
the part of the run already gone (the schedule lag shows it). The flight record keeps every switch
(version, time, item, per vehicle the upload and the acknowledgement) and each vehicle's segments.
"""

from __future__ import annotations

import asyncio
import dataclasses
import datetime as dt
import time
import uuid

from api.services.errors import Conflict
from api.services.flights.clock import target_item
from api.services.flights.context import FlightsContext
from api.services.flights.record import (
    SWAPPABLE,
    Flight,
    FlightVehicle,
    Segment,
    SetCurrentRecord,
    SwapRecord,
    SwapVehicleRecord,
    UploadSummary,
    Version,
    utc_now_text,
)
from api.services.flights.report import vehicle_reports
from api.services.links import VehicleLink
from gcqap_mission.errors import GcqapError, MissionRejected, MissionTimeout
from gcqap_mission.mission.items import MissionType


async def swap(ctx: FlightsContext, flight_id: str, plan_id: str, *, by: str | None) -> SwapRecord:
    """Make the done version ``plan_id`` of the flight's lineage take over, every vehicle at
    once; returns the switch as the flight record keeps it.

    Raises:
        UnknownResource: No such flight or plan (404).
        Conflict: The flight is not flying, a switch is under way, or the plan is of another
            lineage (409).
        PlanNotReady: The plan is not done (409).
    """
    f = await ctx.flying_flight(flight_id, "swap")
    if f.swapping:
        raise Conflict(f"flight {flight_id} is switching plans already")
    record = await asyncio.to_thread(ctx.fleet.plans.get_plan, plan_id)
    if record.root_id != f.root_id:
        raise Conflict(
            f"plan {plan_id} is not a version of this flight's plan {f.plan_id} "
            "(see GET /v1/plans/{id}/versions)",
            field="plan_id",
        )
    f.swapping = True
    try:
        version = await ctx.version(plan_id)
        missing = [v.uav for v in f.vehicles.values() if v.uav not in version.missions]
        if missing:
            raise Conflict(f"plan {plan_id} has no UAV {missing[0]}", field="plan_id")
        return await _swap(ctx, f, version, by=by)
    finally:
        f.swapping = False


async def _swap(ctx: FlightsContext, f: Flight, version: Version, *, by: str | None) -> SwapRecord:
    record = SwapRecord(
        id=uuid.uuid4().hex,
        plan_id=version.id,
        version=version.number,
        start_slot=version.start_slot,
        by=by,
        requested=utc_now_text(),
    )
    f.doc.swaps.append(record)
    ctx.bus.publish(
        "flight.swap_started",
        {"swap_id": record.id, "version": version.number},
        flight_id=f.id,
        plan_id=version.id,
    )
    record.vehicles = list(
        await asyncio.gather(
            *(_swap_vehicle(ctx, f, v, version, record.id) for v in f.vehicles.values())
        )
    )
    good = [e for e in record.vehicles if e.accepted]
    record.status = "done" if len(good) == len(record.vehicles) else "partial" if good else "failed"
    record.finished = utc_now_text()
    if good:
        f.current = version
        f.doc.current_plan_id, f.doc.current_version = version.id, version.number
    f.doc.vehicles = vehicle_reports(f)
    await ctx.save(f)
    ctx.bus.publish(
        "flight.swap",
        {
            "swap_id": record.id,
            "status": record.status,
            "version": version.number,
            "vehicles": {e.vehicle_id: e.accepted for e in record.vehicles},
        },
        flight_id=f.id,
        plan_id=version.id,
    )
    return record


async def _swap_vehicle(
    ctx: FlightsContext, f: Flight, v: FlightVehicle, version: Version, swap_id: str
) -> SwapVehicleRecord:
    entry = SwapVehicleRecord(swap_id=swap_id, vehicle_id=v.vehicle_id, uav=v.uav)
    busy = ctx.fleet._busy  # noqa: SLF001 - uploads and switches exclude each other
    client = v.link.client
    if v.state not in SWAPPABLE or v.vehicle_id in busy or client is None:
        entry.reason = f"not switched: {'busy' if v.vehicle_id in busy else v.state}"
        return entry
    busy.add(v.vehicle_id)
    try:
        item, slot = target_item(f, v, version)
        items = tuple(
            dataclasses.replace(it, current=int(it.seq == item))
            for it in version.missions[v.uav].mission
        )
        entry.item, entry.slot = item, slot
        before, began = len(v.link.state.reached), time.monotonic()
        began_utc = dt.datetime.now(dt.UTC)
        result = await client.upload(items, MissionType.MISSION)
        entry.upload = UploadSummary(
            accepted=result.accepted,
            plan_id=result.plan_id,
            duration_s=round(result.duration_s, 6),
            transfer_s=round(result.transfer_s, 6),
            retries=result.retries,
            attempts=result.attempts,
        )
        if not result.accepted:  # the vehicle keeps flying its old mission
            entry.status = "failed"
            if result.error is not None:
                entry.error = ctx.describe_error(result.error)
            return entry
        # The new mission flies from its ACK on: items reached from then are its own.
        acked_s = began + result.transfer_s
        acked_utc = began_utc + dt.timedelta(seconds=result.transfer_s)
        reached = v.link.state.reached
        first = next(
            (i for i in range(before, len(reached)) if reached[i][1] >= acked_utc), len(reached)
        )
        v.segments.append(Segment(version, first, v.link.state.vehicle_time_s(acked_s), item))
        now_item, now_slot = target_item(f, v, version)
        now_item = max(now_item, item)  # never back (the vehicle clock is an estimate)
        entry.set_current = await _set_current(v.link, now_item, now_slot)
        entry.status, entry.accepted, entry.time = "done", True, utc_now_text()
        await _held(ctx, v, version, swap_id, result.plan_id, item)
    except (GcqapError, OSError) as exc:
        entry.status, entry.error = "failed", ctx.describe_error(exc)
    finally:
        busy.discard(v.vehicle_id)
        ctx.bus.publish(
            "flight.swap_vehicle",
            {
                "swap_id": entry.swap_id,
                "status": entry.status,
                "accepted": entry.accepted,
                "item": entry.item,
                "slot": entry.slot,
                "set_current": None
                if entry.set_current is None
                else entry.set_current.model_dump(),
            },
            flight_id=f.id,
            vehicle_id=v.vehicle_id,
            plan_id=version.id,
        )
    return entry


async def _set_current(link: VehicleLink, item: int, slot: int | None) -> SetCurrentRecord:
    """DO_SET_MISSION_CURRENT through the mission client: acknowledged, then confirmed by the
    vehicle's MISSION_CURRENT (``reported``: the item it reports, at ``item`` or past it)."""
    out = SetCurrentRecord(item=item, slot=slot)
    if link.client is None:
        raise AssertionError("a switch without a mission client")
    try:
        got = await link.client.set_current(item)
    except MissionRejected as exc:
        out.result = (exc.result_name or str(exc.result)).removeprefix("MAV_RESULT_").lower()
    except MissionTimeout:
        out.result = "timeout"
    else:
        out.accepted, out.result, out.reported = True, "accepted", got.seq
    return out


async def _held(
    ctx: FlightsContext,
    v: FlightVehicle,
    version: Version,
    swap_id: str,
    mission_id: int,
    item: int,
) -> None:
    """The vehicle holds the version now (its fence and rally points are unchanged)."""
    record = await asyncio.to_thread(ctx.fleet.store.vehicle, v.vehicle_id)
    held = record.held or {"fence": False, "rally": False, "ids": {}}
    held = {
        **held,
        "plan_id": version.id,
        "upload_id": swap_id,
        "uav": v.uav,
        "current_item": item,
        "ids": {**held.get("ids", {}), "mission": mission_id},
    }
    await asyncio.to_thread(ctx.fleet.store.set_held, v.vehicle_id, held)
    ctx.fleet._held_at[v.vehicle_id] = time.monotonic()  # noqa: SLF001 - the held plan's time


__all__ = ["swap"]
