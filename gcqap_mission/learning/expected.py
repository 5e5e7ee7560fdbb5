"""The expected-reward learner: independent Q-learning that reaches the best placement the graph allows.

The letter's learner (:mod:`~gcqap_mission.learning.trainer`) learns from one fresh fading draw per
slot: its rewards are so noisy that the differences between neighbouring moves drown (docs/MODEL.md,
"Learning"). This learner keeps the method, one Q-table per UAV over its own waypoint, epsilon-greedy
over feasible moves, the TD update of eq. (M15), and changes the learning signal (``reward =
"objective"``, ``reward_samples = S``):

- every UAV learns from minus the letter's objective ``mu_pr P_pr + mu_nr P_nr`` (eq. (M10)) of the
  joint placement, so no UAV gains by serving nobody and the learner optimises what the oracle
  measures;
- that reward is its expectation over S common draws (the same draws for every placement, so
  comparisons between moves are not fading noise), each user's outage counted as its conditional
  probability given the draw but its own signal fading (eq. (M12), a Rao-Blackwellisation: 2-10x
  less variance than the outage indicator, same mean); values are cached per joint placement;
- ``restarts`` independent runs (fewer for fleets above ``restarts_fleet`` where that is set:
  ``LearningParams.runs``) share the cache; the plan keeps the run whose greedy rollout from the
  launch waypoints earns the most (by the same expected reward), the first among equals; a run
  whose rollout earns the bound 0 (no user in outage on any draw) ends the restarts, since no
  later run could be kept instead;
- ``settle``: a greedy rollout ends in a cycle of joint placements (the policies are deterministic);
  with static users a placement's reward does not change with time, so holding the cycle's best
  placement earns at least the cycle's mean: the rollout holds it instead of flying back and forth.

Random streams: from ``rng`` (the env's "training" stream) the S draws ``standard_exponential((S, M,
K))`` and under "rb" ``random((S, K))``, then per run the episode starts (the first N of
``argsort(random((E, M)))`` per episode); from each UAV's exploration generator per run
``u_explore = random((E, T))`` then ``u_action = random((E, T))``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from gcqap_mission._typing import FloatArray, IntArray
from gcqap_mission.errors import ConfigError
from gcqap_mission.learning import _fast_kernels as kern
from gcqap_mission.learning.env import WaypointEnv
from gcqap_mission.learning.evaluate import greedy_rollout
from gcqap_mission.learning.fast import SlotTables, block_keys, block_orders, feasible_csr
from gcqap_mission.learning.trainer import train
from gcqap_mission.learning.training import (
    Engine,
    Progress,
    TrainingResult,
    epsilon_at,
    initial_tables,
)
from gcqap_mission.model.scenario import LearningParams

_EPISODES_PER_CALL = 100  # progress granularity
_DENSE_LIMIT = 2**21  # placements kept in dense arrays (3 x 16 MiB) rather than behind a hash table
# draws scoring a placement at its first visit: one, so that a step costs about one scoring of
# the joint placement however rarely placements repeat (against four, on dev seeds 1000-1003,
# uncoordinated blocks: training 1.8x faster at 6 UAVs with the same outage on three seeds of
# four; at 3 UAVs, seeds 1000-1007, the same time and outage within a few 1e-3)
_FIRST_DRAWS = 1


class PlacementStore(NamedTuple):
    """The kernels' ``store`` bundle: the values stored per joint placement and the common draws
    they are scored on (:func:`~gcqap_mission.learning._fast_kernels.placement_reward`).

    The arrays are updated in place by the kernels; one store is shared by every run of a plan.
    Where the placements are too many for a dense store, an open-addressing hash table in two
    arrays (``table_keys``, ``table_slots``) maps a placement's key to its slot: a lookup is a
    multiply and a load or two (numba's typed Dict took about 0.25 us, a twentieth of a 12-UAV
    step). Slots are taken in first-visit order, the values are the same whichever index.
    """

    dense: bool  # the store is indexed by the key itself (M^N slots)
    sums: FloatArray  # (C,) summed objective of the draws used so far, per slot
    used: IntArray  # (C,) draws used
    visits: IntArray  # (C,) lookups
    counter: IntArray  # (1,) slots taken (hash store)
    table_keys: IntArray  # (H,) placement key per table entry, -1 where empty; H = 2^b (or 1)
    table_slots: IntArray  # (H,) the entry's store slot
    table_shift: int  # 64 - b: the entry of a key is the top b bits of key * 2^64 / phi
    first: int  # draws at a placement's first visit
    fading: FloatArray  # (S, M, K) the common draws, S the most a placement is scored on
    orders: IntArray  # (S, K) block orders of the draws under "rb", else (0, K)
    keys: FloatArray  # (S, K) the draws' block-order keys under "rb", else (0, K)


class PlacementValues:
    """Minus the expected objective of joint placements on common draws, stored per placement and
    refined with use (:func:`~gcqap_mission.learning._fast_kernels.placement_reward`)."""

    def __init__(
        self, env: WaypointEnv, fading: FloatArray, keys: FloatArray | None, *, capacity: int
    ) -> None:
        m, n = env.graph.size, env.num_uavs
        if n * math.log2(max(m, 2)) >= 62:
            raise ConfigError(
                f"{m} waypoints and {n} UAVs have too many joint placements to key; "
                "leave learning.reward_samples unset (the letter's learner)",
                field="learning.reward_samples",
            )
        self.tables = SlotTables.build(env.path_loss_table_db, env.is_priority, env.radio, n)
        k = env.user_xy_m.shape[0]
        draws = np.ascontiguousarray(fading, dtype=np.float64)
        # a dense store where it is small (a lookup is then a load, not a hash probe)
        dense = m**n <= _DENSE_LIMIT
        slots = m**n if dense else min(capacity, math.comb(m + n - 1, n))
        bits = 0 if dense else max(1, (2 * slots - 1).bit_length())  # at most half full
        self.store = PlacementStore(
            dense=dense,
            sums=np.zeros(slots),
            used=np.zeros(slots, dtype=np.int64),
            visits=np.zeros(slots, dtype=np.int64),
            counter=np.zeros(1, dtype=np.int64),
            table_keys=np.full(1 << bits, -1, dtype=np.int64),
            table_slots=np.zeros(1 << bits, dtype=np.int64),
            table_shift=64 - bits,
            first=min(_FIRST_DRAWS, draws.shape[0]),
            fading=draws,
            orders=block_orders(keys, k, self.tables.rb),
            keys=block_keys(keys, k, self.tables.rb),
        )
        self.work = self.tables.scratch(n)  # the plan's own: its calls run on one thread
        self._srt = np.empty(n, dtype=np.int64)
        self._scratch = np.empty(draws.shape[0])

    @property
    def evaluated(self) -> int:
        """Distinct joint placements scored so far."""
        return int(np.count_nonzero(self.store.used))

    @property
    def draws_used(self) -> int:
        """Placement-draw evaluations so far."""
        return int(self.store.used.sum())

    def reward(self, placement: IntArray) -> float:
        """Minus the expected objective of ``placement`` (N waypoints, any order)."""
        pos = np.ascontiguousarray(placement, dtype=np.int64)
        return float(
            kern.placement_reward(pos, self._srt, self.store, self.tables, self.work, self._scratch)
        )

    def path_reward(self, paths: IntArray) -> float:
        """Summed reward of slots 1..T of ``paths`` (N, T + 1)."""
        return sum(self.reward(paths[:, t]) for t in range(1, paths.shape[1]))


def settle(paths: IntArray, values: PlacementValues) -> IntArray:
    """The greedy rollout with its final cycle of joint placements replaced by a hold at the
    cycle's best placement (the first one reached of the best); ``paths`` if it ends holding."""
    slots = paths.shape[1] - 1
    seen: dict[tuple[int, ...], int] = {}
    for t in range(slots + 1):
        state = tuple(int(v) for v in paths[:, t])
        if state in seen:
            t0 = seen[state]
            break
        seen[state] = t
    else:
        return paths  # no repeat within the horizon
    cycle = [paths[:, j] for j in range(t0, t)]
    if len(cycle) == 1:
        return paths
    # With static users the reward of a placement does not change with time, so the best placement
    # of a cycle earns at least the cycle's mean: flying the cycle never pays more than holding it.
    best = int(np.argmax([values.reward(c) for c in cycle]))
    hold_from = t0 + best
    out = paths.copy()
    out[:, hold_from:] = paths[:, hold_from][:, None]
    return out


@dataclass(frozen=True, slots=True)
class ExpectedTraining:
    training: TrainingResult  # the kept run's Q-tables and returns
    paths: IntArray  # (N, T + 1) its greedy rollout from the start waypoints (settled if asked)
    placements_evaluated: int
    draws_used: int  # placement-draw evaluations of the expected reward
    run_rewards: tuple[float, ...]  # each run's greedy-rollout reward (the runs trained)


def train_expected(
    env: WaypointEnv,
    params: LearningParams,
    *,
    rng: np.random.Generator,
    exploration: Sequence[np.random.Generator],
    start: IntArray,
    progress: Progress | None = None,
    initial_q: FloatArray | None = None,
    epsilon_start: float = 1.0,
) -> ExpectedTraining:
    """Train ``params.runs(N)`` runs on the expected team objective; keep the best (see module).

    A warm start begins every run from ``initial_q`` (N, M, M; default zeros) with exploration
    ``epsilon_start * decay^episode`` (default 1, the cold schedule of (M14))."""
    if params.reward_samples is None:
        raise ConfigError("the expected-reward learner needs reward_samples", field="learning")
    n, m, t_max = env.num_uavs, env.graph.size, env.slots_per_episode
    k = env.user_xy_m.shape[0]
    fading = rng.standard_exponential((params.reward_samples, m, k))
    keys = rng.random((params.reward_samples, k)) if env.radio.interference == "rb" else None
    episodes = params.episodes
    restarts = params.runs(n)
    values = PlacementValues(
        env, fading, keys, capacity=restarts * (episodes + 1) * t_max + t_max + 1
    )
    ptr, idx = feasible_csr(env)
    eps = np.array([epsilon_at(e, params, epsilon_start) for e in range(episodes)])
    alpha, gamma = float(params.step_size), float(params.discount)

    def run_episodes(
        q: FloatArray,
        starts: IntArray,
        u_explore: FloatArray,
        u_action: FloatArray,
        lo: int,
        hi: int,
    ) -> FloatArray:
        """Episodes ``lo:hi`` of a run on ``q``; returns their summed rewards."""
        out = np.zeros(hi - lo)
        kern.train_expected(
            q,
            starts[lo:hi],
            np.ascontiguousarray(u_explore[:, lo:hi]),
            np.ascontiguousarray(u_action[:, lo:hi]),
            eps[lo:hi],
            alpha,
            gamma,
            ptr,
            idx,
            values.store,
            values.tables,
            values.work,
            out,
        )
        return out

    # nothing to do, the real call's types: loads (or compiles) the kernel before the clock starts
    no_run = np.empty((n, 0, t_max))
    run_episodes(np.zeros((n, m, m)), np.zeros((0, n), dtype=np.int64), no_run, no_run, 0, 0)
    values.reward(np.asarray(start, dtype=np.int64))  # loads placement_reward too
    clock = time.perf_counter()
    total = restarts * episodes
    best: tuple[float, FloatArray, FloatArray, IntArray] | None = None
    run_rewards = []
    for run in range(restarts):
        q = initial_tables(initial_q, (n, m, m))
        starts = np.argsort(rng.random((episodes, m)), axis=1, kind="stable")[:, :n]
        starts = np.ascontiguousarray(starts, dtype=np.int64)
        u_explore = np.stack([g.random((episodes, t_max)) for g in exploration])
        u_action = np.stack([g.random((episodes, t_max)) for g in exploration])
        returns = np.zeros(episodes)
        for lo in range(0, episodes, _EPISODES_PER_CALL):
            hi = min(lo + _EPISODES_PER_CALL, episodes)
            returns[lo:hi] = run_episodes(q, starts, u_explore, u_action, lo, hi)
            if progress is not None:
                progress(run * episodes + hi, total)
        paths = greedy_rollout(q, env.graph, start, t_max)
        earned = values.path_reward(paths)
        run_rewards.append(earned)
        if best is None or earned > best[0]:
            best = (earned, q, returns, paths)
        if earned >= 0.0:
            # the bound: no user in outage on any draw of any slot (the objective is >= 0); a
            # later run can only tie, and ties keep the earlier run: the same plan, sooner
            break
    assert best is not None  # restarts >= 1
    _, q, returns, paths = best
    if progress is not None and len(run_rewards) < restarts:
        progress(total, total)
    if params.settle:
        paths = settle(paths, values)
    wall = time.perf_counter() - clock
    return ExpectedTraining(
        training=TrainingResult(
            q_tables=q,
            episode_returns=returns,
            wall_time_s=wall,
            steps=len(run_rewards) * episodes * t_max,
        ),
        paths=paths,
        placements_evaluated=values.evaluated,
        draws_used=values.draws_used,
        run_rewards=tuple(run_rewards),
    )


def learn_paths(
    env: WaypointEnv,
    params: LearningParams,
    *,
    rng: np.random.Generator,
    exploration: Sequence[np.random.Generator],
    start: IntArray,
    progress: Progress | None = None,
    engine: Engine = "fast",
    initial_q: FloatArray | None = None,
    epsilon_start: float = 1.0,
) -> tuple[TrainingResult, IntArray]:
    """The learning step of a plan: train the scenario's learner and return its trajectories.

    The letter's learner (``reward_samples`` None): :func:`~gcqap_mission.learning.trainer.train`
    and the greedy rollout from ``start``; the expected-reward learner: :func:`train_expected`
    (its rollouts are part of its run selection), with ``rng`` its "training" stream. A warm start
    passes ``initial_q`` and ``epsilon_start`` (re-planning, :mod:`gcqap_mission.replan`).

    Returns:
        (training result, (N, T + 1) waypoint indices from ``start``).
    """
    if params.reward_samples is None:
        training = train(
            env,
            params,
            exploration=exploration,
            progress=progress,
            engine=engine,
            initial_q=initial_q,
            epsilon_start=epsilon_start,
        )
        return training, greedy_rollout(training.q_tables, env.graph, start, env.slots_per_episode)
    if engine != "fast":
        raise ConfigError(
            "the expected-reward learner (learning.reward_samples) runs on the fast engine",
            field="engine",
        )
    expected = train_expected(
        env,
        params,
        rng=rng,
        exploration=exploration,
        start=start,
        progress=progress,
        initial_q=initial_q,
        epsilon_start=epsilon_start,
    )
    return expected.training, expected.paths


__all__ = [
    "ExpectedTraining",
    "PlacementStore",
    "PlacementValues",
    "learn_paths",
    "settle",
    "train_expected",
]
