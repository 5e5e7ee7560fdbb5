"""The fleet's repository: registered vehicles (and the plan each was last given), upload jobs
and flights, each with its JSON document."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Any, TypeVar

from sqlalchemy import select

from api.db.engine import Database
from api.db.tables import (
    FlightRow,
    FlightStatus,
    PlanRow,
    Record,
    UploadJobRow,
    UploadStatus,
    VehicleRow,
    now_utc,
)
from api.services.errors import Conflict, UnknownPlan, UnknownResource


class VehicleRecord(Record):
    id: str
    name: str
    url: str
    system_id: int
    signing: bool
    created: dt.datetime
    held: dict[str, Any] | None


class _JobRecord(Record):
    id: str
    plan_id: str
    created: dt.datetime
    finished: dt.datetime | None
    submitted_by: str | None
    doc: dict[str, Any]


class UploadRecord(_JobRecord):
    """An upload job: its status, times and its JSON document (a report per vehicle)."""

    status: UploadStatus


class FlightRecord(_JobRecord):
    """A flight: its status, times and its JSON document (start, vehicles, commands, swaps)."""

    status: FlightStatus


_R = TypeVar("_R", bound=_JobRecord)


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
        record: type[_R],
        *,
        plan_id: str,
        status: str,
        submitted_by: str | None,
        doc: dict[str, Any],
    ) -> _R:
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
        return record.model_validate(row, from_attributes=True)

    def _get(self, table: Any, record: type[_R], ident: str, kind: str) -> _R:
        with self.db.session() as s:
            row = s.get(table, ident)
            if row is None:
                raise UnknownResource(kind, ident)
            return record.model_validate(row, from_attributes=True)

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

    def _list(self, table: Any, record: type[_R], plan_id: str | None, limit: int) -> list[_R]:
        with self.db.session() as s:
            q = select(table)
            if plan_id is not None:
                q = q.where(table.plan_id == plan_id)
            rows = s.scalars(q.order_by(table.created.desc(), table.id).limit(limit))
            return [record.model_validate(r, from_attributes=True) for r in rows]

    def create_upload(
        self, *, plan_id: str, status: UploadStatus, submitted_by: str | None, doc: dict[str, Any]
    ) -> UploadRecord:
        return self._create(
            UploadJobRow,
            UploadRecord,
            plan_id=plan_id,
            status=status,
            submitted_by=submitted_by,
            doc=doc,
        )

    def upload(self, upload_id: str) -> UploadRecord:
        return self._get(UploadJobRow, UploadRecord, upload_id, "upload")

    def set_upload(
        self, upload_id: str, *, status: UploadStatus, doc: dict[str, Any], finished: bool = False
    ) -> None:
        self._set(UploadJobRow, upload_id, status=status, doc=doc, finished=finished)

    def uploads(self, plan_id: str | None = None, limit: int = 100) -> list[UploadRecord]:
        return self._list(UploadJobRow, UploadRecord, plan_id, limit)

    def create_flight(
        self, *, plan_id: str, status: FlightStatus, submitted_by: str | None, doc: dict[str, Any]
    ) -> FlightRecord:
        return self._create(
            FlightRow,
            FlightRecord,
            plan_id=plan_id,
            status=status,
            submitted_by=submitted_by,
            doc=doc,
        )

    def flight(self, flight_id: str) -> FlightRecord:
        return self._get(FlightRow, FlightRecord, flight_id, "flight")

    def set_flight(
        self, flight_id: str, *, status: FlightStatus, doc: dict[str, Any], finished: bool = False
    ) -> None:
        self._set(FlightRow, flight_id, status=status, doc=doc, finished=finished)

    def flights(self, plan_id: str | None = None, limit: int = 100) -> list[FlightRecord]:
        return self._list(FlightRow, FlightRecord, plan_id, limit)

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


__all__ = ["FleetStore", "FlightRecord", "UploadRecord", "VehicleRecord"]
