"""The operator's console: its static page at ``/`` (no key: the page holds no data) and the
routes it needs beyond the others: ``GET /v1/whoami`` (the key's role, so the page offers only
what the role may do), ``GET /v1/console/settings`` (the basemap),
``GET /v1/console/tiles/{z}/{x}/{y}`` (the basemap's tiles from a local MBTiles file,
``GCQAP_CONSOLE_TILES``) and ``GET /v1/plans/{id}/replay`` (a plan slot by slot, for the replay
slider).

The page and its ES modules live in ``api/console/`` (package data), Leaflet's files come from the
installed ``xstatic-leaflet`` package at ``/console/leaflet/``: nothing is fetched at run time.
Every answer of theirs carries a Content-Security-Policy that lets the page reach this service
only (and the tile server, when ``GCQAP_CONSOLE_TILE_URL`` names one).
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path as FilePath
from typing import Annotated, Any, Literal
from urllib.parse import urlsplit

import xstatic.pkg.leaflet
from fastapi import APIRouter, FastAPI, Path, Request
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field
from starlette.responses import Response
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

from api.core.auth import ViewerKey
from api.core.config import Settings
from api.core.tiles import MAX_ZOOM, Mbtiles, open_mbtiles
from api.db.tables import Role
from api.deps import SettingsDep, StoreDep
from api.routes import AUTH_RESPONSES, CONFLICT, NOT_FOUND
from api.services.errors import PlanNotReady, UnknownResource
from gcqap_mission.planner import Plan, slot_replay

CONSOLE_DIR = FilePath(__file__).resolve().parents[1] / "console"
ASSETS_PATH = "/console"
LEAFLET_DIR = FilePath(xstatic.pkg.leaflet.BASE_DIR)
LEAFLET_PATH = f"{ASSETS_PATH}/leaflet"
TILES_ROUTE = "/console/tiles/{z}/{x}/{y}"
PAGE_PATH = "/"

router = APIRouter(tags=["console"], responses=AUTH_RESPONSES)


class WhoAmIOut(BaseModel):
    """The key a request came with (never the key itself)."""

    id: str
    name: str
    role: Role = Field(description="viewer < planner < operator < admin")


class ConsoleSettingsOut(BaseModel):
    """What the console's map draws under the plan: slippy-map tiles, or none (a blank
    background with a graticule)."""

    tile_source: Literal["mbtiles", "url"] | None = Field(
        description="mbtiles: this service's tiles (GCQAP_CONSOLE_TILES), read with the key; "
        "url: a tile server's (GCQAP_CONSOLE_TILE_URL); null: no basemap (the default)"
    )
    tile_url: str | None = Field(
        description="a template with {z}, {x}, {y}: an http(s) URL, or this service's tile route"
    )
    tile_attribution: str | None
    tile_min_zoom: int | None = Field(description="mbtiles: the file's least zoom level")
    tile_max_zoom: int | None = Field(
        description="mbtiles: the file's greatest zoom level (deeper zooms enlarge its tiles)"
    )
    # a list, not a tuple: a tuple's JSON schema (array-form "items") is no valid OpenAPI schema
    tile_bounds_deg: list[float] | None = Field(
        min_length=4,
        max_length=4,
        description="mbtiles: west, south, east, north [deg] the file covers (its metadata)",
    )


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


@lru_cache(maxsize=4)
def _open_mbtiles(path: FilePath) -> Mbtiles:
    return open_mbtiles(path)  # its metadata read once (Settings checked the file)


def _mbtiles(settings: Settings) -> Mbtiles | None:
    return None if settings.console_tiles is None else _open_mbtiles(settings.console_tiles)


@router.get("/console/settings")
def console_settings(_key: ViewerKey, settings: SettingsDep) -> ConsoleSettingsOut:
    """The console's basemap (``GCQAP_CONSOLE_TILES`` or ``GCQAP_CONSOLE_TILE_URL``; none by
    default)."""
    mb = _mbtiles(settings)
    if mb is not None:
        return ConsoleSettingsOut(
            tile_source="mbtiles",
            tile_url=f"/v1{TILES_ROUTE}",
            tile_attribution=settings.console_tile_attribution or mb.attribution,
            tile_min_zoom=mb.min_zoom,
            tile_max_zoom=mb.max_zoom,
            tile_bounds_deg=None if mb.bounds_deg is None else list(mb.bounds_deg),
        )
    url = settings.console_tile_url
    return ConsoleSettingsOut(
        tile_source=None if url is None else "url",
        tile_url=url,
        tile_attribution=settings.console_tile_attribution,
        tile_min_zoom=None,
        tile_max_zoom=None,
        tile_bounds_deg=None,
    )


@router.get(
    TILES_ROUTE,
    responses={**NOT_FOUND, 200: {"content": {"image/png": {}}, "description": "the tile"}},
    response_class=Response,
)
def console_tile(
    z: Annotated[int, Path(ge=0, le=MAX_ZOOM, description="zoom level")],
    x: Annotated[int, Path(ge=0, description="column, from the west")],
    y: Annotated[int, Path(ge=0, description="row, from the north")],
    _key: ViewerKey,
    settings: SettingsDep,
) -> Response:
    """One tile of the MBTiles basemap (``GCQAP_CONSOLE_TILES``), in the file's own format; 404
    where the file has none (the map shows its background there) or no file is set."""
    mb = _mbtiles(settings)
    if mb is None:
        raise UnknownResource("tile set", "GCQAP_CONSOLE_TILES is not set")
    if x >= 1 << z or y >= 1 << z:
        raise UnknownResource("tile", f"{z}/{x}/{y} (zoom {z} has {1 << z} columns and rows)")
    data = mb.tile(z=z, x=x, y=y)
    if data is None:
        raise UnknownResource("tile", f"{z}/{x}/{y}")
    # a tile of the file never changes while the service runs: the browser keeps it an hour
    return Response(
        data, media_type=mb.media_type, headers={"Cache-Control": "private, max-age=3600"}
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

    def __init__(self, *, directory: FilePath, headers: dict[str, str]) -> None:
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

    # Leaflet's files, from the installed package; mounted first, inside the console's path
    app.mount(LEAFLET_PATH, _ConsoleFiles(directory=LEAFLET_DIR, headers=headers), name="leaflet")
    app.mount(ASSETS_PATH, _ConsoleFiles(directory=CONSOLE_DIR, headers=headers), name="console")


__all__ = [
    "ASSETS_PATH",
    "CONSOLE_DIR",
    "LEAFLET_DIR",
    "LEAFLET_PATH",
    "PAGE_PATH",
    "TILES_ROUTE",
    "ConsoleSettingsOut",
    "ReplayOut",
    "WhoAmIOut",
    "mount",
    "router",
    "security_headers",
]
