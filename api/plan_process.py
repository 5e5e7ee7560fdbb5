"""Plan jobs' computation in worker processes, one per job thread of :class:`~api.jobs.PlanJobs`.

Planning is CPU bound and mostly pure Python and numpy: run on a thread of the service's process,
it holds the interpreter lock for most of each switch interval, and every request, event stream
and MAVLink link on the event loop waits its turn behind it (measured under the resource-abuse
flood: ``/v1/health`` p99 0.3-0.5 s with plans running on a thread beside the loop, 0.16 s with
none). So a job's thread only supervises it (the store, the events, stop requests) and the plan
itself is computed by a :class:`PlanProcess`: a worker process kept for the service's life,
talking to its thread over a pipe:

- thread -> worker: a task (``("plan", scenario, request)`` or ``("replan", parent plan JSON,
  request)``), or None to exit;
- worker -> thread: ``("progress", done, total)`` after every training episode, then
  ``("done", result)``, ``("stopped",)``, ``("error", GcqapError)`` or ``("crash", text)``.

A stop request (cancel, shutdown) sets the worker's stop event; the worker's progress callback
raises :class:`~api.exceptions.JobStopped` at the next episode, as it did on a thread. Workers
come from the ``forkserver`` start method with the planner preloaded: a fresh interpreter (never a
fork of the service's threads) started once, from which each worker forks in milliseconds. A
worker whose service dies (even by SIGKILL) is killed with it (Linux parent-death signal) or, on
other systems, exits at its next progress message.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import logging
import multiprocessing
import signal
import sys
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from api.exceptions import JobStopped, ServiceError
from api.planning import PlanRequest, ReplanRequest, replan_result
from gcqap_mission.errors import GcqapError
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.planner import Plan, plan, scheme_spec
from gcqap_mission.replan import Replan, replan
from gcqap_mission.sweep.worker import limit_threads

_log = logging.getLogger(__name__)

#: Imported once by the fork server, so that every worker starts with them loaded (and the
#: numba kernels warm: :mod:`api.plan_warm`). A worker re-runs the imports of the service's main
#: script (``gcqap-mission``: the command line), so those are preloaded too.
PRELOAD = ["gcqap_mission.cli", "api.plan_process", "api.plan_warm"]
_PR_SET_PDEATHSIG = 1

_context_lock = threading.Lock()
_context: Any = None


class WorkerDied(ServiceError, RuntimeError):
    """The planning process of a job exited before answering (killed, out of memory)."""


def _mp_context() -> Any:
    global _context
    with _context_lock:
        if _context is None:
            if "forkserver" in multiprocessing.get_all_start_methods():
                server = multiprocessing.get_context("forkserver")
                server.set_forkserver_preload(PRELOAD)
                _context = server
            else:  # pragma: no cover - Windows without forkserver
                _context = multiprocessing.get_context("spawn")
        return _context


def start_server() -> None:
    """Start the fork server of the planning workers now (it preloads the planner), if the
    platform has one; a no-op once it runs."""
    try:
        if _mp_context().get_start_method() == "forkserver":
            from multiprocessing import forkserver

            forkserver.ensure_running()
    except Exception:  # the first job will try again and report it
        _log.exception("could not start the planning fork server")


def _die_with_parent() -> None:
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


def run_plan(
    scenario: Scenario, request: PlanRequest, *, progress: Callable[[int, int], None]
) -> Plan:
    """The planner call of a plan job."""
    return plan(
        scenario,
        scheme=scheme_spec(request.scheme).id,
        seed=request.seed,
        oracle=request.oracle,
        progress=progress,
    )


def run_replan(
    parent: Plan, request: ReplanRequest, *, progress: Callable[[int, int], None]
) -> tuple[Replan, Replan | None]:
    """The library's re-plan of a job, then (``compare_cold``) the cold plan of the same problem;
    progress counts the episodes of both runs."""
    offset = 0

    def counted(done: int, total: int) -> None:
        progress(offset + done, offset + total)

    same_problem = functools.partial(
        replan, parent, from_slot=request.from_slot,
        users=None if request.users is None else list(request.users),
        start_positions=None if request.start_positions is None else list(request.start_positions),
        seed=request.seed, progress=counted,
    )  # fmt: skip
    made = same_problem(warm_start=request.warm_start, oracle=request.oracle)
    if not (request.compare_cold and request.warm_start):
        return made, None
    offset = made.episodes * made.restarts
    return made, same_problem(warm_start=False)


def _compute(task: tuple[Any, ...], progress: Callable[[int, int], None]) -> Any:
    kind = task[0]
    if kind == "plan":
        _, scenario, request = task
        return run_plan(scenario, request, progress=progress)
    if kind == "replan":
        _, parent_json, request = task
        warm, cold = run_replan(Plan.from_json(parent_json), request, progress=progress)
        return warm.plan, replan_result(warm, cold)
    raise ValueError(f"unknown task {kind!r}")


def _serve(conn: Connection, stop: Any) -> None:
    """The worker's loop: one task at a time until None or the pipe closes."""
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C of the service: the service stops us
    limit_threads()  # one BLAS/OpenMP thread per plan (a no-op when forked from the server)

    def progress(done: int, total: int) -> None:
        conn.send(("progress", done, total))
        if stop.is_set():
            raise JobStopped("stopped")

    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        try:
            result = _compute(task, progress)
            answer: tuple[Any, ...] = ("done", result)
        except JobStopped:
            answer = ("stopped",)
        except GcqapError as exc:
            answer = ("error", exc)
        except (BrokenPipeError, EOFError):
            return  # the service went away
        except Exception as exc:
            _log.exception("plan computation crashed")
            answer = ("crash", f"{type(exc).__name__}: {exc}")
        try:
            conn.send(answer)
        except (BrokenPipeError, OSError):
            return


class PlanProcess:
    """One planning worker process and the pipe to it (one job at a time).

    Attributes:
        stop: Set to ask the running task to stop at its next training episode; cleared at the
            start of every task.
    """

    def __init__(self) -> None:
        ctx = _mp_context()
        self._conn, child = ctx.Pipe(duplex=True)
        self.stop = ctx.Event()
        self._proc = ctx.Process(
            target=_serve, args=(child, self.stop), name="gcqap-plan-worker", daemon=True
        )
        self._proc.start()
        child.close()

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def run(self, task: tuple[Any, ...], *, on_progress: Callable[[int, int], None]) -> Any:
        """Run ``task`` in the worker; ``on_progress(done, total)`` on this thread at every episode.

        Raises:
            JobStopped: The task stopped on :attr:`stop`. GcqapError: The planner's error.
            WorkerDied: The worker exited, or crashed on an unexpected error.
        """
        try:
            self._conn.send(task)
            while True:
                msg = self._conn.recv()
                if msg[0] == "progress":
                    on_progress(msg[1], msg[2])
                elif msg[0] == "done":
                    return msg[1]
                elif msg[0] == "stopped":
                    raise JobStopped("stopped")
                elif msg[0] == "error":
                    raise msg[1]
                else:
                    raise WorkerDied(f"the planning process failed: {msg[1]}")
        except (EOFError, OSError) as exc:
            self._proc.join(timeout=1.0)
            raise WorkerDied(
                f"the planning process exited with code {self._proc.exitcode} before it answered"
            ) from exc

    def close(self, *, timeout_s: float = 2.0) -> None:
        """Ask the worker to exit, then terminate it if it has not within ``timeout_s``."""
        self.stop.set()
        with contextlib.suppress(OSError, ValueError):
            self._conn.send(None)
        self._proc.join(timeout=timeout_s)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=timeout_s)
        self._conn.close()


__all__ = ["PRELOAD", "PlanProcess", "WorkerDied", "run_plan", "run_replan", "start_server"]
