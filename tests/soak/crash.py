"""Crash consistency: ``kill -9`` of the service at random points of plan jobs, uploads and
flights, on SQLite and on PostgreSQL, then a restart on the same database.

Four simulated vehicles run in their own process the whole time (they keep flying across the
service's restarts): two take uploads, two fly. Each cycle starts the service, checks what the
last kill left, then sets three drivers going at once (a batch of small plan jobs; uploads of a
done plan one after another; flights of another done plan one after another), and at a random
moment takes a snapshot of every record (plans, uploads, flights) and kills the service with
SIGKILL. After the restart:

- every record the snapshot saw finished is still there, unchanged in status (a done plan still
  serves its plan JSON): 0 lost;
- no record is left queued or running: every one the kill cut short is ``interrupted``, and each
  interrupted plan job runs again to ``done`` with ``POST /v1/plans/{id}/rerun``;
- every vehicle's link is up again within 30 s (the service re-opens the links it stored);
- on SQLite, ``PRAGMA integrity_check`` of the file, taken while the service is dead, says ok.
"""

from __future__ import annotations

import asyncio
import random
import sqlite3
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from tests.soak.harness import (
    START_TIMEOUT_S,
    UNFINISHED,
    auth,
    finished,
    links_up,
    make_keys,
    register_vehicles,
    serve,
)
from tests.soak.report import Row
from tests.support.postgres import PostgresServer, why_unavailable
from tests.support.rest import SIM_SPEED_M_S, SMALL_SCENARIO, small_body
from tests.support.service import vehicles

FINISHED = {"done", "failed", "cancelled", "aborted"}
RELINK_S = 30.0


@dataclass(frozen=True, slots=True)
class Targets:
    plans: int
    uploads: int
    flights: int
    plans_per_cycle: int = 10
    max_cycles: int = 40
    kill_after_s: tuple[float, float] = (0.3, 10.0)  # the kill's random moment, from the start


FULL = Targets(plans=100, uploads=100, flights=20)
QUICK = Targets(
    plans=3, uploads=2, flights=1, plans_per_cycle=3, max_cycles=1, kill_after_s=(1.5, 3.0)
)  # while the flight flies


@dataclass
class Tally:
    kills: int = 0
    plans: int = 0
    uploads: int = 0
    flights: int = 0
    finished_seen: int = 0
    lost: list[str] = field(default_factory=list)
    cut_short: int = 0
    interrupted: dict[str, int] = field(default_factory=dict)
    left_unfinished: list[str] = field(default_factory=list)
    reruns: int = 0
    reruns_failed: list[str] = field(default_factory=list)
    relinks: int = 0
    relinks_failed: int = 0
    relink_s: list[float] = field(default_factory=list)
    integrity: int = 0
    integrity_failed: list[str] = field(default_factory=list)
    restart_s: list[float] = field(default_factory=list)


Snapshot = dict[str, tuple[str, str]]  # "plan:ID" -> (kind, status)


async def snapshot(http: httpx.AsyncClient, upload_plan: str, flight_plan: str) -> Snapshot:
    """Every plan job, upload and flight with its status, as the service reports them now."""
    out: Snapshot = {}
    plans = (await http.get("/plans", params={"limit": 1000})).json()
    out.update({f"plan:{p['id']}": ("plan", p["status"]) for p in plans})
    for plan_id in (upload_plan, flight_plan):
        ups = (await http.get(f"/plans/{plan_id}/uploads", params={"limit": 1000})).json()
        out.update({f"upload:{u['id']}": ("upload", u["status"]) for u in ups})
    flights = (await http.get("/flights", params={"limit": 1000})).json()
    out.update({f"flight:{f['id']}": ("flight", f["status"]) for f in flights})
    return out


async def _plans_driver(http: httpx.AsyncClient, rng: random.Random, n: int, t: Tally) -> None:
    for _ in range(n):
        episodes = rng.choice((5, 20, 60))
        learning = {"episodes": episodes, "slots_per_episode": 10, "eval_rollouts": 2}
        body = small_body(
            seed=rng.randrange(1000), scenario={**SMALL_SCENARIO, "learning": learning}
        )
        r = await http.post("/plans", json=body)
        if r.status_code == 202:
            t.plans += 1


async def _uploads_driver(
    http: httpx.AsyncClient, plan_id: str, vehicles: list[str], t: Tally, stop_at: int
) -> None:
    body = {
        "assignments": [{"uav": i, "vehicle_id": v} for i, v in enumerate(vehicles)],
        "fence": True,
        "rally": True,
    }
    while t.uploads < stop_at:
        r = await http.post(f"/plans/{plan_id}/uploads", json=body)
        if r.status_code == 409:  # a vehicle still busy (an upload the kill cut short)
            await asyncio.sleep(0.1)
            continue
        r.raise_for_status()
        t.uploads += 1
        await finished(http, f"/uploads/{r.json()['id']}")


async def _ready(http: httpx.AsyncClient, vehicles: list[str]) -> None:
    """Until every vehicle of ``vehicles`` is up, disarmed and in sync (a flight cut short by a
    kill flies on to its end and lands)."""
    while True:
        r = await http.get("/vehicles")
        state = {v["id"]: v for v in r.json()} if r.status_code == 200 else {}
        if all(
            v in state
            and state[v]["link"] == "up"
            and state[v]["armed"] is False
            and state[v]["in_sync"]
            for v in vehicles
        ):
            return
        await asyncio.sleep(0.1)


async def _flights_driver(
    http: httpx.AsyncClient, plan_id: str, vehicles: list[str], t: Tally, stop_at: int
) -> None:
    body = {
        "plan_id": plan_id,
        "assignments": [{"uav": i, "vehicle_id": v} for i, v in enumerate(vehicles)],
    }
    while t.flights < stop_at:
        await _ready(http, vehicles)
        r = await http.post("/flights", json=body)
        if r.status_code == 409:  # not ready yet (position stale, ...)
            await asyncio.sleep(0.2)
            continue
        r.raise_for_status()
        t.flights += 1
        await finished(http, f"/flights/{r.json()['id']}")


async def _check_after(
    http: httpx.AsyncClient, before: Snapshot, upload_plan: str, flight_plan: str, t: Tally
) -> None:
    after = await snapshot(http, upload_plan, flight_plan)
    for ident, (kind, status) in before.items():
        now = after.get(ident, (kind, "missing"))[1]
        if status in FINISHED:
            t.finished_seen += 1
            if now != status:
                t.lost.append(f"{ident} {status} -> {now}")
            elif kind == "plan" and status == "done":
                r = await http.get(f"/plans/{ident.split(':')[1]}/plan")
                if r.status_code != 200 or not r.content:
                    t.lost.append(f"{ident}: plan JSON {r.status_code}")
        elif status in UNFINISHED:
            t.cut_short += 1
    for ident, (kind, status) in after.items():
        if status in UNFINISHED:
            t.left_unfinished.append(f"{ident} {status}")
        elif status == "interrupted":
            was = before.get(ident, (kind, "?"))[1]
            if was == "interrupted":
                continue
            t.interrupted[kind] = t.interrupted.get(kind, 0) + 1
            if kind == "plan":
                plan_id = ident.split(":")[1]
                r = await http.post(f"/plans/{plan_id}/rerun", params={"wait": "true"})
                t.reruns += 1
                if r.status_code != 200 or r.json().get("status") != "done":
                    t.reruns_failed.append(f"{plan_id}: {r.status_code}")


def _integrity(db_file: Path, t: Tally) -> None:
    with sqlite3.connect(db_file) as conn:
        verdict = conn.execute("PRAGMA integrity_check").fetchone()[0]
    t.integrity += 1
    if verdict != "ok":
        t.integrity_failed.append(str(verdict)[:100])


async def _campaign(database_url: str, db_file: Path | None, targets: Targets, seed: int) -> Tally:
    t = Tally()
    rng = random.Random(seed)
    keys = make_keys(database_url)
    key = keys["operator"][1]
    env = {
        "GCQAP_MAX_QUEUED_JOBS": "100",
        "GCQAP_RATE_PER_KEY": "100000",
        "GCQAP_LINK_TIMEOUT_S": "2",
    }
    svc = serve(database_url, env)
    with vehicles(4, speedup=100.0, max_speed_m_s=SIM_SPEED_M_S) as sims:
        async with httpx.AsyncClient(base_url=svc.base_url, headers=auth(key), timeout=60) as http:
            await asyncio.to_thread(svc.start, START_TIMEOUT_S)
            ids = await register_vehicles(http, sims)
            plans = []
            for s in (seed, seed + 1):
                r = await http.post("/plans", params={"wait": "true"}, json=small_body(seed=s))
                r.raise_for_status()
                plans.append(r.json()["id"])
            upload_plan, flight_plan = plans
            first = await http.post(
                f"/plans/{flight_plan}/uploads",
                json={"assignments": [{"uav": i, "vehicle_id": v} for i, v in enumerate(ids[2:])]},
            )
            first.raise_for_status()
            await finished(http, f"/uploads/{first.json()['id']}")
            before: Snapshot | None = None

            async def restart_and_check(before: Snapshot) -> None:
                t0 = time.monotonic()
                await asyncio.to_thread(svc.start, START_TIMEOUT_S)
                t.restart_s.append(time.monotonic() - t0)
                t0 = time.monotonic()
                up = await links_up(http, ids, RELINK_S)
                t.relinks += len(ids)
                t.relinks_failed += 0 if up else len(ids)
                t.relink_s.append(time.monotonic() - t0)
                await _check_after(http, before, upload_plan, flight_plan, t)

            for _cycle in range(targets.max_cycles):
                if before is not None:
                    await restart_and_check(before)
                    before = None
                if (
                    t.plans >= targets.plans
                    and t.uploads >= targets.uploads
                    and t.flights >= targets.flights
                ):
                    break
                per_cycle_uploads = max(1, targets.uploads // 5)
                drivers = [
                    asyncio.create_task(
                        _plans_driver(
                            http, rng, min(targets.plans_per_cycle, targets.plans - t.plans), t
                        )
                    ),
                    asyncio.create_task(
                        _uploads_driver(
                            http,
                            upload_plan,
                            ids[:2],
                            t,
                            min(targets.uploads, t.uploads + per_cycle_uploads),
                        )
                    ),
                    asyncio.create_task(
                        _flights_driver(
                            http, flight_plan, ids[2:], t, min(targets.flights, t.flights + 3)
                        )
                    ),
                ]
                await asyncio.sleep(rng.uniform(*targets.kill_after_s))  # the kill's moment
                before = await snapshot(http, upload_plan, flight_plan)
                svc.kill()
                t.kills += 1
                for d in drivers:
                    d.cancel()
                await asyncio.gather(*drivers, return_exceptions=True)
                if db_file is not None:
                    _integrity(db_file, t)
            if before is not None:
                await restart_and_check(before)
            svc.stop()
    return t


def _rows(backend: str, t: Tally) -> list[Row]:
    kinds = ", ".join(f"{k} {v}" for k, v in sorted(t.interrupted.items())) or "none"
    return [
        Row(
            part="crash consistency",
            check=f"{backend}: finished records kept across kill -9",
            cases=t.finished_seen,
            failures=len(t.lost),
            note=f"{t.kills} kills over {t.plans} plan jobs, {t.uploads} uploads, {t.flights} "
            f"flights" + (f"; lost: {t.lost[:3]}" if t.lost else ""),
        ),
        Row(
            part="crash consistency",
            check=f"{backend}: cut-short jobs interrupted, plans re-run to done",
            cases=t.cut_short + t.reruns,
            failures=len(t.left_unfinished) + len(t.reruns_failed),
            note=f"interrupted: {kinds}; {t.reruns} re-runs"
            + (f"; left unfinished {t.left_unfinished[:3]}" if t.left_unfinished else "")
            + (f"; re-runs failed {t.reruns_failed[:3]}" if t.reruns_failed else ""),
        ),
        Row(
            part="crash consistency",
            check=f"{backend}: vehicles re-linked after restart",
            cases=t.relinks,
            failures=t.relinks_failed,
            times_s=tuple(t.relink_s),
            note="restart to health: p50 "
            f"{sorted(t.restart_s)[len(t.restart_s) // 2] if t.restart_s else 0:.1f} s",
        ),
    ]


async def run_crash_consistency(quick: bool, seed: int) -> list[Row]:
    targets = QUICK if quick else FULL
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="gcqap-soak-crash-") as tmp:
        db_file = Path(tmp) / "crash.db"
        t = await _campaign(f"sqlite:///{db_file}", db_file, targets, seed)
        rows += _rows("SQLite", t)
        rows.append(
            Row(
                part="crash consistency",
                check="SQLite: PRAGMA integrity_check ok",
                cases=t.integrity,
                failures=len(t.integrity_failed),
                note="; ".join(t.integrity_failed[:2]),
            )
        )
    if quick:
        return rows
    reason = why_unavailable()
    if reason is not None:
        rows.append(
            Row(
                part="crash consistency",
                check="PostgreSQL: not run",
                cases=0,
                failures=0,
                note=reason,
            )
        )
        return rows
    with PostgresServer() as pg:
        url = pg.create_database("soak")
        rows += _rows("PostgreSQL", await _campaign(url, None, targets, seed + 7))
    return rows


__all__ = ["FULL", "QUICK", "Targets", "run_crash_consistency", "snapshot"]
