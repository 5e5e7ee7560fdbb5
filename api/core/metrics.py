"""Prometheus metrics of the service (prometheus-client), one registry per app.

- ``gcqap_plan_jobs{status}``: plan jobs in the store by status (read at scrape time);
- ``gcqap_planning_seconds``: histogram of finished plan jobs' wall time;
- ``gcqap_vehicle_uploads_total{outcome}``, ``gcqap_upload_retries_total``: per-vehicle uploads
  (accepted / failed) and the messages they resent;
- ``gcqap_mission_swaps_total{outcome}`` (done / failed / skipped), ``gcqap_replans_total{changed}``:
  in-flight plan switches per vehicle, re-plan jobs done;
- ``gcqap_vehicles{link}``: registered vehicles by link state (``gcqap_vehicles_linked``: up);
- ``gcqap_sweeps{status}``: sweeps in the store by status (read at scrape time);
  ``gcqap_sweep_cells_total{outcome}``: cells run by sweeps (ok / failed), counted as a run ends;
- ``gcqap_http_requests_total{method,route,status}``, ``gcqap_http_request_seconds{method,route}``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Histogram, generate_latest
from prometheus_client.core import GaugeMetricFamily
from prometheus_client.registry import Collector
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.core.events import Event
from api.db.tables import PLAN_STATUSES, SWEEP_STATUSES

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"


class _StateCollector(Collector):
    def __init__(self, state: Callable[[], Any]) -> None:
        self.state = state  # () -> app.state, or None before the lifespan ran

    def collect(self) -> Iterator[GaugeMetricFamily]:
        st = self.state()
        store = getattr(st, "store", None)
        fleet = getattr(st, "fleet", None)
        jobs = GaugeMetricFamily("gcqap_plan_jobs", "plan jobs by status", labels=["status"])
        if store is not None:
            for status in PLAN_STATUSES:
                jobs.add_metric([status], store.count_plans(status))
        yield jobs
        links = GaugeMetricFamily(
            "gcqap_vehicles", "registered vehicles by link state", labels=["link"]
        )
        linked = GaugeMetricFamily("gcqap_vehicles_linked", "registered vehicles with the link up")
        counts = {"connecting": 0, "up": 0, "lost": 0}
        if fleet is not None:
            for link in list(fleet.links.values()):
                counts[link.state.link] = counts.get(link.state.link, 0) + 1
        for state, n in counts.items():
            links.add_metric([state], n)
        linked.add_metric([], counts["up"])
        yield links
        yield linked
        sweeps = GaugeMetricFamily("gcqap_sweeps", "sweeps by status", labels=["status"])
        runner = getattr(st, "sweeps", None)
        if runner is not None:
            for status in SWEEP_STATUSES:
                sweeps.add_metric([status], runner.store.count(status))
        yield sweeps


class ServiceMetrics:
    def __init__(self, state: Callable[[], Any]) -> None:
        self.registry = CollectorRegistry()
        self.planning = Histogram(
            "gcqap_planning_seconds",
            "wall time of finished plan jobs",
            buckets=(0.1, 0.25, 0.5, 1, 2, 5, 10, 30, 60, 120, 300),
            registry=self.registry,
        )
        self.uploads = Counter(
            "gcqap_vehicle_uploads",
            "per-vehicle uploads by outcome",
            ["outcome"],
            registry=self.registry,
        )
        self.retries = Counter(
            "gcqap_upload_retries", "messages resent by uploads", registry=self.registry
        )
        self.swaps = Counter(
            "gcqap_mission_swaps",
            "in-flight plan switches per vehicle by outcome",
            ["outcome"],
            registry=self.registry,
        )
        self.replans = Counter(
            "gcqap_replans",
            "re-plan jobs done, by whether a UAV's plan changed",
            ["changed"],
            registry=self.registry,
        )
        self.requests = Counter(
            "gcqap_http_requests",
            "HTTP requests",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "gcqap_http_request_seconds",
            "HTTP request latency",
            ["method", "route"],
            buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 10),
            registry=self.registry,
        )
        self.sweep_cells = Counter(
            "gcqap_sweep_cells",
            "cells run by sweeps, by outcome",
            ["outcome"],
            registry=self.registry,
        )
        self.registry.register(_StateCollector(state))

    def on_event(self, event: Event) -> None:
        if event.kind == "plan.done":
            self.planning.observe(float(event.data.get("duration_s", 0.0)))
            if "parent_id" in event.data:
                self.replans.labels(str(bool(event.data.get("changed"))).lower()).inc()
        elif event.kind == "flight.swap_vehicle":
            self.swaps.labels(str(event.data.get("status", "failed"))).inc()
        elif event.kind == "upload.vehicle_done":
            self.uploads.labels("accepted" if event.data.get("accepted") else "failed").inc()
            self.retries.inc(int(event.data.get("retries", 0)))
        elif event.kind == "sweep.finished":
            failed = int(event.data.get("ran_failed", 0))
            self.sweep_cells.labels("ok").inc(max(0, int(event.data.get("ran", 0)) - failed))
            self.sweep_cells.labels("failed").inc(failed)

    def render(self) -> bytes:
        return generate_latest(self.registry)


class HttpMetrics:
    """ASGI middleware: count and time every request by method, route template and status."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        metrics_of: Callable[[], ServiceMetrics],
        prefix: str,
        unprefixed: tuple[str, ...] = ("/metrics",),
    ) -> None:
        self.app = app
        self.metrics_of = metrics_of
        self.prefix = prefix
        #: route templates served outside the prefix (the metrics, the console's page and files)
        self.unprefixed = unprefixed

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        status = 500

        async def send_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            route = getattr(scope.get("route"), "path", None)
            if route is None:
                route = "unmatched"
            elif not route.startswith(self.prefix) and route not in self.unprefixed:
                route = self.prefix + route
            m = self.metrics_of()
            m.requests.labels(scope["method"], route, str(status)).inc()
            m.latency.labels(scope["method"], route).observe(time.perf_counter() - t0)


__all__ = ["CONTENT_TYPE", "HttpMetrics", "ServiceMetrics"]
