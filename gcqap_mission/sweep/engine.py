"""The sweep engine: run cells on a backend, store each row as its plan completes, resume.

``run_sweep(spec, results="out.parquet", backend=...)`` expands the SPEC into cells, skips the
cells the results file already holds (by hash), runs the rest on the backend and appends each
finished row to the results file at once (a killed driver loses none). ``run_cells`` does the same
for a ready list of cells (what ``compare`` and ``reproduce`` build with
:func:`~gcqap_mission.sweep.cells.scenario_cells`).
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcqap_mission.errors import ConfigError, GcqapError
from gcqap_mission.sweep.backends import Backend, LocalBackend
from gcqap_mission.sweep.cells import Cell, code_version, expand, git_commit
from gcqap_mission.sweep.spec import SweepSpec
from gcqap_mission.sweep.store import ResultsStore, param_type, param_value, results_schema
from gcqap_mission.sweep.worker import Task

if TYPE_CHECKING:
    import pandas as pd

_log = logging.getLogger(__name__)

Progress = Callable[[int, int], None]


class CellFailed(GcqapError):
    """A plan of a sweep failed with an error other than a configuration error.

    Attributes:
        cell: The cell's hash (its row in the results).
    """

    def __init__(self, message: str, *, cell: str) -> None:
        super().__init__(message)
        self.cell = cell


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep did, and its rows.

    Attributes:
        rows: One row per cell of this sweep that is stored (run now or before), sorted by the
            cell's parameters, scheme and seed; ``pandas.DataFrame``.
        param_names: The grid fields (columns of ``rows`` holding each cell's parameters).
        total: Cells of the sweep.
        ran: Cells run by this call.
        skipped: Cells already stored, not run again.
        failed: Rows of this sweep whose plan failed (``error`` set).
        cancelled: The run stopped early (Ctrl-C, ``cancel``); finished rows are stored.
        wall_s: Wall time of this call's runs.
        results: The results directory (``None``: kept in memory).
        run_id: This call's id (the ``run_id`` column of the rows it ran).
    """

    rows: pd.DataFrame
    param_names: tuple[str, ...]
    total: int
    ran: int
    skipped: int
    failed: int
    cancelled: bool
    wall_s: float
    results: Path | None
    run_id: str = ""

    @property
    def mean_cell_s(self) -> float:
        """Mean time a worker spent on one of this call's cells (plan and scenario set-up)."""
        if self.rows.empty:
            return float("nan")
        mine = self.rows[self.rows["run_id"] == self.run_id]
        return float(mine["time_cell_s"].mean()) if len(mine) else float("nan")

    def raise_for_errors(self) -> None:
        """Raise the first failed row's error (for callers that need every plan, e.g. a table):
        :class:`ConfigError` with its field for a configuration error, else :class:`CellFailed`.
        """
        if self.rows.empty:
            return
        failed = self.rows[self.rows["error"].notna()]
        if failed.empty:
            return
        row = failed.iloc[0]
        message = str(row["error"])
        field = row.get("error_field")
        if row["error_type"] == "ConfigError":
            if isinstance(field, str) and message.startswith(f"{field}: "):
                message = message[len(field) + 2 :]
            raise ConfigError(message, field=field if isinstance(field, str) else None)
        raise CellFailed(
            f"{row['error_type']} in the {row['scheme']} plan of seed {row['seed']}: {message}",
            cell=str(row["hash"]),
        )

    def overhead_per_plan_s(self, workers: int) -> float:
        """Wall time per plan and worker beyond the worker's own time on it: what the backend
        (start-up, scheduling, transfer, the driver's writes) adds to each plan."""
        if not self.ran:
            return float("nan")
        return self.wall_s * workers / self.ran - self.mean_cell_s


def _param_types(cells: Sequence[Cell]) -> tuple[tuple[str, ...], dict[str, Any]]:
    if not cells:
        return (), {}
    names = tuple(k for k, _ in cells[0].params)
    for c in cells:
        if tuple(k for k, _ in c.params) != names:
            raise ConfigError(
                "every cell of one sweep must have the same grid fields", field="grid"
            )
    values: dict[str, list[Any]] = {n: [] for n in names}
    seen: set[int] = set()
    for c in cells:
        if id(c.params) in seen:  # cells of one grid point share their params tuple
            continue
        seen.add(id(c.params))
        for k, v in c.params:
            values[k].append(v)
    return names, {n: param_type(values[n]) for n in names}


def run_cells(
    cells: Sequence[Cell],
    *,
    results: str | Path | None = None,
    backend: Backend | None = None,
    retry_failed: bool = False,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    flush_rows: int = 256,
    flush_s: float = 10.0,
) -> SweepOutcome:
    """Run the cells not yet stored and return every stored row of them.

    Args:
        cells: The sweep (``expand(spec)`` or ``scenario_cells(...)``); hashes must be unique.
        results: Parquet dataset directory to append to and resume from; ``None``: in memory.
        backend: An entered backend (``with LocalBackend(jobs=2) as b``); ``None``: in-process.
        retry_failed: Run cells again whose stored row is a failure.
        progress: Called with (done, to_run) after each completed plan.
        cancel: Set it (from another thread) to stop after the plans in flight.
        flush_rows / flush_s: Batching of the Parquet parts (every row is journalled at once).

    Raises:
        ConfigError: duplicate cells, a results directory of another sweep's columns.
        BackendError: a worker process died; the finished rows are stored.
        KeyboardInterrupt: after storing every finished row (the sweep resumes on a rerun).
    """
    if len({c.hash for c in cells}) != len(cells):
        raise ConfigError("the sweep lists one cell twice", field="grid")
    names, types = _param_types(cells)
    schema = results_schema(types)
    store = ResultsStore(results, schema, flush_rows=flush_rows, flush_s=flush_s)
    run_id = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ") + "-" + uuid.uuid4().hex[:6]
    meta = {"code_version": code_version(), "git_commit": git_commit(), "run_id": run_id}
    by_hash = {c.hash: c for c in cells}
    stored = store.stored()
    todo = [c for c in cells if c.hash not in stored or (retry_failed and stored[c.hash])]
    skipped = len(cells) - len(todo)

    def row_of(figures: dict[str, Any]) -> dict[str, Any]:
        cell = by_hash[figures["hash"]]
        row: dict[str, Any] = {
            "hash": cell.hash,
            "preset": cell.preset,
            "scheme": cell.scheme,
            "seed": cell.seed,
            "oracle": cell.oracle,
            "vary_users": cell.vary_users,
            **meta,
            "params": json.dumps(dict(cell.params), sort_keys=True),
        }
        for k, v in cell.params:
            row[k] = param_value(v, types[k])
        row.update(figures)
        row["finished_at"] = dt.datetime.now(dt.UTC)
        return row

    def tasks() -> Iterator[Task]:
        for c in todo:
            yield Task.of(c)

    ran = 0
    cancelled = False
    start = time.perf_counter()
    runner = backend if backend is not None else LocalBackend(jobs=1)
    try:
        if backend is None:
            runner.__enter__()
        try:
            if todo:
                for figures in runner.run(tasks(), cancel=cancel):
                    store.append(row_of(figures))
                    ran += 1
                    if progress is not None:
                        progress(ran, len(todo))
            cancelled = cancel is not None and cancel.is_set()
        except KeyboardInterrupt:
            cancelled = True
            raise
        finally:
            for figures in getattr(runner, "leftover", ()):
                store.append(row_of(figures))
                ran += 1
            if backend is None:
                runner.__exit__(None, None, None)
    finally:
        wall_s = time.perf_counter() - start
        if not cancelled and ran == len(todo) and (ran or store.part_count() > 1):
            store.compact(sort_by=[*names, "scheme", "seed"])
        store.close()
        if cancelled:
            _log.info("sweep stopped: %d rows of %d stored", len(store.stored()), len(cells))
    rows = store.rows()
    if not rows.empty:
        rows = rows[rows["hash"].isin(by_hash)]
        rows = rows.sort_values([*names, "scheme", "seed"], kind="stable").reset_index(drop=True)
    failed = 0 if rows.empty else int(rows["error"].notna().sum())
    return SweepOutcome(
        rows=rows,
        param_names=names,
        total=len(cells),
        ran=ran,
        skipped=skipped,
        failed=failed,
        cancelled=cancelled,
        wall_s=wall_s,
        results=None if results is None else Path(results),
        run_id=run_id,
    )


def run_sweep(
    spec: SweepSpec,
    *,
    results: str | Path | None = None,
    backend: Backend | None = None,
    confirmed: bool = False,
    retry_failed: bool = False,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    flush_rows: int = 256,
    flush_s: float = 10.0,
) -> SweepOutcome:
    """Expand ``spec`` (``confirmed``: allow more than the confirmation limit) and run it."""
    cells = expand(spec, confirmed=confirmed)
    return run_cells(
        cells,
        results=results,
        backend=backend,
        retry_failed=retry_failed,
        progress=progress,
        cancel=cancel,
        flush_rows=flush_rows,
        flush_s=flush_s,
    )


__all__ = ["CellFailed", "Progress", "SweepOutcome", "run_cells", "run_sweep"]
