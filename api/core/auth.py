"""API keys and roles: ``Authorization: Bearer KEY`` on every route but ``GET /v1/health``.

Roles, lowest first: ``viewer`` (read), ``planner`` (+ plans), ``operator`` (+ vehicles, uploads,
flights, commands), ``admin`` (+ keys, audit). A route declares the lowest role it needs with one
of the ``Annotated`` aliases below (``key: PlannerKey``); a request without a key, or with an
unknown or revoked one, gets 401, a key of a lower role 403. The key that passed is kept in the
request's audit context (:mod:`api.core.middleware`), so the audit log names it.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from api.db.keys import KeyRecord, KeyStore, role_rank
from api.db.tables import Role
from api.services.errors import Forbidden, NotAuthenticated

_bearer = HTTPBearer(auto_error=False, description="an API key (`gcqap-mission keys create`)")

AUDIT_SCOPE_KEY = "gcqap.audit"


def audit_context(request: Request) -> dict[str, Any]:
    """The mutable per-request record the audit middleware writes (a fresh dict without it)."""
    ctx = request.scope.get(AUDIT_SCOPE_KEY)
    if ctx is None:
        ctx = request.scope[AUDIT_SCOPE_KEY] = {}
    return ctx


def require(role: Role) -> Any:
    """A dependency: the request's key, if active and of ``role`` or above."""

    def dependency(
        request: Request,
        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    ) -> KeyRecord:
        if credentials is None or credentials.scheme.lower() != "bearer":
            raise NotAuthenticated("an API key is needed: Authorization: Bearer KEY")
        keys: KeyStore = request.app.state.keys
        key = keys.authenticate(credentials.credentials)
        if key is None:
            raise NotAuthenticated("unknown or revoked API key")
        audit_context(request)["key"] = key
        if role_rank(key.role) < role_rank(role):
            raise Forbidden(
                f"this route needs the {role} role; key {key.name!r} is {key.role}",
                needed=role,
                role=key.role,
            )
        return key

    dependency.__name__ = f"require_{role}"
    return Depends(dependency)


ViewerKey = Annotated[KeyRecord, require("viewer")]
PlannerKey = Annotated[KeyRecord, require("planner")]
OperatorKey = Annotated[KeyRecord, require("operator")]
AdminKey = Annotated[KeyRecord, require("admin")]

__all__ = [
    "AUDIT_SCOPE_KEY",
    "AdminKey",
    "OperatorKey",
    "PlannerKey",
    "ViewerKey",
    "audit_context",
    "require",
]
