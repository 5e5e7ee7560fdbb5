"""The persisted plan store: plans and their uploads, SQLAlchemy 2 (SQLite by default).

Every write is one transaction (``Session.begin()``): a failed or rejected request rolls back and
never touches what was stored before. The store is synchronous; the API calls it from worker
threads (``run_in_threadpool`` / the job executor), never on the event loop.
"""

from __future__ import annotations

import datetime as dt
import json
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from sqlalchemy import (
    JSON,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    create_engine,
    event,
    func,
    select,
)
from sqlalchemy.engine import Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, sessionmaker

Status = Literal["queued", "running", "done", "failed"]
STATUSES: tuple[Status, ...] = ("queued", "running", "done", "failed")


class Base(DeclarativeBase):
    pass


class PlanRow(Base):
    __tablename__ = "plans"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    created: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
    status: Mapped[str] = mapped_column(String(16), index=True)
    scheme: Mapped[str] = mapped_column(String(16))
    seed: Mapped[int] = mapped_column(Integer)
    oracle: Mapped[bool]
    scenario_json: Mapped[str] = mapped_column(Text)
    plan_json: Mapped[str | None] = mapped_column(Text, nullable=True)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    error_field: Mapped[str | None] = mapped_column(String(200), nullable=True)
    finished: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class UploadRow(Base):
    __tablename__ = "uploads"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    plan_id: Mapped[str] = mapped_column(ForeignKey("plans.id"), index=True)
    created: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
    uav: Mapped[int] = mapped_column(Integer)
    url: Mapped[str] = mapped_column(String(200))
    system_id: Mapped[int] = mapped_column(Integer)
    accepted: Mapped[bool]
    duration_s: Mapped[float] = mapped_column(Float)
    report: Mapped[dict[str, Any]] = mapped_column(JSON)


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanRecord:
    """A stored plan job, detached from its session."""

    id: str
    created: dt.datetime
    status: Status
    scheme: str
    seed: int
    oracle: bool
    scenario: dict[str, Any]
    summary: dict[str, Any] | None
    error: str | None
    error_field: str | None
    finished: dt.datetime | None


def _record(row: PlanRow) -> PlanRecord:
    return PlanRecord(
        id=row.id,
        created=row.created,
        status=row.status,  # type: ignore[arg-type]
        scheme=row.scheme,
        seed=row.seed,
        oracle=row.oracle,
        scenario=json.loads(row.scenario_json),
        summary=row.summary,
        error=row.error,
        error_field=row.error_field,
        finished=row.finished,
    )


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class UnknownPlan(LookupError):
    """No plan with this id (mapped to 404)."""

    def __init__(self, plan_id: str) -> None:
        super().__init__(f"no plan {plan_id!r}")
        self.plan_id = plan_id


class PlanNotReady(RuntimeError):
    """The plan job has not finished (or failed): it has no plan yet (mapped to 409)."""

    def __init__(self, plan_id: str, status: str) -> None:
        super().__init__(f"plan {plan_id} is {status}: it has no plan yet")
        self.plan_id = plan_id
        self.status = status


class PlanStore:
    """Plans and uploads in one database.

    Args:
        database_url: SQLAlchemy URL (``sqlite:///path.db``); tables are created if missing.
    """

    def __init__(self, database_url: str) -> None:
        connect_args: dict[str, Any] = {}
        if database_url.startswith("sqlite"):
            connect_args["check_same_thread"] = False  # sessions are short, one per call
        self.engine: Engine = create_engine(database_url, connect_args=connect_args)
        if database_url.startswith("sqlite"):
            event.listen(self.engine, "connect", _sqlite_pragmas)
        Base.metadata.create_all(self.engine)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)

    def close(self) -> None:
        self.engine.dispose()

    # --- plans ---------------------------------------------------------------------------------
    def create_plan(
        self, *, scenario: dict[str, Any], scheme: str, seed: int, oracle: bool
    ) -> PlanRecord:
        row = PlanRow(
            id=uuid.uuid4().hex,
            created=_now(),
            status="queued",
            scheme=scheme,
            seed=seed,
            oracle=oracle,
            scenario_json=json.dumps(scenario, sort_keys=True),
        )
        with self._sessions.begin() as s:
            s.add(row)
        return _record(row)

    def get_plan(self, plan_id: str) -> PlanRecord:
        with self._sessions() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            return _record(row)

    def list_plans(self, *, limit: int = 100, offset: int = 0) -> list[PlanRecord]:
        with self._sessions() as s:
            rows = s.scalars(
                select(PlanRow).order_by(PlanRow.created.desc()).limit(limit).offset(offset)
            )
            return [_record(r) for r in rows]

    def count_plans(self) -> int:
        with self._sessions() as s:
            return int(s.scalar(select(func.count()).select_from(PlanRow)) or 0)

    def plan_json(self, plan_id: str) -> str | None:
        """The stored plan JSON (None while the job is not done)."""
        with self._sessions() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            return row.plan_json

    def mark_running(self, plan_id: str) -> None:
        with self._sessions.begin() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            row.status = "running"

    def mark_done(self, plan_id: str, *, plan_json: str, summary: dict[str, Any]) -> None:
        with self._sessions.begin() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            row.status, row.plan_json, row.summary, row.finished = (
                "done",
                plan_json,
                summary,
                _now(),
            )

    def mark_failed(self, plan_id: str, *, error: str, field: str | None) -> None:
        with self._sessions.begin() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            row.status, row.error, row.error_field, row.finished = "failed", error, field, _now()

    def fail_unfinished(self, reason: str) -> int:
        """Mark jobs left queued/running by an earlier process as failed; returns how many."""
        with self._sessions.begin() as s:
            rows = list(s.scalars(select(PlanRow).where(PlanRow.status.in_(("queued", "running")))))
            for row in rows:
                row.status, row.error, row.finished = "failed", reason, _now()
            return len(rows)

    # --- uploads -------------------------------------------------------------------------------
    def add_uploads(self, plan_id: str, reports: Sequence[dict[str, Any]]) -> None:
        """Store one row per vehicle report (keys uav, url, system_id, accepted, duration_s)."""
        now = _now()
        with self._sessions.begin() as s:
            if s.get(PlanRow, plan_id) is None:
                raise UnknownPlan(plan_id)
            for rep in reports:
                s.add(
                    UploadRow(
                        plan_id=plan_id,
                        created=now,
                        uav=int(rep["uav"]),
                        url=str(rep["url"]),
                        system_id=int(rep["system_id"]),
                        accepted=bool(rep["accepted"]),
                        duration_s=float(rep["duration_s"]),
                        report=dict(rep),
                    )
                )

    def uploads(self, plan_id: str) -> list[dict[str, Any]]:
        with self._sessions() as s:
            if s.get(PlanRow, plan_id) is None:
                raise UnknownPlan(plan_id)
            rows = s.scalars(
                select(UploadRow).where(UploadRow.plan_id == plan_id).order_by(UploadRow.id)
            )
            return [dict(r.report, created=r.created.isoformat()) for r in rows]


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA busy_timeout=5000")
    cursor.close()


__all__ = ["STATUSES", "PlanNotReady", "PlanRecord", "PlanStore", "Status", "UnknownPlan"]
