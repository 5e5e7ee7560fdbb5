"""Flights: a plan flown by registered vehicles, started together and followed.

``start`` first checks every vehicle (link up, holds this plan's UAV and is in sync, disarmed,
position known, not flying or busy, and able to fly it: the speed, acceleration and ceiling its
parameters report over MAVLink against what its mission commands and the timing assumes, by
:func:`~gcqap_mission.mavlink.params.check_needs`'s rule); if any fails, :class:`NotReady` lists
the reasons per vehicle and nothing is sent to any. What the check could not verify is in each
vehicle's ``warnings`` (and in the flight's ``start.readiness``, with the limits read). Otherwise it arms every vehicle at once, then sends every
MISSION_START back to back and reports the spread of the acknowledged start times. A monitor
follows each vehicle (positions on the vehicle's clock, reached items, link lost) until every
vehicle has landed or is lost; :meth:`Flights.view` adds the flown-against-planned outage and the
schedule lag (:mod:`api.flown`).

**Versions in flight.** The flight's clock is its first plan's: slot s starts ``s * slot_s`` after
a vehicle reached its first waypoint, and a version of the lineage (a re-plan, ``start_slot`` S)
has its slot j at slot ``S + j``. :meth:`Flights.swap` makes a done version take over at once, per
vehicle: the version's mission item for the slot the vehicle is in (the waypoint of the run that
holds slot ``s - S``; its first waypoint for a version from a later slot, its end action past its
end) is flagged ``current`` and the whole mission uploaded (verified). A vehicle keeps flying its
old mission until the new one is accepted and then goes on at the flagged item, as PX4 does
(``sim_vehicle`` too), so after the switch every item flown is of the new version and none is
from its item 0; an upload that fails leaves the old mission flying. Then DO_SET_MISSION_CURRENT
sets the item of the slot it is in by now (the upload took time), acknowledged per vehicle. A
vehicle taken over mid-run holds that waypoint's whole hold from its arrival, so it runs late by
the part of the run already gone (the schedule lag shows it). The flight record keeps every switch
(version, time, item, per vehicle the upload and the acknowledgement) and each vehicle's segments.

**Periodic re-planning.** With ``replan_every_slots`` N, when every vehicle is past slot N, 2N, ...
(while within the first plan's slots) the flight re-plans the version it flies from the slot
they are in, each UAV from its live position, for the users last posted to
``POST /v1/plans/{id}/users`` (for any version of the lineage) or else where the scenario's
mobility model has them, and swaps the new version in once it is planned.
"""

from __future__ import annotations

import asyncio
import dataclasses
import datetime as dt
import functools
import logging
import math
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from fastapi.concurrency import run_in_threadpool

from api import telemetry as tm
from api.core.config import Limits
from api.core.events import EventBus
from api.core.problems import error_out
from api.flown import TrackPoint, flown_vs_planned, planned_reach_s, slot_samples, waypoint_seqs
from api.links import Position, VehicleLink
from api.services.errors import Conflict, NotReady, PlanNotReady, ServiceError, UnknownResource
from api.services.fleet import Assignment, Fleet, unregistered
from api.services.jobs import PlanJobs
from api.services.planning import ReplanRequest, check_limits
from api.store import JobDoc, PlanRecord
from gcqap_mission.errors import ConfigError, GcqapError, MissionRejected, MissionTimeout
from gcqap_mission.mavlink.client import MissionClient
from gcqap_mission.mavlink.params import FlightNeeds, VehicleLimits, check_needs
from gcqap_mission.mission.convert import UavMission, slot_runs
from gcqap_mission.mission.geo import geodetic_to_local
from gcqap_mission.mission.items import MavCmd, MissionType
from gcqap_mission.mission.limits import FlightLimits
from gcqap_mission.model.scenario import Scenario, User
from gcqap_mission.planner import Plan
from gcqap_mission.replan import StartPosition

_log = logging.getLogger(__name__)

POSITION_MAX_AGE_S = 5.0
#: GLOBAL_POSITION_INT interval asked of flying vehicles (SET_MESSAGE_INTERVAL), for the track.
TRACK_INTERVAL_US = 20_000
COMMANDS = {"pause", "resume", "rtl", "land"}
SWAPPABLE = ("flying", "paused")


@dataclass(slots=True)
class _Version:
    """A done plan of the flight's lineage: its slot 0 is the flight's slot ``start_slot``."""

    id: str
    root_id: str
    number: int
    start_slot: int
    plan: Plan
    missions: dict[int, UavMission]


@dataclass(slots=True)
class _Segment:
    """One version flown by one vehicle, from the item it took over at."""

    version: _Version
    reached_from: int  # index into link.state.reached of its first reached item
    since_s: float | None = None  # vehicle clock when it took over (None: the flight's start)
    item: int | None = None  # the item it took over at (None: from the start)


@dataclass(slots=True)
class _Vehicle:
    vehicle_id: str
    uav: int
    link: VehicleLink
    segments: list[_Segment]
    state: str = "starting"
    track: list[TrackPoint] = field(default_factory=list)
    was_armed: bool = False
    stop: Any = None
    left_mission_s: float | None = None  # vehicle clock when it went to RTL or landing
    t0_s: float | None = None  # vehicle clock of the flight's slot 0 (first waypoint reached)
    slot: int | None = None  # the lineage slot last told (flight.slot events)

    @property
    def version(self) -> _Version:
        return self.segments[-1].version

    @property
    def mission(self) -> UavMission:
        return self.version.missions[self.uav]


@dataclass(slots=True)
class _Flight:
    id: str
    plan_id: str
    plan: Plan
    vehicles: dict[str, _Vehicle]
    doc: dict[str, Any]
    root_id: str = ""
    current: _Version | None = None  # the version last swapped in (the first plan at first)
    status: str = "flying"
    task: asyncio.Task[None] | None = None
    replan_every_slots: int | None = None
    next_replan_slot: int = 0
    users_used_s: float = -math.inf  # monotonic time of the posted users last re-planned for
    swapping: bool = False
    replanning: bool = False


def _utc() -> str:
    return dt.datetime.now(dt.UTC).isoformat().replace("+00:00", "Z")


class Flights:
    def __init__(
        self, fleet: Fleet, *, bus: EventBus, jobs: PlanJobs | None = None,
        limits: Limits | None = None,
    ) -> None:  # fmt: skip
        self.fleet = fleet
        self.bus = bus
        self.jobs = jobs
        self.limits = limits if limits is not None else Limits()
        self.active: dict[str, _Flight] = {}
        self._plans: dict[str, Plan] = {}
        # lineage (root plan id) -> (users, monotonic time, UTC time) last posted
        self._users: dict[str, tuple[tuple[User, ...], float, str]] = {}

    async def close(self) -> None:
        for f in list(self.active.values()):
            if f.task is not None:
                f.task.cancel()
        await asyncio.gather(
            *(f.task for f in self.active.values() if f.task), return_exceptions=True
        )
        for f in list(self.active.values()):
            self._detach(f)
            f.doc["vehicles"] = self._vehicle_docs(f)
            self.fleet.store.set_flight(f.id, status="interrupted", doc=f.doc, finished=True)
        self.active.clear()

    async def _plan(self, plan_id: str) -> Plan:
        plan = self._plans.get(plan_id)
        if plan is None:
            text = await run_in_threadpool(self.fleet.plans.plan_json, plan_id)
            if text is None:
                await self.fleet.missions(plan_id)  # raises PlanNotReady
                raise AssertionError("unreachable")
            plan = await run_in_threadpool(Plan.from_json, text)
            self._plans[plan_id] = plan
        return plan

    def flying(self, vehicle_id: str) -> str | None:
        for f in self.active.values():
            if vehicle_id in f.vehicles:
                return f.id
        return None

    # --- start ---------------------------------------------------------------------------------
    async def readiness(
        self, plan_id: str, assignments: Sequence[Assignment]
    ) -> list[dict[str, Any]]:
        missions = {m.uav: m for m in await self.fleet.missions(plan_id)}
        # the acceleration the missions' timing assumes (None: speed changes at once)
        accel = FlightLimits.from_scenario((await self._plan(plan_id)).scenario).max_accel_m_s2
        out: list[dict[str, Any]] = []
        asks: list[tuple[dict[str, Any], MissionClient, FlightNeeds]] = []
        seen: set[str] = set()
        for i, a in enumerate(assignments):
            if a.uav not in missions:
                raise ConfigError(f"the plan has no UAV {a.uav}", field=f"assignments.{i}.uav")
            if a.vehicle_id in seen:
                raise ConfigError("a vehicle can fly one UAV only",
                                  field=f"assignments.{i}.vehicle_id")  # fmt: skip
            seen.add(a.vehicle_id)
            try:
                record = await run_in_threadpool(self.fleet.store.vehicle, a.vehicle_id)
            except UnknownResource:
                raise unregistered(i, a.vehicle_id) from None
            link = self.fleet.links.get(a.vehicle_id)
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
                reasons.append(f"holds plan {held['plan_id']} UAV {held['uav']}, "
                               f"not plan {plan_id} UAV {a.uav}")  # fmt: skip
            elif s is not None and s.link == "up":
                sync = await self.fleet.in_sync(record)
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
            other = self.flying(a.vehicle_id)
            if other is not None:
                reasons.append(f"in flight {other}")
            if a.vehicle_id in self.fleet._busy:  # noqa: SLF001 - same package
                reasons.append("busy with an upload")
            entry: dict[str, Any] = {"vehicle_id": a.vehicle_id, "uav": a.uav,
                                     "ready": not reasons, "reasons": reasons, "warnings": [],
                                     "limits": None}  # fmt: skip
            out.append(entry)
            if link is not None and link.client is not None and s is not None and s.link == "up":
                asks.append((entry, link.client, _needs(missions[a.uav], accel)))
        # what each vehicle says it can fly, asked of all at once (a vehicle without these
        # parameters takes its read's whole timeout)
        reported = await asyncio.gather(*(client.read_limits() for _e, client, _n in asks))
        for (entry, _client, needs), limits in zip(asks, reported, strict=True):
            verdict = check_needs(needs, limits)
            entry["reasons"].extend(verdict.refusals)
            entry["warnings"].extend(verdict.warnings)
            entry["ready"] = not entry["reasons"]
            entry["limits"] = _limits_doc(limits)
        return out

    async def start(
        self, plan_id: str, assignments: Sequence[Assignment], *, submitted_by: str | None,
        replan_every_slots: int | None = None,
    ) -> JobDoc:  # fmt: skip
        checks = await self.readiness(plan_id, assignments)
        if not all(c["ready"] for c in checks):
            bad = [c for c in checks if not c["ready"]]
            raise NotReady(f"{len(bad)} of {len(checks)} vehicles are not ready; nothing was sent",
                           checks)  # fmt: skip
        if replan_every_slots is not None and self.jobs is None:
            raise ConfigError("this service plans no jobs", field="replan_every_slots")
        first = await self._version(plan_id)
        vehicles = {
            a.vehicle_id: _Vehicle(
                a.vehicle_id, a.uav, self.fleet.links[a.vehicle_id], [_Segment(first, 0)]
            )  # fmt: skip
            for a in assignments
        }
        start_readiness = [{"vehicle_id": c["vehicle_id"], "warnings": c["warnings"],
                            "limits": c["limits"]} for c in checks]  # fmt: skip
        for v in vehicles.values():
            v.segments[0].reached_from = len(v.link.state.reached)
            await v.link.command(511, (float(tm.GLOBAL_POSITION_INT), float(TRACK_INTERVAL_US)))

        # Arm every vehicle at once; if one refuses, disarm the others and stop there.
        arms = await asyncio.gather(*(v.link.command(tm.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
                                      for v in vehicles.values()))  # fmt: skip
        start: dict[str, Any] = {
            "arm": {vid: a.result for vid, a in zip(vehicles, arms, strict=True)},
            "readiness": start_readiness,
        }
        status = "flying"
        if not all(a.accepted for a in arms):
            await asyncio.gather(*(v.link.command(tm.MAV_CMD_COMPONENT_ARM_DISARM, (0.0,))
                                   for v in vehicles.values()))  # fmt: skip
            status = "aborted"
        else:
            for v in vehicles.values():
                v.track.clear()
                v.stop = v.link.on_position(self._recorder(v))
            sent: dict[str, float] = {}
            acked: dict[str, float] = {}

            async def go(vid: str, v: _Vehicle) -> Any:
                sent[vid] = time.monotonic()
                r = await v.link.command(tm.MAV_CMD_MISSION_START, (0.0, 0.0))
                acked[vid] = time.monotonic()
                return r

            starts = await asyncio.gather(*(go(vid, v) for vid, v in vehicles.items()))
            start["mission_start"] = {
                vid: r.result for vid, r in zip(vehicles, starts, strict=True)
            }
            start["send_spread_s"] = round(max(sent.values()) - min(sent.values()), 6)
            start["start_spread_s"] = round(max(acked.values()) - min(acked.values()), 6)
            start["started"] = _utc()
            if not all(r.accepted for r in starts):
                status = "aborted"
                await asyncio.gather(*(v.link.command(tm.MAV_CMD_NAV_RETURN_TO_LAUNCH)
                                       for v in vehicles.values()))  # fmt: skip
        for v in vehicles.values():
            v.state = "flying" if status == "flying" else "aborted"
        doc = {"assignments": [{"uav": a.uav, "vehicle_id": a.vehicle_id} for a in assignments],
               "start": start, "commands": [], "vehicles": [],
               "replan_every_slots": replan_every_slots, "current_plan_id": plan_id,
               "current_version": first.number, "swaps": [], "replans": []}  # fmt: skip
        job = await run_in_threadpool(
            lambda: self.fleet.store.create_flight(
                plan_id=plan_id, status=status, submitted_by=submitted_by, doc=doc
            )  # fmt: skip
        )
        flight = _Flight(job.id, plan_id, first.plan, vehicles, doc, root_id=first.root_id,
                         current=first, status=status, replan_every_slots=replan_every_slots,
                         next_replan_slot=first.start_slot + (replan_every_slots or 0))  # fmt: skip
        doc["vehicles"] = self._vehicle_docs(flight)
        if status == "flying":
            self.active[job.id] = flight
            flight.task = self.fleet.spawn(self._monitor(flight))
        else:
            self._detach(flight)
        await run_in_threadpool(lambda: self.fleet.store.set_flight(job.id, status=status, doc=doc,
                                                                     finished=status != "flying"))  # fmt: skip
        self.bus.publish(f"flight.{status}", {"start": start,
                         "replan_every_slots": replan_every_slots}, flight_id=job.id,
                         plan_id=plan_id)  # fmt: skip
        return await run_in_threadpool(self.fleet.store.flight, job.id)

    async def _version(self, plan_id: str) -> _Version:
        """A done plan as a version (404 unknown, 409 not done)."""
        record = await run_in_threadpool(self.fleet.plans.get_plan, plan_id)
        if record.status != "done":
            raise PlanNotReady(plan_id, record.status)
        plan = await self._plan(plan_id)
        missions = {m.uav: m for m in await self.fleet.missions(plan_id)}
        return _Version(plan_id, record.root_id, record.version, record.start_slot, plan, missions)

    def _recorder(self, v: _Vehicle) -> Any:
        def record(p: Position) -> None:
            if len(v.track) < 200_000:
                v.track.append(TrackPoint(p.boot_s, p.lat_deg, p.lon_deg, p.relative_alt_m))

        return record

    def _detach(self, f: _Flight) -> None:
        for v in f.vehicles.values():
            if v.stop is not None:
                v.stop()
                v.stop = None

    # --- the flight's clock -------------------------------------------------------------------
    def _base(self, v: _Vehicle) -> int:
        """The lineage slot of the flight's start (the first version's start slot)."""
        return v.segments[0].version.start_slot

    def _t0(self, f: _Flight, v: _Vehicle) -> float | None:
        """Vehicle clock of the flight's first slot: when the vehicle reached the first waypoint of
        the first version it flew from before its first waypoint (less that version's offset)."""
        if v.t0_s is not None:
            return v.t0_s
        reached = v.link.state.reached
        slot_s = f.plan.scenario.slot_s
        for i, seg in enumerate(v.segments):
            first = waypoint_seqs(seg.version.missions[v.uav].mission)[0]
            if seg.item is not None and seg.item > first:
                continue
            end = v.segments[i + 1].reached_from if i + 1 < len(v.segments) else len(reached)
            for seq, _t, boot_s in reached[seg.reached_from : end]:
                if seq == first and boot_s is not None:
                    v.t0_s = boot_s - (seg.version.start_slot - self._base(v)) * slot_s
                    return v.t0_s
        return None

    def _slot(self, f: _Flight, v: _Vehicle) -> int | None:
        """The lineage slot the vehicle is in now (None before its first waypoint)."""
        t0, now = self._t0(f, v), v.link.state.vehicle_time_s()
        if t0 is None or now is None:
            return None
        return self._base(v) + int((now - t0) // f.plan.scenario.slot_s)

    def _target(self, f: _Flight, v: _Vehicle, version: _Version) -> tuple[int, int | None]:
        """(item of ``version``'s mission for the slot the vehicle is in, that lineage slot)."""
        mission = version.missions[v.uav].mission
        seqs = waypoint_seqs(mission)
        s = self._slot(f, v)
        if s is None:  # not at its first waypoint yet: go on with the item it flies (0 or 1)
            return min(v.link.state.mission_seq or 0, seqs[0]), None
        j = max(0, s - version.start_slot)
        for r, run in enumerate(slot_runs(version.plan.trajectories[v.uav].positions_m)):
            if j < run.first_slot + run.num_slots:
                return seqs[r], s
        return len(mission) - 1, s  # past the version's end: its end action

    # --- follow --------------------------------------------------------------------------------
    async def _monitor(self, f: _Flight) -> None:
        last_saved = 0.0
        while True:
            await asyncio.sleep(0.1)
            changed = False
            for v in f.vehicles.values():
                s = v.link.state
                new = v.state
                if s.link == "lost":
                    new = "lost"
                elif s.armed:
                    v.was_armed = True
                    new = {"hold": "paused", "rtl": "rtl", "land": "landing"}.get(
                        s.mode or "", "flying"
                    )
                elif v.was_armed and s.armed is False:
                    new = "landed"
                if new in ("rtl", "landing") and v.left_mission_s is None:
                    v.left_mission_s = s.vehicle_time_s()
                if new != v.state:
                    if new == "lost" or v.state == "lost":
                        kind = "flight.vehicle_lost" if new == "lost" else "flight.vehicle_regained"
                        self.bus.publish(kind, {"vehicle_id": v.vehicle_id}, flight_id=f.id,
                                         vehicle_id=v.vehicle_id)  # fmt: skip
                    v.state = new
                    changed = True
                    self.bus.publish("flight.vehicle_state", {"state": new}, flight_id=f.id,
                                     vehicle_id=v.vehicle_id)  # fmt: skip
            for v in f.vehicles.values():
                slot = self._slot(f, v)
                if slot is not None and slot != v.slot:
                    v.slot = slot
                    self.bus.publish("flight.slot", {"slot": slot}, flight_id=f.id,
                                     vehicle_id=v.vehicle_id)  # fmt: skip
            done = all(v.state in ("landed", "lost") for v in f.vehicles.values())
            if not done:
                self._maybe_replan(f)
            now = time.monotonic()
            if changed or done or now - last_saved > 2.0:
                last_saved = now
                f.doc["vehicles"] = self._vehicle_docs(f)
                if done:
                    f.doc["result"] = await run_in_threadpool(self._analysis, f)
                    self._detach(f)
                await run_in_threadpool(
                    functools.partial(
                        self.fleet.store.set_flight, f.id, status="done" if done else f.status,
                        doc=f.doc, finished=done,
                    )
                )  # fmt: skip
                if done:  # stored first: a reader never sees "done" before it is
                    f.status = "done"
                    self.active.pop(f.id, None)
                    self.bus.publish("flight.done", {"vehicles": {v.vehicle_id: v.state
                                     for v in f.vehicles.values()}}, flight_id=f.id,
                                     plan_id=f.plan_id)  # fmt: skip
                    return

    def _vehicle_docs(self, f: _Flight) -> list[dict[str, Any]]:
        out = []
        for v in f.vehicles.values():
            s = v.link.state
            t0 = self._t0(f, v)
            lag = self._lag(f, v, t0)
            lags = [r["lag_s"] for r in lag if r["lag_s"] is not None]
            reached = s.reached[v.segments[0].reached_from :]
            version = v.version
            out.append({
                "vehicle_id": v.vehicle_id, "uav": v.uav, "state": v.state,
                "current_item": s.mission_seq, "items": len(v.mission.mission),
                "slot": self._slot(f, v),
                "slots": version.start_slot + len(version.plan.trajectories[v.uav].positions_m),
                "reached": [{"seq": q, "time": t.isoformat().replace("+00:00", "Z")}
                            for q, t, _b in reached],
                "schedule_lag": lag,
                "max_lag_s": None if not lags else max(lags, key=abs),
                "mean_lag_s": None if not lags else round(sum(lags) / len(lags), 3),
                "track_points": len(v.track),
                "t0_s": t0,
                "plan_id": version.id, "version": version.number,
                "segments": [{"plan_id": g.version.id, "version": g.version.number,
                              "start_slot": g.version.start_slot, "item": g.item,
                              "since_s": g.since_s} for g in v.segments],
            })  # fmt: skip
        return out

    def _lag(self, f: _Flight, v: _Vehicle, t0: float | None) -> list[dict[str, Any]]:
        """Per waypoint of every segment: planned and reached time after the flight's slot 0
        (the planned time of a version's waypoint is its own plus its start slot)."""
        reached = v.link.state.reached
        slot_s = f.plan.scenario.slot_s
        rows: list[dict[str, Any]] = []
        for i, seg in enumerate(v.segments):
            last = i + 1 == len(v.segments)
            end = len(reached) if last else v.segments[i + 1].reached_from
            mission = seg.version.missions[v.uav].mission
            when = {q: b for q, _t, b in reached[seg.reached_from : end] if b is not None}
            offset_s = (seg.version.start_slot - self._base(v)) * slot_s
            planned = planned_reach_s(seg.version.plan, v.uav, mission)
            for seq, p in zip(waypoint_seqs(mission), planned, strict=False):
                got = when.get(seq)
                if (seg.item is not None and seq < seg.item) or (got is None and not last):
                    continue  # before the item it took over at, or left for the next version
                at = None if got is None or t0 is None else got - t0
                rows.append({"seq": seq, "plan_id": seg.version.id, "version": seg.version.number,
                             "planned_s": round(offset_s + p, 3),
                             "reached_s": None if at is None else round(at, 3),
                             "lag_s": None if at is None else round(at - offset_s - p, 3)})  # fmt: skip
        return rows

    def _analysis(self, f: _Flight) -> dict[str, Any]:
        """Flown against planned over the first version's slots (until a vehicle left it), and,
        after swaps, the same for each version swapped in (``versions``)."""
        order: list[_Version] = []
        for v in f.vehicles.values():
            for g in v.segments:
                if all(g.version.id != o.id for o in order):
                    order.append(g.version)
        per_version = []
        out: dict[str, Any] = {}
        for k, version in enumerate(order):
            samples = {}
            for v in f.vehicles.values():
                flown = self._samples(f, v, version)
                if flown is not None:
                    samples[v.uav] = flown
            result = flown_vs_planned(version.plan, samples)
            result["predicted"] = _predicted(version.plan)
            if k == 0:
                out = result
                out["tracks"] = {
                    v.vehicle_id: [None if p is None else [round(p.lat_deg, 7), round(p.lon_deg, 7),
                                   round(p.relative_alt_m, 2)] for p in samples[v.uav]]
                    for v in f.vehicles.values() if v.uav in samples
                }  # fmt: skip
            else:
                per_version.append({"plan_id": version.id, "version": version.number,
                                    "start_slot": version.start_slot, **result})  # fmt: skip
        if per_version:
            out["versions"] = per_version
        return out

    def _samples(
        self, f: _Flight, v: _Vehicle, version: _Version
    ) -> list[TrackPoint | None] | None:
        """The vehicle's flown position mid-slot for every slot of ``version``, where it flew that
        version (None: it never flew it)."""
        t0 = self._t0(f, v)
        spans = []
        for i, g in enumerate(v.segments):
            if g.version.id == version.id:
                until = v.segments[i + 1].since_s if i + 1 < len(v.segments) else None
                spans.append((-math.inf if g.since_s is None else g.since_s,
                              math.inf if until is None else until))  # fmt: skip
        if not spans:
            return None
        slot_s = f.plan.scenario.slot_s
        start = None if t0 is None else t0 + (version.start_slot - self._base(v)) * slot_s
        per_slot = slot_samples(version.plan, start, v.track, end_s=v.left_mission_s)
        if start is None:
            return per_slot
        return [p if any(lo <= start + (t + 0.5) * slot_s < hi for lo, hi in spans) else None
                for t, p in enumerate(per_slot)]  # fmt: skip

    # --- read and command -----------------------------------------------------------------------
    async def view(self, flight_id: str) -> JobDoc:
        f = self.active.get(flight_id)
        if f is None:
            return await run_in_threadpool(self.fleet.store.flight, flight_id)
        f.doc["vehicles"] = self._vehicle_docs(f)
        f.doc["result"] = await run_in_threadpool(self._analysis, f)
        job = await run_in_threadpool(self.fleet.store.flight, flight_id)
        return JobDoc(id=job.id, plan_id=job.plan_id, created=job.created, finished=job.finished,
                      status=f.status, submitted_by=job.submitted_by, doc=f.doc)  # fmt: skip

    async def command(
        self, flight_id: str, command: str, vehicles: Sequence[str] | None
    ) -> list[dict[str, Any]]:
        f = self.active.get(flight_id)
        if f is None or f.status != "flying":
            job = await run_in_threadpool(self.fleet.store.flight, flight_id)  # 404 if unknown
            status = job.status if f is None else f.status
            raise Conflict(f"flight {flight_id} is {status}: no commands")
        targets = list(f.vehicles) if vehicles is None else list(vehicles)
        for i, vid in enumerate(targets):
            if vid not in f.vehicles:
                raise ConfigError(f"vehicle {vid} is not in this flight", field=f"vehicles.{i}")
        if command not in COMMANDS:
            raise ConfigError(
                f"command must be one of {', '.join(sorted(COMMANDS))}", field="command"
            )

        async def one(vid: str) -> dict[str, Any]:
            link = f.vehicles[vid].link
            if command == "pause":
                r = await link.set_mode("hold")
            elif command == "resume":
                r = await link.set_mode("mission")
            elif command == "rtl":
                r = await link.command(tm.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            else:
                r = await link.command(tm.MAV_CMD_NAV_LAND)
            return {
                "vehicle_id": vid,
                "command": command,
                "accepted": r.accepted,
                "result": r.result,
            }

        results = list(await asyncio.gather(*(one(v) for v in targets)))
        f.doc["commands"].append({"time": _utc(), "command": command, "results": results})
        self.bus.publish("flight.command", {"command": command, "results": results}, flight_id=f.id)
        return results

    def unknown(self, flight_id: str) -> UnknownResource:
        return UnknownResource("flight", flight_id)

    async def _flying(self, flight_id: str, what: str) -> _Flight:
        f = self.active.get(flight_id)
        if f is None or f.status != "flying":
            job = await run_in_threadpool(self.fleet.store.flight, flight_id)  # 404 if unknown
            raise Conflict(f"flight {flight_id} is {job.status if f is None else f.status}: "
                           f"no {what}")  # fmt: skip
        return f

    # --- versions in flight -------------------------------------------------------------------
    async def swap(self, flight_id: str, plan_id: str, *, by: str | None) -> dict[str, Any]:
        """Make the done version ``plan_id`` of the flight's lineage take over, every vehicle at
        once (see the module docstring); returns the switch as the flight record keeps it.

        Raises:
            UnknownResource: No such flight or plan (404).
            Conflict: The flight is not flying, a switch is under way, or the plan is of another
                lineage (409). PlanNotReady: the plan is not done (409).
        """
        f = await self._flying(flight_id, "swap")
        if f.swapping:
            raise Conflict(f"flight {flight_id} is switching plans already")
        record = await run_in_threadpool(self.fleet.plans.get_plan, plan_id)
        if record.root_id != f.root_id:
            raise Conflict(f"plan {plan_id} is not a version of this flight's plan {f.plan_id} "
                           "(see GET /v1/plans/{id}/versions)", field="plan_id")  # fmt: skip
        f.swapping = True
        try:
            version = await self._version(plan_id)
            missing = [v.uav for v in f.vehicles.values() if v.uav not in version.missions]
            if missing:
                raise Conflict(f"plan {plan_id} has no UAV {missing[0]}", field="plan_id")
            return await self._swap(f, version, by=by)
        finally:
            f.swapping = False

    async def _swap(self, f: _Flight, version: _Version, *, by: str | None) -> dict[str, Any]:
        swap: dict[str, Any] = {"id": uuid.uuid4().hex, "plan_id": version.id,
                                "version": version.number, "start_slot": version.start_slot,
                                "by": by, "requested": _utc(), "finished": None,
                                "status": "running", "vehicles": []}  # fmt: skip
        f.doc.setdefault("swaps", []).append(swap)
        self.bus.publish("flight.swap_started", {"swap_id": swap["id"], "version": version.number},
                         flight_id=f.id, plan_id=version.id)  # fmt: skip
        swap["vehicles"] = list(await asyncio.gather(
            *(self._swap_vehicle(f, v, version, swap["id"]) for v in f.vehicles.values())))  # fmt: skip
        good = [e for e in swap["vehicles"] if e["accepted"]]
        swap["status"] = ("done" if len(good) == len(swap["vehicles"]) else
                          "partial" if good else "failed")  # fmt: skip
        swap["finished"] = _utc()
        if good:
            f.current = version
            f.doc["current_plan_id"], f.doc["current_version"] = version.id, version.number
        f.doc["vehicles"] = self._vehicle_docs(f)
        await run_in_threadpool(
            functools.partial(self.fleet.store.set_flight, f.id, status=f.status, doc=f.doc)
        )
        self.bus.publish("flight.swap", {"swap_id": swap["id"], "status": swap["status"],
                         "version": version.number, "vehicles": {e["vehicle_id"]: e["accepted"]
                         for e in swap["vehicles"]}}, flight_id=f.id, plan_id=version.id)  # fmt: skip
        return swap

    async def _swap_vehicle(
        self, f: _Flight, v: _Vehicle, version: _Version, swap_id: str
    ) -> dict[str, Any]:
        entry: dict[str, Any] = {"swap_id": swap_id, "vehicle_id": v.vehicle_id, "uav": v.uav,
                                 "status": "skipped",
                                 "accepted": False, "slot": None, "item": None, "upload": None,
                                 "set_current": None, "time": None, "reason": None,
                                 "error": None}  # fmt: skip
        busy = self.fleet._busy  # noqa: SLF001 - same package: uploads and switches exclude each other
        if v.state not in SWAPPABLE or v.vehicle_id in busy or v.link.client is None:
            entry["reason"] = f"not switched: {'busy' if v.vehicle_id in busy else v.state}"
            return entry
        busy.add(v.vehicle_id)
        try:
            item, slot = self._target(f, v, version)
            items = tuple(dataclasses.replace(it, current=int(it.seq == item))
                          for it in version.missions[v.uav].mission)  # fmt: skip
            entry.update(item=item, slot=slot)
            before, began = len(v.link.state.reached), time.monotonic()
            began_utc = dt.datetime.now(dt.UTC)
            result = await v.link.client.upload(items, MissionType.MISSION)
            entry["upload"] = {"accepted": result.accepted, "plan_id": result.plan_id,
                               "duration_s": round(result.duration_s, 6),
                               "transfer_s": round(result.transfer_s, 6),
                               "retries": result.retries, "attempts": result.attempts}  # fmt: skip
            if not result.accepted:  # the vehicle keeps flying its old mission
                entry["status"] = "failed"
                if result.error is not None:
                    entry["error"] = error_out(result.error).model_dump(exclude_none=True)
                return entry
            # The new mission flies from its ACK on: items reached from then are its own.
            acked_s = began + result.transfer_s
            acked_utc = began_utc + dt.timedelta(seconds=result.transfer_s)
            reached = v.link.state.reached
            first = next((i for i in range(before, len(reached)) if reached[i][1] >= acked_utc),
                         len(reached))  # fmt: skip
            v.segments.append(_Segment(version, first, v.link.state.vehicle_time_s(acked_s), item))
            now_item, now_slot = self._target(f, v, version)
            now_item = max(now_item, item)  # never back (the vehicle clock is an estimate)
            entry["set_current"] = await self._set_current(v.link, now_item, now_slot)
            entry.update(status="done", accepted=True, time=_utc())
            await self._held(v, version, swap_id, result.plan_id, item)
        except (GcqapError, OSError) as exc:
            entry["status"] = "failed"
            entry["error"] = error_out(exc).model_dump(exclude_none=True)
        finally:
            busy.discard(v.vehicle_id)
            self.bus.publish("flight.swap_vehicle", {k: entry[k] for k in ("swap_id", "status",
                             "accepted", "item", "slot", "set_current") if k in entry},
                             flight_id=f.id, vehicle_id=v.vehicle_id, plan_id=version.id)  # fmt: skip
        return entry

    @staticmethod
    async def _set_current(link: VehicleLink, item: int, slot: int | None) -> dict[str, Any]:
        """DO_SET_MISSION_CURRENT through the mission client: acknowledged, then confirmed by the
        vehicle's MISSION_CURRENT (``reported``: the item it reports, at ``item`` or past it)."""
        out: dict[str, Any] = {"item": item, "slot": slot, "accepted": False, "result": "",
                               "reported": None}  # fmt: skip
        assert link.client is not None
        try:
            got = await link.client.set_current(item)
        except MissionRejected as exc:
            out["result"] = (exc.result_name or str(exc.result)).removeprefix("MAV_RESULT_").lower()
        except MissionTimeout:
            out["result"] = "timeout"
        else:
            out.update(accepted=True, result="accepted", reported=got.seq)
        return out

    async def _held(
        self, v: _Vehicle, version: _Version, swap_id: str, mission_id: int, item: int
    ) -> None:
        """The vehicle holds the version now (its fence and rally points are unchanged)."""
        record = await run_in_threadpool(self.fleet.store.vehicle, v.vehicle_id)
        held = dict(record.held or {"fence": False, "rally": False, "ids": {}})
        held.update(plan_id=version.id, upload_id=swap_id, uav=v.uav, current_item=item,
                    ids={**held.get("ids", {}), "mission": mission_id})  # fmt: skip
        await run_in_threadpool(self.fleet.store.set_held, v.vehicle_id, held)
        self.fleet._held_at[v.vehicle_id] = time.monotonic()  # noqa: SLF001 - same package

    async def live_start(self, plan_id: str) -> tuple[int, tuple[StartPosition, ...]]:
        """For a re-plan of ``plan_id`` "now": (its slot the flight flying it is in, each UAV's
        live position); Conflict when no flight flies it."""
        for f in self.active.values():
            if f.status == "flying" and f.current is not None and f.current.id == plan_id:
                return self._live(f, f.current)
        raise Conflict(f"plan {plan_id} is not being flown: give the slot to re-plan from",
                       field="from")  # fmt: skip

    def _live(self, f: _Flight, version: _Version) -> tuple[int, tuple[StartPosition, ...]]:
        on = [v for v in f.vehicles.values() if v.version.id == version.id]
        slots = [s for s in (self._slot(f, v) for v in on) if s is not None]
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

    async def post_users(self, plan_id: str, users: Sequence[User]) -> dict[str, Any]:
        """Where the users of ``plan_id``'s lineage are now, for its flights' next periodic
        re-plan; ConfigError(field="users") for users outside the plan's area."""
        record = await run_in_threadpool(self.fleet.plans.get_plan, plan_id)
        scenario = Scenario.model_validate(record.scenario)
        try:
            scenario.with_updates(users=[u.model_dump() for u in users], mobility=None)
        except ConfigError as exc:
            raise ConfigError(str(exc), field="users") from None
        posted = _utc()
        self._users[record.root_id] = (tuple(users), time.monotonic(), posted)
        flights = [f.id for f in self.active.values() if f.root_id == record.root_id]
        self.bus.publish("plan.users", {"users": len(users), "root_id": record.root_id,
                         "flights": flights}, plan_id=plan_id)  # fmt: skip
        return {"root_id": record.root_id, "users": len(users), "posted": posted,
                "flights": flights}  # fmt: skip

    def _maybe_replan(self, f: _Flight) -> None:
        """Start the periodic re-plan once every vehicle flying the current version is past the
        next multiple of ``replan_every_slots`` (within the first plan's slots)."""
        n, current = f.replan_every_slots, f.current
        if n is None or current is None or f.status != "flying" or f.replanning or f.swapping:
            return
        on = [v for v in f.vehicles.values() if v.state in SWAPPABLE and v.version.id == current.id]
        slots = [self._slot(f, v) for v in on]
        if not on or any(s is None for s in slots):
            return
        s = min(s for s in slots if s is not None)
        horizon = f.plan.scenario.learning.slots_per_episode + self._base(on[0])
        if s < f.next_replan_slot or s >= horizon:
            return
        f.next_replan_slot = (s // n + 1) * n
        f.replanning = True
        self.fleet.spawn(self._periodic(f, current, s))

    async def _periodic(self, f: _Flight, parent: _Version, slot: int) -> None:
        entry: dict[str, Any] = {"slot": slot, "parent_id": parent.id, "plan_id": None,
                                 "status": "planning", "requested": _utc(), "users": "plan",
                                 "swap_id": None, "error": None}  # fmt: skip
        f.doc.setdefault("replans", []).append(entry)
        try:
            assert self.jobs is not None  # start() refuses periodic flights without jobs
            from_slot, starts = self._live(f, parent)
            posted = self._users.get(f.root_id)
            users = None
            if posted is not None and posted[1] > f.users_used_s:
                users, f.users_used_s = posted[0], posted[1]
                entry["users"] = f"posted {posted[2]}"
            request = ReplanRequest(
                parent_id=parent.id, from_slot=from_slot, users=users, start_positions=starts,
                compare_cold=False, asked={"periodic": True, "flight_id": f.id, "slot": slot},
            )  # fmt: skip
            record = await run_in_threadpool(self._submit, request, parent.plan.scenario)
            entry["plan_id"] = record.id
            self.bus.publish("flight.replan", {"slot": slot, "parent_id": parent.id,
                             "version": record.version}, flight_id=f.id, plan_id=record.id)  # fmt: skip
            await self.jobs.wait(record.id)
            record = await run_in_threadpool(self.fleet.plans.get_plan, record.id)
            if record.status != "done":
                entry.update(status=record.status, error=record.error)
            elif f.status != "flying":
                entry["status"] = "planned after the flight"
            else:
                swap = await self.swap(f.id, record.id, by="periodic re-plan")
                entry.update(status=f"swap {swap['status']}", swap_id=swap["id"])
        except (GcqapError, ServiceError) as exc:
            entry.update(status="failed", error=error_out(exc).model_dump(exclude_none=True))
        finally:
            f.replanning = False
            entry["finished"] = _utc()
            self.bus.publish("flight.replan_done", {k: entry[k] for k in ("slot", "status",
                             "swap_id")}, flight_id=f.id, plan_id=entry["plan_id"])  # fmt: skip

    def _submit(self, request: ReplanRequest, parent: Scenario) -> PlanRecord:
        assert self.jobs is not None
        scenario = request.scenario(parent)
        check_limits(scenario, oracle=request.oracle, limits=self.limits)
        return self.jobs.submit_replan(request, scenario, submitted_by="periodic re-plan")


def _needs(mission: UavMission, accel_m_s2: float | None) -> FlightNeeds:
    """What ``mission`` asks of its vehicle: its speed, the acceleration its timing assumes and
    its highest item above home."""
    heights = [it.z for it in mission.mission
               if it.command in (MavCmd.NAV_TAKEOFF, MavCmd.NAV_WAYPOINT)]  # fmt: skip
    return FlightNeeds(speed_m_s=mission.speed_m_s, accel_m_s2=accel_m_s2,
                       altitude_m=max(heights, default=0.0))  # fmt: skip


def _limits_doc(limits: VehicleLimits) -> dict[str, Any]:
    return {"autopilot": limits.autopilot, "max_speed_m_s": limits.max_speed_m_s,
            "max_accel_m_s2": limits.max_accel_m_s2, "max_alt_m": limits.max_alt_m,
            "parameters": {name: raw for name, raw in limits.sources.values()}}  # fmt: skip


def _predicted(plan: Plan) -> dict[str, float]:
    e = plan.evaluation
    return {"priority": e.outage_priority, "non_priority": e.outage_non_priority,
            "network": e.outage_network}  # fmt: skip


__all__ = ["COMMANDS", "Flights", "NotReady"]
