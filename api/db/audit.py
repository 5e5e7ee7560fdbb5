"""The audit log's repository: one entry per state-changing request (who, what, on which target,
with which outcome, when)."""

from __future__ import annotations

import datetime as dt

from sqlalchemy import select

from api.db.engine import Database
from api.db.keys import KeyRecord
from api.db.tables import AuditRow, Outcome, Record, Role, now_utc


class AuditRecord(Record):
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


def outcome_of(status: int) -> Outcome:
    """The outcome of a request answered with HTTP ``status``."""
    return "ok" if status < 400 else "denied" if status in (401, 403) else "error"


class AuditStore:
    """The audit log in ``db``."""

    def __init__(self, db: Database) -> None:
        self.db = db

    def add(
        self,
        *,
        key: KeyRecord | None,
        method: str,
        path: str,
        action: str,
        target: str | None,
        status: int,
    ) -> None:
        with self.db.transaction() as s:
            s.add(
                AuditRow(
                    time=now_utc(),
                    key_id=None if key is None else key.id,
                    key_name=None if key is None else key.name,
                    role=None if key is None else key.role,
                    method=method,
                    path=path[:300],
                    action=action[:100],
                    target=None if target is None else target[:100],
                    status=status,
                    outcome=outcome_of(status),
                )
            )

    def entries(self, *, limit: int = 100, offset: int = 0) -> list[AuditRecord]:
        """The newest ``limit`` entries after the first ``offset``, newest first."""
        with self.db.session() as s:
            q = select(AuditRow).order_by(AuditRow.id.desc()).limit(limit).offset(offset)
            return [AuditRecord.model_validate(r, from_attributes=True) for r in s.scalars(q)]


__all__ = ["AuditRecord", "AuditStore", "outcome_of"]
