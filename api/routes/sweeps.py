"""Sweeps: submit a SPEC (the CLI's sweep file as JSON), follow, cancel, resume; the rows, the
summary over seeds and the Parquet results."""

from __future__ import annotations

import io
import math
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Depends, Query, Request, Response, status

from api.core.auth import PlannerKey, ViewerKey, audit_context
from api.core.problems import ErrorOut
from api.db.sweeps import SweepRecord
from api.db.tables import SWEEP_STATUSES, SweepStatus
from api.deps import SettingsDep
from api.routes import AUTH_RESPONSES, CONFLICT, NOT_FOUND
from api.schemas.sweeps import SweepOut, SweepRowsOut, SweepSummaryOut
from api.services.errors import Conflict
from api.services.sweeps import SweepRunner, param_names, spec_of
from gcqap_mission.presets import PRESET_NAMES
from gcqap_mission.sweep import SweepSpec
from gcqap_mission.sweep.aggregate import (
    CONFIDENCE,
    SUMMARY_FIGURES,
    SUMMARY_NOTE,
    aggregate,
    to_markdown,
)
from gcqap_mission.sweep.spec import MAX_CELLS, MAX_CELLS_WITHOUT_CONFIRMATION

router = APIRouter(prefix="/sweeps", tags=["sweeps"], responses=AUTH_RESPONSES)

PARQUET = "application/vnd.apache.parquet"


async def _runner(request: Request) -> SweepRunner:
    return request.app.state.sweeps


RunnerDep = Annotated[SweepRunner, Depends(_runner)]


# --- JSON of pandas values -----------------------------------------------------------------------
def _plain(value: Any) -> Any:
    """A cell of a frame as JSON: numpy scalars as Python, NaN and NaT as null, times in ISO."""
    if value is None:
        return None
    if hasattr(value, "isoformat"):  # Timestamp, datetime (NaT has isoformat too)
        text = value.isoformat()
        return None if text == "NaT" else text.replace("+00:00", "Z")
    if hasattr(value, "item") and not isinstance(value, str | bytes):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _records(frame: Any) -> list[dict[str, Any]]:
    return [{k: _plain(v) for k, v in row.items()} for row in frame.to_dict("records")]


# --- routes --------------------------------------------------------------------------------------
def _spec_schema() -> dict[str, Any]:
    schema = SweepSpec.model_json_schema()
    schema["properties"]["seeds"] = {
        "anyOf": [
            {"type": "integer", "minimum": 1, "maximum": MAX_CELLS, "description": "0 .. N-1"},
            {
                "type": "array",
                "items": {"type": "integer", "minimum": 0},
                "minItems": 1,
                "uniqueItems": True,
            },
        ],
        "default": 1,
    }
    schemes = schema["properties"]["schemes"]
    schema["properties"]["schemes"] = {
        "anyOf": [
            {"type": "array", "items": schemes["items"], "minItems": 1, "uniqueItems": True},
            schemes["items"],
        ],
        "default": schemes["default"],
    }
    schema["properties"]["grid"]["minProperties"] = 1
    schema["properties"]["grid"]["additionalProperties"]["minItems"] = 1
    schema["properties"]["preset"]["enum"] = list(PRESET_NAMES)
    schema["required"] = ["grid"]
    schema["description"] = (
        "The SPEC of `gcqap-mission sweep` as JSON: a preset, an optional partial scenario "
        "deep-merged onto it, a grid over dotted Scenario fields (the cells are their product "
        "x schemes x seeds), schemes, seeds (a count or a list), oracle, vary_users."
    )
    schema["examples"] = [
        {
            "preset": "letter",
            "scenario": {"learning": {"episodes": 50}},
            "grid": {"num_uavs": [2, 3]},
            "schemes": ["qap", "kmeans"],
            "seeds": 3,
            "oracle": False,
        }
    ]
    return schema


QUEUE_FULL: dict[int | str, dict[str, Any]] = {
    429: {
        "model": ErrorOut,
        "description": "too many sweeps waiting; see Retry-After",
        "headers": {"Retry-After": {"schema": {"type": "integer"}, "description": "seconds"}},
    },
}


def _answer(
    record: SweepRecord, runner: SweepRunner, http: Request, response: Response
) -> SweepOut:
    audit_context(http)["target"] = record.id
    response.headers["Location"] = f"/v1/sweeps/{record.id}"
    return SweepOut.of(record, runner.live(record.id))


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=SweepOut,
    responses=QUEUE_FULL,
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {"application/json": {"schema": _spec_schema()}},
        }
    },
)
async def submit_sweep(
    body: Annotated[dict[str, Any], Body()],
    key: PlannerKey,
    runner: RunnerDep,
    settings: SettingsDep,
    http: Request,
    response: Response,
    confirm: Annotated[
        bool,
        Query(
            description=f"run a sweep of more than {MAX_CELLS_WITHOUT_CONFIRMATION:,} cells "
            f"(never more than {MAX_CELLS:,})"
        ),
    ] = False,
) -> SweepOut:
    """Queue a sweep; 202 with it. The SPEC is checked as the command line checks a SPEC file
    (unknown field with a suggestion, wrong type, empty grid, size), then every grid point
    against the service's limits of one plan: 422 naming the SPEC field. Its rows go to a
    Parquet directory under the service's data directory as each plan completes."""
    record = await runner.submit_body(
        body, confirmed=confirm, limits=settings.limits(), submitted_by=key.name
    )
    return _answer(record, runner, http, response)


@router.get("")
def list_sweeps(
    _key: ViewerKey,
    runner: RunnerDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    status: Annotated[
        SweepStatus | None, Query(description=f"one of {', '.join(SWEEP_STATUSES)}")
    ] = None,
) -> list[SweepOut]:
    """Stored sweeps, newest first."""
    records = runner.store.list(limit=limit, offset=offset, status=status)
    return [SweepOut.of(r, runner.live(r.id)) for r in records]


@router.get("/{sweep_id}", responses=NOT_FOUND)
def get_sweep(sweep_id: str, _key: ViewerKey, runner: RunnerDep) -> SweepOut:
    """A sweep's status and cells done, failed and total; while it runs, its rate and time
    left."""
    return SweepOut.of(runner.store.get(sweep_id), runner.live(sweep_id))


@router.post("/{sweep_id}/cancel", responses={**NOT_FOUND, **CONFLICT})
def cancel_sweep(sweep_id: str, _key: PlannerKey, runner: RunnerDep, http: Request) -> SweepOut:
    """Cancel a queued or running sweep: a running one stops after the plans in flight, and
    keeps every stored row (``resume`` runs the rest). 409 once it has ended."""
    audit_context(http)["target"] = sweep_id
    return SweepOut.of(runner.cancel(sweep_id), runner.live(sweep_id))


@router.post(
    "/{sweep_id}/resume",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=SweepOut,
    responses={**NOT_FOUND, **CONFLICT, **QUEUE_FULL},
)
def resume_sweep(
    sweep_id: str, _key: PlannerKey, runner: RunnerDep, http: Request, response: Response
) -> SweepOut:
    """Queue an interrupted, cancelled or failed sweep again: the cells already stored are
    skipped, the others run. 409 for a queued, running or done sweep."""
    return _answer(runner.resume(sweep_id), runner, http, response)


@router.get("/{sweep_id}/rows", responses=NOT_FOUND)
def sweep_rows(
    sweep_id: str,
    _key: ViewerKey,
    runner: RunnerDep,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
) -> SweepRowsOut:
    """The stored rows, a page at a time: each cell's parameters, scheme, seed, outage per
    class, the oracle's, rates, condensation cost, timings, and the error of a failed plan."""
    record = runner.store.get(sweep_id)
    rows = runner.rows(record)
    page = rows.iloc[offset : offset + limit]
    return SweepRowsOut(
        sweep_id=sweep_id, total=len(rows), offset=offset, limit=limit, rows=_records(page)
    )


_TEXT = {"schema": {"type": "string"}}


@router.get(
    "/{sweep_id}/summary",
    response_model=None,
    responses={
        200: {
            "model": SweepSummaryOut,
            "description": "JSON (`format=json`), CSV with every column, or a Markdown table "
            "of mean [95 % confidence interval]",
            "content": {"text/csv": _TEXT, "text/markdown": _TEXT},
        },
        **NOT_FOUND,
    },
)
def sweep_summary(
    sweep_id: str,
    _key: ViewerKey,
    runner: RunnerDep,
    format: Annotated[Literal["json", "csv", "markdown"], Query()] = "json",
) -> Response:
    """Mean and 95 % confidence interval over seeds of every summarised figure, per cell
    (preset, scheme and grid point), over the rows stored so far (see SweepSummaryOut)."""
    record = runner.store.get(sweep_id)
    keys = param_names(spec_of(record))
    summary = aggregate(runner.rows(record), keys=keys)
    if format == "csv":
        return Response(summary.to_csv(index=False), media_type="text/csv")
    if format == "markdown":
        text = SUMMARY_NOTE + "\n\n" + to_markdown(summary, keys=keys)
        return Response(text, media_type="text/markdown")
    out = SweepSummaryOut(
        sweep_id=sweep_id,
        keys=list(keys),
        figures=list(SUMMARY_FIGURES),
        confidence=CONFIDENCE,
        cells=_records(summary),
    )
    return Response(out.model_dump_json(), media_type="application/json")


@router.get(
    "/{sweep_id}/results.parquet",
    response_model=None,
    responses={
        200: {
            "content": {PARQUET: {"schema": {"type": "string", "format": "binary"}}},
            "description": "every stored row as one Parquet file",
        },
        **NOT_FOUND,
        **CONFLICT,
    },
)
def sweep_results(sweep_id: str, _key: ViewerKey, runner: RunnerDep) -> Response:
    """Every stored row as one Parquet file (``pandas.read_parquet`` reads it); 409 while no
    row is stored."""
    record = runner.store.get(sweep_id)
    path = runner.results_path(sweep_id)
    parts = sorted(path.glob("part-*.parquet"))
    journal = path / "_journal.jsonl"
    content: bytes | None = None
    if len(parts) == 1 and not (journal.exists() and journal.stat().st_size):
        try:
            content = parts[0].read_bytes()  # a finished sweep: its one compacted part
        except FileNotFoundError:
            content = None
    if content is None:
        rows = runner.rows(record)
        if rows.empty:
            raise Conflict(f"sweep {sweep_id} is {record.status} and has no stored row yet")
        import pyarrow as pa
        import pyarrow.parquet as pq

        buf = io.BytesIO()
        pq.write_table(pa.Table.from_pandas(rows, preserve_index=False), buf)
        content = buf.getvalue()
    name = f"sweep-{sweep_id}.parquet"
    return Response(
        content,
        media_type=PARQUET,
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )


__all__ = ["router"]
