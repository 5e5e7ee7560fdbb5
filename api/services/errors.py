"""The service's own errors (a leaf module: imports nothing from ``api``), and what an error says.

They sit beside :mod:`gcqap_mission.errors`; :mod:`api.core.problems` maps both to HTTP statuses.
:func:`error_doc` describes one (class, message, field to change, reason) without HTTP: the service
stores it in job records (a failed upload, swap or re-plan) and answers it as the error body.
"""

from __future__ import annotations

from typing import Any

from gcqap_mission.errors import ConfigError, LimitViolation, MissionMismatch, MissionRejected


class ServiceError(Exception):
    """Root of the errors the service raises on purpose."""


class UnknownResource(ServiceError, LookupError):
    """No such plan, key, vehicle... (404)."""

    def __init__(self, kind: str, ident: str) -> None:
        super().__init__(f"no {kind} {ident!r}")
        self.kind = kind
        self.ident = ident


class UnknownPlan(UnknownResource):
    """No plan with this id (404)."""

    def __init__(self, plan_id: str) -> None:
        super().__init__("plan", plan_id)
        self.plan_id = plan_id


class PlanNotReady(ServiceError, RuntimeError):
    """The plan job has not finished (or failed): it has no plan yet (409)."""

    def __init__(self, plan_id: str, status: str) -> None:
        super().__init__(f"plan {plan_id} is {status}: it has no plan yet")
        self.plan_id = plan_id
        self.status = status


class Conflict(ServiceError):
    """The request conflicts with the resource's state (409), e.g. cancelling a finished job."""

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class LinkNotUp(Conflict):
    """A vehicle's link is not up (``connecting`` or ``lost``): nothing is sent to it (409)."""

    def __init__(self, vehicle_id: str, *, link: str, since: str, field: str | None = None) -> None:
        heard = "never heard from" if link == "connecting" else "no HEARTBEAT"
        super().__init__(
            f"vehicle {vehicle_id}'s link is {link} since {since} ({heard}); nothing was sent",
            field=field,
        )
        self.vehicle_id = vehicle_id
        self.link = link
        self.since = since


class NotReady(ServiceError):
    """A flight's readiness check failed (409): the reasons per vehicle; nothing was sent."""

    def __init__(self, message: str, vehicles: list[dict[str, object]]) -> None:
        super().__init__(message)
        self.vehicles = vehicles


class NotAuthenticated(ServiceError):
    """No API key, or an unknown or revoked one (401)."""


class Forbidden(ServiceError):
    """The key's role is below the one the route needs (403)."""

    def __init__(self, message: str, *, needed: str, role: str) -> None:
        super().__init__(message)
        self.needed = needed
        self.role = role


class QueueFull(ServiceError):
    """Too many queued jobs (429 with ``Retry-After``)."""

    def __init__(self, message: str, *, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


class OverLimit(ServiceError, ValueError):
    """A well-formed request over a configured limit (422 naming the field)."""

    def __init__(self, message: str, *, field: str, limit: float, value: float) -> None:
        super().__init__(message)
        self.field = field
        self.limit = limit
        self.value = value


class JobStopped(ServiceError):
    """Raised inside a running job to stop it (cancelled by a user, or the service stopping)."""

    def __init__(self, status: str) -> None:
        super().__init__(f"job {status}")
        self.status = status


def error_doc(exc: BaseException) -> dict[str, Any]:
    """What went wrong: the error's class, its one-line message and, where known, the field to
    change, the reason, the plan job and every problem (None values left out)."""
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
    errors: list[dict[str, Any]] | None = None
    if isinstance(exc, NotReady):
        errors = list(exc.vehicles)
    elif isinstance(exc, ConfigError) and exc.also:  # every problem, the first included
        errors = [{"field": f, "message": m} for f, m in exc.problems]
    doc = {
        "error": type(exc).__name__,
        "message": str(exc).replace("\n", " ") or type(exc).__name__,
        "field": field,
        "reason": reason,
        "plan_id": getattr(exc, "plan_id", None),
        "errors": errors,
    }
    return {k: v for k, v in doc.items() if v is not None}


__all__ = [
    "Conflict",
    "Forbidden",
    "JobStopped",
    "LinkNotUp",
    "NotAuthenticated",
    "NotReady",
    "OverLimit",
    "PlanNotReady",
    "QueueFull",
    "ServiceError",
    "UnknownPlan",
    "UnknownResource",
    "error_doc",
]
