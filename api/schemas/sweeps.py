"""Response models of sweeps: a sweep and its cells, a page of its rows, its summary over seeds."""

from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, Field

from api.db.sweeps import SweepRecord
from api.db.tables import SweepStatus


class CellsOut(BaseModel):
    total: int = Field(description="cells of the sweep (grid points x schemes x seeds)")
    done: int = Field(description="cells stored, failed ones included")
    failed: int = Field(description="stored cells whose plan failed (the row holds its error)")


class RateOut(BaseModel):
    cells_per_s: float = Field(description="cells this run completed per second")
    time_left_s: float | None = Field(description="at that rate; null before the first cell")


class SweepOut(BaseModel):
    """A sweep: its SPEC, where it runs, its cells, and while it runs its rate."""

    id: str
    status: SweepStatus
    created: dt.datetime
    started: dt.datetime | None
    finished: dt.datetime | None
    submitted_by: str | None
    backend: str | None = Field(description="the service's local pool, or a dask scheduler")
    spec: dict[str, Any] = Field(description="the validated SPEC (seeds as a list)")
    cells: CellsOut
    progress: RateOut | None = Field(None, description="while running")
    error: str | None = Field(None, description="why it stopped: cancelled, interrupted, failed")

    @classmethod
    def of(cls, record: SweepRecord, live: dict[str, Any] | None) -> SweepOut:
        done, failed = record.cells_done, record.cells_failed
        rate = None
        if live is not None:
            done, failed = live["done"], live["failed"]
            rate = RateOut(cells_per_s=live["cells_per_s"], time_left_s=live["time_left_s"])
        return cls(
            id=record.id,
            status=record.status,
            created=record.created,
            started=record.started,
            finished=record.finished,
            submitted_by=record.submitted_by,
            backend=record.backend,
            spec=record.spec,
            cells=CellsOut(total=record.cells_total, done=done, failed=failed),
            progress=rate,
            error=record.error,
        )


class SweepRowsOut(BaseModel):
    """A page of a sweep's rows (one per stored cell), in results order: grid fields, scheme,
    seed. Numbers are exact (JSON shortest round-trip); NaN is null."""

    sweep_id: str
    total: int = Field(description="rows stored")
    offset: int
    limit: int
    rows: list[dict[str, Any]]


class SweepSummaryOut(BaseModel):
    """Mean and 95 % confidence interval over seeds per cell (Student's t within the figure's
    range for outage and rates, the percentile bootstrap for times): for each figure
    ``<figure>_mean``, ``_low``, ``_high``; null where undefined."""

    sweep_id: str
    keys: list[str] = Field(description="the grid fields; a cell is preset, scheme and these")
    figures: list[str]
    confidence: float
    cells: list[dict[str, Any]]


__all__ = [
    "CellsOut",
    "RateOut",
    "SweepOut",
    "SweepRowsOut",
    "SweepSummaryOut",
]
