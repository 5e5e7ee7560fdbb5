"""Greedy rollouts, their evaluation under fresh fading, and the static-placement oracle."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from itertools import combinations
from typing import Protocol

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray, IntArray
from gcqap_mission.condensation.graph import WaypointGraph
from gcqap_mission.learning.training import Engine
from gcqap_mission.model.params import RadioParams
from gcqap_mission.model.radio import (
    SlotBatch,
    conditional_outage_probability,
    evaluate_slots,
    path_loss_db,
)
from gcqap_mission.model.scenario import OracleParams, Scenario

# Slots evaluated per vectorised call (bounds memory at about CHUNK * N * K * 8 bytes per array).
_CHUNK_SLOTS = 4096


def start_waypoints(graph: WaypointGraph, launch_xy_m: FloatArray) -> IntArray:
    """Nearest waypoint to each launch point, distinct, assigned in UAV order."""
    taken: set[int] = set()
    out = []
    for p in np.asarray(launch_xy_m, dtype=np.float64):
        order = np.argsort(np.hypot(*(graph.points_m - p).T), kind="stable")
        node = next(int(v) for v in order if int(v) not in taken)
        taken.add(node)
        out.append(node)
    return np.array(out, dtype=np.int64)


def greedy_rollout(
    q_tables: FloatArray, graph: WaypointGraph, start: IntArray, slots: int
) -> IntArray:
    """(N, T + 1) waypoint indices of the greedy policy (ties -> lowest index) from ``start``."""
    n = q_tables.shape[0]
    path = np.empty((n, slots + 1), dtype=np.int64)
    path[:, 0] = start
    for t in range(slots):
        for i in range(n):
            s = int(path[i, t])
            feas = graph.neighbours(s)
            path[i, t + 1] = feas[int(np.argmax(q_tables[i, s, feas]))]
    return path


@dataclass(frozen=True, slots=True)
class Evaluation:
    """Outage and rate of a set of UAV paths over rollouts with fresh fading."""

    outage_priority: float  # mean fraction of priority users in outage (nan: no priority user)
    outage_non_priority: float
    outage_network: float
    outage_priority_std: float  # standard deviation over rollouts
    outage_non_priority_std: float
    outage_network_std: float
    mean_rate_bps: float  # per user and slot
    mean_system_reward: float  # per slot
    rollouts: int
    slots: int

    def objective(self, mu_pr: float, mu_nr: float) -> float:
        """The letter's per-slot objective ``mu_pr P_pr + mu_nr P_nr`` (a missing class counts 0)."""
        return mu_pr * _nz(self.outage_priority) + mu_nr * _nz(self.outage_non_priority)


def _nz(x: float) -> float:
    return 0.0 if math.isnan(x) else x


def _evaluate_chunks(
    pl_bnk: FloatArray,
    fading: FloatArray,
    is_priority: BoolArray,
    radio: RadioParams,
    keys: FloatArray | None,
) -> list[SlotBatch]:
    out = []
    for lo in range(0, pl_bnk.shape[0], _CHUNK_SLOTS):
        hi = lo + _CHUNK_SLOTS
        out.append(
            evaluate_slots(
                pl_bnk[lo:hi],
                fading[lo:hi],
                is_priority,
                radio,
                rb_keys=None if keys is None else keys[lo:hi],
            )
        )
    return out


def _rollout_draws(
    rng: np.random.Generator, slots: int, n: int, k: int, radio: RadioParams
) -> tuple[FloatArray, FloatArray | None]:
    """The evaluation's draws of ``slots`` slots: fading (slots, N, K), then block keys (slots, K)
    under ``interference="rb"``."""
    fading = rng.standard_exponential((slots, n, k))
    keys = rng.random((slots, k)) if radio.interference == "rb" else None
    return fading, keys


def slot_path_loss_tables(
    points_m: FloatArray,
    user_xy_m: FloatArray,
    *,
    altitude_m: float,
    radio: RadioParams,
) -> FloatArray:
    """Large-scale loss from a UAV above every waypoint to every user at every slot: (T + 1, M, K)
    dB for the users' positions ``user_xy_m`` (T + 1, K, 2) at slots 0..T (docs/MODEL.md (M18))."""
    xy = np.asarray(user_xy_m, dtype=np.float64)
    return np.stack(
        [path_loss_db(points_m, xy[t], altitude_m=altitude_m, params=radio) for t in range(len(xy))]
    )


def moving_user_tables(scenario: Scenario, points_m: FloatArray, slots: int) -> FloatArray | None:
    """:func:`slot_path_loss_tables` of the scenario's users at slots 0..``slots`` when they move
    (``scenario.mobility``), None for static users (the (M, K) table then serves every slot)."""
    if scenario.mobility is None:
        return None
    return slot_path_loss_tables(
        points_m,
        scenario.user_positions(slots),
        altitude_m=scenario.altitude_m,
        radio=scenario.radio,
    )


def _slot_losses(path_loss_table_db: FloatArray, paths: IntArray) -> FloatArray:
    """(T, N, K): the loss at slots 1..T of ``paths`` (N, T+1) from each UAV's waypoint to every
    user, from an (M, K) table (static users) or (T' + 1, M, K) tables (moving users, T' >= T)."""
    t1 = paths.shape[1]
    if path_loss_table_db.ndim == 3:  # slot t: the users where they are then
        if path_loss_table_db.shape[0] < t1:
            raise ValueError(f"{path_loss_table_db.shape[0]} slot tables for {t1} slots")
        return path_loss_table_db[np.arange(1, t1)[:, None], paths[:, 1:].T]
    return path_loss_table_db[paths[:, 1:].T]


def evaluate_paths(
    paths: IntArray,
    path_loss_table_db: FloatArray,
    is_priority: BoolArray,
    radio: RadioParams,
    *,
    rollouts: int,
    rng: np.random.Generator,
    engine: Engine = "fast",
) -> Evaluation:
    """Evaluate slots 1..T of ``paths`` (N, T+1) over ``rollouts`` fresh fading draws.

    ``path_loss_table_db`` is (M, K) for static users, or (T' + 1, M, K) with T' >= T, the loss at
    each slot for moving users (:func:`slot_path_loss_tables`): slot t of the paths is then
    evaluated with the users where they are at slot t (docs/MODEL.md (M18)). Stream:
    ``rng.standard_exponential((R * T, N, K))``, then ``rng.random((R * T, K))`` under
    ``interference="rb"``. ``engine="fast"`` evaluates the slots in a numba kernel for static
    users (the same per-slot floats; the reductions below are shared), else with
    :func:`evaluate_slots`.
    """
    n, t1 = paths.shape
    slots = t1 - 1
    k = path_loss_table_db.shape[-1]
    moving = path_loss_table_db.ndim == 3
    if moving and path_loss_table_db.shape[0] < t1:
        raise ValueError(f"{path_loss_table_db.shape[0]} slot tables for {t1} slots")
    fading, keys = _rollout_draws(rng, rollouts * slots, n, k, radio)
    if engine == "fast" and not moving:
        from gcqap_mission.learning.fast import eval_slots_fast  # numba loads when needed

        sinr, reward, counts = eval_slots_fast(
            paths, path_loss_table_db, fading, is_priority, radio, keys
        )
        k_users = path_loss_table_db.shape[-1]
        bandwidth_hz = (
            radio.bandwidth_hz / radio.blocks_for(k_users, n)
            if radio.interference == "rb"
            else radio.bandwidth_hz
        )
        pr = np.asarray(is_priority, dtype=bool)
        n_prio = int(pr.sum())
        n_non = k - n_prio
        nan = np.full(rollouts * slots, np.nan)
        cat = {
            "outage_priority": counts[:, 0] / n_prio if n_prio else nan,
            "outage_non_priority": counts[:, 1] / n_non if n_non else nan,
            "outage_network": counts[:, 2] / k,
            "rate_bps": bandwidth_hz * np.log2(1.0 + sinr),
            "reward": reward,
        }
    else:
        pl_all = np.tile(_slot_losses(path_loss_table_db, paths), (rollouts, 1, 1))  # (R*T, N, K)
        batches = _evaluate_chunks(pl_all, fading, is_priority, radio, keys)
        cat = {
            f: np.concatenate([getattr(b, f) for b in batches])
            for f in (
                "outage_priority",
                "outage_non_priority",
                "outage_network",
                "rate_bps",
                "reward",
            )
        }
    per_roll = {
        f: cat[f].reshape(rollouts, slots).mean(axis=1)
        for f in ("outage_priority", "outage_non_priority", "outage_network")
    }
    return Evaluation(
        outage_priority=float(per_roll["outage_priority"].mean()),
        outage_non_priority=float(per_roll["outage_non_priority"].mean()),
        outage_network=float(per_roll["outage_network"].mean()),
        outage_priority_std=float(per_roll["outage_priority"].std()),
        outage_non_priority_std=float(per_roll["outage_non_priority"].std()),
        outage_network_std=float(per_roll["outage_network"].std()),
        mean_rate_bps=float(cat["rate_bps"].mean()),
        mean_system_reward=float(cat["reward"].sum(axis=1).mean()),
        rollouts=rollouts,
        slots=slots,
    )


@dataclass(frozen=True, slots=True)
class SlotReplay:
    """Slot by slot, what the evaluation of a set of paths saw (slots 1..T; shapes T slots, K users).

    Each user's serving UAV (the largest received power, eq. (M4) of docs/MODEL.md) changes with the
    fading draw, so the association is the UAV that served the user in most rollouts.
    """

    serving: IntArray  # (T, K) UAV serving the user in most rollouts (ties -> lowest index)
    serving_share: FloatArray  # (T, K) fraction of the rollouts in which that UAV served it
    outage: FloatArray  # (T, K) fraction of the rollouts in which the user was in outage
    outage_priority: FloatArray  # (T,) mean over rollouts (nan: no priority user)
    outage_non_priority: FloatArray  # (T,) mean over rollouts (nan: no non-priority user)
    outage_network: FloatArray  # (T,) mean over rollouts
    rollouts: int


def replay_paths(
    paths: IntArray,
    path_loss_table_db: FloatArray,
    is_priority: BoolArray,
    radio: RadioParams,
    *,
    rollouts: int,
    rng: np.random.Generator,
) -> SlotReplay:
    """Per-slot association and outage of ``paths`` (N, T+1) over ``rollouts`` fading draws.

    ``path_loss_table_db`` as :func:`evaluate_paths` takes it ((M, K), or per-slot tables of
    moving users). The draws are :func:`evaluate_paths`'s (same stream, same order), so with a
    generator in the same state the per-slot outages average, over the slots, to its
    :class:`Evaluation`.
    """
    n, t1 = paths.shape
    slots = t1 - 1
    k = path_loss_table_db.shape[-1]
    fading, keys = _rollout_draws(rng, rollouts * slots, n, k, radio)
    pl = np.tile(_slot_losses(path_loss_table_db, paths), (rollouts, 1, 1))  # (R*T, N, K)
    batches = _evaluate_chunks(pl, fading, is_priority, radio, keys)
    serving = np.concatenate([b.serving for b in batches]).reshape(rollouts, slots, k)
    outage = np.concatenate([b.outage for b in batches]).reshape(rollouts, slots, k)
    counts = np.stack([(serving == i).sum(axis=0) for i in range(n)], axis=-1)  # (T, K, N)

    def per_slot(field: str) -> FloatArray:
        x = np.concatenate([getattr(b, field) for b in batches]).reshape(rollouts, slots)
        return x.mean(axis=0)

    return SlotReplay(
        serving=counts.argmax(axis=-1),
        serving_share=counts.max(axis=-1) / rollouts,
        outage=outage.mean(axis=0),
        outage_priority=per_slot("outage_priority"),
        outage_non_priority=per_slot("outage_non_priority"),
        outage_network=per_slot("outage_network"),
        rollouts=rollouts,
    )


@dataclass(frozen=True, slots=True)
class OracleResult:
    """The best static placement of the N UAVs on the graph's waypoints."""

    waypoints: tuple[int, ...]
    evaluation: Evaluation
    tuples_scored: int
    exhaustive: bool
    wall_time_s: float
    # The race on fresh draws that picked the winner (the letter's objective, mu_pr P_pr + mu_nr P_nr)
    objective: float = math.nan  # the winner's, mean over the race draws
    objective_se: float = math.nan  # its standard error
    runner_up_gap: float = math.nan  # runner-up's objective minus the winner's (paired draws)
    runner_up_gap_se: float = math.nan
    candidates_raced: int = 0


def fading_rows(tup: IntArray, num_waypoints: int) -> IntArray:
    """The rows of the common draws (S, M, K) each UAV of a static placement takes its fading from.

    A UAV's row is its waypoint's (common random numbers across placements), except for a UAV on a
    waypoint an earlier UAV of the tuple holds already: it takes the lowest row no UAV of the tuple
    uses, so that co-located UAVs fade independently, as two UAVs do (with one row they would be
    one UAV twice: equal gains, and (M12) would count the copy's gain as the user's own).
    """
    rows = np.array(tup, dtype=np.int64)
    taken = set(int(v) for v in rows)
    spare = (r for r in range(num_waypoints) if r not in taken)
    seen: set[int] = set()
    for i, w in enumerate(rows.tolist()):
        if w in seen:
            rows[i] = next(spare)
        seen.add(w)
    return rows


def indicator_objective_scores(
    tuples: IntArray,
    table: FloatArray,
    fading: FloatArray,
    keys: FloatArray | None,
    is_priority: BoolArray,
    radio: RadioParams,
) -> FloatArray:
    """Letter objective of each static tuple (C, N) under common fading (S, M, K): (C,).

    The numpy specification of the indicator scoring (outage counted per draw); the oracle scores
    with conditional outage probabilities (:func:`conditional_objective_samples`).
    """
    s = fading.shape[0]
    scores = np.empty(tuples.shape[0])
    per = max(1, _CHUNK_SLOTS // s)
    for lo in range(0, tuples.shape[0], per):
        tup = tuples[lo : lo + per]  # (c, N)
        c = tup.shape[0]
        pl = np.repeat(table[tup], s, axis=0)  # (c*S, N, K)
        rows = np.stack([fading_rows(t, fading.shape[1]) for t in tup])  # (C, N)
        fad = fading[:, rows, :].transpose(1, 0, 2, 3).reshape(c * s, tup.shape[1], -1)
        kk = None if keys is None else np.tile(keys, (c, 1))
        out = evaluate_slots(pl, fad, is_priority, radio, rb_keys=kk)
        pr = np.nan_to_num(out.outage_priority).reshape(c, s).mean(axis=1)
        nr = np.nan_to_num(out.outage_non_priority).reshape(c, s).mean(axis=1)
        scores[lo : lo + c] = radio.mu_pr * pr + radio.mu_nr * nr
    return scores


def conditional_objective_samples(
    tuples: IntArray,
    table: FloatArray,
    fading: FloatArray,
    keys: FloatArray | None,
    is_priority: BoolArray,
    radio: RadioParams,
) -> FloatArray:
    """(C, S): the letter's objective of each static tuple (C, N) per common draw (S, M, K), each
    user's outage counted as its conditional probability (docs/MODEL.md eq. (M12)).

    The numpy specification of the oracle's scoring kernel (``OracleScorer.samples``).
    """
    c_tuples, n = tuples.shape
    s = fading.shape[0]
    pr = np.asarray(is_priority, dtype=bool)
    n_pr, n_nr = int(pr.sum()), int((~pr).sum())
    out = np.empty((c_tuples, s))
    for c in range(c_tuples):
        tup = tuples[c]
        pl = np.broadcast_to(table[tup], (s, n, table.shape[1]))
        p = conditional_outage_probability(
            pl,
            fading[:, fading_rows(tup, fading.shape[1]), :],
            radio,
            rb_keys=keys,
            is_priority=pr,
        )
        f_pr = p[:, pr].sum(axis=1) / n_pr if n_pr else np.zeros(s)
        f_nr = p[:, ~pr].sum(axis=1) / n_nr if n_nr else np.zeros(s)
        out[c] = radio.mu_pr * f_pr + radio.mu_nr * f_nr
    return out


class _Scorer(Protocol):
    def samples(
        self, tuples: IntArray, fading: FloatArray, keys: FloatArray | None = None
    ) -> FloatArray: ...


@dataclass(frozen=True, slots=True)
class _NumpyScorer:
    """The oracle's scoring on the numpy specification (``engine="reference"``)."""

    table: FloatArray
    is_priority: BoolArray
    radio: RadioParams

    def samples(
        self, tuples: IntArray, fading: FloatArray, keys: FloatArray | None = None
    ) -> FloatArray:
        return conditional_objective_samples(
            tuples, self.table, fading, keys, self.is_priority, self.radio
        )


@dataclass(frozen=True, slots=True)
class _Race:
    best: tuple[int, ...]
    scored: int
    exhaustive: bool
    objective: float
    objective_se: float
    gap: float
    gap_se: float
    raced: int


def placement_descent(
    score: Callable[[IntArray], FloatArray],
    start: IntArray,
    start_score: float,
    num_waypoints: int,
    *,
    seen: dict[tuple[int, ...], float] | None = None,
) -> tuple[IntArray, float, int]:
    """Coordinate descent over placements: each UAV in turn moved to the waypoint (not held by
    another) whose placement ``score`` rates lowest, the others held, until none moves.

    ``score`` maps (T, N) placements to (T,) objectives; every placement scored is written to
    ``seen`` (sorted tuple -> score) when given. Returns the placement (sorted), its score and
    the number of placements scored.
    """
    cur, cur_score, scored = start, start_score, 0
    improved = True
    while improved:
        improved = False
        for i in range(cur.size):
            others = np.delete(cur, i)
            cands = np.setdiff1d(np.arange(num_waypoints), others)
            trial = np.repeat(cur[None], cands.size, axis=0)
            trial[:, i] = cands
            sc = score(trial)
            scored += cands.size
            if seen is not None:
                for t, v in zip(trial, sc, strict=True):
                    seen[tuple(sorted(int(x) for x in t))] = float(v)
            j = int(np.argmin(sc))
            if sc[j] < cur_score - 1e-12:
                cur, cur_score, improved = np.sort(trial[j]), float(sc[j]), True
    return cur, cur_score, scored


def _best_placement(
    scorer: _Scorer,
    m: int,
    k: int,
    *,
    num_uavs: int,
    params: OracleParams,
    rng: np.random.Generator,
    rb: bool,
) -> _Race:
    """Steps 1 and 2 of :func:`static_oracle` (screening, then the race) on ``scorer``."""
    fading = rng.standard_exponential((params.fading_samples, m, k))
    keys = rng.random((params.fading_samples, k)) if rb else None
    n_tuples = math.comb(m, num_uavs)
    screened: dict[tuple[int, ...], float] = {}
    if n_tuples <= params.exhaustive_limit:
        tuples = np.array(list(combinations(range(m), num_uavs)), dtype=np.int64).reshape(
            -1, num_uavs
        )
        scores = scorer.samples(tuples, fading, keys).mean(axis=1)
        screened = {
            tuple(int(v) for v in t): float(sc) for t, sc in zip(tuples, scores, strict=True)
        }
        scored, exhaustive = len(tuples), True
    else:
        scored, exhaustive = 0, False
        for _ in range(params.restarts):
            cur = np.sort(rng.choice(m, size=num_uavs, replace=False))
            cur_score = float(scorer.samples(cur[None], fading, keys).mean())
            screened[tuple(int(v) for v in cur)] = cur_score

            def score(trial: IntArray) -> FloatArray:
                return scorer.samples(trial, fading, keys).mean(axis=1)

            _, _, n_scored = placement_descent(score, cur, cur_score, m, seen=screened)
            scored += n_scored
    # the race: leading candidates (ties by tuple order) on fresh draws
    leaders = sorted(screened.items(), key=lambda kv: (kv[1], kv[0]))[: params.race_candidates]
    cand = np.array([t for t, _ in leaders], dtype=np.int64).reshape(-1, num_uavs)
    per_draw = np.empty((cand.shape[0], params.race_samples))
    for lo in range(0, params.race_samples, 128):
        hi = min(lo + 128, params.race_samples)
        f = rng.standard_exponential((hi - lo, m, k))
        kk = rng.random((hi - lo, k)) if rb else None
        per_draw[:, lo:hi] = scorer.samples(cand, f, kk)
    means = per_draw.mean(axis=1)
    order = np.argsort(means, kind="stable")
    win = int(order[0])
    best = tuple(int(v) for v in cand[win])
    s2 = params.race_samples
    objective_se = float(per_draw[win].std(ddof=1) / math.sqrt(s2))
    if cand.shape[0] > 1:
        diff = per_draw[int(order[1])] - per_draw[win]
        gap, gap_se = float(diff.mean()), float(diff.std(ddof=1) / math.sqrt(s2))
    else:
        gap, gap_se = math.nan, math.nan
    return _Race(
        best, scored, exhaustive, float(means[win]), objective_se, gap, gap_se, int(cand.shape[0])
    )


def slot_oracle_paths(
    slot_tables_db: FloatArray,
    is_priority: BoolArray,
    radio: RadioParams,
    *,
    num_uavs: int,
    params: OracleParams,
    rng: np.random.Generator,
    engine: Engine = "fast",
) -> IntArray:
    """(N, T + 1) the best placement of each slot for its users: :func:`static_oracle`'s
    screening and race on slot t's table ``slot_tables_db[t]`` (T + 1, M, K), slot by slot (slot 0
    too). Unconstrained by flight between slots: a bound for moving users (docs/REPLANNING.md).

    Stream: per slot, :func:`static_oracle`'s draws of steps 1 and 2 in its order.
    """
    t1, m, k = slot_tables_db.shape
    rb = radio.interference == "rb"
    out = np.empty((num_uavs, t1), dtype=np.int64)
    for t in range(t1):
        table = np.ascontiguousarray(slot_tables_db[t])
        scorer: _Scorer
        if engine == "fast":
            from gcqap_mission.learning.fast import OracleScorer  # numba loads when needed

            scorer = OracleScorer.build(table, is_priority, radio, num_uavs)
        else:
            scorer = _NumpyScorer(table, is_priority, radio)
        race = _best_placement(scorer, m, k, num_uavs=num_uavs, params=params, rng=rng, rb=rb)
        out[:, t] = race.best
    return out


def static_oracle(
    graph: WaypointGraph,
    path_loss_table_db: FloatArray,
    is_priority: BoolArray,
    radio: RadioParams,
    *,
    num_uavs: int,
    params: OracleParams,
    slots: int,
    rollouts: int,
    rng: np.random.Generator,
    engine: Engine = "fast",
    evaluation_table_db: FloatArray | None = None,
) -> OracleResult:
    """Best static placement by the letter's objective, picked by a race on fresh draws.

    1. Screening: every tuple of distinct waypoints is scored on the same ``fading_samples`` draws
       (common random numbers) with conditional outage probabilities (eq. (M12), far less noise
       than counting outages), exhaustively when C(M, N) <= ``exhaustive_limit``; otherwise by
       coordinate-descent local search (move one UAV to the waypoint that lowers the score most,
       until none does) from ``restarts`` random tuples.
    2. Race: the ``race_candidates`` best-screened tuples are scored again on ``race_samples``
       fresh common draws; the lowest mean wins. The screening's winner-of-many bias does not
       reach the race (its draws are independent of the screening), and the result states the
       winner's standard error and its paired margin over the runner-up.
    3. The winner is evaluated on fresh fading like a plan's trajectories (outage indicators), on
       ``evaluation_table_db`` if given (the per-slot tables of moving users, as the plan is),
       else on ``path_loss_table_db``.

    Stream: ``rng.standard_exponential((S, M, K))``, ``rng.random((S, K))`` under "rb", the local
    search's random starts, then per chunk of at most 128 race draws ``standard_exponential`` and
    ``random`` likewise, then the final evaluation's draws. ``engine="reference"`` scores with
    :func:`conditional_objective_samples` (numpy; the kernel's floats up to rounding).
    """
    m, k = path_loss_table_db.shape
    rb = radio.interference == "rb"
    scorer: _Scorer
    if engine == "fast":
        from gcqap_mission.learning.fast import OracleScorer  # numba loads when needed

        # the kernel, loaded before the clock starts
        scorer = OracleScorer.build(path_loss_table_db, is_priority, radio, num_uavs)
    else:
        scorer = _NumpyScorer(path_loss_table_db, is_priority, radio)
    start = time.perf_counter()
    race = _best_placement(scorer, m, k, num_uavs=num_uavs, params=params, rng=rng, rb=rb)
    best = race.best
    paths = np.repeat(np.array(best, dtype=np.int64)[:, None], slots + 1, axis=1)
    table = path_loss_table_db if evaluation_table_db is None else evaluation_table_db
    evaluation = evaluate_paths(
        paths, table, is_priority, radio, rollouts=rollouts, rng=rng, engine=engine
    )
    return OracleResult(
        waypoints=best,
        evaluation=evaluation,
        tuples_scored=race.scored,
        exhaustive=race.exhaustive,
        wall_time_s=time.perf_counter() - start,
        objective=race.objective,
        objective_se=race.objective_se,
        runner_up_gap=race.gap,
        runner_up_gap_se=race.gap_se,
        candidates_raced=race.raced,
    )


__all__ = [
    "Evaluation",
    "OracleResult",
    "SlotReplay",
    "conditional_objective_samples",
    "indicator_objective_scores",
    "evaluate_paths",
    "fading_rows",
    "moving_user_tables",
    "slot_oracle_paths",
    "slot_path_loss_tables",
    "greedy_rollout",
    "replay_paths",
    "start_waypoints",
    "static_oracle",
]
