"""The campaign's drivers of the REST service: keys of every role made in-process on the store (as
``gcqap-mission keys create`` does), vehicles registered until their links are up, records waited
on until final. The processes themselves (the service, simulated vehicles, PostgreSQL) start
through :mod:`tests.support`.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

import httpx

from api.db.engine import Database
from api.db.keys import KeyStore
from api.db.tables import ROLES
from api.demo.processes import ServeProcess, clean_env

#: The service's start-up limit for the campaign: a loaded machine, a restart after SIGKILL.
START_TIMEOUT_S = 60.0
#: Job statuses that are not final yet (plan jobs, uploads, flights).
UNFINISHED = frozenset({"queued", "running", "flying"})
#: The campaign's service runs one planning worker (as the demo's does).
SERVICE_ENV = {"GCQAP_PLAN_WORKERS": "1"}


def serve(database_url: str, env: dict[str, str]) -> ServeProcess:
    """The campaign's ``gcqap-mission serve`` on ``database_url`` (not started yet): a fixed free
    port, :data:`SERVICE_ENV` and ``env`` its only ``GCQAP_`` settings; ``kill()`` is SIGKILL,
    ``start()`` again brings it back on the same port and database."""
    return ServeProcess(database_url, env=clean_env(**SERVICE_ENV, **env))


def make_keys(database_url: str) -> dict[str, tuple[str, str]]:
    """A key of every role in the store (creating its schema): role -> (key id, key)."""
    db = Database(database_url)
    try:
        out: dict[str, tuple[str, str]] = {}
        for role in ROLES:
            record, key = KeyStore(db).create_key(role=role, name=f"soak-{role}")
            out[role] = (record.id, key)
        return out
    finally:
        db.close()


def auth(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


async def register_vehicles(http: httpx.AsyncClient, urls: list[str]) -> list[str]:
    """Register each URL as vehicle ``sim-I`` (system id I); their ids, links up."""
    ids = []
    for i, url in enumerate(urls):
        body = {"name": f"sim-{i + 1}", "url": url, "system_id": i + 1}
        r = await http.post("/vehicles", json=body)
        r.raise_for_status()
        ids.append(r.json()["id"])
    await links_up(http, ids)
    return ids


async def finished(
    http: httpx.AsyncClient, path: str, timeout_s: float | None = None
) -> dict[str, Any]:
    """The record at ``path`` once its status is final; TimeoutError after ``timeout_s``."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        doc: dict[str, Any] = (await http.get(path)).json()
        if doc.get("status") not in UNFINISHED:
            return doc
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(f"{path} did not finish within {timeout_s:.0f} s")
        await asyncio.sleep(0.05)


async def links_up(http: httpx.AsyncClient, ids: list[str], timeout_s: float = 30.0) -> bool:
    """Wait until every vehicle of ``ids`` reports its link up; False on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r = await http.get("/vehicles")
        if r.status_code == 200:
            up = {v["id"] for v in r.json() if v["link"] == "up"}
            if set(ids) <= up:
                return True
        await asyncio.sleep(0.1)
    return False


__all__ = [
    "SERVICE_ENV",
    "START_TIMEOUT_S",
    "UNFINISHED",
    "auth",
    "finished",
    "links_up",
    "make_keys",
    "register_vehicles",
    "serve",
]
