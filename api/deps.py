"""Shared dependencies as ``Annotated`` aliases (settings, store, plan jobs, fleet, events)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from api.core.config import Settings, get_settings
from api.core.events import EventBus
from api.flights import Flights
from api.services.fleet import Fleet
from api.services.jobs import PlanJobs
from api.store import PlanStore


async def _store(request: Request) -> PlanStore:
    return request.app.state.store  # type: ignore[no-any-return]


async def _jobs(request: Request) -> PlanJobs:
    return request.app.state.jobs  # type: ignore[no-any-return]


async def _fleet(request: Request) -> Fleet:
    return request.app.state.fleet  # type: ignore[no-any-return]


async def _flights(request: Request) -> Flights:
    return request.app.state.flights  # type: ignore[no-any-return]


async def _bus(request: Request) -> EventBus:
    return request.app.state.bus  # type: ignore[no-any-return]


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[PlanStore, Depends(_store)]
JobsDep = Annotated[PlanJobs, Depends(_jobs)]
FleetDep = Annotated[Fleet, Depends(_fleet)]
BusDep = Annotated[EventBus, Depends(_bus)]
FlightsDep = Annotated[Flights, Depends(_flights)]

__all__ = ["BusDep", "FleetDep", "FlightsDep", "JobsDep", "SettingsDep", "StoreDep"]
