"""What runs on a worker: one cell's plan and its figures, and the worker's one-thread set-up.

Both backends call :func:`run_task` with a :class:`Task` (small, picklable: the scenario travels
as its JSON). It never raises for a failing plan: the error goes into the figures so the sweep
goes on and the results file records it.
"""

from __future__ import annotations

import math
import os
import resource
import socket
import sys
import time
from dataclasses import dataclass
from typing import Any

from gcqap_mission.sweep.cells import Cell, cell_scenario

# Fields of an Evaluation kept per plan and per oracle (outage per class, spread, rate, reward).
EVALUATION_FIGURES = (
    "outage_priority",
    "outage_non_priority",
    "outage_network",
    "outage_priority_std",
    "outage_non_priority_std",
    "outage_network_std",
    "mean_rate_bps",
    "mean_system_reward",
)
# Float figures of a row: the plan's, the oracle's (nan without oracle), the condensation's.
FLOAT_FIGURES = (
    *EVALUATION_FIGURES,
    "objective",  # the letter's mu_pr P_pr + mu_nr P_nr of the plan's evaluation
    "final_return_per_slot",  # mean training return of the last 20 episodes, per slot
    *(f"oracle_{f}" for f in EVALUATION_FIGURES),
    "oracle_objective",  # the oracle's race: the winner's objective and its standard error
    "oracle_objective_se",
    "condensation_cost",
    # the radio settings flown (decided by the radio plan, else the scenario's own)
    "flown_altitude_m",
    "p0_dbm",
    "alpha_ol",
    "p0_priority_offset_db",
)
INT_FIGURES = ("candidate_count", "waypoint_count", "user_count", "priority_user_count")
ORACLE_FLAGS = ("oracle_tuples_scored", "oracle_exhaustive")
# Wall-clock figures: they differ between runs and backends; everything else must not.
TIMING_COLUMNS = (
    "time_condensation_s",
    "time_training_s",
    "time_evaluation_s",
    "time_oracle_s",
    "time_plan_s",
    "time_cell_s",
    "worker_peak_rss_mb",
    "worker",
    "finished_at",
    "run_id",
)
_PLAN_TIMINGS = {
    "time_condensation_s": "condensation",
    "time_training_s": "training",
    "time_evaluation_s": "evaluation",
    "time_oracle_s": "oracle",
    "time_plan_s": "total",
}

# Environment a worker process needs before numpy/scikit-learn load their thread pools.
ONE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}

_LIMITS: list[object] = []


def limit_threads() -> None:
    """One thread per plan in this process: N workers x the libraries' own threads would
    oversubscribe the cores (and skew the timings). Idempotent; a worker initializer."""
    for key, value in ONE_THREAD_ENV.items():
        os.environ.setdefault(key, value)  # scikit-learn's OpenMP runtime loads later
    if _LIMITS:
        return
    from threadpoolctl import threadpool_limits

    _load_thread_pools()
    _LIMITS.append(threadpool_limits(limits=1))


def _load_thread_pools() -> None:
    """Load numpy's BLAS and scikit-learn's OpenMP runtime, so a thread limit reaches both (a
    library loaded after the limit would start its own threads: k-means inertia then sums in
    another order and differs in the last bits)."""
    import numpy  # noqa: F401 - BLAS
    import sklearn.cluster  # noqa: F401 - GC-k-means imports it lazily; its OpenMP runtime


def one_thread() -> Any:
    """A context holding every loaded thread pool (BLAS, OpenMP) at one thread: plans run in
    the caller's process then compute exactly what they compute in a worker."""
    from threadpoolctl import threadpool_limits

    _load_thread_pools()
    return threadpool_limits(limits=1)


def local_worker_init() -> None:
    """Initializer of a local pool worker: one thread, Ctrl-C handled by the driver only, and an
    exit when the driver dies (kill -9): the pool's queues never report it to a waiting worker."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="gcqap-driver-watch", daemon=True).start()
    limit_threads()


@dataclass(frozen=True, slots=True)
class Task:
    """What a worker needs to run one cell (the hash comes back with the figures)."""

    hash: str
    scenario_json: str
    scheme: str
    seed: int
    oracle: bool
    vary_users: bool
    keep_plan: bool = False

    @classmethod
    def of(cls, cell: Cell) -> Task:
        return cls(
            hash=cell.hash,
            scenario_json=cell.scenario_json,
            scheme=cell.scheme,
            seed=cell.seed,
            oracle=cell.oracle,
            vary_users=cell.vary_users,
            keep_plan=cell.keep_plan,
        )


def empty_figures() -> dict[str, Any]:
    """The figures of a cell that produced none (failed): nan / None everywhere."""
    out: dict[str, Any] = dict.fromkeys(FLOAT_FIGURES, math.nan)
    out.update(dict.fromkeys(INT_FIGURES))
    out.update(dict.fromkeys(ORACLE_FLAGS))
    out.update(dict.fromkeys(_PLAN_TIMINGS, math.nan))
    out.update(error=None, error_type=None, error_field=None, plan_json=None)
    return out


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def run_task(task: Task) -> dict[str, Any]:
    """Plan one cell and return its figures (``error`` set, figures nan, when the plan fails)."""
    from gcqap_mission.planner import plan, scheme_spec

    start = time.perf_counter()
    out = empty_figures()
    out["hash"] = task.hash
    try:
        sc = cell_scenario(task.scenario_json, seed=task.seed, vary_users=task.vary_users)
        p = plan(sc, scheme=scheme_spec(task.scheme).id, seed=task.seed, oracle=task.oracle)
    except Exception as exc:  # a failing cell is data: recorded, and the sweep goes on
        out["error"] = f"{exc}".replace("\n", " ") or type(exc).__name__
        out["error_type"] = type(exc).__name__
        field = getattr(exc, "field", None)
        out["error_field"] = field if isinstance(field, str) else None
    else:
        for f in EVALUATION_FIGURES:
            out[f] = float(getattr(p.evaluation, f))
            if p.oracle is not None:
                out[f"oracle_{f}"] = float(getattr(p.oracle.evaluation, f))
        out["objective"] = float(p.evaluation.objective(sc.radio.mu_pr, sc.radio.mu_nr))
        returns = p.training_returns[-20:]
        if len(returns):
            out["final_return_per_slot"] = float(returns.mean()) / sc.learning.slots_per_episode
        if p.oracle is not None:
            out["oracle_tuples_scored"] = int(p.oracle.tuples_scored)
            out["oracle_exhaustive"] = bool(p.oracle.exhaustive)
            out["oracle_objective"] = float(getattr(p.oracle, "objective", math.nan))
            out["oracle_objective_se"] = float(getattr(p.oracle, "objective_se", math.nan))
        if task.keep_plan:
            out["plan_json"] = p.to_json()
        out["condensation_cost"] = float(p.condensation_cost)
        out["flown_altitude_m"] = float(p.scenario.altitude_m)
        out["p0_dbm"] = float(p.scenario.radio.p0_dbm)
        out["alpha_ol"] = float(p.scenario.radio.alpha_ol)
        out["p0_priority_offset_db"] = float(p.scenario.radio.p0_priority_offset_db)
        out["candidate_count"] = int(p.candidate_count)
        out["waypoint_count"] = len(p.waypoints_m)
        out["user_count"] = len(p.is_priority)
        out["priority_user_count"] = int(p.is_priority.sum())
        for column, key in _PLAN_TIMINGS.items():
            out[column] = float(p.timings_s.get(key, math.nan))
    out["time_cell_s"] = time.perf_counter() - start
    out["worker_peak_rss_mb"] = _peak_rss_mb()
    out["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return out


def run_tasks(tasks: tuple[Task, ...]) -> list[dict[str, Any]]:
    """Plan several cells in one task (fewer, longer tasks when the scheduler is the limit)."""
    return [run_task(t) for t in tasks]


__all__ = [
    "EVALUATION_FIGURES",
    "FLOAT_FIGURES",
    "INT_FIGURES",
    "ONE_THREAD_ENV",
    "ORACLE_FLAGS",
    "TIMING_COLUMNS",
    "Task",
    "empty_figures",
    "limit_threads",
    "local_worker_init",
    "one_thread",
    "run_task",
    "run_tasks",
]
