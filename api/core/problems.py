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

:mod:`api.schemas.plans` (response models) and :mod:`api.errors` (the FastAPI handlers) both import this
module; it imports neither, so there is no import circle.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field

from api.services.errors import (
    Conflict,
    Forbidden,
    LinkNotUp,
    NotAuthenticated,
    NotReady,
    OverLimit,
    PlanNotReady,
    QueueFull,
    UnknownResource,
)
from gcqap_mission.errors import (
    ConfigError,
    FormatError,
    LimitViolation,
    LinkError,
    MavlinkError,
    MissionMismatch,
    MissionRejected,
    MissionTimeout,
)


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
    elif isinstance(exc, Forbidden):
        reason = f"needs role {exc.needed}, the key has {exc.role}"
    elif isinstance(exc, LinkNotUp):
        reason = f"link {exc.link} since {exc.since}"
    elif isinstance(exc, OverLimit):
        reason = f"limit {exc.limit:g}, asked {exc.value:g}"
    message = str(exc).replace("\n", " ") or type(exc).__name__
    plan_id = getattr(exc, "plan_id", None)
    errors: list[dict[str, Any]] | None = None
    if isinstance(exc, NotReady):
        errors = list(exc.vehicles)
    elif isinstance(exc, ConfigError) and exc.also:  # every problem, the first included
        errors = [{"field": f, "message": m} for f, m in exc.problems]
    return ErrorOut(
        error=type(exc).__name__,
        message=message,
        field=field,
        reason=reason,
        plan_id=plan_id,
        errors=errors,
    )


__all__ = ["STATUS_TABLE", "ErrorOut", "error_out", "status_for"]
