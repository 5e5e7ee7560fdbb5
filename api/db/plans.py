"""The plans' repository: plan jobs (their lineage of versions, status, progress, result) and the
per-vehicle upload reports of the first release's upload route.

Every write is one transaction of the :class:`~api.db.engine.Database` it is given.
"""

from __future__ import annotations

import datetime as dt
import json
import uuid
from collections.abc import Sequence
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import defer

from api.db.engine import Database
from api.db.tables import UNFINISHED, PlanRow, PlanStatus, Record, now_utc
from api.services.errors import UnknownPlan


class PlanRecord(Record):
    """A stored plan job (without its plan JSON: :meth:`PlanStore.plan_json`)."""

    id: str
    created: dt.datetime
    status: PlanStatus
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
    return PlanRecord.model_validate(row, from_attributes=True)


class PlanStore:
    """Plan jobs and their upload reports in ``db``."""

    def __init__(self, db: Database) -> None:
        self.db = db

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
                created=now_utc(),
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
                with self.db.transaction() as s:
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
        with self.db.session() as s:
            row = s.get(PlanRow, plan_id, options=[defer(PlanRow.plan_json)])
            if row is None:
                raise UnknownPlan(plan_id)
            return _record(row)

    def list_plans(
        self, *, limit: int = 100, offset: int = 0, status: PlanStatus | None = None
    ) -> list[PlanRecord]:
        with self.db.session() as s:
            q = select(PlanRow).options(defer(PlanRow.plan_json))  # the record has no plan
            if status is not None:
                q = q.where(PlanRow.status == status)
            rows = s.scalars(
                q.order_by(PlanRow.created.desc(), PlanRow.id).limit(limit).offset(offset)
            )
            return [_record(r) for r in rows]

    def versions(self, plan_id: str) -> list[PlanRecord]:
        """Every plan of ``plan_id``'s lineage, version 1 first."""
        with self.db.session() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            q = select(PlanRow).where(PlanRow.root_id == row.root_id).order_by(PlanRow.version)
            return [_record(r) for r in s.scalars(q)]

    def set_replan(self, plan_id: str, replan: dict[str, Any]) -> None:
        """Store a re-plan's request and result document."""
        self._update(plan_id, replan=replan)

    def count_plans(self, *statuses: PlanStatus) -> int:
        with self.db.session() as s:
            q = select(func.count()).select_from(PlanRow)
            if statuses:
                q = q.where(PlanRow.status.in_(statuses))
            return int(s.scalar(q) or 0)

    def plan_json(self, plan_id: str) -> str | None:
        """The stored plan JSON (None while the job is not done)."""
        with self.db.session() as s:
            row = s.get(PlanRow, plan_id)
            if row is None:
                raise UnknownPlan(plan_id)
            return row.plan_json

    def _update(self, plan_id: str, *, only_if: Sequence[str] | None = None, **values: Any) -> bool:
        with self.db.transaction() as s:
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
        return self._update(plan_id, only_if=("queued",), status="running", started=now_utc())

    def set_progress(self, plan_id: str, done: int, total: int) -> None:
        self._update(plan_id, episodes_done=done, episodes_total=total)

    def mark_done(self, plan_id: str, *, plan_json: str, summary: dict[str, Any]) -> None:
        self._update(
            plan_id, status="done", plan_json=plan_json, summary=summary, finished=now_utc()
        )

    def mark_failed(self, plan_id: str, *, error: str, field: str | None) -> None:
        self._update(plan_id, status="failed", error=error, error_field=field, finished=now_utc())

    def mark_stopped(self, plan_id: str, status: PlanStatus, reason: str) -> bool:
        """An unfinished job -> cancelled / interrupted; False if it had finished already."""
        return self._update(
            plan_id, only_if=UNFINISHED, status=status, error=reason, finished=now_utc()
        )

    def interrupt_unfinished(self, reason: str) -> int:
        """Mark jobs left queued/running (by this or an earlier process) interrupted."""
        with self.db.transaction() as s:
            rows = list(s.scalars(select(PlanRow).where(PlanRow.status.in_(UNFINISHED))))
            for row in rows:
                row.status, row.error, row.finished = "interrupted", reason, now_utc()
            return len(rows)


__all__ = ["PlanRecord", "PlanStore"]
