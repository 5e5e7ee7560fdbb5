"""Plan jobs are computed in worker processes: not in the service's, a dead worker fails only its
job (named) and is replaced, a cancel reaches the worker, and none outlives the service."""

from __future__ import annotations

import collections
import json
import os
import signal
import threading
import time
from multiprocessing.connection import Connection

import pytest

from api.db.engine import Database
from api.db.plans import PlanStore
from api.services.errors import JobStopped
from api.services.jobs import STOP_GRACE_S
from api.services.plan_process import PlanProcess, PlanTask, WorkerDied, run_plan
from tests.support.rest import ClientFactory, long_body, small_body, wait_status

pytestmark = pytest.mark.timeout(120)


def _any_task() -> PlanTask:
    """A task for a worker that never computes it (dead, or being closed)."""
    from api.services.planning import PlanRequest

    request = PlanRequest()
    return PlanTask(scenario=request.scenario(), request=request)


def _workers(client) -> list[PlanProcess]:  # noqa: ANN001 - the test client
    return list(client.app.state.jobs._processes)


async def test_a_plan_is_computed_in_a_worker_process_not_the_services(
    make_client: ClientFactory,
) -> None:
    async with make_client() as client:
        r = await client.post("/plans", json=small_body(), params={"wait": "true"})
        assert r.status_code == 200 and r.json()["status"] == "done", r.text
        (worker,) = _workers(client)
        assert worker.alive and worker.pid not in (None, os.getpid())
        again = await client.post("/plans", json=small_body(seed=1), params={"wait": "true"})
        assert again.json()["status"] == "done"
        assert _workers(client) == [worker]  # kept: one process per worker, reused
    assert not worker.alive  # stopped with the service


async def test_a_killed_worker_fails_its_job_by_name_and_the_next_job_gets_a_new_one(
    make_client: ClientFactory,
) -> None:
    async with make_client() as client:
        job = (await client.post("/plans", json=long_body())).json()
        await wait_status(
            client,
            job["id"],
            lambda j: j["status"] == "running" and j["progress"]["episodes_done"] > 0,
        )
        (worker,) = _workers(client)
        assert worker.pid is not None
        os.kill(worker.pid, signal.SIGKILL)
        failed = await wait_status(client, job["id"], lambda j: j["status"] == "failed")
        assert failed["error"]["error"] == "WorkerDied"
        assert "the planning process exited with code -9" in failed["error"]["message"]
        r = await client.post("/plans", json=small_body(), params={"wait": "true"})
        assert r.json()["status"] == "done", r.text
        (fresh,) = _workers(client)
        assert fresh is not worker and fresh.alive


async def test_cancel_reaches_the_worker_within_an_episode_and_the_worker_stays(
    make_client: ClientFactory,
) -> None:
    async with make_client() as client:
        job = (await client.post("/plans", json=long_body())).json()
        await wait_status(client, job["id"], lambda j: j["status"] == "running")
        r = await client.post(f"/plans/{job['id']}/cancel")
        assert r.status_code == 200, r.text
        done = await wait_status(client, job["id"], lambda j: j["status"] == "cancelled")
        assert done["progress"]["episodes_done"] < done["progress"]["episodes"]
        (worker,) = _workers(client)
        assert worker.alive  # the same worker takes the next job
        r = await client.post("/plans", json=small_body(), params={"wait": "true"})
        assert r.json()["status"] == "done" and _workers(client) == [worker]


def test_a_worker_that_exits_is_reported_not_waited_for() -> None:
    proc = PlanProcess()
    try:
        assert proc.pid is not None
        os.kill(proc.pid, signal.SIGKILL)
        with pytest.raises(WorkerDied, match="exited with code -9"):
            proc.run(_any_task(), on_progress=lambda _d, _t: None)
    finally:
        proc.close()


@pytest.mark.parametrize("scheme", ["kmeans", "snrp", "qap"])
async def test_every_scheme_plans_in_a_worker_as_the_library_plans_it(
    make_client: ClientFactory, scheme: str
) -> None:
    """A GC-k-means plan once hung in a worker: scikit-learn's OpenMP pool, started in the fork
    server by its warm-up, does not exist in a forked child. Workers plan at one BLAS/OpenMP
    thread, as sweeps do, and give what the library gives at one thread, bit for bit."""
    from api.services.planning import PlanRequest
    from gcqap_mission.sweep.worker import one_thread

    body = small_body(scheme=scheme, oracle=True)
    async with make_client() as client:
        r = await client.post("/plans", json=body, params={"wait": "true"})
        assert r.status_code == 200 and r.json()["status"] == "done", r.text
        served = (await client.get(f"/plans/{r.json()['id']}/plan")).json()
    request = PlanRequest(
        preset=body["preset"],
        overrides=body["scenario"],
        scheme=scheme,
        seed=body["seed"],
        oracle=True,
    )
    with one_thread():
        mine = run_plan(request.scenario(), request, progress=lambda _d, _t: None)
    expected = json.loads(mine.to_json())
    for doc in (served, expected):  # times it took, and the service's own version record
        del doc["timings_s"], doc["lineage"], doc["oracle"]["wall_time_s"]
    assert served == expected


def _closes_counted(monkeypatch: pytest.MonkeyPatch) -> collections.Counter[int]:
    """Count every closing of a pipe end by file descriptor, each held open a moment longer
    (the window in which a second closer, unguarded, closes the same descriptor again)."""
    closed: collections.Counter[int] = collections.Counter()
    real = Connection._close

    def slow_close(self: Connection, *args: object) -> None:
        closed[self.fileno()] += 1
        time.sleep(0.2)
        real(self, *args)

    monkeypatch.setattr(Connection, "_close", slow_close)
    return closed


def test_closing_from_two_threads_at_once_closes_the_pipe_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """At shutdown the service and the job's own thread close the same worker at once: the
    pipe was closed twice (``OSError: [Errno 9] Bad file descriptor`` at best)."""
    proc = PlanProcess()
    closed = _closes_counted(monkeypatch)
    start = threading.Barrier(2)
    errors: list[BaseException] = []

    def close() -> None:
        start.wait()
        try:
            proc.close(timeout_s=10.0)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=close) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30.0)
    assert errors == [] and not proc.alive
    assert list(closed.values()) == [1]


def test_closing_while_a_task_runs_stops_it_and_closes_the_pipe_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from api.services.planning import PlanRequest

    body = long_body()
    request = PlanRequest(
        preset=body["preset"],
        overrides=body["scenario"],
        scheme=body["scheme"],
        seed=body["seed"],
        oracle=False,
    )
    proc = PlanProcess()
    closed = _closes_counted(monkeypatch)
    progressed = threading.Event()
    outcome: list[BaseException] = []

    def run() -> None:
        try:
            proc.run(
                PlanTask(scenario=request.scenario(), request=request),
                on_progress=lambda _d, _t: progressed.set(),
            )
        except BaseException as exc:  # noqa: BLE001 - reported below
            outcome.append(exc)

    thread = threading.Thread(target=run)
    thread.start()
    assert progressed.wait(60.0)
    proc.close(timeout_s=10.0)
    thread.join(timeout=30.0)
    assert not thread.is_alive() and not proc.alive
    assert [type(e) for e in outcome] == [JobStopped]
    assert list(closed.values()) == [1]
    with pytest.raises(WorkerDied, match="being closed"):  # and it takes no task any more
        proc.run(_any_task(), on_progress=lambda _d, _t: None)


async def test_shutdown_kills_a_worker_that_cannot_reach_its_next_episode_in_time(
    make_client: ClientFactory, db_url: str
) -> None:
    """A worker starved of CPU (here: stopped outright) never reaches the episode at which it
    would stop: the service stops within its grace anyway, the job stored as interrupted at
    its last progress."""
    async with make_client() as client:
        job = (await client.post("/plans", json=long_body())).json()
        await wait_status(
            client,
            job["id"],
            lambda j: j["status"] == "running" and j["progress"]["episodes_done"] > 0,
        )
        (worker,) = _workers(client)
        assert worker.pid is not None
        os.kill(worker.pid, signal.SIGSTOP)
        t0 = time.monotonic()
    took_s = time.monotonic() - t0
    assert not worker.alive
    assert took_s < STOP_GRACE_S + 3.0, f"shutdown took {took_s:.1f} s"
    db = Database(db_url)
    try:
        record = PlanStore(db).get_plan(job["id"])
    finally:
        db.close()
    assert record.status == "interrupted"
    assert 0 < record.episodes_done < record.episodes_total
