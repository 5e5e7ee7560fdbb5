"""Where the plans run: in this process, a local process pool, or dask.distributed.

A backend is a context manager with :meth:`run`, which takes an iterator of
:class:`~gcqap_mission.sweep.worker.Task` and yields each one's figures as it completes (any
order). At most ``window`` tasks are out at once, so a sweep of a million cells never holds a
million futures and a cancel returns quickly. Every backend runs the same
:func:`~gcqap_mission.sweep.worker.run_task` with one thread per plan, so figures are identical
on every backend and worker count.

dask.distributed is the optional extra ``gcqap-mission[dask]``; the local backends need only the
base install.
"""

from __future__ import annotations

import itertools
import logging
import re
import threading
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from types import TracebackType
from typing import Any, Protocol

from gcqap_mission.errors import ConfigError, GcqapError
from gcqap_mission.sweep.worker import (
    ONE_THREAD_ENV,
    Task,
    empty_figures,
    limit_threads,
    local_worker_init,
    one_thread,
    run_task,
    run_tasks,
)

_log = logging.getLogger(__name__)

# glibc returns freed memory to the system above this many bytes (dask's recommendation), so a
# worker's resident size follows its plans instead of only growing.
MALLOC_TRIM_THRESHOLD_BYTES = 65536
_SCHEDULER_RE = re.compile(r"^(tcp|tls)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):\d{1,5}$")


class BackendError(GcqapError):
    """The machinery running the plans failed: a worker process died, no scheduler answered.

    Finished rows are kept; rerunning the sweep resumes it.
    """


class Backend(Protocol):
    """What the engine needs of a backend."""

    name: str
    workers: int

    def run(
        self, tasks: Iterator[Task], *, cancel: threading.Event | None = None
    ) -> Iterator[dict[str, Any]]: ...

    def __enter__(self) -> Backend: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


def _infrastructure_failure(task: Task, exc: BaseException) -> dict[str, Any]:
    out = empty_figures()
    out["hash"] = task.hash
    out["error"] = f"{exc}".replace("\n", " ") or type(exc).__name__
    out["error_type"] = type(exc).__name__
    return out


class LocalBackend:
    """Plans on this machine: in this process (``jobs=1``) or ``jobs`` spawned worker processes.

    Plans run with one BLAS/OpenMP thread either way (in this process for the duration of
    :meth:`run`); workers leave Ctrl-C to the driver. ``leftover`` holds
    the figures of plans that finished while a run was being cancelled.
    """

    name = "local"

    def __init__(
        self, *, jobs: int = 1, window: int | None = None, max_pool_restarts: int = 3
    ) -> None:
        if jobs < 1:
            raise ConfigError("needs at least 1", field="jobs")
        self.workers = jobs
        self._window = window or 4 * jobs
        self._max_restarts = max_pool_restarts
        self._pool: ProcessPoolExecutor | None = None
        self.leftover: list[dict[str, Any]] = []
        self.pool_restarts = 0

    def _start_pool(self) -> None:
        import multiprocessing

        # spawn: a fresh interpreter per worker (never a fork of a process holding threads)
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=local_worker_init,
        )

    def __enter__(self) -> LocalBackend:
        if self.workers > 1:
            self._start_pool()
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def run(
        self, tasks: Iterator[Task], *, cancel: threading.Event | None = None
    ) -> Iterator[dict[str, Any]]:
        self.leftover = []
        if self._pool is None:
            with one_thread():  # as in a worker, or the figures could differ in the last bits
                for task in tasks:
                    if cancel is not None and cancel.is_set():
                        return
                    yield run_task(task)
            return
        pending: dict[Future[dict[str, Any]], Task] = {}
        retry: list[Task] = []  # in flight when a worker died: run again on the new pool

        def fill() -> bool:
            """Top up the window; False when the pool turned out broken."""
            assert self._pool is not None
            while len(pending) < self._window:
                task = retry.pop() if retry else next(tasks, None)
                if task is None:
                    return True
                try:
                    fut = self._pool.submit(run_task, task)
                except BrokenProcessPool:
                    retry.append(task)
                    return False
                pending[fut] = task
            return True

        try:
            broken = not fill()
            while pending or broken:
                if cancel is not None and cancel.is_set():
                    return
                if broken:
                    yield from self._restart(pending, retry)
                    broken = not fill()
                    continue
                done, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = pending.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        retry.append(task)
                        broken = True
                        continue
                    except Exception as exc:  # pickling, a worker failing to start
                        result = _infrastructure_failure(task, exc)
                    yield result
                if not broken:
                    broken = not fill()
        finally:
            self._harvest(pending)

    def _restart(
        self, pending: dict[Future[dict[str, Any]], Task], retry: list[Task]
    ) -> list[dict[str, Any]]:
        """A worker died (killed, out of memory): every plan in flight is lost with the pool.
        Finished rows are stored already; start a new pool and run the lost plans again."""
        self.pool_restarts += 1
        if self.pool_restarts > self._max_restarts:
            raise BackendError(
                f"worker processes died {self.pool_restarts} times (out of memory or killed); "
                "the finished rows are kept, rerun the sweep to resume"
            )
        _log.warning("a worker process died; restarting the pool (%d)", self.pool_restarts)
        finished = []
        for fut, task in list(pending.items()):
            # finished before the pool broke: keep; otherwise lost with the pool
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                finished.append(fut.result())
            else:
                retry.append(task)
            del pending[fut]
        assert self._pool is not None
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._start_pool()
        return finished

    def _harvest(self, pending: dict[Future[dict[str, Any]], Task]) -> None:
        """On a cancel: drop what has not started; keep what the running workers finish."""
        if not pending:
            return
        for fut in pending:
            fut.cancel()
        running = [f for f in pending if not f.cancelled()]
        wait(running, timeout=60)
        for fut in running:
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                self.leftover.append(fut.result())


def _check_scheduler(address: str) -> str:
    if not _SCHEDULER_RE.match(address):
        raise ConfigError(
            f"{address!r} is not a scheduler address like tcp://127.0.0.1:8786", field="scheduler"
        )
    return address


def dask_available() -> bool:
    """Whether the ``dask`` extra (dask.distributed) is installed."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _one_thread_plugin() -> Any:
    from distributed import WorkerPlugin

    class OneThreadPerWorker(WorkerPlugin):
        """Every worker (present and future): one BLAS/OpenMP thread, like local workers."""

        name = "gcqap-one-thread"

        def setup(self, worker: Any) -> None:
            limit_threads()

    return OneThreadPerWorker()


def _check_worker_versions(client: Any) -> None:
    """Workers someone else started must run this version: a cell's hash names the version its
    row was computed with."""
    from gcqap_mission.sweep.cells import code_version

    mine = code_version()
    theirs = client.run(code_version)
    other = {addr: v for addr, v in theirs.items() if v != mine}
    if other:
        addr, version = next(iter(other.items()))
        raise BackendError(
            f"the worker at {addr} runs gcqap-mission {version}, this driver {mine}: install the "
            "same version on every worker"
        )


class DaskBackend:
    """Plans on dask.distributed: a :class:`distributed.LocalCluster` of ``workers`` processes
    on this machine, or the existing cluster whose scheduler listens at ``scheduler``.

    A LocalCluster binds its scheduler to 127.0.0.1 with the dashboard off, runs one thread per
    worker process, and its nannies start workers with ``MALLOC_TRIM_THRESHOLD_`` set and one
    BLAS/OpenMP thread; closing it stops the workers before the scheduler (SpecCluster's close
    scales to zero first). On an existing cluster a worker plugin sets the same one-thread limit
    (the environment of workers someone else started is theirs: see docs/SCALING.md); the
    cluster itself is left running.
    """

    name = "dask"

    def __init__(
        self,
        *,
        scheduler: str | None = None,
        workers: int = 2,
        window: int | None = None,
        connect_timeout_s: float = 10.0,
        memory_limit: str | float = "auto",
        batch: int = 1,
    ) -> None:
        if workers < 1:
            raise ConfigError("needs at least 1", field="jobs")
        if batch < 1:
            raise ConfigError("needs at least 1", field="batch")
        self.batch = batch
        self.scheduler = None if scheduler is None else _check_scheduler(scheduler)
        self.workers = workers
        self._window_arg = window
        self._connect_timeout_s = connect_timeout_s
        self._memory_limit = memory_limit
        self._cluster: Any = None
        self._client: Any = None
        self._config: Any = None
        self.leftover: list[dict[str, Any]] = []

    @property
    def client(self) -> Any:
        """The connected ``distributed.Client`` (inside the ``with`` block)."""
        return self._client

    def __enter__(self) -> DaskBackend:
        if not dask_available():
            raise ConfigError(
                "dask.distributed is not installed: pip install 'gcqap-mission[dask]'",
                field="backend",
            )
        import dask
        from distributed import Client, LocalCluster

        environ = {"MALLOC_TRIM_THRESHOLD_": MALLOC_TRIM_THRESHOLD_BYTES, **ONE_THREAD_ENV}
        self._config = dask.config.set({"distributed.nanny.pre-spawn-environ": environ})
        self._config.__enter__()
        try:
            if self.scheduler is None:
                self._cluster = LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    scheduler_port=0,
                    dashboard_address=None,
                    # no dashboard, and its HTTP routes on a free loopback port: without this
                    # they take 8787, which another cluster (or a notebook) may hold
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    memory_limit=self._memory_limit,
                    silence_logs=logging.WARNING,
                )
                self._client = Client(self._cluster)
            else:
                try:
                    self._client = Client(self.scheduler, timeout=self._connect_timeout_s)
                except (OSError, TimeoutError) as exc:
                    raise BackendError(
                        f"no dask scheduler answered at {self.scheduler}: {exc}"
                    ) from None
                self.workers = max(1, len(self._client.scheduler_info()["workers"]))
                _check_worker_versions(self._client)
            self._client.register_plugin(_one_thread_plugin())
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()  # workers first, then the scheduler
            self._cluster = None
        if self._config is not None:
            self._config.__exit__(None, None, None)
            self._config = None

    def run(
        self, tasks: Iterator[Task], *, cancel: threading.Event | None = None
    ) -> Iterator[dict[str, Any]]:
        """Yield each cell's figures as its task completes; ``batch`` cells travel per task."""
        from distributed import as_completed

        self.leftover = []
        client = self._client
        window = self._window_arg or max(16, 4 * self.workers)
        by_key: dict[str, tuple[Task, ...]] = {}

        def batches() -> Iterator[tuple[Task, ...]]:
            while chunk := tuple(itertools.islice(tasks, self.batch)):
                yield chunk

        def submit(chunk: tuple[Task, ...]) -> Any:
            key = f"gcqap-cells-{chunk[0].hash}-{len(chunk)}"
            fut = client.submit(run_tasks, chunk, key=key, pure=False)
            by_key[fut.key] = chunk
            return fut

        pending = batches()
        first = [submit(chunk) for chunk in itertools.islice(pending, window)]
        if not first:
            return
        # with_results: the client fetches results as tasks finish, not one round trip each
        queue = as_completed(first, with_results=True, raise_errors=False)
        outstanding = set(first)
        try:
            for fut, value in queue:
                outstanding.discard(fut)
                chunk = by_key.pop(fut.key)
                if fut.status == "error":  # KilledWorker: the cells took down their workers
                    results = [_infrastructure_failure(t, value[1]) for t in chunk]
                elif isinstance(value, BaseException):  # cancelled by someone else
                    results = [_infrastructure_failure(t, value) for t in chunk]
                else:
                    results = value
                fut.release()
                yield from results
                if cancel is not None and cancel.is_set():
                    return
                nxt = next(pending, None)
                if nxt is not None:
                    f = submit(nxt)
                    outstanding.add(f)
                    queue.add(f)
        finally:
            if outstanding:
                for fut in outstanding:
                    if fut.done() and fut.status == "finished":
                        self.leftover.extend(fut.result())
                client.cancel(list(outstanding))


__all__ = [
    "MALLOC_TRIM_THRESHOLD_BYTES",
    "Backend",
    "BackendError",
    "DaskBackend",
    "LocalBackend",
    "dask_available",
]
