"""The fast training engine: the reference's Q-learning with the per-slot work in a numba kernel.

Same random streams as :func:`~gcqap_mission.learning.trainer.train_reference`: every episode makes
``env.reset()``'s draws (starts by numpy; the ``(T, N, K)`` fading block and, under
``interference="rb"``, the block-order keys inside the kernel, with numba's implementation of the
same numpy algorithms on the env's generator, as the env's contract orders them), then draws each UAV's
``u_explore = rng.random(T)`` and ``u_action = rng.random(T)`` (the trainer's contract), and hands
them to :func:`~gcqap_mission.learning._fast_kernels.train_episode`, which runs the T slots. The
kernel repeats the reference's arithmetic operation for operation (see ``_fast_kernels``), so both
engines return the same Q-tables and episode returns, bit for bit.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple, TypeVar

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray, IntArray
from gcqap_mission.learning import _fast_kernels as kern
from gcqap_mission.learning.env import WaypointEnv
from gcqap_mission.learning.training import Progress, TrainingResult, epsilon_at, initial_tables
from gcqap_mission.model.params import BLOCK_ASSIGNMENTS, RadioParams
from gcqap_mission.model.radio import user_p0_dbm
from gcqap_mission.model.scenario import LearningParams
from gcqap_mission.units import db_to_lin, dbm_to_w

_T = TypeVar("_T")
_R = TypeVar("_R")
_MAX_THREADS = 4
_TUPLES_PER_THREAD = 4  # fewer tuples than this per thread are scored on the caller's thread
_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def kernel_threads() -> int:
    """Threads the scoring kernels are spread over: ``NUMBA_NUM_THREADS`` where set (a sweep's
    or the service's planning workers set 1: their parallelism is across processes), else the
    CPUs this process may run on, at most 4. The kernels release the GIL; each call owns its
    scratch, so the results are those of one thread, bit for bit."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    wanted = os.environ.get("NUMBA_NUM_THREADS", "")
    if wanted.isdigit():
        cpus = min(cpus, int(wanted))
    return max(1, min(_MAX_THREADS, cpus))


def _forget_pool() -> None:
    """In a forked child: the parent's pool threads do not exist here (work handed to them
    would wait forever); the child starts its own pool when it needs one."""
    global _pool, _pool_lock
    _pool = None
    _pool_lock = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def map_threads(fn: Callable[[_T], _R], items: Sequence[_T]) -> list[_R]:
    """``[fn(x) for x in items]``, the items split into :func:`kernel_threads` contiguous runs
    computed on as many threads; ``fn`` must not share mutable state between items."""
    global _pool
    threads = min(kernel_threads(), len(items))
    if threads < 2:
        return [fn(x) for x in items]
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(kernel_threads(), thread_name_prefix="gcqap-kernel")
        pool = _pool
    cuts = [len(items) * i // threads for i in range(threads + 1)]

    def run(i: int) -> list[_R]:
        return [fn(x) for x in items[cuts[i] : cuts[i + 1]]]

    ahead = [pool.submit(run, i) for i in range(1, threads)]
    out = run(0)  # the caller's thread takes the first run
    for f in ahead:
        out.extend(f.result())
    return out


class SlotScratch(NamedTuple):
    """The working arrays of one slot (the kernels' ``work`` argument), for N UAVs and K users.

    A kernel call owns its scratch (:meth:`SlotTables.scratch` makes one per call, or one per
    training for the calls of one thread); every slot overwrites what it reads.
    """

    gain: FloatArray  # (N, K) large-scale gain times fading at each UAV
    rx: FloatArray  # (N, K) received power [W] at each UAV (rb only)
    serving: IntArray  # (K,) each user's serving UAV
    sinr: FloatArray  # (K,)
    outage: BoolArray  # (K,)
    reward: FloatArray  # (N,)
    row: FloatArray  # (K,)
    per_block: FloatArray  # (N, R) interference per block; (N, 1) under "full"
    block: IntArray  # (K,) each user's block (rb only)
    counts: IntArray  # (N, 4) per UAV: n_pr, n_nr, o_pr, o_nr
    occupied: IntArray  # (N, R) users per block ("random" assignment only)
    members: IntArray  # (K,) the users grouped by block, ascending within a block (rb only)
    first: IntArray  # (R + 1,) where each block's users begin in ``members`` (rb only)
    other: FloatArray  # (K,) each user's strongest gain among the other UAVs (the objective's)
    fad_rows: IntArray  # (N,) each UAV's fading row (the objective's)


class SlotTables(NamedTuple):
    """Per-(waypoint, user) large-scale quantities the kernels read, and the radio scalars.

    The kernels of :mod:`~gcqap_mission.learning._fast_kernels` take it whole as their ``tables``
    argument: numba passes a NamedTuple as one typed value and reads its fields by name, so the
    bundle is built once (:meth:`build`) and never unpacked on the way in. Its fields' types are
    part of the kernels' compiled signature: keep arrays C-contiguous float64 (bool for
    ``is_priority``), scalars Python float, bool and int.
    """

    gain_lin: FloatArray  # (M, K) 10^(-L/10), exactly evaluate_slots' db_to_lin(-pl)
    tx_w: FloatArray  # (M, K) open-loop tx power [W] of a user served from that waypoint
    is_priority: BoolArray  # (K,)
    noise_w: float
    threshold_lin: float
    mu_pr: float
    mu_nr: float
    rb: bool
    blocks: int  # R under "rb", else 1
    assign: int  # block plan code: 0 lowest, 1 random, 2 coordinated, + 4 priority first
    cond_a: FloatArray  # (M, K) gamma_th / (tx_w gain_lin): the conditional outage's scale
    cond_b: FloatArray  # (M, K) 1 / gain_lin
    class_weight: FloatArray  # (K,) mu_pr / K_pr for a priority user, mu_nr / K_nr otherwise

    @classmethod
    def build(
        cls, path_loss_table_db: FloatArray, is_priority: BoolArray, radio: RadioParams, n: int
    ) -> SlotTables:
        pl = np.ascontiguousarray(path_loss_table_db, dtype=np.float64)
        k = pl.shape[1]
        # The same numpy expressions as evaluate_slots, element for element.
        tx_dbm = np.minimum(
            radio.p_max_dbm,
            user_p0_dbm(radio, is_priority)
            + radio.alpha_ol * pl
            + 10.0 * np.log10(radio.resource_blocks),
        )
        rb = radio.interference == "rb"
        gain = np.ascontiguousarray(db_to_lin(-pl))
        tx_w = np.ascontiguousarray(dbm_to_w(tx_dbm))
        threshold = float(db_to_lin(radio.sinr_threshold_db))
        return cls(
            gain_lin=gain,
            tx_w=tx_w,
            is_priority=np.ascontiguousarray(is_priority, dtype=np.bool_),
            noise_w=float(dbm_to_w(radio.noise_dbm_for(k, n))),
            threshold_lin=threshold,
            mu_pr=float(radio.mu_pr),
            mu_nr=float(radio.mu_nr),
            rb=rb,
            blocks=radio.blocks_for(k, n) if rb else 1,
            assign=BLOCK_ASSIGNMENTS.index(radio.block_assignment) + 4 * int(radio.priority_first),
            cond_a=np.ascontiguousarray(threshold / (tx_w * gain)),
            cond_b=np.ascontiguousarray(1.0 / gain),
            class_weight=_class_weights(is_priority, float(radio.mu_pr), float(radio.mu_nr)),
        )

    def scratch(self, num_uavs: int) -> SlotScratch:
        """Fresh working arrays of :func:`~gcqap_mission.learning._fast_kernels.slot`."""
        n, k, r = num_uavs, self.gain_lin.shape[1], max(self.blocks, 1)
        return SlotScratch(
            gain=np.empty((n, k)),
            rx=np.empty((n, k)),
            serving=np.empty(k, dtype=np.int64),
            sinr=np.empty(k),
            outage=np.empty(k, dtype=np.bool_),
            reward=np.empty(n),
            row=np.empty(k),
            per_block=np.empty((n, r)),
            block=np.empty(k, dtype=np.int64),
            counts=np.empty((n, 4), dtype=np.int64),
            occupied=np.empty((n, r), dtype=np.int64),
            members=np.empty(k, dtype=np.int64),
            first=np.empty(r + 1, dtype=np.int64),
            other=np.empty(k),
            fad_rows=np.empty(n, dtype=np.int64),
        )


def _class_weights(is_priority: BoolArray, mu_pr: float, mu_nr: float) -> FloatArray:
    """(K,) each user's weight in the letter's objective ``mu_pr P_pr + mu_nr P_nr`` (eq. (M10)):
    ``mu / K_class`` (0 for a class without users), the kernels' floats (one division each)."""
    pr = np.asarray(is_priority, dtype=bool)
    n_pr = int(pr.sum())
    n_nr = pr.size - n_pr
    c_pr = mu_pr / n_pr if n_pr > 0 else 0.0
    c_nr = mu_nr / n_nr if n_nr > 0 else 0.0
    return np.where(pr, c_pr, c_nr).astype(np.float64)


def block_keys(keys: FloatArray | None, num_users: int, rb: bool) -> FloatArray:
    """(S, K) the block-order keys as the kernels take them; (0, K) when not under "rb"."""
    if not rb or keys is None:
        return np.empty((0, num_users))
    return np.ascontiguousarray(keys, dtype=np.float64)


def block_orders(keys: FloatArray | None, num_users: int, rb: bool) -> IntArray:
    """(S, K) each draw's users in ascending block-order key, ties by index (``kind="stable"``, as
    the kernels' own ``stable_argsort``); (0, K) when not under "rb"."""
    if not rb or keys is None:
        return np.empty((0, num_users), dtype=np.int64)
    return np.ascontiguousarray(np.argsort(keys, axis=1, kind="stable"), dtype=np.int64)


def feasible_csr(env: WaypointEnv) -> tuple[IntArray, IntArray]:
    """The env's feasible moves as CSR (ptr (M+1,), idx): ``idx[ptr[m]:ptr[m+1]] = feasible(m)``."""
    rows = [np.asarray(env.feasible(m), dtype=np.int64) for m in range(env.graph.size)]
    ptr = np.zeros(len(rows) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([r.size for r in rows])
    return ptr, np.concatenate(rows).astype(np.int64)


def _reset_starts(env: WaypointEnv, fading: FloatArray, keys: FloatArray | None) -> IntArray:
    """The first of ``env.reset()``'s draws (its module docstring's contract): the starts.

    Draws ``choice(M, N, replace=False)`` from the env's generator; the kernel then draws the
    fading block ``standard_exponential((T, N, K))`` and, under "rb", ``random((T, K))`` from the
    same generator, into ``fading`` and ``keys``. The env is left at t = 0 with these buffers
    (under "full", ``fading`` holds the last slot's rows once the kernel has run).
    """
    rng = env._rng  # noqa: SLF001 - the env's documented stream, shared by contract
    start = rng.choice(env.graph.size, size=env.num_uavs, replace=False).astype(np.int64)
    env.positions = start.copy()
    env.fading = fading
    env.rb_keys = keys
    env.t = 0
    return start


def train_fast(
    env: WaypointEnv,
    params: LearningParams,
    *,
    exploration: Sequence[np.random.Generator],
    progress: Progress | None = None,
    initial_q: FloatArray | None = None,
    epsilon_start: float = 1.0,
) -> TrainingResult:
    """Independent Q-learning, identical in result to ``train_reference`` (see the module doc)."""
    n, m, t_max = env.num_uavs, env.graph.size, env.slots_per_episode
    k = env.user_xy_m.shape[0]
    tables = SlotTables.build(env.path_loss_table_db, env.is_priority, env.radio, n)
    work = tables.scratch(n)
    ptr, idx = feasible_csr(env)
    q = initial_tables(initial_q, (n, m, m))
    returns = np.zeros(params.episodes)
    no_keys = np.empty((0, k))
    rb = env.radio.interference == "rb"
    fading = np.empty((t_max if rb else 1, n, k))  # "full": one slot's rows, drawn per slot
    keys_buf = np.empty((t_max, k)) if rb else None
    rng = env._rng  # noqa: SLF001 - the env's documented stream; the kernel draws the fading
    u_explore = np.empty((n, t_max))
    u_action = np.empty((n, t_max))
    alpha, gamma = float(params.step_size), float(params.discount)
    team = env.team_reward
    keys = no_keys if keys_buf is None else keys_buf

    def episode(
        start_nodes: IntArray, explore: FloatArray, action: FloatArray, eps: float
    ) -> float:
        """One episode from ``start_nodes`` on ``q``; returns its summed system reward."""
        return float(
            kern.train_episode(
                q,
                start_nodes,
                rng,
                fading,
                keys,
                explore,
                action,
                eps,
                alpha,
                gamma,
                team,
                ptr,
                idx,
                tables,
                work,
            )
        )

    # A 0-slot episode with the real call's types: loads (or compiles) the kernel before the
    # clock starts, draws nothing and leaves q as it is.
    no_slots = np.empty((n, 0))
    episode(np.zeros(n, dtype=np.int64), no_slots, no_slots, 0.0)
    start = time.perf_counter()
    for done in range(params.episodes):
        eps = epsilon_at(done, params, epsilon_start)
        start_nodes = _reset_starts(env, fading, keys_buf)
        for i, g in enumerate(exploration):
            g.random(out=u_explore[i])
        for i, g in enumerate(exploration):
            g.random(out=u_action[i])
        returns[done] = episode(start_nodes, u_explore, u_action, float(eps))
        if progress is not None:
            progress(done + 1, params.episodes)
    return TrainingResult(
        q_tables=q,
        episode_returns=returns,
        wall_time_s=time.perf_counter() - start,
        steps=params.episodes * t_max,
    )


@dataclass(frozen=True, slots=True)
class OracleScorer:
    """The oracle's letter objective of static tuples, by the slot kernel; tables built once.

    ``score(tuples, fading, keys)`` is identical to the numpy scoring in
    :mod:`gcqap_mission.learning.evaluate` for the same draws (under "rb" with a single block per
    cell, up to the last bit of an interference sum: see :mod:`~gcqap_mission.learning._fast_kernels`).
    Building it loads (or compiles) the kernel, so the first score is not numba's start.
    """

    tables: SlotTables

    @classmethod
    def build(
        cls, path_loss_table_db: FloatArray, is_priority: BoolArray, radio: RadioParams, n: int
    ) -> OracleScorer:
        scorer = cls(SlotTables.build(path_loss_table_db, is_priority, radio, n))
        m, k = path_loss_table_db.shape
        # no tuple, the real call's types: loads the kernel
        no_tuple = np.empty((0, n), dtype=np.int64)
        one_draw = np.ones((1, m, k)), np.zeros((1, k)) if scorer.tables.rb else None
        scorer.score(no_tuple, *one_draw)
        scorer.samples(no_tuple, *one_draw)
        return scorer

    def score(
        self, tuples: IntArray, fading: FloatArray, keys: FloatArray | None = None
    ) -> FloatArray:
        t = self.tables
        if t.rb and keys is None:
            raise ValueError("interference='rb' needs the block-order keys")
        k = t.gain_lin.shape[1]
        return kern.oracle_scores(
            np.ascontiguousarray(tuples, dtype=np.int64),
            np.ascontiguousarray(fading, dtype=np.float64),
            np.ascontiguousarray(keys, dtype=np.float64) if t.rb else np.empty((0, k)),
            t,
            t.scratch(tuples.shape[1]),
        )

    def samples(
        self,
        tuples: IntArray,
        fading: FloatArray,
        keys: FloatArray | None = None,
        *,
        orders: IntArray | None = None,
    ) -> FloatArray:
        """(C, S): the letter's objective of each tuple per draw, on conditional outage
        probabilities (the same floats' specification: ``conditional_objective_samples``).
        ``orders`` are :func:`block_orders` of ``keys`` when the caller has them already."""
        t = self.tables
        if t.rb and keys is None:
            raise ValueError("interference='rb' needs the block-order keys")
        k = t.gain_lin.shape[1]
        tup = np.ascontiguousarray(tuples, dtype=np.int64)
        out = np.empty((tup.shape[0], fading.shape[0]))
        draws = np.ascontiguousarray(fading, dtype=np.float64)
        order = block_orders(keys, k, t.rb) if orders is None else orders
        key = block_keys(keys, k, t.rb)

        def rows(span: tuple[int, int]) -> None:  # each tuple's row of ``out`` is its own
            lo, hi = span
            kern.conditional_scores(
                tup[lo:hi], draws, order, key, t, t.scratch(tup.shape[1]), out[lo:hi]
            )

        c = tup.shape[0]
        parts = max(1, min(kernel_threads(), c // _TUPLES_PER_THREAD))
        map_threads(rows, [(c * i // parts, c * (i + 1) // parts) for i in range(parts)])
        return out


def oracle_scores_fast(
    tuples: IntArray,
    path_loss_table_db: FloatArray,
    fading: FloatArray,
    is_priority: BoolArray,
    radio: RadioParams,
    keys: FloatArray | None = None,
) -> FloatArray:
    """One-shot :meth:`OracleScorer.score` (builds the tables for this call)."""
    scorer = OracleScorer(SlotTables.build(path_loss_table_db, is_priority, radio, tuples.shape[1]))
    return scorer.score(tuples, fading, keys)


def eval_slots_fast(
    paths: IntArray,
    path_loss_table_db: FloatArray,
    fading: FloatArray,
    is_priority: BoolArray,
    radio: RadioParams,
    keys: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Slots 1..T of ``paths`` over ``fading.shape[0] // T`` rollouts, ``keys`` (R*T, K) the
    slots' block-order keys under "rb" (None: index order).

    Returns (sinr (R*T, K), reward (R*T, N), outage counts (R*T, 3): priority, non-priority, all),
    each the same floats :func:`~gcqap_mission.model.radio.evaluate_slots` computes.
    """
    n = paths.shape[0]
    b, k = fading.shape[0], path_loss_table_db.shape[1]
    tables = SlotTables.build(path_loss_table_db, is_priority, radio, n)
    if tables.rb and keys is None:
        keys = np.broadcast_to(np.arange(k, dtype=np.float64), (b, k))
    sinr = np.empty((b, k))
    reward = np.empty((b, n))
    counts = np.empty((b, 3), dtype=np.int64)
    kern.eval_slots(
        np.ascontiguousarray(paths, dtype=np.int64),
        np.ascontiguousarray(fading),
        block_orders(keys, k, tables.rb),
        block_keys(keys, k, tables.rb),
        tables,
        tables.scratch(n),
        sinr,
        reward,
        counts,
    )
    return sinr, reward, counts


def steps_per_second(result: TrainingResult) -> float:
    return result.steps / result.wall_time_s if result.wall_time_s > 0 else math.inf


__all__ = [
    "SlotScratch",
    "SlotTables",
    "block_keys",
    "block_orders",
    "eval_slots_fast",
    "feasible_csr",
    "kernel_threads",
    "map_threads",
    "OracleScorer",
    "oracle_scores_fast",
    "steps_per_second",
    "train_fast",
]
