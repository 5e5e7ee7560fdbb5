"""Error -> HTTP status and error body, in one table (the bottom of the ``api`` package).

=====================================  ======
UnknownResource (UnknownPlan, ...)      404
NotAuthenticated                        401
Forbidden                               403
QueueFull                               429    (``Retry-After``)
ConfigError, LimitViolation, OverLimit  422    (with ``field`` / ``reason``)
FormatError, request validation         422
MissionRejected, MissionMismatch        409
PlanNotReady, Conflict, NotReady        409    (NotReady: ``errors`` per vehicle)
LinkNotUp (a Conflict)                  409    (``reason``: the link's state and since when)
MissionTimeout                          504
LinkError (and any other MavlinkError)  502
anything else                           500    (logged; never a stack trace in the response)
=====================================  ======

The body of a known error is :func:`api.services.errors.error_doc` (what a job's record stores too);
anything else answers as an internal error. :func:`install_error_handlers` registers the handlers
(once, from :func:`api.main.create_app`): every error response is an :class:`ErrorOut`, never a
stack trace.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path

from api.services.errors import (
    Conflict,
    Forbidden,
    NotAuthenticated,
    NotReady,
    OverLimit,
    PlanNotReady,
    QueueFull,
    ServiceError,
    UnknownResource,
    error_doc,
)
from gcqap_mission.errors import (
    ConfigError,
    FormatError,
    GcqapError,
    LimitViolation,
    LinkError,
    MavlinkError,
    MissionMismatch,
    MissionRejected,
    MissionTimeout,
)
from gcqap_mission.validation import problems


class ErrorOut(BaseModel):
    """Every error response: what went wrong and, where one is to blame, the field."""

    error: str = Field(description="error class, e.g. ConfigError, RequestValidationError")
    message: str
    field: str | None = None
    reason: str | None = None
    plan_id: str | None = Field(None, description="the stored (failed) plan job, if one was made")
    errors: list[dict[str, Any]] | None = None


#: First match wins: subclasses before their bases.
STATUS_TABLE: tuple[tuple[type[BaseException], int], ...] = (
    (UnknownResource, 404),
    (NotAuthenticated, 401),
    (Forbidden, 403),
    (QueueFull, 429),
    (OverLimit, 422),
    (PlanNotReady, 409),
    (NotReady, 409),
    (Conflict, 409),
    (ConfigError, 422),
    (LimitViolation, 422),
    (FormatError, 422),
    (MissionRejected, 409),
    (MissionMismatch, 409),
    (MissionTimeout, 504),
    (LinkError, 502),
    (MavlinkError, 502),
)


def status_for(exc: BaseException) -> int:
    """The HTTP status of an exception (500 for anything not in :data:`STATUS_TABLE`)."""
    for kind, status in STATUS_TABLE:
        if isinstance(exc, kind):
            return status
    return 500


def error_out(exc: BaseException) -> ErrorOut:
    """The response body of an error: a known one's class, one-line message, field and reason
    (:func:`~api.services.errors.error_doc`); anything else an internal error."""
    if status_for(exc) == 500:
        return ErrorOut(error="InternalError", message="internal error (see the service log)")
    return ErrorOut(**error_doc(exc))


# --- the FastAPI handlers ------------------------------------------------------------------------
_log = logging.getLogger(__name__)

#: FastAPI's 400 for a body its JSON parser raised on other than with a syntax error (a
#: RecursionError at about 1,000 levels of nesting): answered as a 422 naming the body.
BODY_PARSE_ERROR = "There was an error parsing the body"


def _respond(status: int, body: ErrorOut, headers: Mapping[str, str] | None = None) -> JSONResponse:
    return JSONResponse(
        status_code=status, content=body.model_dump(exclude_none=True), headers=headers
    )


def _field_of(loc: tuple[Any, ...] | list[Any]) -> str:
    parts = [str(p) for p in loc]
    if parts and parts[0] in ("body", "query", "path", "header"):
        parts = parts[1:]
    return ".".join(p for p in parts if not p.startswith("function-")) or "body"


def _body_model(request: Request) -> type[BaseModel] | None:
    """The pydantic model of the matched route's JSON body, if it has one."""
    body = getattr(request.scope.get("route"), "body_field", None)
    annotation = getattr(getattr(body, "field_info", None), "annotation", None)
    return (
        annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None
    )


async def _validation_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    model = _body_model(request)
    found: list[tuple[str, str]] = []
    for e in exc.errors():  # body errors read along the body's model: suggestions, no tags
        loc = tuple(e.get("loc", ()))
        if loc[:1] == ("body",):
            found += [(f or "body", m) for f, m in problems([{**e, "loc": loc[1:]}], model)]
        else:
            message = str(e.get("msg", "invalid")).removeprefix("Value error, ")
            found.append((_field_of(loc), message))
    found = list(dict.fromkeys(found)) or [("body", "invalid request")]
    return _respond(
        422,
        ErrorOut(
            error="RequestValidationError",
            message="; ".join(f"{f}: {m}" for f, m in found),
            field=found[0][0],
            errors=[{"field": f, "message": m} for f, m in found],
        ),
    )


async def _domain_handler(_request: Request, exc: Exception) -> JSONResponse:
    status = status_for(exc)
    if status == 500:
        _log.error("unexpected error", exc_info=exc)
    headers: dict[str, str] = {}
    if isinstance(exc, QueueFull):
        headers["Retry-After"] = str(exc.retry_after_s)
    elif isinstance(exc, NotAuthenticated):
        headers["WWW-Authenticate"] = "Bearer"
    return _respond(status, error_out(exc), headers)


def _allowed_methods(request: Request) -> str | None:
    """Every method the OpenAPI document gives this path (Starlette's 405 names only the first
    matching route's, so ``OPTIONS /v1/plans`` said ``Allow: POST`` though ``GET`` works too);
    None for a path the document does not describe."""
    state = request.app.state
    table = getattr(state, "allow_table", None)
    if table is None:
        paths = request.app.openapi().get("paths", {})
        table = state.allow_table = [
            (compile_path(p)[0], {m.upper() for m in ops}) for p, ops in paths.items()
        ]
    path = request.scope.get("path", "")
    methods = set().union(*(ms for regex, ms in table if regex.match(path)))
    return ", ".join(sorted(methods)) if methods else None


async def _http_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    if exc.status_code == 400 and exc.detail == BODY_PARSE_ERROR:  # e.g. JSON nested too deep
        body = ErrorOut(
            error="RequestValidationError",
            field="body",
            message="body: not a JSON document this service can read (nested too deeply?)",
        )
        return _respond(422, body)
    headers = dict(exc.headers or {})
    allow = _allowed_methods(request) if exc.status_code == 405 else None
    if allow is not None:
        headers["Allow"] = allow
    return _respond(
        exc.status_code, ErrorOut(error="HTTPException", message=str(exc.detail)), headers
    )


def install_error_handlers(app: FastAPI) -> None:
    """Register the handlers on ``app`` (once, from :func:`api.main.create_app`)."""
    app.add_exception_handler(RequestValidationError, _validation_handler)
    app.add_exception_handler(StarletteHTTPException, _http_handler)
    for kind in (GcqapError, ServiceError, Exception):
        app.add_exception_handler(kind, _domain_handler)


__all__ = ["STATUS_TABLE", "ErrorOut", "error_out", "install_error_handlers", "status_for"]
