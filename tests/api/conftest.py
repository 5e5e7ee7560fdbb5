"""Fixtures of the REST tests: an app on a temporary SQLite file, driven in-process over ASGI."""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest

from api.config import Settings
from api.main import create_app

# Small enough to plan in well under a second (oracle off), big enough to be a real plan.
SMALL_SCENARIO: dict[str, Any] = {
    "users": {"count": 30, "seed": 1},
    "num_waypoints": 16,
    "v_max_m_s": 20,
    "grid_spacing_m": 50,
    "learning": {"episodes": 5, "slots_per_episode": 10, "eval_rollouts": 2},
}


def small_body(**changes: Any) -> dict[str, Any]:
    body: dict[str, Any] = {"scenario": dict(SMALL_SCENARIO), "scheme": "qap", "seed": 3,
                            "oracle": False}  # fmt: skip
    body.update(changes)
    return body


ClientFactory = Callable[..., AbstractAsyncContextManager[httpx.AsyncClient]]


@pytest.fixture
def db_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'plans.db'}"


@pytest.fixture
def make_client(db_url: str) -> ClientFactory:
    """``async with make_client(**settings) as client``: a fresh app (lifespan run) per block."""

    @asynccontextmanager
    async def factory(**overrides: Any) -> AsyncIterator[httpx.AsyncClient]:
        app = create_app(Settings(**{"database_url": db_url, **overrides}))
        async with app.router.lifespan_context(app):
            transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
            async with httpx.AsyncClient(transport=transport, base_url="http://api") as client:
                yield client

    return factory


@pytest.fixture
async def client(make_client: ClientFactory) -> AsyncIterator[httpx.AsyncClient]:
    async with make_client() as c:
        yield c
