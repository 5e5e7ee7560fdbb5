"""``GET /v1/health``: the one route that needs no key; it names no file, path or address.
``GET /v1/openapi.json``: the OpenAPI document, to any key."""

from __future__ import annotations

import math
import time
from importlib.metadata import PackageNotFoundError, version

import anyio
import anyio.to_thread
from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from api.core.auth import ViewerKey
from api.db.engine import Database
from api.routes import AUTH_RESPONSES
from api.schemas.health import HealthOut

router = APIRouter(tags=["health"], responses={400: AUTH_RESPONSES[400]})


def _version() -> str:
    try:
        return version("gcqap-mission")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


VERSION = _version()
#: A database ping answers every health check for this long (under a flood of health checks,
#: one query per interval instead of one per request).
PING_REUSE_S = 0.5


@router.get("/openapi.json", include_in_schema=False)
def openapi_document(request: Request, _key: ViewerKey) -> JSONResponse:
    """The OpenAPI document (any key)."""
    return JSONResponse(request.app.openapi())


@router.get("/health")
async def health(request: Request) -> HealthOut:
    """The service is up and its database answers (a ping at most 0.5 s old)."""
    state = request.app.state
    db: Database = state.db
    at, ok = getattr(state, "health_ping", (-math.inf, False))
    if time.monotonic() - at > PING_REUSE_S:
        # Its own threads: a flood that fills the shared thread pool must not queue the check.
        limiter = getattr(state, "health_limiter", None)
        if limiter is None:
            limiter = state.health_limiter = anyio.CapacityLimiter(4)
        ok = await anyio.to_thread.run_sync(db.ping, limiter=limiter)
        state.health_ping = (time.monotonic(), ok)
    return HealthOut(
        status="ok" if ok else "degraded", version=VERSION, database="ok" if ok else "unavailable"
    )
