"""The registered vehicles: their links, what they hold, and uploads to them.

:class:`Fleet` opens one :class:`~api.services.links.VehicleLink` per registered vehicle when the service
starts (re-linking after a restart) and when one is registered. It answers ``in_sync``: whether
the vehicle holds exactly the plan (plan id, upload id) the service last uploaded to it --
compared by the plan ids the vehicle reports in MISSION_CURRENT (mission, fence, rally) when it
reports them, else by downloading its plans and comparing them item by item.

An upload job sends each assigned UAV's mission, then fence, then rally points over the
vehicle's own link (the library's verified upload: accepted only if read back equal), stopping a
vehicle at its first plan not accepted; the vehicle's ``held`` plan is cleared before and set only
once every plan was accepted, so a half plan is never taken for the plan.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from api.core.addresses import check_vehicle_url
from api.core.events import EventBus
from api.db.fleet import FleetStore, FlightRecord, UploadRecord, VehicleRecord
from api.db.plans import PlanStore
from api.db.tables import UploadStatus
from api.services.errors import Conflict, LinkNotUp, PlanNotReady, UnknownResource, error_doc
from api.services.links import VehicleLink
from gcqap_mission.errors import ConfigError, MavlinkError
from gcqap_mission.mavlink.client import UploadResult, compare_plans
from gcqap_mission.mission.convert import UavMission, plan_to_missions
from gcqap_mission.mission.items import MissionType
from gcqap_mission.planner import Plan

_log = logging.getLogger(__name__)

TYPE_NAMES: dict[int, str] = {
    MissionType.MISSION: "mission",
    MissionType.FENCE: "fence",
    MissionType.RALLY: "rally",
}


@dataclass(frozen=True, slots=True)
class Assignment:
    uav: int
    vehicle_id: str


def unregistered(i: int, vehicle_id: str) -> ConfigError:
    """Entry ``i`` of a body's ``assignments`` names a vehicle that is not registered: that
    field is wrong (422), not the route (404 is for the ids of the path)."""
    return ConfigError(
        f"no vehicle {vehicle_id!r} is registered", field=f"assignments.{i}.vehicle_id"
    )


class Fleet:
    def __init__(
        self,
        plans: PlanStore,
        *,
        bus: EventBus,
        vehicle_hosts: Sequence[str],
        signing_key: str | None,
        link_timeout_s: float,
        upload_timeout_s: float,
    ) -> None:
        self.plans = plans
        self.store = FleetStore(plans.db)
        self.bus = bus
        self.vehicle_hosts = list(vehicle_hosts)
        self.signing_key = None if signing_key is None else bytes.fromhex(signing_key)
        self.link_timeout_s = link_timeout_s
        self.upload_timeout_s = upload_timeout_s
        self.links: dict[str, VehicleLink] = {}
        self._missions: dict[str, tuple[UavMission, ...]] = {}
        self._tasks: set[asyncio.Task[None]] = set()
        self._busy: set[str] = set()  # vehicles in an upload or a flight start
        self._held_at: dict[str, float] = {}  # monotonic time the held plan was set

    # --- lifecycle -----------------------------------------------------------------------------
    async def start(self) -> None:
        stale = await asyncio.to_thread(self.store.interrupt_unfinished)
        if stale:
            _log.warning(
                "%d upload job(s) or flight(s) from an earlier run marked interrupted", stale
            )
        for v in await asyncio.to_thread(self.store.vehicles):
            await self._open(v)

    async def close(self) -> None:
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        for link in self.links.values():
            await link.close()
        self.links.clear()

    def spawn(self, coro: Any) -> asyncio.Task[None]:
        task: asyncio.Task[None] = asyncio.create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    def _on_link(self, vehicle_id: str, event: str, data: dict[str, Any]) -> None:
        self.bus.publish(f"vehicle.{event}", data, vehicle_id=vehicle_id)

    async def _open(self, v: VehicleRecord) -> VehicleLink:
        link = VehicleLink(
            v.id,
            v.url,
            v.system_id,
            signing_key=self.signing_key if v.signing else None,
            link_timeout_s=self.link_timeout_s,
            upload_timeout_s=self.upload_timeout_s,
            listener=self._on_link,
        )
        await link.open()
        self.links[v.id] = link
        return link

    # --- registry ------------------------------------------------------------------------------
    async def register(
        self, *, name: str, url: str, system_id: int, signing: bool
    ) -> VehicleRecord:
        check_vehicle_url(url, self.vehicle_hosts, field="url")
        if signing and self.signing_key is None:
            raise ConfigError(
                "signing asked but the service has no GCQAP_SIGNING_KEY", field="signing"
            )
        record = await asyncio.to_thread(
            lambda: self.store.create_vehicle(
                name=name, url=url, system_id=system_id, signing=signing
            )
        )
        try:
            await self._open(record)
        except Exception:
            await asyncio.to_thread(self.store.delete_vehicle, record.id)
            raise
        self.bus.publish("vehicle.registered", {"name": name}, vehicle_id=record.id)
        return record

    async def remove(self, vehicle_id: str) -> None:
        if vehicle_id in self._busy:
            raise Conflict(f"vehicle {vehicle_id} is busy (an upload or a flight start)")
        await asyncio.to_thread(self.store.delete_vehicle, vehicle_id)
        link = self.links.pop(vehicle_id, None)
        if link is not None:
            await link.close()
        self.bus.publish("vehicle.removed", {}, vehicle_id=vehicle_id)

    async def vehicles(self) -> list[VehicleRecord]:
        """Every registered vehicle's record."""
        return await asyncio.to_thread(self.store.vehicles)

    async def vehicle(self, vehicle_id: str) -> VehicleRecord:
        """A registered vehicle's record (UnknownResource if there is none)."""
        return await asyncio.to_thread(self.store.vehicle, vehicle_id)

    async def uploads(self, plan_id: str, limit: int) -> list[UploadRecord]:
        """A plan's upload jobs, newest first (UnknownPlan for an unknown plan)."""
        await asyncio.to_thread(self.plans.get_plan, plan_id)
        return await asyncio.to_thread(self.store.uploads, plan_id, limit)

    async def upload(self, upload_id: str) -> UploadRecord:
        """An upload job (UnknownResource if there is none)."""
        return await asyncio.to_thread(self.store.upload, upload_id)

    async def flights(self, plan_id: str | None, limit: int) -> list[FlightRecord]:
        """Stored flights (of ``plan_id``, or all), newest first."""
        return await asyncio.to_thread(self.store.flights, plan_id, limit)

    def link(self, vehicle_id: str) -> VehicleLink:
        link = self.links.get(vehicle_id)
        if link is None:
            raise UnknownResource("vehicle", vehicle_id)
        return link

    # --- what a vehicle holds -------------------------------------------------------------------
    async def missions(self, plan_id: str) -> tuple[UavMission, ...]:
        cached = self._missions.get(plan_id)
        if cached is not None:
            return cached

        def load() -> tuple[UavMission, ...]:
            text = self.plans.plan_json(plan_id)
            if text is None:
                raise PlanNotReady(plan_id, self.plans.get_plan(plan_id).status)
            return plan_to_missions(Plan.from_json(text))

        missions = await asyncio.to_thread(load)
        self._missions[plan_id] = missions
        return missions

    async def in_sync(self, v: VehicleRecord) -> dict[str, Any]:
        """``{"in_sync": bool | None, "method": ..., "reason": ...}`` (None: cannot tell now)."""
        held = v.held
        if held is None:
            return {
                "in_sync": False,
                "method": None,
                "reason": "the service has uploaded no plan to this vehicle",
            }
        link = self.links.get(v.id)
        if link is None or link.state.link != "up":
            return {"in_sync": None, "method": None, "reason": "the link is not up"}
        ids = link.state.reported_ids
        reported_at = link.state.reported_at_s
        fresh = reported_at is not None and reported_at > self._held_at.get(v.id, -1.0)
        if ids is not None and fresh:
            for name in ("mission", "fence", "rally"):
                want = held["ids"].get(name)
                if want and ids.get(name) != want:
                    return {
                        "in_sync": False,
                        "method": "mission_ids",
                        "reason": f"the vehicle reports {name} plan id {ids.get(name)}, "
                        f"the service uploaded {want}",
                    }
            return {"in_sync": True, "method": "mission_ids", "reason": None}
        # The vehicle reports no plan ids (or none since the upload): download and compare.
        missions = {m.uav: m for m in await self.missions(held["plan_id"])}
        m = missions[held["uav"]]
        mission = m.mission
        if held.get("current_item") is not None:  # switched in flight: entered at that item
            mission = tuple(
                dataclasses.replace(it, current=int(it.seq == held["current_item"]))
                for it in mission
            )
        expected: list[tuple[int, tuple[Any, ...]]] = [(MissionType.MISSION, mission)]
        if held.get("fence") and m.fence:
            expected.append((MissionType.FENCE, m.fence))
        if held.get("rally") and m.rally:
            expected.append((MissionType.RALLY, m.rally))
        assert link.client is not None
        try:
            for kind, items in expected:
                got = await link.client.download(kind)
                compare_plans(items, got.items)
        except MavlinkError as exc:
            return {
                "in_sync": False,
                "method": "download",
                "reason": f"{TYPE_NAMES.get(kind, str(kind))}: {exc}",
            }
        return {"in_sync": True, "method": "download", "reason": None}

    # --- uploads -------------------------------------------------------------------------------
    async def start_upload(
        self,
        plan_id: str,
        assignments: Sequence[Assignment],
        *,
        fence: bool,
        rally: bool,
        submitted_by: str | None,
    ) -> UploadRecord:
        missions = {m.uav: m for m in await self.missions(plan_id)}
        seen: set[str] = set()
        vehicles: list[dict[str, Any]] = []
        for i, a in enumerate(assignments):
            if a.uav not in missions:
                raise ConfigError(
                    f"the plan has no UAV {a.uav} (it has {', '.join(map(str, missions))})",
                    field=f"assignments.{i}.uav",
                )
            if a.vehicle_id not in self.links:
                raise unregistered(i, a.vehicle_id)
            if a.vehicle_id in seen:
                raise ConfigError(
                    "a vehicle can fly one UAV only", field=f"assignments.{i}.vehicle_id"
                )
            if a.vehicle_id in self._busy:
                raise Conflict(
                    f"vehicle {a.vehicle_id} is busy", field=f"assignments.{i}.vehicle_id"
                )
            state = self.links[a.vehicle_id].state
            if state.link != "up":  # it would only time out: say why now, and send nothing
                raise LinkNotUp(
                    a.vehicle_id,
                    link=state.link,
                    since=state.link_since_text,
                    field=f"assignments.{i}.vehicle_id",
                )
            seen.add(a.vehicle_id)
            vehicles.append(
                {
                    "vehicle_id": a.vehicle_id,
                    "uav": a.uav,
                    "status": "pending",
                    "step": None,
                    "accepted": False,
                    "results": [],
                    "error": None,
                    "duration_s": None,
                }
            )
        doc = {
            "fence": fence,
            "rally": rally,
            "vehicles": vehicles,
            "accepted": None,
            "duration_s": None,
        }
        job = await asyncio.to_thread(
            lambda: self.store.create_upload(
                plan_id=plan_id, status="running", submitted_by=submitted_by, doc=doc
            )
        )
        self._busy |= seen
        self.spawn(self._run_upload(job.id, plan_id, missions, doc))
        self.bus.publish(
            "upload.started", {"vehicles": len(vehicles)}, plan_id=plan_id, upload_id=job.id
        )
        return job

    async def _run_upload(
        self, upload_id: str, plan_id: str, missions: dict[int, UavMission], doc: dict[str, Any]
    ) -> None:
        t0 = time.monotonic()
        lock = asyncio.Lock()

        async def save() -> None:
            async with lock:
                await asyncio.to_thread(
                    lambda: self.store.set_upload(upload_id, status="running", doc=doc)
                )

        async def one(entry: dict[str, Any]) -> None:
            vid = entry["vehicle_id"]
            link = self.links[vid]
            m = missions[entry["uav"]]
            start = time.monotonic()
            await asyncio.to_thread(self.store.set_held, vid, None)  # in transition
            plans: list[tuple[int, tuple[Any, ...]]] = [(MissionType.MISSION, m.mission)]
            if doc["fence"] and m.fence:
                plans.append((MissionType.FENCE, m.fence))
            if doc["rally"] and m.rally:
                plans.append((MissionType.RALLY, m.rally))
            entry["status"] = "uploading"
            ids: dict[str, int] = {}
            try:
                assert link.client is not None
                for kind, items in plans:
                    entry["step"] = TYPE_NAMES[kind]
                    await save()
                    self.bus.publish(
                        "upload.progress",
                        {"vehicle_id": vid, "step": entry["step"]},
                        plan_id=plan_id,
                        upload_id=upload_id,
                        vehicle_id=vid,
                    )
                    result = await link.client.upload(items, kind)
                    entry["results"].append(_result(result))
                    if not result.accepted:
                        break
                    ids[TYPE_NAMES[kind]] = result.plan_id
            except MavlinkError as exc:
                entry["error"] = error_doc(exc)
            accepted = (
                entry["error"] is None
                and all(r["accepted"] for r in entry["results"])
                and len(entry["results"]) == len(plans)
            )
            if not accepted and entry["error"] is None:
                bad = next((r for r in entry["results"] if not r["accepted"]), None)
                entry["error"] = None if bad is None else bad["error"]
            entry["accepted"] = accepted
            entry["status"] = "done" if accepted else "failed"
            entry["step"] = None
            entry["duration_s"] = round(time.monotonic() - start, 6)
            if accepted:
                held = {
                    "plan_id": plan_id,
                    "upload_id": upload_id,
                    "uav": entry["uav"],
                    "fence": bool(doc["fence"] and m.fence),
                    "rally": bool(doc["rally"] and m.rally),
                    "ids": ids,
                }
                await asyncio.to_thread(self.store.set_held, vid, held)
                self._held_at[vid] = time.monotonic()
            retries = sum(int(r["retries"]) for r in entry["results"])
            self.bus.publish(
                "upload.vehicle_done",
                {"vehicle_id": vid, "accepted": accepted, "retries": retries},
                plan_id=plan_id,
                upload_id=upload_id,
                vehicle_id=vid,
            )

        try:
            await asyncio.gather(*(one(e) for e in doc["vehicles"]))
            doc["accepted"] = all(e["accepted"] for e in doc["vehicles"])
            doc["duration_s"] = round(time.monotonic() - t0, 6)
            status: UploadStatus = "done" if doc["accepted"] else "failed"
            await asyncio.to_thread(
                lambda: self.store.set_upload(upload_id, status=status, doc=doc, finished=True)
            )
            self.bus.publish(
                "upload.done",
                {"accepted": doc["accepted"], "status": status},
                plan_id=plan_id,
                upload_id=upload_id,
            )
        except asyncio.CancelledError:
            self.store.set_upload(upload_id, status="interrupted", doc=doc, finished=True)
            raise
        finally:
            for e in doc["vehicles"]:
                self._busy.discard(e["vehicle_id"])


def _result(r: UploadResult) -> dict[str, Any]:
    return {
        "mission_type": TYPE_NAMES.get(r.mission_type, str(r.mission_type)),
        "accepted": r.accepted,
        "items": len(r.items),
        "plan_id": r.plan_id,
        "duration_s": round(r.duration_s, 6),
        "retries": r.retries,
        "attempts": r.attempts,
        "rounds": r.rounds,
        "error": None if r.error is None else error_doc(r.error),
    }


__all__ = ["Assignment", "Fleet", "unregistered"]
