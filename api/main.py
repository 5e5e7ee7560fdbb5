"""The FastAPI application factory.

``create_app(settings)`` builds an app whose lifespan opens the plan store and the job runner (and
closes them). Vehicle links are opened per upload by :func:`gcqap_mission.mavlink.client.upload_fleet`
(one client per vehicle, closed when its upload ends), so an idle service holds no sockets.

Run it with ``gcqap-mission serve`` or ``uvicorn --factory api.main:create_app``.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from api.config import Settings, get_settings
from api.errors import install_error_handlers
from api.jobs import PlanJobs
from api.routes import health, missions, plans
from api.store import PlanStore

_log = logging.getLogger(__name__)


def create_app(settings: Settings | None = None) -> FastAPI:
    """A new app; ``settings`` default to :func:`api.config.get_settings` (the environment)."""

    def current_settings() -> Settings:
        return settings if settings is not None else get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        s = current_settings()
        store = PlanStore(s.database_url)
        stale = store.fail_unfinished("the service restarted before the job finished")
        if stale:
            _log.warning("%d unfinished plan job(s) from an earlier run marked failed", stale)
        jobs = PlanJobs(store, workers=s.plan_workers)
        app.state.store, app.state.jobs = store, jobs
        try:
            yield
        finally:
            jobs.shutdown()
            store.close()

    app = FastAPI(
        title="gcqap-mission",
        summary="GC-QAP UAV mission planner: plans, MAVLink missions, uploads to vehicles",
        lifespan=lifespan,
    )
    if settings is not None:
        app.dependency_overrides[get_settings] = current_settings
    install_error_handlers(app)
    for router in (health.router, plans.router, missions.router):
        app.include_router(router)
    return app


__all__ = ["create_app"]
