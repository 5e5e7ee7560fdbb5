"""Shared dependencies as ``Annotated`` aliases (settings, plans, keys, audit log, plan jobs, fleet,
events)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from api.core.config import Settings, get_settings
from api.core.events import EventBus
from api.db.audit import AuditStore
from api.db.keys import KeyStore
from api.db.plans import PlanStore
from api.services.fleet import Fleet
from api.services.flights import Flights
from api.services.jobs import PlanJobs


async def _store(request: Request) -> PlanStore:
    return request.app.state.store


async def _keys(request: Request) -> KeyStore:
    return request.app.state.keys


async def _audit(request: Request) -> AuditStore:
    return request.app.state.audit


async def _jobs(request: Request) -> PlanJobs:
    return request.app.state.jobs


async def _fleet(request: Request) -> Fleet:
    return request.app.state.fleet


async def _flights(request: Request) -> Flights:
    return request.app.state.flights


async def _bus(request: Request) -> EventBus:
    return request.app.state.bus


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[PlanStore, Depends(_store)]
KeysDep = Annotated[KeyStore, Depends(_keys)]
AuditDep = Annotated[AuditStore, Depends(_audit)]
JobsDep = Annotated[PlanJobs, Depends(_jobs)]
FleetDep = Annotated[Fleet, Depends(_fleet)]
BusDep = Annotated[EventBus, Depends(_bus)]
FlightsDep = Annotated[Flights, Depends(_flights)]

__all__ = [
    "AuditDep",
    "BusDep",
    "FleetDep",
    "FlightsDep",
    "JobsDep",
    "KeysDep",
    "SettingsDep",
    "StoreDep",
]
