"""Plan jobs' computation in worker processes, one per job thread of :class:`~api.services.jobs.PlanJobs`.

Planning is CPU bound and mostly pure Python and numpy: run on a thread of the service's process,
it holds the interpreter lock for most of each switch interval, and every request, event stream
and MAVLink link on the event loop waits its turn behind it (measured under the resource-abuse
flood: ``/v1/health`` p99 0.3-0.5 s with plans running on a thread beside the loop, 0.16 s with
none). So a job's thread only supervises it (the store, the events, stop requests) and the plan
itself is computed by a :class:`PlanProcess`: a worker process kept for the service's life,
talking to its thread over a pipe:

- thread -> worker: a task (a :class:`PlanTask`: the scenario and its request, or a
  :class:`ReplanTask`: the parent's plan JSON and the re-plan request), or None to exit;
- worker -> thread: ``("progress", done, total)`` after every training episode, then
  ``("done", result)``, ``("stopped",)``, ``("error", GcqapError)`` or ``("crash", text)``.

A stop request (cancel, shutdown) sets the worker's stop event; the worker's progress callback
raises :class:`~api.services.errors.JobStopped` at the next episode, as it did on a thread. Workers
come from the ``forkserver`` start method with the planner preloaded: a fresh interpreter (never a
fork of the service's threads) started once, from which each worker forks in milliseconds. A
worker whose service dies (even by SIGKILL) is killed with it (Linux parent-death signal) or, on
other systems, exits at its next progress message.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import logging
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from api.services.errors import JobStopped, ServiceError
from api.services.planning import PlanRequest, ReplanRequest, replan_result
from gcqap_mission.errors import GcqapError
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.planner import Plan, plan
from gcqap_mission.replan import Replan, replan
from gcqap_mission.sweep.worker import limit_threads

_log = logging.getLogger(__name__)

#: Imported once by the fork server, so that every worker starts with them loaded (and the
#: numba kernels warm: :mod:`api.services.plan_warm`). A worker re-runs the imports of the service's main
#: script (``gcqap-mission``: the command line), so those are preloaded too.
PRELOAD = ["gcqap_mission.cli", "api.services.plan_process", "api.services.plan_warm"]
_PR_SET_PDEATHSIG = 1
#: Seconds to wait for a killed (or exiting) worker to be reaped: SIGKILL is not refused.
_REAP_S = 5.0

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
                atexit.register(_stop_server)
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


def _stop_server() -> None:
    """At exit: kill the fork server this process started, if it runs. It holds no state (its
    workers are closed by then, and die with it), and left to notice its parent's exit it would
    tear down the preloaded planner first: seconds on a busy machine, while it still holds the
    service's stderr and a place in its service manager's process group."""
    from multiprocessing import forkserver

    pid = getattr(getattr(forkserver, "_forkserver", None), "_forkserver_pid", None)
    if pid is None:
        return
    with contextlib.suppress(OSError):  # gone already
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)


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
        scheme=request.scheme,
        seed=request.seed,
        oracle=request.oracle,
        progress=progress,
    )


def run_replan(
    parent: Plan, request: ReplanRequest, *, progress: Callable[[int, int], None]
) -> Replan:
    """The library's re-plan of a job and (``compare_cold``) the cold plan of the same problem;
    progress counts the episodes of both runs."""
    return replan(
        parent,
        from_slot=request.from_slot,
        users=None if request.users is None else list(request.users),
        start_positions=None if request.start_positions is None else list(request.start_positions),
        seed=request.seed,
        warm_start=request.warm_start,
        oracle=request.oracle,
        compare_cold=request.compare_cold,
        progress=progress,
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanTask:
    """A plan job's work for its worker: plan ``scenario`` as ``request`` asks."""

    scenario: Scenario
    request: PlanRequest

    def compute(self, progress: Callable[[int, int], None]) -> Plan:
        return run_plan(self.scenario, self.request, progress=progress)


@dataclass(frozen=True, slots=True, kw_only=True)
class ReplanTask:
    """A re-plan job's work for its worker: re-plan the parent (its stored plan JSON)."""

    parent_json: str
    request: ReplanRequest

    def compute(self, progress: Callable[[int, int], None]) -> Replanned:
        made = run_replan(Plan.from_json(self.parent_json), self.request, progress=progress)
        return Replanned(plan=made.plan, result=replan_result(made))


@dataclass(frozen=True, slots=True, kw_only=True)
class Replanned:
    """What a :class:`ReplanTask` answers: the new plan and its stored result."""

    plan: Plan
    result: dict[str, Any]


#: The work a :class:`PlanProcess` takes.
Task = PlanTask | ReplanTask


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
            result = task.compute(progress)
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
        # The pipe is used by the job's thread (run) and closed by whoever closes the worker
        # (the job's thread, or the service's shutdown, at the same moment): _lock makes its
        # closing happen once, and never while run() still reads it (a file descriptor closed
        # twice, or under a reader, is EBADF at best and another file's at worst).
        self._lock = threading.Lock()
        self._running = False
        self._closing = False
        self._released = False
        # The worker's exit status is read from the fork server once: one waiter at a time.
        self._wait_lock = threading.Lock()
        self._proc = ctx.Process(
            target=_serve, args=(child, self.stop), name="gcqap-plan-worker", daemon=True
        )
        self._proc.start()
        child.close()

    @property
    def alive(self) -> bool:
        with self._wait_lock:
            return self._proc.is_alive()

    def _exited(self, timeout_s: float) -> bool:
        """Whether the worker has exited, waiting for it up to ``timeout_s``."""
        with self._wait_lock:
            self._proc.join(timeout=max(0.0, timeout_s))
            return self._proc.exitcode is not None

    def _release(self) -> None:
        # with self._lock held
        if not self._released:
            self._released = True
            self._conn.close()

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def run(self, task: Task, *, on_progress: Callable[[int, int], None]) -> Plan | Replanned:
        """Run ``task`` in the worker; ``on_progress(done, total)`` on this thread at every episode.

        Raises:
            JobStopped: The task stopped on :attr:`stop`. GcqapError: The planner's error.
            WorkerDied: The worker exited, crashed on an unexpected error, or is being closed.
        """
        with self._lock:
            if self._closing:
                raise WorkerDied("the planning process is being closed")
            self._running = True
        try:
            return self._run(task, on_progress)
        finally:
            with self._lock:
                self._running = False
                if self._closing:  # close() left the pipe to us
                    self._release()

    def _run(self, task: Task, on_progress: Callable[[int, int], None]) -> Plan | Replanned:
        try:
            self._conn.send(task)
            while True:
                msg = self._conn.recv()
                if msg[0] == "progress":
                    on_progress(msg[1], msg[2])
                elif msg[0] == "done":
                    answer: Plan | Replanned = msg[1]
                    return answer
                elif msg[0] == "stopped":
                    raise JobStopped("stopped")
                elif msg[0] == "error":
                    raise msg[1]
                else:
                    raise WorkerDied(f"the planning process failed: {msg[1]}")
        except (EOFError, OSError) as exc:
            self._exited(_REAP_S)
            raise WorkerDied(
                f"the planning process exited with code {self._proc.exitcode} before it answered"
            ) from exc

    def close(self, *, timeout_s: float = 2.0) -> None:
        """Ask the worker to exit (a task it computes stops at its next episode); kill it if it
        has not exited within ``timeout_s``. Returns once it has exited: within ``timeout_s``
        plus the moment a SIGKILL takes.

        Safe from any thread, more than once, while :meth:`run` waits on another thread (which
        then raises JobStopped, or WorkerDied once the worker is killed).
        """
        self.stop.set()
        with self._lock:
            self._closing = True
            if not self._running and not self._released:  # idle: waiting for its next task
                with contextlib.suppress(OSError):
                    self._conn.send(None)
        if not self._exited(timeout_s):
            with contextlib.suppress(OSError):  # exited meanwhile
                self._proc.kill()
            if not self._exited(_REAP_S):  # pragma: no cover - SIGKILL is not refused
                _log.error("planning process %s outlived SIGKILL for %.1f s", self.pid, _REAP_S)
        with self._lock:
            if not self._running:  # else run() closes the pipe as it returns
                self._release()


__all__ = [
    "PRELOAD",
    "PlanProcess",
    "PlanTask",
    "ReplanTask",
    "Replanned",
    "Task",
    "WorkerDied",
    "run_plan",
    "run_replan",
    "start_server",
]
