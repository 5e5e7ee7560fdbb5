"""The fleet's repository: registered vehicles (and the plan each was last given), upload jobs
and flights, each with its JSON document."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Any

from sqlalchemy import select

from api.db.engine import Database
from api.db.tables import FlightRow, PlanRow, Record, UploadJobRow, VehicleRow, now_utc
from api.exceptions import Conflict, UnknownPlan, UnknownResource


class VehicleRecord(Record):
    id: str
    name: str
    url: str
    system_id: int
    signing: bool
    created: dt.datetime
    held: dict[str, Any] | None


class JobDoc(Record):
    """An upload job or a flight: status, times and its JSON document."""

    id: str
    plan_id: str
    created: dt.datetime
    finished: dt.datetime | None
    status: str
    submitted_by: str | None
    doc: dict[str, Any]


class FleetStore:
    """Vehicles, upload jobs and flights in ``db``."""

    def __init__(self, db: Database) -> None:
        self.db = db

    # --- vehicles ------------------------------------------------------------------------------
    def create_vehicle(
        self, *, name: str, url: str, system_id: int, signing: bool
    ) -> VehicleRecord:
        with self.db.transaction() as s:
            if s.scalars(select(VehicleRow).where(VehicleRow.name == name)).first() is not None:
                raise Conflict(f"a vehicle is already named {name!r}", field="name")
            for row in s.scalars(select(VehicleRow).where(VehicleRow.url == url)):
                if row.system_id == system_id:
                    raise Conflict(
                        f"vehicle {row.name!r} is registered at {url} with system id {system_id}",
                        field="url",
                    )
            row = VehicleRow(
                id=uuid.uuid4().hex,
                name=name,
                url=url,
                system_id=system_id,
                signing=signing,
                created=now_utc(),
                held=None,
            )
            s.add(row)
        return VehicleRecord.model_validate(row, from_attributes=True)

    def vehicles(self) -> list[VehicleRecord]:
        with self.db.session() as s:
            rows = s.scalars(select(VehicleRow).order_by(VehicleRow.created, VehicleRow.id))
            return [VehicleRecord.model_validate(r, from_attributes=True) for r in rows]

    def vehicle(self, vehicle_id: str) -> VehicleRecord:
        with self.db.session() as s:
            row = s.get(VehicleRow, vehicle_id)
            if row is None:
                raise UnknownResource("vehicle", vehicle_id)
            return VehicleRecord.model_validate(row, from_attributes=True)

    def delete_vehicle(self, vehicle_id: str) -> None:
        with self.db.transaction() as s:
            row = s.get(VehicleRow, vehicle_id)
            if row is None:
                raise UnknownResource("vehicle", vehicle_id)
            s.delete(row)

    def set_held(self, vehicle_id: str, held: dict[str, Any] | None) -> None:
        with self.db.transaction() as s:
            row = s.get(VehicleRow, vehicle_id)
            if row is None:
                raise UnknownResource("vehicle", vehicle_id)
            row.held = held

    # --- upload jobs and flights ----------------------------------------------------------------
    def _create(
        self,
        table: Any,
        *,
        plan_id: str,
        status: str,
        submitted_by: str | None,
        doc: dict[str, Any],
    ) -> JobDoc:
        with self.db.transaction() as s:
            if s.get(PlanRow, plan_id) is None:
                raise UnknownPlan(plan_id)
            row = table(
                id=uuid.uuid4().hex,
                plan_id=plan_id,
                created=now_utc(),
                status=status,
                submitted_by=submitted_by,
                doc=doc,
            )
            s.add(row)
        return JobDoc.model_validate(row, from_attributes=True)

    def _get(self, table: Any, ident: str, kind: str) -> JobDoc:
        with self.db.session() as s:
            row = s.get(table, ident)
            if row is None:
                raise UnknownResource(kind, ident)
            return JobDoc.model_validate(row, from_attributes=True)

    def _set(
        self,
        table: Any,
        ident: str,
        *,
        status: str,
        doc: dict[str, Any],
        finished: bool = False,
    ) -> None:
        with self.db.transaction() as s:
            row = s.get(table, ident)
            if row is None:
                raise UnknownResource(table.__tablename__, ident)
            row.status, row.doc = status, doc
            if finished:
                row.finished = now_utc()

    def _list(self, table: Any, plan_id: str | None, limit: int) -> list[JobDoc]:
        with self.db.session() as s:
            q = select(table)
            if plan_id is not None:
                q = q.where(table.plan_id == plan_id)
            rows = s.scalars(q.order_by(table.created.desc(), table.id).limit(limit))
            return [JobDoc.model_validate(r, from_attributes=True) for r in rows]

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
        with self.db.transaction() as s:
            tables: tuple[Any, ...] = (UploadJobRow, FlightRow)
            for table in tables:
                q = select(table).where(
                    table.status.in_(("queued", "running", "flying", "starting"))
                )
                for row in s.scalars(q):
                    row.status, row.finished = "interrupted", now_utc()
                    n += 1
        return n


__all__ = ["FleetStore", "JobDoc", "VehicleRecord"]
