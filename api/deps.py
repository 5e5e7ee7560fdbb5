"""Shared dependencies as ``Annotated`` aliases (settings, plan store, plan jobs)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from api.config import Settings, get_settings
from api.jobs import PlanJobs
from api.store import PlanStore


def _store(request: Request) -> PlanStore:
    return request.app.state.store  # type: ignore[no-any-return]


def _jobs(request: Request) -> PlanJobs:
    return request.app.state.jobs  # type: ignore[no-any-return]


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[PlanStore, Depends(_store)]
JobsDep = Annotated[PlanJobs, Depends(_jobs)]

__all__ = ["JobsDep", "SettingsDep", "StoreDep"]
