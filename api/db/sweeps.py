"""The sweeps' repository: sweeps submitted through the service, their SPEC, progress in cells
and outcome (the rows themselves are in each sweep's Parquet journal)."""

from __future__ import annotations

import datetime as dt
import uuid
from collections.abc import Sequence
from typing import Any

from sqlalchemy import func, select

from api.db.engine import Database
from api.db.tables import UNFINISHED, Record, SweepRow, SweepStatus, now_utc
from api.services.errors import UnknownResource


class SweepRecord(Record):
    """A stored sweep: its validated SPEC (JSON), where it runs, and its cells so far."""

    id: str
    created: dt.datetime
    status: SweepStatus
    submitted_by: str | None
    spec: dict[str, Any]
    backend: str | None
    cells_total: int
    cells_done: int
    cells_failed: int
    error: str | None
    started: dt.datetime | None
    finished: dt.datetime | None


class SweepStore:
    """Sweeps in ``db``; their rows live in Parquet files."""

    def __init__(self, db: Database) -> None:
        self.db = db

    def create(
        self, *, spec: dict[str, Any], cells_total: int, backend: str, submitted_by: str | None
    ) -> SweepRecord:
        row = SweepRow(
            id=uuid.uuid4().hex,
            created=now_utc(),
            status="queued",
            submitted_by=submitted_by,
            spec=spec,
            backend=backend,
            cells_total=cells_total,
            cells_done=0,
            cells_failed=0,
        )
        with self.db.transaction() as s:
            s.add(row)
        return SweepRecord.model_validate(row, from_attributes=True)

    def get(self, sweep_id: str) -> SweepRecord:
        with self.db.session() as s:
            row = s.get(SweepRow, sweep_id)
            if row is None:
                raise UnknownResource("sweep", sweep_id)
            return SweepRecord.model_validate(row, from_attributes=True)

    def list(
        self, *, limit: int = 100, offset: int = 0, status: SweepStatus | None = None
    ) -> list[SweepRecord]:
        with self.db.session() as s:
            q = select(SweepRow)
            if status is not None:
                q = q.where(SweepRow.status == status)
            q = q.order_by(SweepRow.created.desc(), SweepRow.id).limit(limit).offset(offset)
            return [SweepRecord.model_validate(r, from_attributes=True) for r in s.scalars(q)]

    def count(self, *statuses: SweepStatus) -> int:
        with self.db.session() as s:
            q = select(func.count()).select_from(SweepRow)
            if statuses:
                q = q.where(SweepRow.status.in_(statuses))
            return int(s.scalar(q) or 0)

    def update(self, sweep_id: str, *, only_if: Sequence[str] | None = None, **values: Any) -> bool:
        """Set ``values`` (``finished=True``: now); False if the status is not in ``only_if``."""
        with self.db.transaction() as s:
            row = s.get(SweepRow, sweep_id)
            if row is None:
                raise UnknownResource("sweep", sweep_id)
            if only_if is not None and row.status not in only_if:
                return False
            for name, value in values.items():
                if name in ("started", "finished") and value is True:
                    value = now_utc()
                setattr(row, name, value)
            return True

    def interrupt_unfinished(self, reason: str) -> int:
        """Sweeps left queued or running (by this or an earlier process): interrupted."""
        with self.db.transaction() as s:
            rows = list(s.scalars(select(SweepRow).where(SweepRow.status.in_(UNFINISHED))))
            for row in rows:
                row.status, row.error, row.finished = "interrupted", reason, now_utc()
            return len(rows)


__all__ = ["SweepRecord", "SweepStore"]
