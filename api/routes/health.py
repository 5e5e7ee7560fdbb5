"""``GET /health``."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter

from api.deps import StoreDep
from api.schemas import HealthOut

router = APIRouter(tags=["health"])


def _version() -> str:
    try:
        return version("gcqap-mission")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


@router.get("/health")
def health(store: StoreDep) -> HealthOut:
    """The service is up and its database answers."""
    return HealthOut(
        status="ok",
        version=_version(),
        database=store.engine.url.render_as_string(hide_password=True),
        plans=store.count_plans(),
    )
