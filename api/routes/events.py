"""``GET /v1/events``: server-sent events, filtered, resumable with ``Last-Event-ID``;
``GET /metrics``: Prometheus text format."""

from __future__ import annotations

import asyncio
import json
import re
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request
from fastapi.responses import Response, StreamingResponse

from api.core.auth import ViewerKey
from api.core.events import Event
from api.core.metrics import CONTENT_TYPE
from api.deps import BusDep
from api.routes import AUTH_RESPONSES
from gcqap_mission.errors import ConfigError

#: The families of the service's events; a ``kind`` filter names one, or one of its kinds.
EVENT_FAMILIES = ("plan", "upload", "vehicle", "flight", "sweep")
_KIND = re.compile(rf"(?:{'|'.join(EVENT_FAMILIES)})(?:\.[a-z_]+)?")

router = APIRouter(tags=["events"], responses=AUTH_RESPONSES)
metrics_router = APIRouter(tags=["metrics"], responses=AUTH_RESPONSES)


def _matches(
    e: Event,
    plan_id: str | None,
    vehicle_id: str | None,
    flight_id: str | None,
    kinds: list[str] | None,
    sweep_id: str | None = None,
) -> bool:
    if plan_id is not None and e.plan_id != plan_id:
        return False
    if sweep_id is not None and e.sweep_id != sweep_id:
        return False
    if vehicle_id is not None and e.vehicle_id != vehicle_id:
        return False
    if flight_id is not None and e.flight_id != flight_id:
        return False
    return kinds is None or any(e.kind == k or e.kind.startswith(k + ".") for k in kinds)


@router.get(
    "/events",
    response_class=StreamingResponse,
    responses={
        200: {
            "content": {"text/event-stream": {}},
            "description": "`id:`, `event:` (the kind) and `data:` (JSON) per event",
        }
    },
)
async def events(
    request: Request,
    _key: ViewerKey,
    bus: BusDep,
    plan_id: str | None = None,
    vehicle_id: str | None = None,
    flight_id: str | None = None,
    sweep_id: str | None = None,
    kind: Annotated[
        list[str] | None,
        Query(
            description="plan, upload, vehicle, flight, sweep, or a full kind such as "
            "vehicle.link_lost"
        ),
    ] = None,
    last_event_id: Annotated[str | None, Header(alias="Last-Event-ID")] = None,
    after: Annotated[int | None, Query(ge=0, description="as Last-Event-ID")] = None,
    replay: Annotated[
        bool,
        Query(
            description="false: no retained events, only those published from now on (the "
            "stream starts with an `id:` line naming the newest event, for a Last-Event-ID "
            "later); a Last-Event-ID or `after` still replays after it"
        ),
    ] = True,
    max_events: Annotated[
        int | None, Query(ge=1, description="end the stream after this many")
    ] = None,
    timeout_s: Annotated[
        float | None,
        Query(gt=0, allow_inf_nan=False, description="end the stream after this long"),
    ] = None,
) -> StreamingResponse:
    """Plan progress/done/failed, upload progress/done, vehicle state and link lost/regained,
    items reached, flight state and commands, sweep progress and end, as server-sent events. A
    client that reconnects with ``Last-Event-ID`` gets every retained event after it first (an
    ``event: gap`` comes first if some were no longer retained). Without either, every retained
    event comes first, unless ``replay=false``: a client that has just read the current state
    (the console) follows from now on."""
    for k in kind or ():
        if not _KIND.fullmatch(k):
            raise ConfigError(
                f"unknown event kind {k[:64]!r}: one of {', '.join(EVENT_FAMILIES)}, or a kind "
                "of one of them such as vehicle.link_lost",
                field="kind",
            )
    start = after if after is not None else 0
    resumed = after is not None
    if last_event_id is not None and last_event_id.strip().isdigit():
        start, resumed = int(last_event_id.strip()), True
    from_now = not replay and not resumed
    if from_now:
        start = bus.newest_id

    loop = asyncio.get_running_loop()
    end = None if timeout_s is None else loop.time() + timeout_s

    async def stream() -> AsyncIterator[bytes]:
        sent = 0
        if start and start + 1 < bus.oldest_id:
            yield f"event: gap\ndata: {json.dumps({'missed_before': bus.oldest_id})}\n\n".encode()
        yield b"retry: 1000\n\n"
        if from_now:  # the place to resume from, should this stream drop before any event
            yield f"id: {start}\n\n".encode()
        keepalive = 15.0 if end is None else min(15.0, max(0.01, end - loop.time()))
        async for e in bus.follow(start, keepalive_s=keepalive):
            if await request.is_disconnected() or (end is not None and loop.time() >= end):
                return
            if e is None:
                yield b": keep-alive\n\n"
                continue
            if not _matches(e, plan_id, vehicle_id, flight_id, kind, sweep_id):
                continue
            yield f"id: {e.id}\nevent: {e.kind}\ndata: {json.dumps(e.json())}\n\n".encode()
            sent += 1
            if max_events is not None and sent >= max_events:
                return

    return StreamingResponse(
        stream(),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"},
    )


@metrics_router.get(
    "/metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}, "description": "version 0.0.4"}},
)
async def metrics(request: Request, _key: ViewerKey) -> Response:
    """Prometheus text format (scrape with ``authorization: {credentials: KEY}``)."""
    return Response(request.app.state.metrics.render(), media_type=CONTENT_TYPE)
