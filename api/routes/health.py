"""``GET /v1/health``: the one route that needs no key; it names no file, path or address.
``GET /v1/openapi.json``: the OpenAPI document, to any key."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

import anyio
import anyio.to_thread
from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from api.auth import ViewerKey
from api.routes import AUTH_RESPONSES
from api.schemas import HealthOut
from api.store import PlanStore

router = APIRouter(tags=["health"], responses={400: AUTH_RESPONSES[400]})


def _version() -> str:
    try:
        return version("gcqap-mission")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


VERSION = _version()


@router.get("/openapi.json", include_in_schema=False)
def openapi_document(request: Request, _key: ViewerKey) -> JSONResponse:
    """The OpenAPI document (any key)."""
    return JSONResponse(request.app.openapi())


@router.get("/health")
async def health(request: Request) -> HealthOut:
    """The service is up and its database answers."""
    store: PlanStore = request.app.state.store
    # Its own threads: a flood that fills the shared thread pool must not queue the health check.
    limiter = getattr(request.app.state, "health_limiter", None)
    if limiter is None:
        limiter = request.app.state.health_limiter = anyio.CapacityLimiter(4)
    ok = await anyio.to_thread.run_sync(store.ping, limiter=limiter)
    return HealthOut(
        status="ok" if ok else "degraded", version=VERSION, database="ok" if ok else "unavailable"
    )
