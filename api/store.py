"""The persisted store: plans, uploads, API keys and the audit log (SQLAlchemy 2; SQLite by
default, PostgreSQL through its URL).

Every write is one transaction (``Session.begin()``): a failed or rejected request rolls back and
never touches what was stored before. The store is synchronous; the API calls it from worker
threads (``run_in_threadpool`` / the job executor), never on the event loop.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import secrets
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args

from sqlalchemy import create_engine, event, func, select
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import defer, sessionmaker

from api import migrations
from api.services.errors import Conflict, PlanNotReady, UnknownPlan, UnknownResource
from api.tables import (
    AuditRow,
    FlightRow,
    KeyRow,
    PlanRow,
    SweepRow,
    UploadJobRow,
    UploadRow,
    VehicleRow,
)
from gcqap_mission.errors import ConfigError

Status = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
STATUSES: tuple[Status, ...] = get_args(Status)
UNFINISHED: tuple[Status, ...] = ("queued", "running")

Role = Literal["viewer", "planner", "operator", "admin"]
#: Lowest first: a key of a role may do everything the roles before it may.
ROLES: tuple[Role, ...] = get_args(Role)

KEY_PREFIX = "gcqap_"


def role_rank(role: str) -> int:
    return ROLES.index(role)  # type: ignore[arg-type]


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def key_digest(key: str) -> str:
    """SHA-256 of the key: keys are 256-bit random tokens, so a fast hash cannot be brute-forced
    (a slow password hash protects low-entropy secrets, which these are not)."""
    return hashlib.sha256(key.encode()).hexdigest()


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanRecord:
    """A stored plan job, detached from its session."""

    id: str
    created: dt.datetime
    status: Status
    preset: str | None
    scheme: str
    seed: int
    oracle: bool
    scenario: dict[str, Any]
    overrides: dict[str, Any] | None
    episodes_done: int
    episodes_total: int
    submitted_by: str | None
    summary: dict[str, Any] | None
    error: str | None
    error_field: str | None
    started: dt.datetime | None
    finished: dt.datetime | None
    parent_id: str | None = None  # the plan this one re-plans (None: the first of its lineage)
    root_id: str = ""  # the lineage: its first plan's id
    version: int = 1  # 1 for the first plan of a lineage, then 2, 3, ...
    start_slot: int = 0  # the first plan's slot this plan's slot 0 falls on
    replan: dict[str, Any] | None = None  # a re-plan's request ("request") and result ("result")


def _record(row: PlanRow) -> PlanRecord:
    return PlanRecord(
        id=row.id,
        created=row.created,
        status=row.status,  # type: ignore[arg-type]
        preset=row.preset,
        scheme=row.scheme,
        seed=row.seed,
        oracle=row.oracle,
        scenario=json.loads(row.scenario_json),
        overrides=None if row.overrides_json is None else json.loads(row.overrides_json),
        episodes_done=row.episodes_done,
        episodes_total=row.episodes_total,
        submitted_by=row.submitted_by,
        summary=row.summary,
        error=row.error,
        error_field=row.error_field,
        started=row.started,
        finished=row.finished,
        parent_id=row.parent_id,
        root_id=row.root_id,
        version=row.version,
        start_slot=row.start_slot,
        replan=row.replan,
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class KeyRecord:
    """An API key as stored (never the key itself)."""

    id: str
    name: str
    role: Role
    prefix: str
    created: dt.datetime
    revoked: dt.datetime | None
    last_used: dt.datetime | None


def _key(row: KeyRow) -> KeyRecord:
    return KeyRecord(
        id=row.id,
        name=row.name,
        role=row.role,  # type: ignore[arg-type]
        prefix=row.prefix,
        created=row.created,
        revoked=row.revoked,
        last_used=row.last_used,
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class AuditRecord:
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
    outcome: str


class PlanStore:
    """Plans, uploads, keys and the audit log in one database.

    Args:
        database_url: SQLAlchemy URL (``sqlite:///path.db``, ``postgresql+psycopg://...``).
        migrate: Bring the schema to the newest Alembic migration first (the default; see
            :mod:`api.migrations`).
    """

    def __init__(self, database_url: str, *, migrate: bool = True) -> None:
        connect_args: dict[str, Any] = {}
        sqlite = database_url.startswith("sqlite")
        if sqlite:
            connect_args["check_same_thread"] = False  # sessions are short, one per call
        try:
            self.engine: Engine = create_engine(database_url, connect_args=connect_args)
        except Exception as exc:  # an unparsable URL or a driver that is not installed
            raise ConfigError(f"cannot use the database: {exc}", field="database_url") from None
        if sqlite:
            event.listen(self.engine, "connect", _sqlite_pragmas)
        if migrate:
            migrations.upgrade(self.engine)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)

    def close(self) -> None:
        self.engine.dispose()

    def ping(self) -> bool:
        """The database answers a trivial query."""
        try:
            with self._sessions() as s:
                s.execute(select(1))
            return True
        except Exception:
            return False

    # --- plans ---------------------------------------------------------------------------------
    def create_plan(
        self,
        *,
        scenario: dict[str, Any],
        scheme: str,
        seed: int,
        oracle: bool,
        preset: str | None = None,
        overrides: dict[str, Any] | None = None,
        episodes_total: int = 0,
        submitted_by: str | None = None,
        parent_id: str | None = None,
        start_slot: int = 0,
        replan: dict[str, Any] | None = None,
    ) -> PlanRecord:
        """A queued plan job; with ``parent_id``, the next version of the parent's lineage."""
        plan_id = uuid.uuid4().hex
        for attempt in range(3):  # two re-plans of one lineage at once may draw one number
            row = PlanRow(
                id=plan_id,
                created=_now(),
                status="queued",
                preset=preset,
                scheme=scheme,
                seed=seed,
                oracle=oracle,
                scenario_json=json.dumps(scenario, sort_keys=True),
                overrides_json=None if overrides is None else json.dumps(overrides, sort_keys=True),
                episodes_done=0,
                episodes_total=episodes_total,
                submitted_by=submitted_by,
                parent_id=parent_id,
                root_id=plan_id,
                version=1,
                start_slot=start_slot,
                replan=replan,
            )
            try:
                with self._sessions.begin() as s:
                    if parent_id is not None:
                        parent = s.get(PlanRow, parent_id)
                        if parent is None:
                            raise UnknownPlan(parent_id)
                        row.root_id = parent.root_id
                        q = select(func.max(PlanRow.version)).where(PlanRow.root_id == row.root_id)
                        row.version = int(s.scalar(q) or 0) + 1
                    s.add(row)
            except IntegrityError:
                if parent_id is None or attempt == 2:
                    raise
                continue
            return _record(row)
        raise AssertionError("unreachable")

    def get_plan(self, plan_id: str) -> PlanRecord:
        with self._sessions() as s:
            row = s.get(PlanRow, plan_id, options=[defer(PlanRow.plan_json)])
            if row is None:
                raise UnknownPlan(plan_id)
            return _record(row)

    def list_plans(
        self, *, limit: int = 100, offset: int = 0, status: str | None = None
    ) -> list[PlanRecord]:
        with self._sessions() as s:
            q = select(PlanRow).options(defer(PlanRow.plan_json))  # the record has no plan
            if status is not None:
                q = q.where(PlanRow.status == status)
            rows = s.scalars(
                q.order_by(PlanRow.created.desc(), PlanRow.id).limit(limit).offset(offset)
            )
            return [_record(r) for r in rows]

    def versions(self, plan_id: str) -> list[PlanRecord]:
        """Every plan of ``plan_id``'s lineage, version 1 first."""
        with self._sessions() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            q = select(PlanRow).where(PlanRow.root_id == row.root_id).order_by(PlanRow.version)
            return [_record(r) for r in s.scalars(q)]

    def set_replan(self, plan_id: str, replan: dict[str, Any]) -> None:
        """Store a re-plan's request and result document."""
        self._update(plan_id, replan=replan)

    def count_plans(self, *statuses: str) -> int:
        with self._sessions() as s:
            q = select(func.count()).select_from(PlanRow)
            if statuses:
                q = q.where(PlanRow.status.in_(statuses))
            return int(s.scalar(q) or 0)

    def plan_json(self, plan_id: str) -> str | None:
        """The stored plan JSON (None while the job is not done)."""
        with self._sessions() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            return row.plan_json

    def _update(self, plan_id: str, *, only_if: Sequence[str] | None = None, **values: Any) -> bool:
        with self._sessions.begin() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            if only_if is not None and row.status not in only_if:
                return False
            for name, value in values.items():
                setattr(row, name, value)
            return True

    def mark_running(self, plan_id: str) -> bool:
        """queued -> running; False if the job is no longer queued (cancelled meanwhile)."""
        return self._update(plan_id, only_if=("queued",), status="running", started=_now())

    def set_progress(self, plan_id: str, done: int, total: int) -> None:
        self._update(plan_id, episodes_done=done, episodes_total=total)

    def mark_done(self, plan_id: str, *, plan_json: str, summary: dict[str, Any]) -> None:
        self._update(plan_id, status="done", plan_json=plan_json, summary=summary, finished=_now())

    def mark_failed(self, plan_id: str, *, error: str, field: str | None) -> None:
        self._update(plan_id, status="failed", error=error, error_field=field, finished=_now())

    def mark_stopped(self, plan_id: str, status: Status, reason: str) -> bool:
        """An unfinished job -> cancelled / interrupted; False if it had finished already."""
        return self._update(
            plan_id, only_if=UNFINISHED, status=status, error=reason, finished=_now()
        )

    def interrupt_unfinished(self, reason: str) -> int:
        """Mark jobs left queued/running (by this or an earlier process) interrupted."""
        with self._sessions.begin() as s:
            rows = list(s.scalars(select(PlanRow).where(PlanRow.status.in_(UNFINISHED))))
            for row in rows:
                row.status, row.error, row.finished = "interrupted", reason, _now()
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

    # --- keys ----------------------------------------------------------------------------------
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
            role=role,
            prefix=key[: len(KEY_PREFIX) + 6],
            digest=key_digest(key),
            created=_now(),
        )
        with self._sessions.begin() as s:
            s.add(row)
        return _key(row), key

    def list_keys(self) -> list[KeyRecord]:
        with self._sessions() as s:
            return [_key(r) for r in s.scalars(select(KeyRow).order_by(KeyRow.created, KeyRow.id))]

    def revoke_key(self, ident: str) -> KeyRecord:
        """Revoke the key with this id (or, if unique, this name)."""
        with self._sessions.begin() as s:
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
                row.revoked = _now()
            return _key(row)

    def authenticate(self, key: str) -> KeyRecord | None:
        """The active key whose digest matches, or None (unknown or revoked)."""
        if not key.startswith(KEY_PREFIX) or len(key) > 100:
            return None
        digest = key_digest(key)
        with self._sessions.begin() as s:
            row = s.scalars(select(KeyRow).where(KeyRow.digest == digest)).first()
            if row is None or row.revoked is not None:
                return None
            if not secrets.compare_digest(row.digest, digest):  # pragma: no cover - same value
                return None
            now = _now()
            if row.last_used is None or (now - row.last_used).total_seconds() > 60:
                row.last_used = now  # coarse: one write a minute per key at most
            return _key(row)

    def active_keys(self) -> int:
        with self._sessions() as s:
            q = select(func.count()).select_from(KeyRow).where(KeyRow.revoked.is_(None))
            return int(s.scalar(q) or 0)

    # --- audit ---------------------------------------------------------------------------------
    def add_audit(
        self,
        *,
        key: KeyRecord | None,
        method: str,
        path: str,
        action: str,
        target: str | None,
        status: int,
    ) -> None:
        outcome = "ok" if status < 400 else "denied" if status in (401, 403) else "error"
        with self._sessions.begin() as s:
            s.add(
                AuditRow(
                    time=_now(),
                    key_id=None if key is None else key.id,
                    key_name=None if key is None else key.name,
                    role=None if key is None else key.role,
                    method=method,
                    path=path[:300],
                    action=action[:100],
                    target=None if target is None else target[:100],
                    status=status,
                    outcome=outcome,
                )
            )

    def audit(self, *, limit: int = 100, offset: int = 0) -> list[AuditRecord]:
        with self._sessions() as s:
            rows = s.scalars(
                select(AuditRow).order_by(AuditRow.id.desc()).limit(limit).offset(offset)
            )
            return [
                AuditRecord(
                    id=r.id,
                    time=r.time,
                    key_id=r.key_id,
                    key_name=r.key_name,
                    role=r.role,
                    method=r.method,
                    path=r.path,
                    action=r.action,
                    target=r.target,
                    status=r.status,
                    outcome=r.outcome,
                )  # fmt: skip
                for r in rows
            ]


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleRecord:
    id: str
    name: str
    url: str
    system_id: int
    signing: bool
    created: dt.datetime
    held: dict[str, Any] | None


def _vehicle(row: VehicleRow) -> VehicleRecord:
    return VehicleRecord(
        id=row.id, name=row.name, url=row.url, system_id=row.system_id, signing=row.signing,
        created=row.created, held=row.held,
    )  # fmt: skip


@dataclass(frozen=True, slots=True, kw_only=True)
class JobDoc:
    """An upload job or a flight: status, times and its JSON document."""

    id: str
    plan_id: str
    created: dt.datetime
    finished: dt.datetime | None
    status: str
    submitted_by: str | None
    doc: dict[str, Any]


def _doc(row: UploadJobRow | FlightRow) -> JobDoc:
    return JobDoc(
        id=row.id, plan_id=row.plan_id, created=row.created, finished=row.finished,
        status=row.status, submitted_by=row.submitted_by, doc=row.doc,
    )  # fmt: skip


class FleetStore:
    """Vehicles, upload jobs and flights (the same database as :class:`PlanStore`)."""

    def __init__(self, plans: PlanStore) -> None:
        self.plans = plans
        self._sessions = plans._sessions

    # --- vehicles ------------------------------------------------------------------------------
    def create_vehicle(
        self, *, name: str, url: str, system_id: int, signing: bool
    ) -> VehicleRecord:
        with self._sessions.begin() as s:
            if s.scalars(select(VehicleRow).where(VehicleRow.name == name)).first() is not None:
                raise Conflict(f"a vehicle is already named {name!r}", field="name")
            for row in s.scalars(select(VehicleRow).where(VehicleRow.url == url)):
                if row.system_id == system_id:
                    raise Conflict(
                        f"vehicle {row.name!r} is registered at {url} with system id {system_id}",
                        field="url",
                    )
            row = VehicleRow(
                id=uuid.uuid4().hex, name=name, url=url, system_id=system_id, signing=signing,
                created=_now(), held=None,
            )  # fmt: skip
            s.add(row)
        return _vehicle(row)

    def vehicles(self) -> list[VehicleRecord]:
        with self._sessions() as s:
            rows = s.scalars(select(VehicleRow).order_by(VehicleRow.created, VehicleRow.id))
            return [_vehicle(r) for r in rows]

    def vehicle(self, vehicle_id: str) -> VehicleRecord:
        with self._sessions() as s:
            row = s.get(VehicleRow, vehicle_id)
            if row is None:
                raise UnknownResource("vehicle", vehicle_id)
            return _vehicle(row)

    def delete_vehicle(self, vehicle_id: str) -> None:
        with self._sessions.begin() as s:
            row = s.get(VehicleRow, vehicle_id)
            if row is None:
                raise UnknownResource("vehicle", vehicle_id)
            s.delete(row)

    def set_held(self, vehicle_id: str, held: dict[str, Any] | None) -> None:
        with self._sessions.begin() as s:
            row = s.get(VehicleRow, vehicle_id)
            if row is None:
                raise UnknownResource("vehicle", vehicle_id)
            row.held = held

    # --- upload jobs and flights ----------------------------------------------------------------
    def _create(
        self, table: Any, *, plan_id: str, status: str,
        submitted_by: str | None, doc: dict[str, Any],
    ) -> JobDoc:  # fmt: skip
        with self._sessions.begin() as s:
            if s.get(PlanRow, plan_id) is None:
                raise UnknownPlan(plan_id)
            row = table(
                id=uuid.uuid4().hex, plan_id=plan_id, created=_now(), status=status,
                submitted_by=submitted_by, doc=doc,
            )  # fmt: skip
            s.add(row)
        return _doc(row)

    def _get(self, table: Any, ident: str, kind: str) -> JobDoc:
        with self._sessions() as s:
            row = s.get(table, ident)
            if row is None:
                raise UnknownResource(kind, ident)
            return _doc(row)

    def _set(
        self, table: Any, ident: str, *, status: str,
        doc: dict[str, Any], finished: bool = False,
    ) -> None:  # fmt: skip
        with self._sessions.begin() as s:
            row = s.get(table, ident)
            if row is None:
                raise UnknownResource(table.__tablename__, ident)
            row.status, row.doc = status, doc
            if finished:
                row.finished = _now()

    def _list(self, table: Any, plan_id: str | None, limit: int) -> list[JobDoc]:
        with self._sessions() as s:
            q = select(table)
            if plan_id is not None:
                q = q.where(table.plan_id == plan_id)
            rows = s.scalars(q.order_by(table.created.desc(), table.id).limit(limit))
            return [_doc(r) for r in rows]

    def create_upload(self, **kw: Any) -> JobDoc:
        return self._create(UploadJobRow, **kw)

    def upload(self, upload_id: str) -> JobDoc:
        return self._get(UploadJobRow, upload_id, "upload")

    def set_upload(self, upload_id: str, **kw: Any) -> None:
        self._set(UploadJobRow, upload_id, **kw)

    def uploads(self, plan_id: str | None = None, limit: int = 100) -> list[JobDoc]:
        return self._list(UploadJobRow, plan_id, limit)

    def create_flight(self, **kw: Any) -> JobDoc:
        return self._create(FlightRow, **kw)

    def flight(self, flight_id: str) -> JobDoc:
        return self._get(FlightRow, flight_id, "flight")

    def set_flight(self, flight_id: str, **kw: Any) -> None:
        self._set(FlightRow, flight_id, **kw)

    def flights(self, plan_id: str | None = None, limit: int = 100) -> list[JobDoc]:
        return self._list(FlightRow, plan_id, limit)

    def interrupt_unfinished(self) -> int:
        """Upload jobs and flights left running by an earlier process: interrupted."""
        n = 0
        with self._sessions.begin() as s:
            tables: tuple[Any, ...] = (UploadJobRow, FlightRow)
            for table in tables:
                q = select(table).where(
                    table.status.in_(("queued", "running", "flying", "starting"))
                )
                for row in s.scalars(q):
                    row.status, row.finished = "interrupted", _now()
                    n += 1
        return n


SweepStatus = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
SWEEP_STATUSES: tuple[SweepStatus, ...] = get_args(SweepStatus)


@dataclass(frozen=True, slots=True, kw_only=True)
class SweepRecord:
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


def _sweep(row: SweepRow) -> SweepRecord:
    return SweepRecord(
        id=row.id, created=row.created, status=row.status,  # type: ignore[arg-type]
        submitted_by=row.submitted_by, spec=row.spec, backend=row.backend,
        cells_total=row.cells_total, cells_done=row.cells_done, cells_failed=row.cells_failed,
        error=row.error, started=row.started, finished=row.finished,
    )  # fmt: skip


class SweepStore:
    """Sweeps (the same database as :class:`PlanStore`); their rows live in Parquet files."""

    def __init__(self, plans: PlanStore) -> None:
        self.plans = plans
        self._sessions = plans._sessions

    def create(
        self, *, spec: dict[str, Any], cells_total: int, backend: str, submitted_by: str | None
    ) -> SweepRecord:
        row = SweepRow(
            id=uuid.uuid4().hex, created=_now(), status="queued", submitted_by=submitted_by,
            spec=spec, backend=backend, cells_total=cells_total, cells_done=0, cells_failed=0,
        )  # fmt: skip
        with self._sessions.begin() as s:
            s.add(row)
        return _sweep(row)

    def get(self, sweep_id: str) -> SweepRecord:
        with self._sessions() as s:
            row = s.get(SweepRow, sweep_id)
            if row is None:
                raise UnknownResource("sweep", sweep_id)
            return _sweep(row)

    def list(
        self, *, limit: int = 100, offset: int = 0, status: str | None = None
    ) -> list[SweepRecord]:
        with self._sessions() as s:
            q = select(SweepRow)
            if status is not None:
                q = q.where(SweepRow.status == status)
            q = q.order_by(SweepRow.created.desc(), SweepRow.id).limit(limit).offset(offset)
            return [_sweep(r) for r in s.scalars(q)]

    def count(self, *statuses: str) -> int:
        with self._sessions() as s:
            q = select(func.count()).select_from(SweepRow)
            if statuses:
                q = q.where(SweepRow.status.in_(statuses))
            return int(s.scalar(q) or 0)

    def update(self, sweep_id: str, *, only_if: Sequence[str] | None = None, **values: Any) -> bool:
        """Set ``values`` (``finished=True``: now); False if the status is not in ``only_if``."""
        with self._sessions.begin() as s:
            row = s.get(SweepRow, sweep_id)
            if row is None:
                raise UnknownResource("sweep", sweep_id)
            if only_if is not None and row.status not in only_if:
                return False
            for name, value in values.items():
                if name in ("started", "finished") and value is True:
                    value = _now()
                setattr(row, name, value)
            return True

    def interrupt_unfinished(self, reason: str) -> int:
        """Sweeps left queued or running (by this or an earlier process): interrupted."""
        with self._sessions.begin() as s:
            rows = list(s.scalars(select(SweepRow).where(SweepRow.status.in_(UNFINISHED))))
            for row in rows:
                row.status, row.error, row.finished = "interrupted", reason, _now()
            return len(rows)


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA busy_timeout=5000")
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.close()


__all__ = [
    "ROLES",
    "FleetStore",
    "JobDoc",
    "VehicleRecord",
    "STATUSES",
    "SWEEP_STATUSES",
    "SweepRecord",
    "SweepStatus",
    "SweepStore",
    "AuditRecord",
    "KeyRecord",
    "PlanNotReady",
    "PlanRecord",
    "PlanStore",
    "Role",
    "Status",
    "UnknownPlan",
    "key_digest",
    "role_rank",
]
