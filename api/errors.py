"""The FastAPI exception handlers: every error response is an :class:`~api.core.problems.ErrorOut`,
with the status of :data:`api.core.problems.STATUS_TABLE` (never a stack trace)."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path

from api.core.problems import ErrorOut, error_out, status_for
from api.services.errors import NotAuthenticated, QueueFull, ServiceError
from gcqap_mission.errors import GcqapError
from gcqap_mission.validation import problems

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
        return _respond(422, ErrorOut(
            error="RequestValidationError", field="body",
            message="body: not a JSON document this service can read (nested too deeply?)",
        ))  # fmt: skip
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


__all__ = ["install_error_handlers"]
