"""Starting a flight: every vehicle checked, then all armed at once and started back to back.

The check (per vehicle): link up, holds this plan's UAV and is in sync, disarmed, position known,
not flying or busy, and able to fly it: the speed, acceleration and ceiling its parameters report
over MAVLink against what its mission commands and the timing assumes, by
:func:`~gcqap_mission.mavlink.params.check_needs`'s rule. If any fails, :class:`NotReady` lists the
reasons per vehicle and nothing is sent to any. What the check could not verify is in each
vehicle's ``warnings`` (and in the flight's ``start.readiness``, with the limits read).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence

from api.db.fleet import FlightRecord
from api.db.tables import FlightStatus
from api.services import telemetry as tm
from api.services.errors import NotReady, UnknownResource
from api.services.fleet import Assignment, unregistered
from api.services.flights.context import FlightsContext
from api.services.flights.monitor import detach, monitor, recorder
from api.services.flights.record import (
    POSITION_MAX_AGE_S,
    AssignedVehicle,
    Flight,
    FlightDoc,
    FlightVehicle,
    Readiness,
    ReadLimits,
    Segment,
    StartReadiness,
    StartRecord,
    utc_now_text,
)
from api.services.flights.report import vehicle_reports
from api.services.links import CommandResult
from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.client import MissionClient
from gcqap_mission.mavlink.params import FlightNeeds, VehicleLimits, check_needs
from gcqap_mission.mission.convert import UavMission
from gcqap_mission.mission.items import MavCmd
from gcqap_mission.mission.limits import FlightLimits

#: GLOBAL_POSITION_INT interval asked of flying vehicles (SET_MESSAGE_INTERVAL), for the track.
TRACK_INTERVAL_US = 20_000


async def readiness(
    ctx: FlightsContext, plan_id: str, assignments: Sequence[Assignment]
) -> list[Readiness]:
    """Each assigned vehicle's readiness to fly ``plan_id`` (nothing is sent to any)."""
    missions = {m.uav: m for m in await ctx.fleet.missions(plan_id)}
    # the acceleration the missions' timing assumes (None: speed changes at once)
    accel = FlightLimits.from_scenario((await ctx.plan(plan_id)).scenario).max_accel_m_s2
    out: list[Readiness] = []
    asks: list[tuple[Readiness, MissionClient, FlightNeeds]] = []
    seen: set[str] = set()
    for i, a in enumerate(assignments):
        if a.uav not in missions:
            raise ConfigError(f"the plan has no UAV {a.uav}", field=f"assignments.{i}.uav")
        if a.vehicle_id in seen:
            raise ConfigError("a vehicle can fly one UAV only", field=f"assignments.{i}.vehicle_id")
        seen.add(a.vehicle_id)
        try:
            record = await asyncio.to_thread(ctx.fleet.store.vehicle, a.vehicle_id)
        except UnknownResource:
            raise unregistered(i, a.vehicle_id) from None
        link = ctx.fleet.links.get(a.vehicle_id)
        reasons: list[str] = []
        s = None if link is None else link.state
        if s is None:
            reasons.append("link closed")
        elif s.link != "up":
            reasons.append(f"link {s.link} since {s.link_since_text}")
        held = record.held
        if held is None:
            reasons.append("holds no plan uploaded by this service")
        elif held["plan_id"] != plan_id or held["uav"] != a.uav:
            reasons.append(
                f"holds plan {held['plan_id']} UAV {held['uav']}, not plan {plan_id} UAV {a.uav}"
            )
        elif s is not None and s.link == "up":
            sync = await ctx.fleet.in_sync(record)
            if sync["in_sync"] is not True:
                reasons.append(f"not in sync: {sync['reason']}")
        if s is not None:
            if s.armed is None:
                reasons.append("armed state unknown")
            elif s.armed:
                reasons.append("armed")
            if s.position is None:
                reasons.append("position unknown")
            elif time.monotonic() - s.position.received_s > POSITION_MAX_AGE_S:
                reasons.append("position stale")
        other = ctx.flying(a.vehicle_id)
        if other is not None:
            reasons.append(f"in flight {other}")
        if a.vehicle_id in ctx.fleet._busy:  # noqa: SLF001 - uploads and starts exclude each other
            reasons.append("busy with an upload")
        entry = Readiness(vehicle_id=a.vehicle_id, uav=a.uav, ready=not reasons, reasons=reasons)
        out.append(entry)
        if link is not None and link.client is not None and s is not None and s.link == "up":
            asks.append((entry, link.client, _needs(missions[a.uav], accel)))
    # what each vehicle says it can fly, asked of all at once (a vehicle without these
    # parameters takes its read's whole timeout)
    reported = await asyncio.gather(*(client.read_limits() for _e, client, _n in asks))
    for (entry, _client, needs), limits in zip(asks, reported, strict=True):
        verdict = check_needs(needs, limits)
        entry.reasons.extend(verdict.refusals)
        entry.warnings.extend(verdict.warnings)
        entry.ready = not entry.reasons
        entry.limits = _read_limits(limits)
    return out


async def start(
    ctx: FlightsContext,
    plan_id: str,
    assignments: Sequence[Assignment],
    *,
    submitted_by: str | None,
    replan_every_slots: int | None = None,
) -> FlightRecord:
    """Check every vehicle; all ready: arm them all, then start every mission back to back."""
    checks = await readiness(ctx, plan_id, assignments)
    if not all(c.ready for c in checks):
        bad = [c for c in checks if not c.ready]
        raise NotReady(
            f"{len(bad)} of {len(checks)} vehicles are not ready; nothing was sent",
            [c.model_dump() for c in checks],
        )
    if replan_every_slots is not None and ctx.jobs is None:
        raise ConfigError("this service plans no jobs", field="replan_every_slots")
    first = await ctx.version(plan_id)
    vehicles = {
        a.vehicle_id: FlightVehicle(
            vehicle_id=a.vehicle_id,
            uav=a.uav,
            link=ctx.fleet.links[a.vehicle_id],
            segments=[Segment(first, 0)],
        )
        for a in assignments
    }
    start_readiness = [
        StartReadiness(vehicle_id=c.vehicle_id, warnings=c.warnings, limits=c.limits)
        for c in checks
    ]
    for v in vehicles.values():
        v.segments[0].reached_from = len(v.link.state.reached)
        await v.link.command(
            MavCmd.SET_MESSAGE_INTERVAL, (float(tm.GLOBAL_POSITION_INT), float(TRACK_INTERVAL_US))
        )

    # Arm every vehicle at once; if one refuses, disarm the others and stop there.
    arms = await _all(vehicles, MavCmd.COMPONENT_ARM_DISARM, (1.0,))
    record = StartRecord(
        arm={vid: a.result for vid, a in zip(vehicles, arms, strict=True)},
        readiness=start_readiness,
    )
    status: FlightStatus = "flying"
    if not all(a.accepted for a in arms):
        await _all(vehicles, MavCmd.COMPONENT_ARM_DISARM, (0.0,))
        status = "aborted"
    else:
        for v in vehicles.values():
            v.track.clear()
            v.stop = v.link.on_position(recorder(v))
        sent: dict[str, float] = {}
        acked: dict[str, float] = {}

        async def go(vid: str, v: FlightVehicle) -> CommandResult:
            sent[vid] = time.monotonic()
            r = await v.link.command(MavCmd.MISSION_START, (0.0, 0.0))
            acked[vid] = time.monotonic()
            return r

        starts = await asyncio.gather(*(go(vid, v) for vid, v in vehicles.items()))
        record.mission_start = {vid: r.result for vid, r in zip(vehicles, starts, strict=True)}
        record.send_spread_s = round(max(sent.values()) - min(sent.values()), 6)
        record.start_spread_s = round(max(acked.values()) - min(acked.values()), 6)
        record.started = utc_now_text()
        if not all(r.accepted for r in starts):
            status = "aborted"
            await _all(vehicles, MavCmd.NAV_RETURN_TO_LAUNCH)
    for v in vehicles.values():
        v.state = "flying" if status == "flying" else "aborted"
    doc = FlightDoc(
        assignments=[AssignedVehicle(uav=a.uav, vehicle_id=a.vehicle_id) for a in assignments],
        start=record,
        replan_every_slots=replan_every_slots,
        current_plan_id=plan_id,
        current_version=first.number,
    )
    job = await asyncio.to_thread(
        ctx.fleet.store.create_flight,
        plan_id=plan_id,
        status=status,
        submitted_by=submitted_by,
        doc=doc.model_dump(),
    )
    flight = Flight(
        id=job.id,
        plan_id=plan_id,
        plan=first.plan,
        vehicles=vehicles,
        doc=doc,
        root_id=first.root_id,
        current=first,
        status=status,
        replan_every_slots=replan_every_slots,
        next_replan_slot=first.start_slot + (replan_every_slots or 0),
    )
    doc.vehicles = vehicle_reports(flight)
    if status == "flying":
        ctx.active[job.id] = flight
        flight.task = ctx.fleet.spawn(monitor(ctx, flight))
    else:
        detach(flight)
    await ctx.save(flight, finished=status != "flying")
    ctx.bus.publish(
        f"flight.{status}",
        {"start": record.model_dump(), "replan_every_slots": replan_every_slots},
        flight_id=job.id,
        plan_id=plan_id,
    )
    return await asyncio.to_thread(ctx.fleet.store.flight, job.id)


async def _all(
    vehicles: dict[str, FlightVehicle], command: MavCmd, params: tuple[float, ...] = ()
) -> list[CommandResult]:
    """One command to every vehicle at once; the results in the vehicles' order."""
    return list(await asyncio.gather(*(v.link.command(command, params) for v in vehicles.values())))


def _needs(mission: UavMission, accel_m_s2: float | None) -> FlightNeeds:
    """What ``mission`` asks of its vehicle: its speed, the acceleration its timing assumes and
    its highest item above home."""
    heights = [
        it.z for it in mission.mission if it.command in (MavCmd.NAV_TAKEOFF, MavCmd.NAV_WAYPOINT)
    ]
    return FlightNeeds(
        speed_m_s=mission.speed_m_s, accel_m_s2=accel_m_s2, altitude_m=max(heights, default=0.0)
    )


def _read_limits(limits: VehicleLimits) -> ReadLimits:
    return ReadLimits(
        autopilot=limits.autopilot,
        max_speed_m_s=limits.max_speed_m_s,
        max_accel_m_s2=limits.max_accel_m_s2,
        max_alt_m=limits.max_alt_m,
        parameters={name: raw for name, raw in limits.sources.values()},
    )


__all__ = ["TRACK_INTERVAL_US", "readiness", "start"]
