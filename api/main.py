"""The FastAPI application factory.

``create_app(settings)`` builds an app whose lifespan opens the store and the job runner (and
closes them: running jobs are interrupted and marked so), the event bus, the fleet (one
MAVLink link per registered vehicle, re-opened at start) and the sweep runner. Everything is
under ``/v1``; every route but ``GET /v1/health`` needs an API key (:mod:`api.core.auth`). The
middleware, outermost first: Host allow-list, audit log, body size limit (:mod:`api.core.middleware`),
HTTP metrics.

Run it with ``gcqap-mission serve`` or ``uvicorn --factory api.main:create_app``.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from api.core.config import Settings, get_settings
from api.core.events import EventBus
from api.core.metrics import HttpMetrics, ServiceMetrics
from api.core.middleware import AuditLog, BodyLimit, HostAllowList, LoadShed
from api.core.problems import error_out, install_error_handlers
from api.db.audit import AuditStore
from api.db.engine import Database
from api.db.keys import KeyStore
from api.db.plans import PlanStore
from api.db.sweeps import SweepStore
from api.routes import admin, console, events, health, missions, plans, vehicles
from api.routes import flights as flight_routes
from api.routes import sweeps as sweep_routes
from api.schemas.plans import summarize
from api.services.fleet import Fleet
from api.services.flights import Flights
from api.services.jobs import PlanJobs
from api.services.sweeps import SweepRunner

_log = logging.getLogger(__name__)

API_PREFIX = "/v1"


def _error_doc(exc: BaseException) -> dict[str, Any]:
    """A failure as a flight's record keeps it: the error table's body of the exception."""
    return error_out(exc).model_dump(exclude_none=True)


def create_app(settings: Settings | None = None) -> FastAPI:
    """A new app; ``settings`` default to :func:`api.core.config.get_settings` (the environment)."""
    s = settings if settings is not None else get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        db = await asyncio.to_thread(Database, s.database_url)
        store = PlanStore(db)
        stale = store.interrupt_unfinished("the service stopped before the job finished")
        if stale:
            _log.warning("%d unfinished plan job(s) from an earlier run marked interrupted", stale)
        bus = EventBus(retention=s.event_retention)
        bus.bind(asyncio.get_running_loop())
        bus.tap(metrics.on_event)

        def on_job(plan_id: str, event: str, data: dict[str, Any]) -> None:
            bus.publish(f"plan.{event}", data, plan_id=plan_id)

        jobs = PlanJobs(
            store,
            summarize=summarize,
            workers=s.plan_workers,
            max_queued=s.max_queued_jobs,
            listener=on_job,
        )
        fleet = Fleet(
            store,
            bus=bus,
            vehicle_hosts=s.vehicle_hosts,
            signing_key=s.signing_key,
            link_timeout_s=s.link_timeout_s,
            upload_timeout_s=s.upload_timeout_s,
        )
        flights = Flights(fleet, bus=bus, describe_error=_error_doc, jobs=jobs, limits=s.limits())

        def on_sweep(sweep_id: str, event: str, data: dict[str, Any]) -> None:
            bus.publish(f"sweep.{event}", data, sweep_id=sweep_id)

        sweeps = await asyncio.to_thread(
            lambda: SweepRunner(
                SweepStore(db),
                results_dir=s.data_dir / "sweeps",
                workers=s.sweep_workers,
                scheduler=s.sweep_scheduler,
                max_queued=s.max_queued_jobs,
                listener=on_sweep,
            )
        )
        app.state.db, app.state.store, app.state.jobs, app.state.bus = db, store, jobs, bus
        app.state.keys, app.state.audit = KeyStore(db), AuditStore(db)
        app.state.fleet, app.state.flights = fleet, flights
        app.state.sweeps = sweeps

        def begin_shutdown() -> None:
            bus.close()  # event streams end
            jobs.begin_shutdown()  # running jobs stop within an episode; their waiters answer
            sweeps.begin_shutdown()  # the running sweep stops after the plans in flight

        app.state.begin_shutdown = begin_shutdown
        try:
            await fleet.start()
            yield
        finally:
            bus.close()
            await flights.close()
            await fleet.close()
            await asyncio.to_thread(jobs.shutdown)
            await asyncio.to_thread(sweeps.shutdown)
            db.close()

    app = FastAPI(
        title="gcqap-mission",
        summary="GC-QAP UAV mission planner: plans, MAVLink missions, uploads to vehicles",
        version="1",
        lifespan=lifespan,
        # The document is served at /v1/openapi.json to keys only (api/routes/health.py);
        # no unauthenticated docs pages.
        openapi_url=None,
        docs_url=None,
        redoc_url=None,
    )

    async def app_settings() -> Settings:  # async: answered on the loop, no thread hop
        return s

    app.dependency_overrides[get_settings] = app_settings
    metrics = ServiceMetrics(lambda: app.state)
    app.state.metrics = metrics
    install_error_handlers(app)
    for module in (health, plans, missions, vehicles, flight_routes, events, admin):
        app.include_router(module.router, prefix=API_PREFIX)
    app.include_router(sweep_routes.router, prefix=API_PREFIX)
    app.include_router(events.metrics_router)
    app.include_router(console.router, prefix=API_PREFIX)
    console.mount(app, s)  # the operator's console at / (api/console), no key for the page
    # Outermost last: Host allow-list, load shedding (a 429 before any work), audit log (so a 413
    # is recorded too), body limit, metrics.
    app.add_middleware(
        HttpMetrics,
        metrics_of=lambda: metrics,
        prefix=API_PREFIX,
        unprefixed=("/metrics", console.PAGE_PATH, console.ASSETS_PATH),
    )
    app.add_middleware(BodyLimit, max_bytes=s.max_body_bytes)
    app.add_middleware(
        AuditLog, audit_of=lambda: getattr(app.state, "audit", None), prefix=API_PREFIX
    )
    app.add_middleware(
        LoadShed,
        max_in_flight=s.max_in_flight,
        max_waiting=s.max_waiting,
        queue_timeout_s=s.queue_timeout_s,
        rate_per_key=s.rate_per_key,
        exempt=frozenset({f"{API_PREFIX}/health", f"{API_PREFIX}/events", console.PAGE_PATH}),
        exempt_prefixes=(f"{console.ASSETS_PATH}/",),
    )
    app.add_middleware(HostAllowList, hosts=s.allowed_hosts)
    return app


__all__ = ["API_PREFIX", "create_app"]
