"""The database schema (SQLAlchemy 2 declarative tables); Alembic migrations in
``api/db/migrations`` create and evolve it, and ``tests/api/test_api_databases.py`` checks they
agree.

Every timestamp is stored and read back as an aware UTC datetime (:class:`UtcDateTime`), on
SQLite (which keeps no time zone) as on PostgreSQL. A column that holds one of a few words is typed
with the ``Literal`` of those words, defined here once: the repositories' records and the API's
schemas use the same one. A repository answers with a :class:`Record`, validated from the row's
attributes rather than copied field by field.
"""

from __future__ import annotations

import datetime as dt
import json
from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict
from sqlalchemy import (
    JSON,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    MetaData,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

PlanStatus = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
PLAN_STATUSES: tuple[PlanStatus, ...] = get_args(PlanStatus)

SweepStatus = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
SWEEP_STATUSES: tuple[SweepStatus, ...] = get_args(SweepStatus)

UploadStatus = Literal["running", "done", "failed", "interrupted"]
FlightStatus = Literal["flying", "done", "aborted", "interrupted"]

#: A plan or sweep that still holds a worker or waits for one.
UNFINISHED: tuple[PlanStatus, ...] = ("queued", "running")

Role = Literal["viewer", "planner", "operator", "admin"]
#: Lowest first: a key of a role may do everything the roles before it may.
ROLES: tuple[Role, ...] = get_args(Role)

#: An audited request's outcome: ``ok`` below 400, ``denied`` for 401 and 403, else ``error``.
Outcome = Literal["ok", "denied", "error"]


class Record(BaseModel):
    """A row read back, detached from its session: ``SomeRecord.model_validate(row,
    from_attributes=True)`` reads the fields it declares from the row's attributes and checks them
    (a ``Literal`` column holding another word raises)."""

    model_config = ConfigDict(frozen=True)


def now_utc() -> dt.datetime:
    """The time a row is stamped with: aware, UTC."""
    return dt.datetime.now(dt.UTC)


class UtcDateTime(TypeDecorator[dt.datetime]):
    """A ``DateTime(timezone=True)`` that always comes back aware, in UTC."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: Dialect) -> Any:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime stored: the store keeps aware UTC times only")
        value = value.astimezone(dt.UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: Any, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        assert isinstance(value, dt.datetime)
        return value.replace(tzinfo=dt.UTC) if value.tzinfo is None else value.astimezone(dt.UTC)


NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class PlanRow(Base):
    __tablename__ = "plans"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    created: Mapped[dt.datetime] = mapped_column(UtcDateTime())
    status: Mapped[PlanStatus] = mapped_column(String(16), index=True)
    preset: Mapped[str | None] = mapped_column(String(32), nullable=True)
    scheme: Mapped[str] = mapped_column(String(16))
    seed: Mapped[int] = mapped_column(Integer)
    oracle: Mapped[bool]
    scenario_json: Mapped[str] = mapped_column(Text)
    overrides_json: Mapped[str | None] = mapped_column(Text, nullable=True)
    episodes_done: Mapped[int] = mapped_column(Integer, default=0)
    episodes_total: Mapped[int] = mapped_column(Integer, default=0)
    submitted_by: Mapped[str | None] = mapped_column(String(64), nullable=True)
    plan_json: Mapped[str | None] = mapped_column(Text, nullable=True)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    error_field: Mapped[str | None] = mapped_column(String(200), nullable=True)
    started: Mapped[dt.datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    finished: Mapped[dt.datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    # Versions (migration 0005): a re-plan is a new plan of its parent's lineage (root_id, the
    # first plan's id), numbered from 1 there; its slot 0 is slot start_slot of the first plan.
    parent_id: Mapped[str | None] = mapped_column(ForeignKey("plans.id"), nullable=True, index=True)
    root_id: Mapped[str] = mapped_column(String(32), index=True)
    version: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    start_slot: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    replan: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)

    __table_args__ = (UniqueConstraint("root_id", "version", name="uq_plans_root_id_version"),)

    @property
    def scenario(self) -> dict[str, Any]:
        """The scenario as submitted (stored as sorted JSON text)."""
        return json.loads(self.scenario_json)

    @property
    def overrides(self) -> dict[str, Any] | None:
        """The preset's overrides as submitted (None: no preset, or none given)."""
        return None if self.overrides_json is None else json.loads(self.overrides_json)


class UploadRow(Base):
    __tablename__ = "uploads"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    plan_id: Mapped[str] = mapped_column(ForeignKey("plans.id"), index=True)
    created: Mapped[dt.datetime] = mapped_column(UtcDateTime())
    uav: Mapped[int] = mapped_column(Integer)
    url: Mapped[str] = mapped_column(String(200))
    system_id: Mapped[int] = mapped_column(Integer)
    accepted: Mapped[bool]
    duration_s: Mapped[float] = mapped_column(Float)
    report: Mapped[dict[str, Any]] = mapped_column(JSON)


class KeyRow(Base):
    """An API key: only its SHA-256 digest is kept (the key itself is shown once, at creation)."""

    __tablename__ = "api_keys"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(64), index=True)
    role: Mapped[Role] = mapped_column(String(16))
    prefix: Mapped[str] = mapped_column(String(16), doc="first characters, to recognise a key")
    digest: Mapped[str] = mapped_column(String(64), unique=True)
    created: Mapped[dt.datetime] = mapped_column(UtcDateTime())
    revoked: Mapped[dt.datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    last_used: Mapped[dt.datetime | None] = mapped_column(UtcDateTime(), nullable=True)


class AuditRow(Base):
    """One state-changing request: who, what, on which target, with which outcome, when."""

    __tablename__ = "audit"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    time: Mapped[dt.datetime] = mapped_column(UtcDateTime(), index=True)
    key_id: Mapped[str | None] = mapped_column(String(32), nullable=True)
    key_name: Mapped[str | None] = mapped_column(String(64), nullable=True)
    role: Mapped[Role | None] = mapped_column(String(16), nullable=True)
    method: Mapped[str] = mapped_column(String(8))
    path: Mapped[str] = mapped_column(String(300))
    action: Mapped[str] = mapped_column(String(100))
    target: Mapped[str | None] = mapped_column(String(100), nullable=True)
    status: Mapped[int] = mapped_column(Integer)
    outcome: Mapped[Outcome] = mapped_column(String(16))


class VehicleRow(Base):
    """A registered vehicle, and the plan the service last uploaded to it (``held``)."""

    __tablename__ = "vehicles"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    url: Mapped[str] = mapped_column(String(200))
    system_id: Mapped[int] = mapped_column(Integer)
    signing: Mapped[bool]
    created: Mapped[dt.datetime] = mapped_column(UtcDateTime())
    held: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)


class UploadJobRow(Base):
    """An upload job: a plan's UAVs to registered vehicles, with a report per vehicle."""

    __tablename__ = "upload_jobs"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    plan_id: Mapped[str] = mapped_column(ForeignKey("plans.id"), index=True)
    created: Mapped[dt.datetime] = mapped_column(UtcDateTime())
    finished: Mapped[dt.datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    status: Mapped[UploadStatus] = mapped_column(String(16))
    submitted_by: Mapped[str | None] = mapped_column(String(64), nullable=True)
    doc: Mapped[dict[str, Any]] = mapped_column(JSON)


class FlightRow(Base):
    """A flight: a plan flown by registered vehicles, its start and its outcome per vehicle."""

    __tablename__ = "flights"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    plan_id: Mapped[str] = mapped_column(ForeignKey("plans.id"), index=True)
    created: Mapped[dt.datetime] = mapped_column(UtcDateTime())
    finished: Mapped[dt.datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    status: Mapped[FlightStatus] = mapped_column(String(16))
    submitted_by: Mapped[str | None] = mapped_column(String(64), nullable=True)
    doc: Mapped[dict[str, Any]] = mapped_column(JSON)


class SweepRow(Base):
    """A sweep submitted through the service: its SPEC, its progress in cells and its outcome;
    the rows themselves are in the sweep's Parquet journal under the data directory."""

    __tablename__ = "sweeps"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    created: Mapped[dt.datetime] = mapped_column(UtcDateTime())
    status: Mapped[SweepStatus] = mapped_column(String(16), index=True)
    submitted_by: Mapped[str | None] = mapped_column(String(64), nullable=True)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    backend: Mapped[str | None] = mapped_column(String(200), nullable=True)
    cells_total: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    cells_done: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    cells_failed: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    started: Mapped[dt.datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    finished: Mapped[dt.datetime | None] = mapped_column(UtcDateTime(), nullable=True)


__all__ = [
    "PLAN_STATUSES",
    "ROLES",
    "SWEEP_STATUSES",
    "UNFINISHED",
    "AuditRow",
    "Base",
    "FlightRow",
    "FlightStatus",
    "KeyRow",
    "Outcome",
    "PlanRow",
    "PlanStatus",
    "Record",
    "Role",
    "SweepRow",
    "SweepStatus",
    "UploadJobRow",
    "UploadRow",
    "UploadStatus",
    "UtcDateTime",
    "VehicleRow",
    "now_utc",
]
