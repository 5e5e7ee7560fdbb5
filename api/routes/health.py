"""``GET /v1/health``: the one route that needs no key; it names no file, path or address."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Request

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


@router.get("/health")
def health(request: Request) -> HealthOut:
    """The service is up and its database answers."""
    store: PlanStore = request.app.state.store
    ok = store.ping()
    return HealthOut(
        status="ok" if ok else "degraded", version=VERSION, database="ok" if ok else "unavailable"
    )
