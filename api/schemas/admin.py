"""API keys and the audit log."""

from __future__ import annotations

import datetime as dt

from pydantic import BaseModel, Field

from api.db.audit import AuditRecord
from api.db.keys import KeyRecord
from api.db.tables import Outcome, Role
from api.schemas.base import RequestModel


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
        return cls.model_validate(k, from_attributes=True)


class KeyCreatedOut(KeyOut):
    key: str = Field(description="the key; shown only here, the service keeps its hash only")


class AuditOut(BaseModel):
    """One state-changing request: who (key), what (action, path), target, outcome, when."""

    id: int
    time: dt.datetime
    key_id: str | None
    key_name: str | None
    role: Role | None
    method: str
    path: str
    action: str
    target: str | None
    status: int
    outcome: Outcome

    @classmethod
    def from_domain(cls, a: AuditRecord) -> AuditOut:
        return cls.model_validate(a, from_attributes=True)


__all__ = [
    "AuditOut",
    "KeyCreatedOut",
    "KeyIn",
    "KeyOut",
]
