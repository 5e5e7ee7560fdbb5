"""API keys and the audit log."""

from __future__ import annotations

import datetime as dt
from typing import Literal

from pydantic import BaseModel, Field

from api.schemas.base import RequestModel
from api.store import AuditRecord, KeyRecord, Role


class KeyIn(RequestModel):
    """``POST /v1/keys``: a new key of ``role``."""

    role: Role
    name: str | None = Field(None, min_length=1, max_length=64)


class KeyOut(BaseModel):
    """A stored key (never the key itself, only its first characters)."""

    id: str
    name: str
    role: Role
    prefix: str
    created: dt.datetime
    revoked: dt.datetime | None
    last_used: dt.datetime | None

    @classmethod
    def from_domain(cls, k: KeyRecord) -> KeyOut:
        return cls(
            id=k.id, name=k.name, role=k.role, prefix=k.prefix, created=k.created,
            revoked=k.revoked, last_used=k.last_used,
        )  # fmt: skip


class KeyCreatedOut(KeyOut):
    key: str = Field(description="the key; shown only here, the service keeps its hash only")


class AuditOut(BaseModel):
    """One state-changing request: who (key), what (action, path), target, outcome, when."""

    id: int
    time: dt.datetime
    key_id: str | None
    key_name: str | None
    role: str | None
    method: str
    path: str
    action: str
    target: str | None
    status: int
    outcome: Literal["ok", "denied", "error"]

    @classmethod
    def from_domain(cls, a: AuditRecord) -> AuditOut:
        return cls(
            id=a.id, time=a.time, key_id=a.key_id, key_name=a.key_name, role=a.role,
            method=a.method, path=a.path, action=a.action, target=a.target, status=a.status,
            outcome=a.outcome,  # type: ignore[arg-type]
        )  # fmt: skip


__all__ = [
    "AuditOut",
    "KeyCreatedOut",
    "KeyIn",
    "KeyOut",
]
