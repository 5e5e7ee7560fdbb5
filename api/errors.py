"""Domain errors -> HTTP, in one table; every error response is an :class:`~api.schemas.ErrorOut`.

=====================================  ======
ConfigError, LimitViolation,            422    (with ``field`` / ``reason``)
FormatError, request validation         422
MissionRejected, MissionMismatch        409
PlanNotReady                            409
MissionTimeout                          504
LinkError (and any other MavlinkError)  502
UnknownPlan                             404
anything else                           500    (logged; never a stack trace in the response)
=====================================  ======
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.schemas import ErrorOut
from api.store import PlanNotReady, UnknownPlan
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

_log = logging.getLogger(__name__)

#: First match wins: subclasses before their bases.
STATUS_TABLE: tuple[tuple[type[BaseException], int], ...] = (
    (UnknownPlan, 404),
    (PlanNotReady, 409),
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
    """The response body of a known error: class, one-line message, field and reason."""
    if status_for(exc) == 500:
        return ErrorOut(error="InternalError", message="internal error (see the service log)")
    field = getattr(exc, "field", None)
    reason: str | None = None
    if isinstance(exc, LimitViolation):
        reason = exc.reason or None
        field = field or (None if exc.seq is None else f"mission.{exc.seq}")
    elif isinstance(exc, MissionRejected):
        reason = exc.result_name or str(exc.result)
    elif isinstance(exc, MissionMismatch) and exc.seq is not None:
        field = f"seq.{exc.seq}"
    message = str(exc).replace("\n", " ") or type(exc).__name__
    plan_id = getattr(exc, "plan_id", None)
    return ErrorOut(
        error=type(exc).__name__, message=message, field=field, reason=reason, plan_id=plan_id
    )


def _respond(status: int, body: ErrorOut) -> JSONResponse:
    return JSONResponse(status_code=status, content=body.model_dump(exclude_none=True))


def _field_of(loc: tuple[Any, ...] | list[Any]) -> str:
    parts = [str(p) for p in loc]
    if parts and parts[0] in ("body", "query", "path", "header"):
        parts = parts[1:]
    return ".".join(p for p in parts if not p.startswith("function-")) or "body"


async def _validation_handler(_request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = [
        {"field": _field_of(e.get("loc", ())), "message": str(e.get("msg", "invalid"))}
        for e in exc.errors()
    ]
    first = errors[0] if errors else {"field": "body", "message": "invalid request"}
    message = first["message"].removeprefix("Value error, ")
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return _respond(
        422,
        ErrorOut(
            error="RequestValidationError",
            message=f"{first['field']}: {message}{more}",
            field=first["field"],
            errors=errors,
        ),
    )


async def _domain_handler(_request: Request, exc: Exception) -> JSONResponse:
    status = status_for(exc)
    if status == 500:
        _log.error("unexpected error", exc_info=exc)
    return _respond(status, error_out(exc))


async def _http_handler(_request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    return _respond(exc.status_code, ErrorOut(error="HTTPException", message=str(exc.detail)))


def install_error_handlers(app: FastAPI) -> None:
    """Register the handlers on ``app`` (once, from :func:`api.main.create_app`)."""
    app.add_exception_handler(RequestValidationError, _validation_handler)
    app.add_exception_handler(StarletteHTTPException, _http_handler)
    for kind in (GcqapError, UnknownPlan, PlanNotReady, Exception):
        app.add_exception_handler(kind, _domain_handler)


__all__ = ["STATUS_TABLE", "error_out", "install_error_handlers", "status_for"]
