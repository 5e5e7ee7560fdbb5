"""Fixtures of the REST tests: an app on a temporary SQLite file, driven in-process over ASGI
(``make_client``); the helpers the tests import (bodies, the client) are in
``tests.support.rest``, ``gcqap-mission serve`` as a real process in ``tests.support.service``."""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest

from api.core.config import Settings
from api.db.keys import KeyStore
from api.main import create_app
from tests.support.postgres import PostgresServer, why_unavailable
from tests.support.rest import ApiClient, ClientFactory, SilentUrl
from tests.support.service import silent_vehicle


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
            keys: KeyStore = app.state.keys
            headers = {}
            if role is not None:
                headers["Authorization"] = f"Bearer {keys.create_key(role=role, name='test')[1]}"
            transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
            async with ApiClient(
                transport=transport, base_url="http://127.0.0.1/v1", headers=headers
            ) as client:
                client.db, client.store, client.keys = app.state.db, app.state.store, keys
                client.app = app
                yield client

    return factory


@pytest.fixture
async def client(make_client: ClientFactory) -> AsyncIterator[ApiClient]:
    async with make_client() as c:
        yield c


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
