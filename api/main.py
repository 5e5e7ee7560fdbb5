"""The FastAPI application factory.

``create_app(settings)`` builds an app whose lifespan opens the store and the job runner (and
closes them: running jobs are interrupted and marked so). Everything is under ``/v1``; every
route but ``GET /v1/health`` needs an API key (:mod:`api.auth`). The middleware, outermost
first: Host allow-list, body size limit, audit log (:mod:`api.middleware`).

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
from api.middleware import AuditLog, BodyLimit, HostAllowList
from api.routes import admin, health, missions, plans
from api.schemas import summarize
from api.store import PlanStore

_log = logging.getLogger(__name__)

API_PREFIX = "/v1"


def create_app(settings: Settings | None = None) -> FastAPI:
    """A new app; ``settings`` default to :func:`api.config.get_settings` (the environment)."""
    s = settings if settings is not None else get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = PlanStore(s.database_url)
        stale = store.interrupt_unfinished("the service stopped before the job finished")
        if stale:
            _log.warning("%d unfinished plan job(s) from an earlier run marked interrupted", stale)
        jobs = PlanJobs(
            store, summarize=summarize, workers=s.plan_workers, max_queued=s.max_queued_jobs
        )
        app.state.store, app.state.jobs = store, jobs
        try:
            yield
        finally:
            jobs.shutdown()
            store.close()

    app = FastAPI(
        title="gcqap-mission",
        summary="GC-QAP UAV mission planner: plans, MAVLink missions, uploads to vehicles",
        version="1",
        lifespan=lifespan,
    )
    app.dependency_overrides[get_settings] = lambda: s
    install_error_handlers(app)
    for router in (health.router, plans.router, missions.router, admin.router):
        app.include_router(router, prefix=API_PREFIX)
    app.add_middleware(
        AuditLog, store_of=lambda: getattr(app.state, "store", None), prefix=API_PREFIX
    )
    app.add_middleware(BodyLimit, max_bytes=s.max_body_bytes)
    app.add_middleware(HostAllowList, hosts=s.allowed_hosts)
    return app


__all__ = ["API_PREFIX", "create_app"]
