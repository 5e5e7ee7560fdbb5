"""Plan jobs: persisted in the :class:`~api.db.plans.PlanStore`, computed in worker processes.

Planning is CPU bound (seconds to minutes), so it never runs in the service's process: a
:class:`PlanJobs` owns a small pool of supervising threads, each with its planning worker
process (:class:`~api.services.plan_process.PlanProcess`, started at its first job and kept); ``submit``
stores the job as *queued* and returns at once, the thread marks it *running*, has its worker
compute the plan, then marks it *done* (plan JSON + summary), *failed* (the error and the field to
change; a worker that dies fails its job and is replaced), *cancelled* (``cancel``) or
*interrupted* (the service stopped).

Stopping a running job: the planner reports ``progress(episode, episodes)`` after every training
episode; once the job is asked to stop, the worker's next report raises
:class:`~api.services.errors.JobStopped`, which unwinds the planner within one episode. Progress is
kept in memory at every episode and written to the store at most every ``progress_interval_s``.

This module knows nothing of HTTP: it takes a :class:`~api.services.planning.PlanRequest` and a
``summarize`` function (plan -> JSON-able summary) from whoever builds it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from api.core.config import Limits
from api.db.plans import PlanRecord, PlanStore
from api.db.tables import PlanStatus
from api.services.errors import Conflict, JobStopped, PlanNotReady, QueueFull
from api.services.plan_process import (
    PlanProcess,
    PlanTask,
    Replanned,
    ReplanTask,
    Task,
    WorkerDied,
    start_server,
)
from api.services.planning import PlanRequest, ReplanRequest, check_limits
from gcqap_mission.errors import GcqapError
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.planner import Plan

_log = logging.getLogger(__name__)

#: Seconds a running job has, from the service's stop request, to stop at a training episode
#: before its worker is killed (one episode takes milliseconds on an idle machine).
STOP_GRACE_S = 1.0
#: Seconds the jobs' threads get to store their outcome once their workers have exited.
_STORE_WAIT_S = 2.0

Summarize = Callable[[Plan], dict[str, Any]]
#: Guards which worker a job is on, so that a late stop request never reaches the next job.
_WORKER_LOCK = threading.Lock()
#: Called with (plan id, event name, data) from worker threads: "running", "progress", "done"...
Listener = Callable[[str, str, dict[str, Any]], None]


@dataclass(slots=True)
class _Job:
    id: str
    request: PlanRequest | ReplanRequest
    scenario: Scenario
    stop: threading.Event = field(default_factory=threading.Event)
    stop_status: PlanStatus = "cancelled"
    done: int = 0
    total: int = 0
    written_at: float = 0.0
    future: Future[None] | None = None
    worker: PlanProcess | None = None  # while its worker computes it

    def ask_stop(self, status: PlanStatus) -> None:
        self.stop_status = status
        self.stop.set()
        with _WORKER_LOCK:  # never the stop of the worker's next job
            if self.worker is not None:
                self.worker.stop.set()


class PlanJobs:
    """Runs plan jobs of one store on ``workers`` planning processes (one thread supervising each).

    Args:
        store: Where jobs are persisted.
        summarize: A done plan -> its stored summary.
        workers: Jobs computed at once (each in its own worker process).
        max_queued: Jobs waiting for a worker at most (``submit`` raises QueueFull beyond).
        listener: Told of every job event (the service's event stream and metrics).
    """

    def __init__(
        self,
        store: PlanStore,
        *,
        summarize: Summarize,
        workers: int = 1,
        max_queued: int = 8,
        listener: Listener | None = None,
        progress_interval_s: float = 0.5,
    ) -> None:
        self.store = store
        self.workers = workers
        self.max_queued = max_queued
        self._summarize = summarize
        self._listener = listener
        self._interval_s = progress_interval_s
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gcqap-plan")
        self._jobs: dict[str, _Job] = {}
        self._lock = threading.Lock()
        self._closed = False
        self._stop_asked_at: float | None = None
        self._idle: queue.SimpleQueue[PlanProcess] = queue.SimpleQueue()
        self._processes: list[PlanProcess] = []
        # The fork server (a few seconds: it loads the planner) starts now, in the background,
        # so that the first plan does not wait for it; workers fork from it in milliseconds.
        threading.Thread(target=start_server, name="gcqap-plan-server", daemon=True).start()

    # --- submitting ----------------------------------------------------------------------------
    def submit(
        self,
        request: PlanRequest | ReplanRequest,
        *,
        limits: Limits,
        submitted_by: str | None = None,
        parent_scenario: Scenario | None = None,
    ) -> PlanRecord:
        """The one way to a plan job: build its scenario, check it against ``limits``, store the
        job (queued) and start it; returns the stored record.

        A re-plan's scenario is its parent's (``parent_scenario``, else the stored parent's) with
        the new users; it is the next version of the parent's lineage.

        Raises:
            ConfigError: The scenario is invalid (naming the body field). OverLimit: The job is
                over a limit. UnknownPlan: No parent. PlanNotReady: The parent is not done.
            QueueFull: ``max_queued`` jobs already wait for a worker.
        """
        parent: PlanRecord | None = None
        if isinstance(request, PlanRequest):
            scenario = request.scenario()
        else:
            parent = self._done_parent(request)
            if parent_scenario is None:
                parent_scenario = Scenario.model_validate(parent.scenario)
            scenario = request.scenario(parent_scenario)
        check_limits(scenario, oracle=request.oracle, limits=limits)
        if isinstance(request, ReplanRequest):
            assert parent is not None  # fetched above
            return self._submit_replan(request, scenario, parent, submitted_by)
        return self._submit(
            request,
            scenario,
            lambda: self.store.create_plan(
                scenario=scenario.model_dump(mode="json"),
                scheme=request.scheme,
                seed=request.seed,
                oracle=request.oracle,
                preset=request.preset,
                overrides=dict(request.overrides),
                episodes_total=scenario.learning.episodes
                * scenario.learning.runs(scenario.num_uavs),
                submitted_by=submitted_by,
            ),
        )

    def _done_parent(self, request: ReplanRequest) -> PlanRecord:
        parent = self.store.get_plan(request.parent_id)
        if parent.status != "done":
            raise PlanNotReady(parent.id, parent.status)
        return parent

    def _submit_replan(
        self,
        request: ReplanRequest,
        scenario: Scenario,
        parent: PlanRecord,
        submitted_by: str | None,
    ) -> PlanRecord:
        return self._submit(
            request,
            scenario,
            lambda: self.store.create_plan(
                scenario=scenario.model_dump(mode="json"),
                scheme=parent.scheme,
                seed=parent.seed if request.seed is None else request.seed,
                oracle=request.oracle,
                preset=parent.preset,
                overrides=None,
                submitted_by=submitted_by,
                parent_id=parent.id,
                start_slot=parent.start_slot + request.from_slot,
                replan={"request": request.doc(), "result": None},
            ),
        )

    def _submit(
        self,
        request: PlanRequest | ReplanRequest,
        scenario: Scenario,
        create: Callable[[], PlanRecord],
    ) -> PlanRecord:
        with self._lock:
            if self._closed:
                raise Conflict("the service is stopping")
            waiting = sum(
                1 for j in self._jobs.values() if j.future is not None and not j.future.running()
            )
            if waiting >= self.max_queued:
                raise QueueFull(
                    f"{waiting} plan jobs are waiting for a worker; try again later",
                    retry_after_s=self._retry_after_s(),
                )
            record = create()
            job = _Job(record.id, request, scenario, total=record.episodes_total)
            self._jobs[record.id] = job
            job.future = self._executor.submit(self._run, job)
        job.future.add_done_callback(lambda _f: self._forget(record.id))
        self._emit(record.id, "queued", {"status": "queued"})
        return record

    def _retry_after_s(self) -> int:
        return 5 * max(1, self.max_queued // max(1, self.workers))

    def _forget(self, plan_id: str) -> None:
        with self._lock:
            self._jobs.pop(plan_id, None)

    def progress(self, plan_id: str) -> tuple[int, int] | None:
        """(episodes done, episodes) of a job this process runs, fresher than the store's."""
        job = self._jobs.get(plan_id)
        return None if job is None else (job.done, job.total)

    async def wait(self, plan_id: str) -> None:
        """Wait for a job started by this process; re-raises its error (ConfigError, ...)."""
        job = self._jobs.get(plan_id)
        future = None if job is None else job.future
        if future is not None:
            await asyncio.shield(asyncio.wrap_future(future))

    # --- stopping ------------------------------------------------------------------------------
    def cancel(self, plan_id: str) -> PlanRecord:
        """Cancel a queued or running job (a running one stops within one training episode)."""
        record = self.store.get_plan(plan_id)
        if record.status not in ("queued", "running"):
            raise Conflict(
                f"plan {plan_id} is {record.status}: only unfinished jobs can be cancelled"
            )
        job = self._jobs.get(plan_id)
        if job is not None:
            job.ask_stop("cancelled")
            if job.future is not None and job.future.cancel():  # never started
                self._stopped(job, "cancelled before it started")
        else:  # left unfinished by another process
            self.store.mark_stopped(plan_id, "cancelled", "cancelled")
        return self.store.get_plan(plan_id)

    def begin_shutdown(self) -> None:
        """Stop taking jobs and ask every unfinished one to stop (does not wait)."""
        with self._lock:
            self._closed = True
            if self._stop_asked_at is None:
                self._stop_asked_at = time.monotonic()
            jobs = list(self._jobs.values())
        for job in jobs:
            job.ask_stop("interrupted")

    def shutdown(self, *, grace_s: float = STOP_GRACE_S) -> None:
        """Stop taking jobs and interrupt every unfinished one; returns once every worker has
        exited and every job's outcome is stored.

        A running job stops at its next training episode, which on a busy machine may be
        seconds away: its worker gets ``grace_s`` from the first stop request
        (:meth:`begin_shutdown`, which the service calls before it waits for open requests),
        then is killed and the job stored as interrupted at its last progress. So the stop
        takes at most ``grace_s`` plus a kill and the store's last writes, however loaded
        the machine.
        """
        self.begin_shutdown()
        with self._lock:
            jobs = list(self._jobs.values())
            asked_at = self._stop_asked_at or time.monotonic()
        self._executor.shutdown(wait=False, cancel_futures=True)
        deadline = asked_at + grace_s
        self._wait_jobs(jobs, deadline)
        with self._lock:
            processes, self._processes = self._processes, []
        for proc in processes:  # exited, or killed now: their jobs' threads end at once
            proc.close(timeout_s=deadline - time.monotonic())
        self._wait_jobs(jobs, time.monotonic() + _STORE_WAIT_S)
        n = self.store.interrupt_unfinished("the service stopped before the job finished")
        if n:
            _log.warning("%d plan job(s) interrupted at shutdown", n)

    @staticmethod
    def _wait_jobs(jobs: list[_Job], deadline: float) -> None:
        for job in jobs:
            if job.future is not None and not job.future.cancelled():
                with contextlib.suppress(Exception):  # its outcome is stored already
                    job.future.result(timeout=max(0.0, deadline - time.monotonic()))

    # --- running -------------------------------------------------------------------------------
    def _emit(self, plan_id: str, event: str, data: dict[str, Any]) -> None:
        if self._listener is not None:
            try:
                self._listener(plan_id, event, data)
            except Exception:
                _log.exception("job listener failed")

    def _stopped(self, job: _Job, reason: str) -> None:
        if self.store.mark_stopped(job.id, job.stop_status, reason):
            self._emit(job.id, job.stop_status, {"status": job.stop_status, "reason": reason})

    def _worker(self) -> PlanProcess:
        """An idle planning process, or a new one (at most one per supervising thread)."""
        while True:
            try:
                proc = self._idle.get_nowait()
            except queue.Empty:
                break
            if proc.alive:
                return proc
            self._discard(proc)
        proc = PlanProcess()
        with self._lock:
            self._processes.append(proc)
        return proc

    def _discard(self, proc: PlanProcess) -> None:
        with self._lock:
            if proc in self._processes:
                self._processes.remove(proc)
        proc.close(timeout_s=0.5)

    def _run(self, job: _Job) -> None:
        if job.stop.is_set():
            self._stopped(job, f"{job.stop_status} before it started")
            return
        if not self.store.mark_running(job.id):
            return
        self._emit(job.id, "running", {"status": "running", "episodes": job.total})

        def progress(done: int, total: int) -> None:
            job.done, job.total = done, total
            now = time.monotonic()
            if now - job.written_at >= self._interval_s or done == total:
                job.written_at = now
                self.store.set_progress(job.id, done, total)
                self._emit(job.id, "progress", {"episodes_done": done, "episodes": total})

        t0 = time.perf_counter()
        replanned: dict[str, Any] | None = None
        proc: PlanProcess | None = None
        try:
            task = self._task(job)
            proc = self._worker()
            with _WORKER_LOCK:
                proc.stop.clear()
                job.worker = proc
                if job.stop.is_set():  # asked before the worker was assigned
                    proc.stop.set()
            answer = proc.run(task, on_progress=progress)
            if isinstance(answer, Replanned):
                assert isinstance(job.request, ReplanRequest)  # a ReplanTask's answer
                result = answer.plan
                record = self.store.get_plan(job.request.parent_id)
                replanned = {
                    "request": job.request.doc(),
                    "result": {**answer.result, "parent_version": record.version},
                }
            else:
                result = answer
            if job.stop.is_set():  # asked to stop after training (evaluation, oracle)
                raise JobStopped(job.stop_status)
        except JobStopped:
            self.store.set_progress(job.id, job.done, job.total)
            self._stopped(job, f"{job.stop_status} after {job.done} of {job.total} episodes")
            return
        except GcqapError as exc:
            self.store.mark_failed(
                job.id, error=f"{type(exc).__name__}: {exc}", field=getattr(exc, "field", None)
            )
            self._emit(job.id, "failed", {"status": "failed", "error": type(exc).__name__})
            raise
        except WorkerDied as exc:
            if proc is not None:
                self._discard(proc)
                proc = None
            if self._closed:  # the service is stopping: its workers go with it
                job.stop_status = "interrupted"
                self.store.set_progress(job.id, job.done, job.total)
                self._stopped(job, f"interrupted after {job.done} of {job.total} episodes")
                return
            _log.error("plan job %s: %s", job.id, exc)
            self.store.mark_failed(job.id, error=f"WorkerDied: {exc}", field=None)
            self._emit(job.id, "failed", {"status": "failed", "error": "WorkerDied"})
            raise
        except Exception:
            _log.exception("plan job %s crashed", job.id)
            self.store.mark_failed(job.id, error="InternalError: see the service log", field=None)
            self._emit(job.id, "failed", {"status": "failed", "error": "InternalError"})
            raise
        finally:
            with _WORKER_LOCK:
                job.worker = None
            if proc is not None:
                if self._closed:  # the service is stopping: no job will take it again
                    self._discard(proc)
                else:
                    self._idle.put(proc)
        self.store.set_progress(job.id, job.total, job.total)
        if replanned is not None:
            self.store.set_replan(job.id, replanned)
        self.store.mark_done(job.id, plan_json=result.to_json(), summary=self._summarize(result))
        done: dict[str, Any] = {"status": "done", "duration_s": round(time.perf_counter() - t0, 6)}
        if replanned is not None and isinstance(job.request, ReplanRequest):
            res = replanned["result"]
            done.update(
                parent_id=job.request.parent_id,
                changed=res["changed"],
                time_saved_s=res["time_saved_s"],
            )
        self._emit(job.id, "done", done)

    def _task(self, job: _Job) -> Task:
        """What the worker computes: the plan, or the re-plan from the parent's stored plan."""
        request = job.request
        if isinstance(request, ReplanRequest):
            _log.info(
                "re-planning %s from slot %d (warm %s)",
                request.parent_id,
                request.from_slot,
                request.warm_start,
            )
            text = self.store.plan_json(request.parent_id)
            if text is None:  # the parent is done (checked at submission); plans are immutable
                raise PlanNotReady(request.parent_id, self.store.get_plan(request.parent_id).status)
            return ReplanTask(parent_json=text, request=request)
        sc = job.scenario
        _log.info(
            "planning %s seed %d (%d UAVs, %d users)",
            request.scheme,
            request.seed,
            sc.num_uavs,
            sc.num_users,
        )
        return PlanTask(scenario=sc, request=request)


__all__ = ["Listener", "PlanJobs", "STOP_GRACE_S", "Summarize"]
