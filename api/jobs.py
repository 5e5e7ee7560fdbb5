"""Plan jobs: persisted in the :class:`~api.store.PlanStore`, run on worker threads.

Planning is CPU bound (seconds to tens of seconds), so it never runs on the event loop: a
:class:`PlanJobs` owns a small thread pool; ``submit`` stores the job as *queued* and returns at
once, the worker marks it *running*, then *done* (plan JSON + summary) or *failed* (the error and
the field to change). ``wait`` lets a request block on the job without blocking the loop.
"""

from __future__ import annotations

import asyncio
import logging
from concurrent.futures import Future, ThreadPoolExecutor

from api.schemas import PlanIn, PlanSummaryOut
from api.store import PlanRecord, PlanStore
from gcqap_mission.errors import GcqapError
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.planner import Plan, plan

_log = logging.getLogger(__name__)


class PlanJobs:
    """Runs plan jobs of one store on ``workers`` threads."""

    def __init__(self, store: PlanStore, *, workers: int = 1) -> None:
        self.store = store
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gcqap-plan")
        self._futures: dict[str, Future[None]] = {}

    def submit(self, request: PlanIn) -> PlanRecord:
        """Store the job (queued) and start it; returns the stored record."""
        record = self.store.create_plan(
            scenario=request.scenario.model_dump(mode="json"),
            scheme=request.scheme,
            seed=request.seed,
            oracle=request.oracle,
        )
        future = self._executor.submit(self._run, record.id, request)
        self._futures[record.id] = future
        future.add_done_callback(lambda _f: self._futures.pop(record.id, None))
        return record

    async def wait(self, plan_id: str) -> None:
        """Wait for a job started by this process; re-raises its error (ConfigError, ...)."""
        future = self._futures.get(plan_id)
        if future is not None:
            await asyncio.wrap_future(future)
        else:  # finished before we looked: the stored status tells
            record = self.store.get_plan(plan_id)
            if record.status in ("queued", "running"):
                raise RuntimeError(f"plan {plan_id} is {record.status} but no worker runs it")

    def _run(self, plan_id: str, request: PlanIn) -> None:
        self.store.mark_running(plan_id)
        try:
            result = run_plan(
                request.scenario, scheme=request.scheme, seed=request.seed, oracle=request.oracle
            )
        except GcqapError as exc:
            self.store.mark_failed(
                plan_id, error=f"{type(exc).__name__}: {exc}", field=getattr(exc, "field", None)
            )
            raise
        except Exception:
            _log.exception("plan job %s crashed", plan_id)
            self.store.mark_failed(plan_id, error="InternalError: see the service log", field=None)
            raise
        self.store.mark_done(
            plan_id,
            plan_json=result.to_json(),
            summary=PlanSummaryOut.from_domain(result).model_dump(mode="json"),
        )

    def shutdown(self) -> None:
        """Stop taking jobs; wait for the running one (queued ones are cancelled)."""
        self._executor.shutdown(wait=True, cancel_futures=True)
        n = self.store.fail_unfinished("the service stopped before the job ran")
        if n:
            _log.warning("%d queued plan job(s) cancelled at shutdown", n)


def run_plan(scenario: Scenario, *, scheme: str, seed: int, oracle: bool) -> Plan:
    """The planner call of a job (a seam for logging and timing, nothing else)."""
    _log.info(
        "planning %s seed %d (%d UAVs, %d users)",
        scheme,
        seed,
        scenario.num_uavs,
        scenario.num_users,
    )
    return plan(scenario, scheme=scheme, seed=seed, oracle=oracle)


__all__ = ["PlanJobs", "run_plan"]
