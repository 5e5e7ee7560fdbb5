"""The operator's console: its static page at ``/`` (no key: the page holds no data) and the
routes it needs beyond the others: ``GET /v1/whoami`` (the key's role, so the page offers only
what the role may do), ``GET /v1/console/settings`` (the basemap) and
``GET /v1/plans/{id}/replay`` (a plan slot by slot, for the replay slider).

The page and its ES modules live in ``api/console/`` (package data, nothing fetched at run
time); every answer of theirs carries a Content-Security-Policy that lets the page reach this
service only (and the tile server, when ``GCQAP_CONSOLE_TILE_URL`` names one).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field
from starlette.responses import Response
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

from api.auth import ViewerKey
from api.config import Settings
from api.deps import SettingsDep, StoreDep
from api.exceptions import PlanNotReady
from api.routes import AUTH_RESPONSES, CONFLICT, NOT_FOUND
from api.store import Role
from gcqap_mission.planner import Plan, slot_replay

CONSOLE_DIR = Path(__file__).resolve().parents[1] / "console"
ASSETS_PATH = "/console"
PAGE_PATH = "/"

router = APIRouter(tags=["console"], responses=AUTH_RESPONSES)


class WhoAmIOut(BaseModel):
    """The key a request came with (never the key itself)."""

    id: str
    name: str
    role: Role = Field(description="viewer < planner < operator < admin")


class ConsoleSettingsOut(BaseModel):
    """What the console's map draws under the plan: slippy-map tiles, or none."""

    tile_url: str | None = Field(
        description="an http(s) template with {z}, {x}, {y}; null: no basemap (the default)"
    )
    tile_attribution: str | None


class ReplayOut(BaseModel):
    """A done plan slot by slot, on the draws of its own evaluation (``rollouts`` fading draws per
    slot): the slots average to the plan's summary outage. Slot ``t`` (``first_slot`` .. ``slots``)
    has the UAVs at row ``t`` of every trajectory; row 0 is the start, not evaluated."""

    plan_id: str
    first_slot: int = Field(description="the slot of the first row of every array (1)")
    slots: int = Field(description="T, the slots evaluated")
    slot_s: float
    rollouts: int
    serving: list[list[int]] = Field(
        description="[slot][user]: the UAV serving the user in most rollouts"
    )
    serving_share: list[list[float]] = Field(
        description="[slot][user]: fraction of the rollouts in which that UAV served the user"
    )
    outage: list[list[float]] = Field(
        description="[slot][user]: fraction of the rollouts in which the user was in outage"
    )
    outage_priority: list[float | None] = Field(description="[slot] (null: no priority user)")
    outage_non_priority: list[float | None] = Field(
        description="[slot] (null: no non-priority user)"
    )
    outage_network: list[float | None]


@router.get("/whoami")
def whoami(key: ViewerKey) -> WhoAmIOut:
    """The name and role of the request's key (any active key)."""
    return WhoAmIOut(id=key.id, name=key.name, role=key.role)


@router.get("/console/settings")
def console_settings(_key: ViewerKey, settings: SettingsDep) -> ConsoleSettingsOut:
    """The console's basemap (``GCQAP_CONSOLE_TILE_URL``; none by default)."""
    return ConsoleSettingsOut(
        tile_url=settings.console_tile_url, tile_attribution=settings.console_tile_attribution
    )


def _rounded(values: Any, digits: int = 6) -> list[Any]:
    return [
        _rounded(v, digits)
        if isinstance(v, list)
        else (None if math.isnan(v) else round(float(v), digits))
        for v in values
    ]


@router.get("/plans/{plan_id}/replay", responses={**NOT_FOUND, **CONFLICT})
def plan_replay(plan_id: str, _key: ViewerKey, store: StoreDep) -> ReplayOut:
    """Each slot's association (which UAV serves each user) and outage per user and per class,
    for the console's slot slider; 409 until the plan is done."""
    text = store.plan_json(plan_id)
    if text is None:
        raise PlanNotReady(plan_id, store.get_plan(plan_id).status)
    plan = Plan.from_json(text)
    r = slot_replay(plan)
    return ReplayOut(
        plan_id=plan_id,
        first_slot=1,
        slots=int(r.serving.shape[0]),
        slot_s=plan.scenario.slot_s,
        rollouts=r.rollouts,
        serving=r.serving.tolist(),
        serving_share=_rounded(r.serving_share.tolist(), 4),
        outage=_rounded(r.outage.tolist(), 4),
        outage_priority=_rounded(r.outage_priority.tolist()),
        outage_non_priority=_rounded(r.outage_non_priority.tolist()),
        outage_network=_rounded(r.outage_network.tolist()),
    )


# --- the static page ------------------------------------------------------------------------------
def security_headers(settings: Settings) -> dict[str, str]:
    """Headers of every console file: the page may talk to this service only (and load tiles
    from the configured tile server); no framing, no referrer, no sniffing."""
    img = "'self' data:"
    if settings.console_tile_url:
        parts = urlsplit(settings.console_tile_url)
        img += f" {parts.scheme}://{parts.netloc}"
    csp = (
        "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; "
        f"img-src {img}; form-action 'self'; base-uri 'none'; frame-ancestors 'none'"
    )
    return {
        "Content-Security-Policy": csp,
        "X-Content-Type-Options": "nosniff",
        "Referrer-Policy": "no-referrer",
        "X-Frame-Options": "DENY",
        "Cache-Control": "no-cache",
    }


class _ConsoleFiles(StaticFiles):
    """The console's files with :func:`security_headers` on every answer."""

    def __init__(self, *, directory: Path, headers: dict[str, str]) -> None:
        super().__init__(directory=directory)
        self._headers = headers

    async def get_response(self, path: str, scope: Scope) -> Response:
        response = await super().get_response(path, scope)
        response.headers.update(self._headers)
        return response


def mount(app: FastAPI, settings: Settings) -> None:
    """Serve the console: ``GET /`` is the page, ``/console/...`` its scripts and styles."""
    headers = security_headers(settings)
    index = CONSOLE_DIR / "index.html"

    @app.get(PAGE_PATH, include_in_schema=False)
    def console_page(_request: Request) -> FileResponse:
        return FileResponse(index, media_type="text/html", headers=headers)

    app.mount(ASSETS_PATH, _ConsoleFiles(directory=CONSOLE_DIR, headers=headers), name="console")


__all__ = [
    "ASSETS_PATH",
    "CONSOLE_DIR",
    "PAGE_PATH",
    "ConsoleSettingsOut",
    "ReplayOut",
    "WhoAmIOut",
    "mount",
    "router",
    "security_headers",
]
