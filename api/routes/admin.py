"""Keys and the audit log (admin only)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, status

from api.core.auth import AdminKey, audit_context
from api.deps import AuditDep, KeysDep
from api.routes import AUTH_RESPONSES, NOT_FOUND, Offset
from api.schemas.admin import AuditOut, KeyCreatedOut, KeyIn, KeyOut

router = APIRouter(tags=["admin"], responses=AUTH_RESPONSES)


@router.post("/keys", status_code=status.HTTP_201_CREATED)
def create_key(body: KeyIn, _key: AdminKey, keys: KeysDep, http: Request) -> KeyCreatedOut:
    """A new API key; the answer is the only place the key itself is ever shown."""
    record, key = keys.create_key(role=body.role, name=body.name)
    audit_context(http)["target"] = record.id
    return KeyCreatedOut(**KeyOut.from_domain(record).model_dump(), key=key)


@router.get("/keys")
def list_keys(_key: AdminKey, keys: KeysDep) -> list[KeyOut]:
    """Every key (active and revoked), oldest first; never the keys themselves."""
    return [KeyOut.from_domain(k) for k in keys.list_keys()]


@router.post("/keys/{key_id}/revoke", responses=NOT_FOUND)
def revoke_key(key_id: str, _key: AdminKey, keys: KeysDep) -> KeyOut:
    """Revoke a key (by id); it is refused (401) from the next request on."""
    return KeyOut.from_domain(keys.revoke_key(key_id))


@router.get("/audit")
def audit(
    _key: AdminKey,
    audit_log: AuditDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Offset = 0,
) -> list[AuditOut]:
    """State-changing requests, newest first: who (key), what, target, outcome, when."""
    return [AuditOut.from_domain(a) for a in audit_log.entries(limit=limit, offset=offset)]
