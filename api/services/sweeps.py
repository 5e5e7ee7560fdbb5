"""Sweeps submitted through the service: stored in the ``sweeps`` table, run one at a time by a
:class:`SweepRunner` with the sweep engine (:func:`gcqap_mission.sweep.run_cells`).

Where the plans run: the service's own pool of ``workers`` spawned processes (a
:class:`~gcqap_mission.sweep.LocalBackend`, kept for the service's life once a sweep needed it),
or the dask.distributed cluster whose scheduler is at ``scheduler`` (a
:class:`~gcqap_mission.sweep.DaskBackend`). Plans never run on the service's own threads.

Every finished row is journalled at once to ``results_dir/<id>.parquet`` (the engine's Parquet
dataset directory), so a stopped or killed service loses no finished cell: the sweep is marked
*interrupted*, and :meth:`SweepRunner.resume` runs only the cells not yet stored. Statuses:
*queued*, *running*, *done* (every cell stored; failed cells are counted, not fatal), *failed*
(the backend broke: no scheduler, workers dying; the finished rows are kept), *cancelled*,
*interrupted*.

Events (through ``listener``): ``queued``, ``running``, ``progress`` (cells done, failed, total,
rate, time left; at most every ``progress_interval_s`` and at the last cell) and ``finished``
(with the final status, whatever it is).

This module knows nothing of HTTP.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from api.core.config import Limits
from api.db.sweeps import SweepRecord, SweepStore
from api.db.tables import SweepStatus
from api.services.errors import Conflict, OverLimit, QueueFull
from api.services.planning import check_limits
from gcqap_mission.errors import ConfigError, GcqapError
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.sweep import BackendError, Cell, DaskBackend, LocalBackend, SweepSpec
from gcqap_mission.sweep.backends import Backend
from gcqap_mission.sweep.cells import expand
from gcqap_mission.sweep.engine import run_cells
from gcqap_mission.sweep.spec import MAX_CELLS_WITHOUT_CONFIRMATION, check_size, spec_from_dict
from gcqap_mission.sweep.store import read_rows
from gcqap_mission.sweep.worker import Task

if TYPE_CHECKING:
    import pandas as pd

_log = logging.getLogger(__name__)

#: Called with (sweep id, event name, data) from the runner's thread.
Listener = Callable[[str, str, dict[str, Any]], None]
UNFINISHED: tuple[SweepStatus, ...] = ("queued", "running")
RESUMABLE: tuple[SweepStatus, ...] = ("interrupted", "cancelled", "failed")
STOPPED_REASON = "the service stopped before the sweep finished"
ROWS_CACHED = 2  # sweeps whose rows stay in memory for paging


def _files_state(path: Path) -> tuple[tuple[str, int, int], ...]:
    """Names, sizes and change times of a results directory's parts and journal."""
    if not path.is_dir():
        return ()
    out = []
    for p in path.iterdir():
        if p.name.startswith("part-") or p.name == "_journal.jsonl":
            st = p.stat()
            out.append((p.name, st.st_size, st.st_mtime_ns))
    return tuple(sorted(out))


class _ServicePool(LocalBackend):
    """The service's pool: always worker processes, even one (a plan is CPU bound for seconds
    to minutes and would hold the service's interpreter)."""

    def __enter__(self) -> _ServicePool:
        self._start_pool()
        return self

    def kill_workers(self) -> None:
        """End the worker processes now (a shutdown that cannot wait for the plans in flight:
        their cells are not stored and run again on resume).

        The work items not yet handed to a worker (the run's cancel has cancelled their
        futures) are taken off the executor's queue first: on Python 3.11 a pool broken while
        it holds a cancelled future crashes its manager thread (``InvalidStateError`` in
        ``terminate_broken``, fixed in 3.12) and the futures in flight are never failed."""
        pool = self._pool
        ids = getattr(pool, "_work_ids", None)
        items = getattr(pool, "_pending_work_items", None)
        if isinstance(ids, queue.Queue) and isinstance(items, dict):
            while True:
                try:
                    items.pop(ids.get_nowait(), None)  # ids the manager thread will not see
                except queue.Empty:
                    break
            # and every cancelled item it still holds (taken off the queue, not yet dropped)
            for work_id, item in list(items.items()):
                future = getattr(item, "future", None)
                if future is not None and future.cancelled():
                    items.pop(work_id, None)
        processes = getattr(pool, "_processes", None) or {}
        for proc in list(processes.values()):
            with contextlib.suppress(Exception):
                proc.kill()


class _Counting:
    """A backend seen through: calls ``on_row`` with each cell's figures as they arrive."""

    def __init__(self, inner: Backend, on_row: Callable[[dict[str, Any]], None]) -> None:
        self.inner = inner
        self.name = inner.name
        self.workers = inner.workers
        self._on_row = on_row

    @property
    def leftover(self) -> list[dict[str, Any]]:
        return list(getattr(self.inner, "leftover", ()))

    def run(
        self, tasks: Iterator[Task], *, cancel: threading.Event | None = None
    ) -> Iterator[dict[str, Any]]:
        for figures in self.inner.run(tasks, cancel=cancel):
            self._on_row(figures)
            yield figures

    def __enter__(self) -> _Counting:
        return self

    def __exit__(self, *exc_info: object) -> None:
        return None  # the runner leaves the backend it wraps entered


@dataclass(slots=True)
class _Run:
    """The sweep the runner is running now."""

    id: str
    total: int
    stop: threading.Event = field(default_factory=threading.Event)
    stop_status: SweepStatus = "cancelled"
    done: int = 0
    failed: int = 0
    ran: int = 0
    ran_failed: int = 0
    started: float = field(default_factory=time.monotonic)
    written_at: float = 0.0

    def rate(self) -> float:
        """Cells per second run by this run so far."""
        elapsed = time.monotonic() - self.started
        return self.ran / elapsed if elapsed > 0 else 0.0

    def left_s(self) -> float | None:
        rate = self.rate()
        return (self.total - self.done) / rate if rate > 0 else None

    def progress(self) -> dict[str, Any]:
        left = self.left_s()
        return {
            "done": self.done,
            "failed": self.failed,
            "total": self.total,
            "ran": self.ran,
            "cells_per_s": round(self.rate(), 4),
            "time_left_s": None if left is None else round(left, 1),
        }


def _spec_field(field: str, grid: Sequence[str]) -> str:
    """A scenario field of a limit (``scenario.learning.episodes``) as the SPEC names it: the
    grid field that sets it (``grid.learning.episodes``), else the SPEC's ``scenario.<field>``."""
    inner = field.removeprefix("scenario.")
    for key in grid:
        if inner == key or inner.startswith(key + ".") or key.startswith(inner + "."):
            return f"grid.{key}"
    return field


def validate_sweep(
    body: object, *, confirmed: bool, limits: Limits
) -> tuple[SweepSpec, list[Cell]]:
    """A SPEC object checked as the CLI checks a SPEC file, then every grid point against the
    service's limits of one plan; the spec and its cells.

    Raises:
        ConfigError: naming the SPEC field (``grid.radio.mu_prr``, ``seeds``, ``grid`` when more
            than 100,000 cells are not ``confirmed`` or more than 10^7 are asked).
        OverLimit: a grid point over a limit, naming the grid (or ``scenario.``) field.
    """
    spec = spec_from_dict(body)
    n = check_size(spec, confirmed=True)
    if n > MAX_CELLS_WITHOUT_CONFIRMATION and not confirmed:
        raise ConfigError(
            f"{n:,} cells (over {MAX_CELLS_WITHOUT_CONFIRMATION:,}): ask with confirm=true to "
            "run them",
            field="grid",
        )
    cells = expand(spec, confirmed=True)
    seen: set[str] = set()
    for cell in cells:
        if cell.scenario_json in seen:
            continue
        seen.add(cell.scenario_json)
        try:
            check_limits(Scenario.from_json(cell.scenario_json), oracle=spec.oracle, limits=limits)
        except OverLimit as exc:
            point = dict(cell.params)
            raise OverLimit(
                f"{exc} (at grid point {point})" if point else str(exc),
                field=_spec_field(exc.field, list(spec.grid)),
                limit=exc.limit,
                value=exc.value,
            ) from None
    return spec, cells


def sorted_rows(rows: pd.DataFrame, spec: SweepSpec) -> pd.DataFrame:
    """Rows in the order of a finished sweep's results: grid fields, scheme, seed."""
    order = [c for c in (*param_names(spec), "scheme", "seed") if c in rows.columns]
    if rows.empty or not order:
        return rows
    return rows.sort_values(order, kind="stable", na_position="first").reset_index(drop=True)


def spec_of(record: SweepRecord) -> SweepSpec:
    """The stored (validated) SPEC of a sweep."""
    return spec_from_dict(record.spec)


def param_names(spec: SweepSpec) -> tuple[str, ...]:
    """The grid fields: the rows' parameter columns, in the SPEC's order."""
    return tuple(spec.grid)


class SweepRunner:
    """Runs the stored sweeps of one service, one at a time, on one backend.

    Args:
        store: Where sweeps are persisted.
        results_dir: Parent of every sweep's Parquet results directory.
        workers: Worker processes of the service's own pool (without ``scheduler``).
        scheduler: ``tcp://HOST:PORT`` of a dask scheduler: run on that cluster instead.
        max_queued: Sweeps waiting at most (``submit`` and ``resume`` raise QueueFull beyond).
        listener: Told of every sweep event (the service's event stream and metrics).
    """

    def __init__(
        self,
        store: SweepStore,
        *,
        results_dir: Path,
        workers: int = 1,
        scheduler: str | None = None,
        max_queued: int = 8,
        listener: Listener | None = None,
        progress_interval_s: float = 0.5,
        flush_s: float = 10.0,
    ) -> None:
        self.store = store
        self.results_dir = Path(results_dir)
        self.workers = workers
        self.scheduler = scheduler
        self.max_queued = max_queued
        self.backend_name = f"dask {scheduler}" if scheduler else f"local pool of {workers}"
        self._listener = listener
        self._interval_s = progress_interval_s
        self._flush_s = flush_s
        self._backend: Backend | None = None
        self._queue: deque[tuple[str, list[Cell] | None]] = deque()
        self._rows_cache: OrderedDict[str, tuple[object, pd.DataFrame]] = OrderedDict()
        self._current: _Run | None = None
        self._cv = threading.Condition()
        self._closed = False
        n = store.interrupt_unfinished(STOPPED_REASON)
        if n:
            _log.warning("%d unfinished sweep(s) from an earlier run marked interrupted", n)
        self._thread = threading.Thread(target=self._loop, name="gcqap-sweeps", daemon=True)
        self._thread.start()

    def results_path(self, sweep_id: str) -> Path:
        """The sweep's Parquet dataset directory (``pandas.read_parquet`` opens it)."""
        return self.results_dir / f"{sweep_id}.parquet"

    def rows(self, record: SweepRecord) -> pd.DataFrame:
        """Every stored row of a sweep, in results order (a running sweep's so far). The last
        few sweeps' rows are kept while their files are unchanged (paging a finished sweep of
        10^5 rows reads it once, not once a page)."""
        path = self.results_path(record.id)
        for attempt in range(3):
            try:
                state = _files_state(path)
                with self._cv:
                    cached = self._rows_cache.get(record.id)
                if cached is not None and cached[0] == state:
                    return cached[1]
                rows = sorted_rows(read_rows(path), spec_of(record))
                break
            except FileNotFoundError:  # a part replaced while it was read (compaction)
                if attempt == 2:
                    raise
        with self._cv:
            self._rows_cache[record.id] = (state, rows)
            self._rows_cache.move_to_end(record.id)
            while len(self._rows_cache) > ROWS_CACHED:
                self._rows_cache.popitem(last=False)
        return rows

    # --- submitting ----------------------------------------------------------------------------
    def _check_room(self) -> None:
        if self._closed:
            raise Conflict("the service is stopping")
        if len(self._queue) >= self.max_queued:
            raise QueueFull(
                f"{len(self._queue)} sweeps are waiting to run; try again later",
                retry_after_s=30,
            )

    def submit(
        self, spec: SweepSpec, cells: Sequence[Cell], *, submitted_by: str | None = None
    ) -> SweepRecord:
        """Store the sweep (queued) and queue it; ``cells`` = ``expand(spec)``, validated."""
        with self._cv:
            self._check_room()
            record = self.store.create(
                spec=spec.model_dump(mode="json"),
                cells_total=len(cells),
                backend=self.backend_name,
                submitted_by=submitted_by,
            )
            self._queue.append((record.id, list(cells)))
            self._cv.notify_all()
        self._emit(record.id, "queued", {"status": "queued", "total": len(cells)})
        return record

    async def submit_body(
        self,
        body: dict[str, Any],
        *,
        confirmed: bool,
        limits: Limits,
        submitted_by: str | None = None,
    ) -> SweepRecord:
        """Validate a SPEC as a client sent it against ``limits`` and submit it (off the event
        loop: expanding a large grid takes a while)."""

        def build() -> SweepRecord:
            spec, cells = validate_sweep(body, confirmed=confirmed, limits=limits)
            return self.submit(spec, cells, submitted_by=submitted_by)

        return await asyncio.to_thread(build)

    def resume(self, sweep_id: str) -> SweepRecord:
        """Queue an interrupted, cancelled or failed sweep again: its stored cells are skipped."""
        with self._cv:
            record = self.store.get(sweep_id)
            if record.status not in RESUMABLE:
                raise Conflict(
                    f"sweep {sweep_id} is {record.status}: only "
                    f"{', '.join(RESUMABLE)} sweeps can be resumed"
                )
            self._check_room()
            self.store.update(
                sweep_id, status="queued", error=None, finished=None, backend=self.backend_name
            )
            self._queue.append((sweep_id, None))
            self._cv.notify_all()
        self._emit(sweep_id, "queued", {"status": "queued", "total": record.cells_total})
        return self.store.get(sweep_id)

    def live(self, sweep_id: str) -> dict[str, Any] | None:
        """The running sweep's progress (fresher than the store's), or None."""
        run = self._current
        return run.progress() if run is not None and run.id == sweep_id else None

    # --- stopping ------------------------------------------------------------------------------
    def cancel(self, sweep_id: str) -> SweepRecord:
        """Cancel a queued or running sweep (a running one after the plans in flight)."""
        with self._cv:
            record = self.store.get(sweep_id)
            if record.status not in UNFINISHED:
                raise Conflict(
                    f"sweep {sweep_id} is {record.status}: only queued or running sweeps can be "
                    "cancelled"
                )
            run = self._current
            if run is not None and run.id == sweep_id:
                run.stop_status = "cancelled"
                run.stop.set()
                return record
            queued = [e for e in self._queue if e[0] == sweep_id]
            for entry in queued:
                self._queue.remove(entry)
            stopped = self.store.update(
                sweep_id,
                only_if=UNFINISHED,
                status="cancelled",
                error="cancelled before it started",
                finished=True,
            )
        if stopped:
            self._emit(sweep_id, "finished", {"status": "cancelled", **self._counts(record)})
        return self.store.get(sweep_id)

    def begin_shutdown(self) -> None:
        """Take no more sweeps; ask the running one to stop (does not wait)."""
        with self._cv:
            self._closed = True
            run = self._current
            if run is not None:
                run.stop_status = "interrupted"
                run.stop.set()
            self._cv.notify_all()

    def shutdown(self, *, grace_s: float = 2.0, timeout_s: float = 5.0) -> None:
        """Stop: the running sweep keeps what its workers finish within ``grace_s``, then the
        pool's workers are ended (their cells run again on resume); every unfinished sweep is
        marked interrupted."""
        self.begin_shutdown()
        self._thread.join(grace_s)
        backend = self._backend
        if self._thread.is_alive() and isinstance(backend, _ServicePool):
            _log.warning("ending the sweep workers: their plans run again on resume")
            backend.kill_workers()
        self._thread.join(timeout_s)
        self._close_backend()
        n = self.store.interrupt_unfinished(STOPPED_REASON)
        if n:
            _log.warning("%d sweep(s) interrupted at shutdown", n)

    # --- running -------------------------------------------------------------------------------
    def _emit(self, sweep_id: str, event: str, data: dict[str, Any]) -> None:
        if self._listener is not None:
            try:
                self._listener(sweep_id, event, data)
            except Exception:
                _log.exception("sweep listener failed")

    @staticmethod
    def _counts(record: SweepRecord) -> dict[str, Any]:
        return {
            "done": record.cells_done,
            "failed": record.cells_failed,
            "total": record.cells_total,
            "ran": 0,
            "ran_failed": 0,
        }

    def _loop(self) -> None:
        while True:
            with self._cv:
                while not self._queue and not self._closed:
                    self._cv.wait()
                if self._closed:
                    return
                sweep_id, cells = self._queue.popleft()
            try:
                self._run(sweep_id, cells)
            except Exception:
                _log.exception("sweep %s crashed", sweep_id)
                with contextlib.suppress(Exception):
                    self.store.update(
                        sweep_id,
                        only_if=UNFINISHED,
                        status="failed",
                        error="InternalError: see the service log",
                        finished=True,
                    )
                    self._emit(sweep_id, "finished", {"status": "failed", "error": "InternalError"})

    def _entered_backend(self) -> Backend:
        if self._backend is None:
            backend: Backend = (
                DaskBackend(scheduler=self.scheduler)
                if self.scheduler is not None
                else _ServicePool(jobs=self.workers)
            )
            self._backend = backend.__enter__()
        return self._backend

    def _close_backend(self) -> None:
        backend, self._backend = self._backend, None
        if backend is not None:
            with contextlib.suppress(Exception):
                backend.__exit__(None, None, None)

    def _run(self, sweep_id: str, cells: list[Cell] | None) -> None:
        record = self.store.get(sweep_id)
        if record.status != "queued":
            return
        try:
            if cells is None:  # resumed: expand the stored SPEC again
                cells = expand(spec_of(record), confirmed=True)
            done, failed = self._stored(sweep_id, cells)
        except GcqapError as exc:
            reason = f"{type(exc).__name__}: {exc}"
            if self.store.update(
                sweep_id, only_if=("queued",), status="failed", error=reason, finished=True
            ):
                self._emit(sweep_id, "finished", {"status": "failed", "error": reason})
            return
        run = _Run(sweep_id, total=len(cells), done=done, failed=failed)
        with self._cv:
            if self._closed:
                return
            if not self.store.update(
                sweep_id, only_if=("queued",), status="running", started=True, finished=None
            ):
                return
            self._current = run
        self._emit(sweep_id, "running", {"status": "running", **run.progress()})
        try:
            status, error = self._execute(run, cells)
        finally:
            with self._cv:
                self._current = None
        values: dict[str, Any] = {
            "status": status,
            "error": error,
            "finished": True,
            "cells_done": run.done,
            "cells_failed": run.failed,
        }
        self.store.update(sweep_id, only_if=("running",), **values)
        self._emit(
            sweep_id,
            "finished",
            {
                "status": status,
                **run.progress(),
                "ran_failed": run.ran_failed,
                **({"error": error} if error else {}),
            },
        )

    def _execute(self, run: _Run, cells: list[Cell]) -> tuple[SweepStatus, str | None]:
        """Run the sweep's cells; (final status, error)."""

        def on_row(figures: dict[str, Any]) -> None:
            if figures.get("error") is not None:
                run.ran_failed += 1

        def progress(ran: int, _todo: int) -> None:
            run.ran = ran
            run.done = skipped + ran
            run.failed = failed_before + run.ran_failed
            now = time.monotonic()
            if now - run.written_at >= self._interval_s or run.done == run.total:
                run.written_at = now
                self.store.update(run.id, cells_done=run.done, cells_failed=run.failed)
                self._emit(run.id, "progress", run.progress())

        skipped, failed_before = run.done, run.failed
        try:
            backend = self._entered_backend()
        except (BackendError, GcqapError) as exc:
            self._close_backend()
            return "failed", f"{type(exc).__name__}: {exc}"
        try:
            out = run_cells(
                cells,
                results=self.results_path(run.id),
                backend=_Counting(backend, on_row),
                cancel=run.stop,
                progress=progress,
                flush_s=self._flush_s,
            )
        except BackendError as exc:  # workers died, the scheduler went away
            self._close_backend()
            self._recount(run, cells)
            return "failed", f"{type(exc).__name__}: {exc}"
        except GcqapError as exc:  # ConfigError: the results directory (in use, other columns)
            self._recount(run, cells)
            return "failed", f"{type(exc).__name__}: {exc}"
        except OSError as exc:  # the data directory (a file, no room, no permission)
            self._close_backend()
            self._recount(run, cells)
            return "failed", f"the results cannot be written: {exc.strerror or exc}"
        except BaseException:
            self._close_backend()
            self._recount(run, cells)
            raise
        run.done, run.failed = len(out.rows), out.failed
        run.ran = out.ran
        if run.done >= run.total:
            return "done", None
        if out.cancelled or run.stop.is_set():
            return run.stop_status, (
                "cancelled" if run.stop_status == "cancelled" else STOPPED_REASON
            )
        return "failed", f"{run.total - run.done} cells were not run"  # pragma: no cover

    def _stored(self, sweep_id: str, cells: Sequence[Cell]) -> tuple[int, int]:
        """(cells stored, of which failed) in the sweep's results, as a run starts."""
        path = self.results_path(sweep_id)
        if not path.exists():
            return 0, 0
        rows = read_rows(path)
        if rows.empty:
            return 0, 0
        rows = rows[rows["hash"].isin({c.hash for c in cells})]
        return len(rows), int(rows["error"].notna().sum())

    def _recount(self, run: _Run, cells: Sequence[Cell]) -> None:
        """The stored cells after a run that stopped on an error."""
        with contextlib.suppress(Exception):
            run.done, run.failed = self._stored(run.id, cells)


__all__ = [
    "RESUMABLE",
    "Listener",
    "SweepRunner",
    "param_names",
    "sorted_rows",
    "spec_of",
    "validate_sweep",
]
