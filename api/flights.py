"""Flights: a plan flown by registered vehicles, started together and followed.

``start`` first checks every vehicle (link up, holds this plan's UAV and is in sync, disarmed,
position known, not flying or busy); if any fails, :class:`NotReady` lists the reasons per
vehicle and nothing is sent to any. Otherwise it arms every vehicle at once, then sends every
MISSION_START back to back and reports the spread of the acknowledged start times. A monitor
follows each vehicle (positions on the vehicle's clock, reached items, link lost) until every
vehicle has landed or is lost; :meth:`Flights.view` adds the flown-against-planned outage and the
schedule lag (:mod:`api.flown`).
"""

from __future__ import annotations

import asyncio
import datetime as dt
import functools
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from fastapi.concurrency import run_in_threadpool

from api import telemetry as tm
from api.events import EventBus
from api.exceptions import Conflict, NotReady, UnknownResource
from api.fleet import Assignment, Fleet
from api.flown import TrackPoint, flown_vs_planned, schedule_lag, slot_samples
from api.links import Position, VehicleLink
from api.store import JobDoc
from gcqap_mission.errors import ConfigError
from gcqap_mission.mission.convert import UavMission
from gcqap_mission.planner import Plan

_log = logging.getLogger(__name__)

POSITION_MAX_AGE_S = 5.0
#: GLOBAL_POSITION_INT interval asked of flying vehicles (SET_MESSAGE_INTERVAL), for the track.
TRACK_INTERVAL_US = 20_000
COMMANDS = {"pause", "resume", "rtl", "land"}


@dataclass(slots=True)
class _Vehicle:
    vehicle_id: str
    uav: int
    link: VehicleLink
    mission: UavMission
    state: str = "starting"
    reached_from: int = 0  # index into link.state.reached at the start
    track: list[TrackPoint] = field(default_factory=list)
    was_armed: bool = False
    stop: Any = None
    left_mission_s: float | None = None  # vehicle clock when it went to RTL or landing


@dataclass(slots=True)
class _Flight:
    id: str
    plan_id: str
    plan: Plan
    vehicles: dict[str, _Vehicle]
    doc: dict[str, Any]
    status: str = "flying"
    task: asyncio.Task[None] | None = None


def _utc() -> str:
    return dt.datetime.now(dt.UTC).isoformat().replace("+00:00", "Z")


class Flights:
    def __init__(self, fleet: Fleet, *, bus: EventBus) -> None:
        self.fleet = fleet
        self.bus = bus
        self.active: dict[str, _Flight] = {}
        self._plans: dict[str, Plan] = {}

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
        out = []
        seen: set[str] = set()
        for i, a in enumerate(assignments):
            if a.uav not in missions:
                raise ConfigError(f"the plan has no UAV {a.uav}", field=f"assignments.{i}.uav")
            if a.vehicle_id in seen:
                raise ConfigError("a vehicle can fly one UAV only",
                                  field=f"assignments.{i}.vehicle_id")  # fmt: skip
            seen.add(a.vehicle_id)
            record = await run_in_threadpool(self.fleet.store.vehicle, a.vehicle_id)
            link = self.fleet.links.get(a.vehicle_id)
            reasons: list[str] = []
            s = None if link is None else link.state
            if s is None or s.link != "up":
                reasons.append(f"link {'closed' if s is None else s.link}")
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
            out.append({"vehicle_id": a.vehicle_id, "uav": a.uav, "ready": not reasons,
                        "reasons": reasons})  # fmt: skip
        return out

    async def start(
        self, plan_id: str, assignments: Sequence[Assignment], *, submitted_by: str | None
    ) -> JobDoc:
        checks = await self.readiness(plan_id, assignments)
        if not all(c["ready"] for c in checks):
            bad = [c for c in checks if not c["ready"]]
            raise NotReady(f"{len(bad)} of {len(checks)} vehicles are not ready; nothing was sent",
                           checks)  # fmt: skip
        plan = await self._plan(plan_id)
        missions = {m.uav: m for m in await self.fleet.missions(plan_id)}
        vehicles = {
            a.vehicle_id: _Vehicle(
                a.vehicle_id, a.uav, self.fleet.links[a.vehicle_id], missions[a.uav]
            )  # fmt: skip
            for a in assignments
        }
        for v in vehicles.values():
            v.reached_from = len(v.link.state.reached)
            await v.link.command(511, (float(tm.GLOBAL_POSITION_INT), float(TRACK_INTERVAL_US)))

        # Arm every vehicle at once; if one refuses, disarm the others and stop there.
        arms = await asyncio.gather(*(v.link.command(tm.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
                                      for v in vehicles.values()))  # fmt: skip
        start: dict[str, Any] = {
            "arm": {vid: a.result for vid, a in zip(vehicles, arms, strict=True)}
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
               "start": start, "commands": [], "vehicles": []}  # fmt: skip
        job = await run_in_threadpool(
            lambda: self.fleet.store.create_flight(
                plan_id=plan_id, status=status, submitted_by=submitted_by, doc=doc
            )  # fmt: skip
        )
        flight = _Flight(job.id, plan_id, plan, vehicles, doc, status)
        doc["vehicles"] = self._vehicle_docs(flight)
        if status == "flying":
            self.active[job.id] = flight
            flight.task = self.fleet.spawn(self._monitor(flight))
        else:
            self._detach(flight)
        await run_in_threadpool(lambda: self.fleet.store.set_flight(job.id, status=status, doc=doc,
                                                                     finished=status != "flying"))  # fmt: skip
        self.bus.publish(f"flight.{status}", {"start": start}, flight_id=job.id, plan_id=plan_id)
        return await run_in_threadpool(self.fleet.store.flight, job.id)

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
            done = all(v.state in ("landed", "lost") for v in f.vehicles.values())
            now = time.monotonic()
            if changed or done or now - last_saved > 2.0:
                last_saved = now
                f.doc["vehicles"] = self._vehicle_docs(f)
                if done:
                    f.status = "done"
                    f.doc["result"] = await run_in_threadpool(self._analysis, f)
                    self._detach(f)
                    self.active.pop(f.id, None)
                await run_in_threadpool(
                    functools.partial(
                        self.fleet.store.set_flight, f.id, status=f.status, doc=f.doc, finished=done
                    )
                )
                if done:
                    self.bus.publish("flight.done", {"vehicles": {v.vehicle_id: v.state
                                     for v in f.vehicles.values()}}, flight_id=f.id,
                                     plan_id=f.plan_id)  # fmt: skip
                    return

    def _vehicle_docs(self, f: _Flight) -> list[dict[str, Any]]:
        out = []
        for v in f.vehicles.values():
            s = v.link.state
            reached = s.reached[v.reached_from :]
            t0, lag = schedule_lag(
                f.plan, v.uav, v.mission.mission, [(q, b) for q, _t, b in reached]
            )
            now_v = s.vehicle_time_s()
            slot = (
                None if t0 is None or now_v is None else int((now_v - t0) // f.plan.scenario.slot_s)
            )
            lags = [r["lag_s"] for r in lag if r["lag_s"] is not None]
            out.append({
                "vehicle_id": v.vehicle_id, "uav": v.uav, "state": v.state,
                "current_item": s.mission_seq, "items": len(v.mission.mission), "slot": slot,
                "slots": len(f.plan.trajectories[v.uav].positions_m),
                "reached": [{"seq": q, "time": t.isoformat().replace("+00:00", "Z")}
                            for q, t, _b in reached],
                "schedule_lag": lag,
                "max_lag_s": None if not lags else max(lags, key=abs),
                "mean_lag_s": None if not lags else round(sum(lags) / len(lags), 3),
                "track_points": len(v.track),
                "t0_s": t0,
            })  # fmt: skip
        return out

    def _analysis(self, f: _Flight) -> dict[str, Any]:
        samples = {}
        tracks = {}
        for v in f.vehicles.values():
            reached = v.link.state.reached[v.reached_from :]
            t0, _lag = schedule_lag(
                f.plan, v.uav, v.mission.mission, [(q, b) for q, _t, b in reached]
            )
            per_slot = slot_samples(f.plan, t0, v.track, end_s=v.left_mission_s)
            samples[v.uav] = per_slot
            tracks[v.vehicle_id] = [None if p is None else
                                    [round(p.lat_deg, 7), round(p.lon_deg, 7), round(p.relative_alt_m, 2)]
                                    for p in per_slot]  # fmt: skip
        out = flown_vs_planned(f.plan, samples)
        out["tracks"] = tracks
        out["predicted"] = {"priority": f.plan.evaluation.outage_priority,
                            "non_priority": f.plan.evaluation.outage_non_priority,
                            "network": f.plan.evaluation.outage_network}  # fmt: skip
        return out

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


__all__ = ["COMMANDS", "Flights", "NotReady"]
