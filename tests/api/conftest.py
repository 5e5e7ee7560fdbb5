"""Fixtures of the REST tests: an app on a temporary SQLite file, driven in-process over ASGI
(``make_client``), or ``gcqap-mission serve`` as a real uvicorn process on a free port
(``tests/api/served.py``)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import uuid
from collections.abc import AsyncIterator, Callable, Iterator
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest
from pg import PostgresServer, why_unavailable

from api.core.config import Settings
from api.main import create_app
from api.soak.harness import FAST_SCENARIO, silent_vehicle
from api.store import PlanStore

# Small enough to plan in well under a second (oracle off), big enough to be a real plan: the
# campaign's own fast scenario, one definition for both.
SMALL_SCENARIO: dict[str, Any] = FAST_SCENARIO
# Simulated vehicles that fly SMALL_SCENARIO's plans are as fast as those plans command: a slower
# vehicle fails the flight's readiness check (its MPC_XY_VEL_MAX below the mission's speed).
SIM_SPEED_M_S = float(SMALL_SCENARIO["v_max_m_s"])

# A job that trains for many seconds (tens of thousands of episodes): for progress and cancel.
LONG_SCENARIO: dict[str, Any] = {
    **SMALL_SCENARIO,
    "users": {"count": 200, "seed": 1},
    "learning": {"episodes": 20_000, "slots_per_episode": 200, "eval_rollouts": 2},
}


def small_body(**changes: Any) -> dict[str, Any]:
    body: dict[str, Any] = {"preset": "letter", "scenario": dict(SMALL_SCENARIO), "scheme": "qap",
                            "seed": 3, "oracle": False}  # fmt: skip
    body.update(changes)
    return body


def long_body(**changes: Any) -> dict[str, Any]:
    return small_body(scenario=dict(LONG_SCENARIO), **changes)


class ApiClient(httpx.AsyncClient):
    """An httpx client on ``/v1`` of an in-process app, with a key of ``role`` by default."""

    store: PlanStore
    app: Any

    def key(self, role: str, name: str | None = None) -> str:
        """A new key of ``role`` in the app's store."""
        return self.store.create_key(role=role, name=name or f"test-{role}")[1]

    def auth(self, role: str) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.key(role)}"}


ClientFactory = Callable[..., AbstractAsyncContextManager[ApiClient]]


SilentUrl = Callable[..., str]


@pytest.fixture
def silent_url() -> Iterator[SilentUrl]:
    """``silent_url(host="127.0.0.1")``: the ``udpout:`` URL of a UDP socket this test binds on
    a free port of ``host`` and keeps open (and silent) until it ends: a vehicle that never
    answers, at an address no one else's program can hold (no test sends to a port it did not
    open itself, such as 9 or a simulator's default 14540)."""
    with contextlib.ExitStack() as held:
        yield lambda host="127.0.0.1": held.enter_context(silent_vehicle(host))


@pytest.fixture
def db_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'plans.db'}"


@pytest.fixture
def make_client(db_url: str) -> ClientFactory:
    """``async with make_client(role=..., **settings) as client``: a fresh app (lifespan run)
    per block; ``role=None`` sends no key."""

    @asynccontextmanager
    async def factory(*, role: str | None = "admin", **overrides: Any) -> AsyncIterator[ApiClient]:
        app = create_app(Settings(**{"database_url": db_url, **overrides}))
        async with app.router.lifespan_context(app):
            store: PlanStore = app.state.store
            headers = {}
            if role is not None:
                headers["Authorization"] = f"Bearer {store.create_key(role=role, name='test')[1]}"
            transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
            async with ApiClient(
                transport=transport, base_url="http://127.0.0.1/v1", headers=headers
            ) as client:
                client.store, client.app = store, app
                yield client

    return factory


@pytest.fixture
async def client(make_client: ClientFactory) -> AsyncIterator[ApiClient]:
    async with make_client() as c:
        yield c


async def wait_status(
    client: httpx.AsyncClient,
    plan_id: str,
    until: Callable[[dict[str, Any]], bool],
    *,
    timeout_s: float = 60.0,
) -> dict[str, Any]:
    """Poll ``GET /plans/{id}`` until ``until(job)``; fails after ``timeout_s``."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while True:
        job = (await client.get(f"/plans/{plan_id}")).json()
        if until(job):
            return job
        assert loop.time() < deadline, f"plan {plan_id} still {job['status']}: {job}"
        await asyncio.sleep(0.02)


@pytest.fixture(scope="session")
def pg_server() -> Iterator[PostgresServer]:
    """One PostgreSQL server for the session (skips with the reason where none can run)."""
    reason = why_unavailable()
    if reason is not None:
        if os.environ.get("POSTGRES_TESTS") == "required":  # make test-postgres
            pytest.fail(reason)
        pytest.skip(reason)
    with PostgresServer() as server:
        yield server


@pytest.fixture
def pg_url(pg_server: PostgresServer, request: pytest.FixtureRequest) -> str:
    """A fresh, empty database on the session's server."""
    name = "t_" + uuid.uuid4().hex[:12]
    return pg_server.create_database(name)
