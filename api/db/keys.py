"""The API keys' repository: a key is a random token shown once; only its SHA-256 digest, its
name, role and first characters are stored."""

from __future__ import annotations

import datetime as dt
import hashlib
import secrets
import uuid

from sqlalchemy import func, select

from api.db.engine import Database
from api.db.tables import ROLES, KeyRow, Record, Role, now_utc
from api.services.errors import Conflict, UnknownResource
from gcqap_mission.errors import ConfigError

KEY_PREFIX = "gcqap_"


def role_rank(role: Role) -> int:
    """The role's place in :data:`~api.db.tables.ROLES` (a higher one may do more)."""
    return ROLES.index(role)


def key_digest(key: str) -> str:
    """SHA-256 of the key: keys are 256-bit random tokens, so a fast hash cannot be brute-forced
    (a slow password hash protects low-entropy secrets, which these are not)."""
    return hashlib.sha256(key.encode()).hexdigest()


class KeyRecord(Record):
    """An API key as stored (never the key itself)."""

    id: str
    name: str
    role: Role
    prefix: str
    created: dt.datetime
    revoked: dt.datetime | None
    last_used: dt.datetime | None


def _key(row: KeyRow) -> KeyRecord:
    return KeyRecord.model_validate(row, from_attributes=True)


class KeyStore:
    """API keys in ``db``."""

    def __init__(self, db: Database) -> None:
        self.db = db

    def create_key(self, *, role: str, name: str | None = None) -> tuple[KeyRecord, str]:
        """A new key of ``role``; returns its record and the key (shown once, never stored)."""
        if role not in ROLES:
            raise ConfigError(f"role must be one of {', '.join(ROLES)}", field="role")
        name = name if name is not None else f"{role}-{secrets.token_hex(3)}"
        if not (1 <= len(name) <= 64) or not name.isprintable():
            raise ConfigError("name must be 1 to 64 printable characters", field="name")
        key = KEY_PREFIX + secrets.token_urlsafe(32)
        row = KeyRow(
            id=uuid.uuid4().hex,
            name=name,
            role=ROLES[ROLES.index(role)],  # the word as a Role
            prefix=key[: len(KEY_PREFIX) + 6],
            digest=key_digest(key),
            created=now_utc(),
        )
        with self.db.transaction() as s:
            s.add(row)
        return _key(row), key

    def list_keys(self) -> list[KeyRecord]:
        with self.db.session() as s:
            return [_key(r) for r in s.scalars(select(KeyRow).order_by(KeyRow.created, KeyRow.id))]

    def revoke_key(self, ident: str) -> KeyRecord:
        """Revoke the key with this id (or, if unique, this name)."""
        with self.db.transaction() as s:
            row = s.get(KeyRow, ident)
            if row is None:
                rows = list(s.scalars(select(KeyRow).where(KeyRow.name == ident)))
                if len(rows) > 1:
                    raise Conflict(
                        f"{len(rows)} keys are named {ident!r}: give the id", field="key"
                    )
                if not rows:
                    raise UnknownResource("key", ident)
                row = rows[0]
            if row.revoked is None:
                row.revoked = now_utc()
            return _key(row)

    def authenticate(self, key: str) -> KeyRecord | None:
        """The active key whose digest matches, or None (unknown or revoked)."""
        if not key.startswith(KEY_PREFIX) or len(key) > 100:
            return None
        digest = key_digest(key)
        with self.db.transaction() as s:
            row = s.scalars(select(KeyRow).where(KeyRow.digest == digest)).first()
            if row is None or row.revoked is not None:
                return None
            if not secrets.compare_digest(row.digest, digest):  # pragma: no cover - same value
                return None
            now = now_utc()
            if row.last_used is None or (now - row.last_used).total_seconds() > 60:
                row.last_used = now  # coarse: one write a minute per key at most
            return _key(row)

    def active_keys(self) -> int:
        with self.db.session() as s:
            q = select(func.count()).select_from(KeyRow).where(KeyRow.revoked.is_(None))
            return int(s.scalar(q) or 0)


__all__ = ["KEY_PREFIX", "KeyRecord", "KeyStore", "key_digest", "role_rank"]
