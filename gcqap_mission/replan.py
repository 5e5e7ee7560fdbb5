"""Re-planning when ground users move: a new version of a plan from a slot on, warm-started from its
Q-tables, and the periodic mode that re-plans every N slots (docs/REPLANNING.md).

:func:`replan` makes a new :class:`~gcqap_mission.plan_file.Plan` from a parent plan for the users
where they are now, starting each UAV where it is, on the parent's condensed waypoint graph, and
reports what changed for each UAV. :func:`rolling_replan` flies a plan against moving users
(``Scenario.mobility``), re-planning every N slots, and evaluates the plan actually flown;
:func:`slot_oracle` is the yardstick: the best placement for each slot's users.

Decisions (docs/REPLANNING.md gives the reasons):

- **Same graph.** A re-plan keeps the parent's waypoints and edges, so that the parent's Q-tables
  (state = own waypoint, action = next waypoint) mean the same thing and can seed the new run.
  ``recondense=True`` condenses again for the new users (the parent's scheme) and then plans cold:
  the Q-tables of another graph mean nothing there.
- **Warm start.** Every training run starts from the parent's Q-tables, with exploration
  ``epsilon_start * decay^episode`` (0.3 by default) and a quarter of the episodes and of the
  fleet's runs (``LearningParams.runs``);
  and the parent's continuation (the UAVs flying on as planned) stays the plan unless the newly
  trained trajectories are better by the expected objective (M10) on common draws by more than
  ``switch_threshold_se`` paired standard errors: a re-plan that changes nothing it need not,
  so a mission swap happens only where it pays.
- **Nothing to re-plan.** With the parent's own inputs (``from_slot=0``, the same users, start,
  scenario and seed) the cold plan is the parent (``plan()`` is deterministic): a warm start
  returns the parent's trajectories and Q-tables without training, and a cold start reproduces
  them (and ``plan()``'s Q-tables) bit for bit; both are checked against a fresh cold plan in
  ``tests/test_replan.py``.
- **Cold start** (``warm_start=False``): the plan a fresh :func:`~gcqap_mission.planner.plan` makes
  on the same graph from the given start, with the scenario's full budget; with nothing changed,
  exactly the parent's trajectories too.
- **Users** are planned for where they are at the re-plan slot, as if they stayed (the learner's
  state is the waypoint only); the plan's evaluation follows them as they move when the scenario
  has a mobility model.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcqap_mission._typing import FloatArray, IntArray
from gcqap_mission.condensation.graph import WaypointGraph
from gcqap_mission.errors import ConfigError
from gcqap_mission.learning.env import WaypointEnv
from gcqap_mission.learning.evaluate import (
    Evaluation,
    conditional_objective_samples,
    evaluate_paths,
    greedy_rollout,
    moving_user_tables,
    slot_oracle_paths,
    slot_path_loss_tables,
    static_oracle,
)
from gcqap_mission.learning.trainer import Engine, Progress
from gcqap_mission.learning.training import TrainingResult
from gcqap_mission.model.scenario import LearningParams, OracleParams, Scenario, User
from gcqap_mission.plan_file import Lineage, Plan, Trajectory
from gcqap_mission.planner import CondensedScenario, condense
from gcqap_mission.rng import generator, spawn_generators, streams

# A UAV's start: a waypoint index of the plan's graph, or (x_m, y_m) in the scenario's frame (the
# nearest waypoint is taken).
StartPosition = int | tuple[float, float]

# Common draws the keep-or-switch test scores both candidates on (as the oracle's screening).
_SWITCH_SAMPLES = 64
_WARM_FRACTION = 4  # a warm start trains 1/4 of the scenario's episodes and restarts
WARM_EPSILON_START = 0.3
# The per-slot oracle's search: exhaustive screening on 16 common draws, the 8 best raced on 128
# fresh draws (the plan's oracle: 64, 32 and 1,024).
SLOT_ORACLE = OracleParams(fading_samples=16, race_candidates=8, race_samples=128)


@dataclass(frozen=True, slots=True)
class UavChange:
    """What a re-plan changed for one UAV.

    ``previous`` is the parent's continuation from the re-plan slot (its trajectory from
    ``from_slot`` on, holding its last waypoint past its end; a greedy rollout of the parent's
    Q-tables when the UAV starts elsewhere), ``new`` the new plan's trajectory, as waypoint indices
    (of the parent's graph and of the new plan's, the same graph unless recondensed) of the new
    plan's slots 0..T: slot j is the parent's slot ``from_slot + j``. A slot has changed when the
    UAV is somewhere else.
    """

    uav: int
    start_waypoint: int
    previous: tuple[int, ...]
    new: tuple[int, ...]
    first_changed_slot: int | None  # the new plan's first slot where they differ; None: unchanged
    changed_slots: int  # slots whose waypoint differs

    @property
    def changed(self) -> bool:
        return self.first_changed_slot is not None


@dataclass(frozen=True, slots=True)
class Replan:
    """The result of :func:`replan`: the new plan and how it came about.

    Attributes:
        plan: The new plan (``plan.lineage``: its parent's id, version, start slot).
        parent_id: :attr:`Plan.plan_id` of the parent.
        from_slot: The parent's slot the new plan starts at (its slot 0).
        changes: Per UAV, what changed (:class:`UavChange`).
        warm_start: Whether training started from the parent's Q-tables.
        recondensed: Whether the waypoints were condensed again (then the start is cold).
        kept_parent: Whether the parent's continuation was kept (the trained trajectories were not
            better by more than the switch threshold); always False for a cold start.
        objective_previous: Expected objective (M10) per slot of the parent's continuation for the
            new users (on the switch test's common draws; nan when recondensed).
        objective_trained: The same for the newly trained trajectories.
        objective_gain_se: Standard error of the paired difference of the two.
        episodes: Training episodes per run of this re-plan.
        restarts: Training runs of this re-plan.
        planning_time_s: Wall time of training and selection (what a mission swap waits for).
        cold_planning_time_s: The same for a cold start on the same problem, when
            ``compare_cold=True`` asked for it (else None).
        cold: That cold plan (``compare_cold=True``), else None.
        cold_episodes: Training episodes per run of that cold plan (else None).
        cold_restarts: Its training runs (else None).
        cold_objective_trained: Its :attr:`objective_trained` (else None).
    """

    plan: Plan
    parent_id: str
    from_slot: int
    changes: tuple[UavChange, ...]
    warm_start: bool
    recondensed: bool
    kept_parent: bool
    objective_previous: float
    objective_trained: float
    objective_gain_se: float
    episodes: int
    restarts: int
    planning_time_s: float
    cold_planning_time_s: float | None = None
    cold: Plan | None = None
    cold_episodes: int | None = None
    cold_restarts: int | None = None
    cold_objective_trained: float | None = None

    @property
    def changed(self) -> bool:
        """Whether any UAV's trajectory changed."""
        return any(c.changed for c in self.changes)

    @property
    def same_as_cold(self) -> bool | None:
        """Whether the cold plan of the same problem flies the same trajectories (None: no cold
        plan was made)."""
        if self.cold is None:
            return None
        return all(
            a.waypoint_indices == b.waypoint_indices
            for a, b in zip(self.plan.trajectories, self.cold.trajectories, strict=True)
        )


def replan(
    parent: Plan,
    *,
    from_slot: int = 0,
    users: FloatArray | Sequence[User] | None = None,
    start_positions: Sequence[StartPosition] | None = None,
    seed: int | None = None,
    warm_start: bool = True,
    recondense: bool = False,
    episodes: int | None = None,
    restarts: int | None = None,
    epsilon_start: float | None = None,
    switch_threshold_se: float = 2.0,
    oracle: bool = False,
    compare_cold: bool = False,
    progress: Progress | None = None,
    engine: Engine = "fast",
) -> Replan:
    """Re-plan ``parent`` from its slot ``from_slot`` on, for the users where they are then.

    Args:
        parent: The plan being flown (any version: a re-plan's result re-plans too).
        from_slot: The parent's slot at which the new plan takes over (its slot 0), >= 0; past
            the parent's end the UAVs are where the parent left them.
        users: Where the users are at ``from_slot``: None = the parent scenario's users at that
            slot (its ``mobility`` model; static users stay where they were); an array (K, 2) [m]
            of the same K users' positions (their priority flags kept); or a sequence of
            :class:`~gcqap_mission.model.scenario.User` (any number, with their own flags).
        start_positions: Per UAV where it is: a waypoint index of the parent's graph, or (x_m,
            y_m), for which the nearest waypoint is taken. None = each UAV's waypoint in the
            parent at ``from_slot``. UAVs may share a waypoint.
        seed: Root of every random draw of the new plan (default: the parent's seed). The same
            seed, users and start as the parent give the parent's trajectories.
        warm_start: Start training from the parent's Q-tables (a shorter budget, see the module
            docstring) and keep the parent's continuation unless the new trajectories are better
            by more than ``switch_threshold_se``; False: a cold plan with the scenario's budget.
        recondense: Condense the waypoints again for the new users (the parent's scheme); the
            Q-tables of the old graph cannot seed the new one, so training is cold.
        episodes: Episodes per training run (default: the scenario's; a quarter, rounded up,
            for a warm start).
        restarts: Training runs of the expected-reward learner (default likewise); the letter's
            learner has one.
        epsilon_start: Exploration at the first episode (default 0.3 warm, 1 cold).
        switch_threshold_se: A warm start switches to the trained trajectories only when they
            lower the expected objective by more than this many paired standard errors (0: when
            they lower it at all).
        oracle: Also compute the best static placement for the new users on the graph.
        compare_cold: Also make the cold plan of the same problem (a warm start only), for its
            planning time, budget and objective (``Replan.cold``, ``Replan.cold_*``).
        progress: Called with (episodes done, total) during training; with ``compare_cold`` the
            cold plan's episodes count on after this re-plan's.
        engine: "fast" or "reference" (:func:`gcqap_mission.planner.plan`'s).

    Returns:
        A :class:`Replan`: the new plan (lineage: parent id, version + 1, start slot) and, per
        UAV, the trajectory diff against the parent's continuation.

    Raises:
        ConfigError: naming the argument (``from_slot``, ``users``, ``start_positions``,
            ``seed``, ``episodes``, ...) or the scenario field to change.
    """
    if from_slot < 0:
        raise ConfigError("from_slot must be >= 0", field="from_slot")
    seed = parent.seed if seed is None else seed
    if seed < 0:
        raise ConfigError("seed must be >= 0", field="seed")
    if switch_threshold_se < 0 or not math.isfinite(switch_threshold_se):
        raise ConfigError(
            "switch_threshold_se must be a finite number >= 0", field="switch_threshold_se"
        )
    clock = time.perf_counter()
    scenario = _replanned_scenario(parent, from_slot, users)
    lp = scenario.learning
    xy, priority = scenario.user_layout()
    parent_graph = parent.graph
    parent_positions = _parent_waypoints(parent, from_slot)
    if recondense:
        prep = condense(scenario, scheme=parent.scheme, seed=seed)  # type: ignore[arg-type]
        graph = prep.graph
        warm_start = False
    else:
        graph = parent_graph
    start = _start_waypoints(
        start_positions, graph, parent_graph.points_m[parent_positions], scenario.num_uavs
    )
    warm = warm_start
    default_episodes = math.ceil(lp.episodes / _WARM_FRACTION) if warm else lp.episodes
    runs = lp.runs(scenario.num_uavs)  # the scenario's budget for this fleet
    default_restarts = math.ceil(runs / _WARM_FRACTION) if warm else runs
    budget = _budget(
        lp,
        default_episodes if episodes is None else episodes,
        default_restarts if restarts is None else restarts,
    )
    eps0 = (WARM_EPSILON_START if warm else 1.0) if epsilon_start is None else epsilon_start
    if not 0 < eps0 <= 1:
        raise ConfigError("epsilon_start must lie in (0, 1]", field="epsilon_start")
    rs = streams(seed)
    env = WaypointEnv(
        graph,
        xy,
        priority,
        num_uavs=scenario.num_uavs,
        radio=scenario.radio,
        altitude_m=scenario.altitude_m,
        slots_per_episode=lp.slots_per_episode,
        reward=lp.reward,
        seed=rs["training"],
    )
    # what the UAVs fly without re-planning (on the parent's graph)
    previous = _continuation(
        parent, from_slot, parent_positions if recondense else start, lp.slots_per_episode
    )
    t_train = time.perf_counter()
    unchanged = warm and _nothing_to_replan(parent, scenario, from_slot, start, seed)
    if unchanged:  # the cold plan of these inputs is the parent itself (plan() is deterministic)
        training = TrainingResult(
            q_tables=parent.q_tables.copy(),
            episode_returns=parent.training_returns.copy(),
            wall_time_s=0.0,
            steps=0,
        )
        trained = previous
    else:
        training, trained = _learn(
            env,
            budget,
            seed=seed,
            start=start,
            initial_q=parent.q_tables if warm else None,
            epsilon_start=eps0,
            progress=progress,
            engine=engine,
        )
    obj_prev = obj_new = gain_se = math.nan
    kept = False
    paths = trained
    if not recondense:  # the same graph: the two candidates can be scored on the same draws
        obj_prev, obj_new, gain_se = _switch_test(previous, trained, env, seed=seed, engine=engine)
        kept = warm and not (obj_prev - obj_new > max(switch_threshold_se * gain_se, 0.0))
        if kept:
            paths = previous
    planning_s = time.perf_counter() - t_train
    timings = {"training": training.wall_time_s, "planning": planning_s}
    t_eval = time.perf_counter()
    moving = moving_user_tables(scenario, graph.points_m, lp.slots_per_episode)
    evaluation = evaluate_paths(
        paths,
        env.path_loss_table_db if moving is None else moving,
        priority,
        scenario.radio,
        rollouts=lp.eval_rollouts,
        rng=generator(rs["evaluation"]),
        engine=engine,
    )
    timings["evaluation"] = time.perf_counter() - t_eval
    oracle_result = None
    if oracle:
        oracle_result = static_oracle(
            graph,
            env.path_loss_table_db,
            priority,
            scenario.radio,
            num_uavs=scenario.num_uavs,
            params=scenario.oracle,
            slots=lp.slots_per_episode,
            rollouts=lp.eval_rollouts,
            rng=generator(rs["oracle"]),
            engine=engine,
            evaluation_table_db=moving,
        )
        timings["oracle"] = oracle_result.wall_time_s
    timings["total"] = time.perf_counter() - clock
    parent_id = parent.plan_id
    lineage = Lineage(
        parent_id=parent_id,
        root_id=parent.lineage.root_id or parent_id,
        version=parent.lineage.version + 1,
        start_slot=parent.lineage.start_slot + from_slot,
        parent_slot=from_slot,
    )
    graph_fields = {} if not recondense else _graph_fields(prep)
    new_plan = dataclasses.replace(
        parent,
        scenario=scenario,
        seed=seed,
        trajectories=_trajectories(paths, graph),
        q_tables=training.q_tables,
        training_returns=training.episode_returns,
        training_steps=training.steps,
        evaluation=evaluation,
        oracle=oracle_result,
        timings_s=timings,
        user_xy_m=xy,
        is_priority=priority,
        lineage=lineage,
        **graph_fields,
    )
    episodes_run = 0 if unchanged else budget.episodes
    restarts_run = 0 if unchanged else budget.restarts
    cold = None
    if compare_cold and warm:
        offset = episodes_run * restarts_run  # the cold plan's episodes count on after these
        cold = replan(
            parent,
            from_slot=from_slot,
            users=users,
            start_positions=start_positions,
            seed=seed,
            warm_start=False,
            switch_threshold_se=switch_threshold_se,
            progress=None if progress is None else _counted_on(progress, offset),
            engine=engine,
        )
    return Replan(
        plan=new_plan,
        parent_id=parent_id,
        from_slot=from_slot,
        changes=_changes(previous, parent_graph, paths, graph, start),
        warm_start=warm,
        recondensed=recondense,
        kept_parent=kept,
        objective_previous=obj_prev,
        objective_trained=obj_new,
        objective_gain_se=gain_se,
        episodes=episodes_run,
        restarts=restarts_run,
        planning_time_s=planning_s,
        cold_planning_time_s=None if cold is None else cold.planning_time_s,
        cold=None if cold is None else cold.plan,
        cold_episodes=None if cold is None else cold.episodes,
        cold_restarts=None if cold is None else cold.restarts,
        cold_objective_trained=None if cold is None else cold.objective_trained,
    )


# ---------------------------------------------------------------------------- helpers of replan
def _counted_on(progress: Progress, offset: int) -> Progress:
    """``progress`` counting on from ``offset`` episodes (a second run after a first)."""

    def counted(done: int, total: int) -> None:
        progress(offset + done, offset + total)

    return counted


def _replanned_scenario(
    parent: Plan, from_slot: int, users: FloatArray | Sequence[User] | None
) -> Scenario:
    """The parent's scenario with the users at ``from_slot``: its own motion continued (None), or
    the given users, static from now on."""
    sc = parent.scenario
    if users is None:
        if sc.mobility is None:
            return sc
        shifted = sc.mobility.model_copy(update={"start_slot": sc.mobility.start_slot + from_slot})
        return sc.with_updates(mobility=shifted.model_dump())
    if isinstance(users, np.ndarray) or (
        len(users) > 0 and not isinstance(next(iter(users)), User)
    ):
        xy = np.asarray(users, dtype=np.float64)
        k = parent.is_priority.shape[0]
        if xy.shape != (k, 2) or not np.all(np.isfinite(xy)):
            raise ConfigError(
                f"users: expected the {k} users' positions as a finite ({k}, 2) array, got "
                f"shape {xy.shape}",
                field="users",
            )
        listed = tuple(
            User(x_m=float(x), y_m=float(y), priority=bool(p))
            for (x, y), p in zip(xy, parent.is_priority, strict=True)
        )
    else:
        listed = tuple(users)
    try:
        return sc.with_updates(users=[u.model_dump() for u in listed], mobility=None)
    except ConfigError as exc:
        raise ConfigError(str(exc), field="users") from None


def _parent_waypoints(parent: Plan, slot: int) -> IntArray:
    """Each UAV's waypoint in the parent at ``slot`` (its last past the end)."""
    return np.array(
        [t.waypoint_indices[min(slot, len(t.waypoint_indices) - 1)] for t in parent.trajectories],
        dtype=np.int64,
    )


def _start_waypoints(
    given: Sequence[StartPosition] | None,
    graph: WaypointGraph,
    parent_xy_m: FloatArray,
    num_uavs: int,
) -> IntArray:
    """Start waypoint per UAV: given indices, nearest to given (x, y), else nearest to where the
    parent has the UAV (its own waypoint on the same graph)."""
    if given is None:
        return np.array([graph.nearest(p) for p in parent_xy_m], dtype=np.int64)
    if len(given) != num_uavs:
        raise ConfigError(
            f"start_positions: {len(given)} positions for {num_uavs} UAVs", field="start_positions"
        )
    out = []
    for i, pos in enumerate(given):
        if isinstance(pos, (int, np.integer)) and not isinstance(pos, bool):
            if not 0 <= int(pos) < graph.size:
                raise ConfigError(
                    f"start_positions[{i}]: waypoint {pos} is not in 0..{graph.size - 1}",
                    field="start_positions",
                )
            out.append(int(pos))
            continue
        xy = np.asarray(pos, dtype=np.float64)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ConfigError(
                f"start_positions[{i}]: a waypoint index or finite (x_m, y_m), got {pos!r}",
                field="start_positions",
            )
        out.append(graph.nearest(xy))
    return np.array(out, dtype=np.int64)


def _budget(lp: LearningParams, episodes: int, restarts: int) -> LearningParams:
    if episodes < 1:
        raise ConfigError("episodes must be >= 1", field="episodes")
    if lp.reward_samples is None:
        restarts = 1  # the letter's learner runs once
    elif not 1 <= restarts <= 64:
        raise ConfigError("restarts must lie in 1..64", field="restarts")
    return LearningParams.model_validate(  # the runs given, not scaled again
        {**lp.model_dump(), "episodes": episodes, "restarts": restarts, "restarts_fleet": None}
    )


def _nothing_to_replan(
    parent: Plan, scenario: Scenario, from_slot: int, start: IntArray, seed: int
) -> bool:
    """Whether the re-plan has the parent's own inputs: its slot 0, users, start and seed."""
    xy, priority = scenario.user_layout()
    same_rest = {**scenario.model_dump(), "users": None, "mobility": None} == {
        **parent.scenario.model_dump(),
        "users": None,
        "mobility": None,
    }
    return (
        from_slot == 0
        and seed == parent.seed
        and same_rest
        and np.array_equal(xy, parent.user_xy_m)
        and np.array_equal(priority, parent.is_priority)
        and np.array_equal(start, _parent_waypoints(parent, 0))
    )


def _learn(
    env: WaypointEnv,
    budget: LearningParams,
    *,
    seed: int,
    start: IntArray,
    initial_q: FloatArray | None,
    epsilon_start: float,
    progress: Progress | None,
    engine: Engine,
) -> tuple[TrainingResult, IntArray]:
    """Train on ``budget`` from ``initial_q`` and roll the greedy policy out from ``start``:
    plan()'s learning step with a warm start (same streams of ``seed``)."""
    from gcqap_mission.learning.expected import learn_paths  # numba loads only when planning

    rs = streams(seed)
    return learn_paths(
        env,
        budget,
        rng=generator(rs["training"]),
        exploration=spawn_generators(rs["exploration"], env.num_uavs),
        start=start,
        progress=progress,
        engine=engine,
        initial_q=initial_q,
        epsilon_start=epsilon_start,
    )


def _continuation(parent: Plan, from_slot: int, start: IntArray, slots: int) -> IntArray:
    """(N, T + 1) what the UAVs fly without re-planning: the parent's trajectories from
    ``from_slot`` on (holding the last waypoint past the end) when they start where the parent has
    them; otherwise the parent's greedy policy from ``start``."""
    here = _parent_waypoints(parent, from_slot)
    if not np.array_equal(here, start):
        return greedy_rollout(parent.q_tables, parent.graph, start, slots)
    out = np.empty((len(parent.trajectories), slots + 1), dtype=np.int64)
    for i, t in enumerate(parent.trajectories):
        w = np.asarray(t.waypoint_indices, dtype=np.int64)
        idx = np.minimum(np.arange(from_slot, from_slot + slots + 1), len(w) - 1)
        out[i] = w[idx]
    return out


def _switch_test(
    previous: IntArray, trained: IntArray, env: WaypointEnv, *, seed: int, engine: Engine
) -> tuple[float, float, float]:
    """Expected objective (M10) per slot of both candidates for the env's users, on common draws
    (conditional outage probabilities, (M12)): (previous, trained, standard error of the paired
    difference). Draws: the seed's "replan" stream."""
    if np.array_equal(previous, trained):
        value = float(_path_objective(previous, env, seed=seed, engine=engine).mean())
        return value, value, 0.0
    a = _path_objective(previous, env, seed=seed, engine=engine)
    b = _path_objective(trained, env, seed=seed, engine=engine)
    diff = a - b
    return float(a.mean()), float(b.mean()), float(diff.std(ddof=1) / math.sqrt(diff.size))


def _path_objective(paths: IntArray, env: WaypointEnv, *, seed: int, engine: Engine) -> FloatArray:
    """(S,) the objective of slots 1..T of ``paths`` averaged over the slots, per common draw."""
    rng = generator(streams(seed)["replan"])
    m, k = env.path_loss_table_db.shape
    fading = rng.standard_exponential((_SWITCH_SAMPLES, m, k))
    keys = rng.random((_SWITCH_SAMPLES, k)) if env.radio.interference == "rb" else None
    placements, counts = np.unique(paths[:, 1:].T, axis=0, return_counts=True)
    if engine == "fast":
        from gcqap_mission.learning.fast import OracleScorer

        scorer = OracleScorer.build(
            env.path_loss_table_db, env.is_priority, env.radio, env.num_uavs
        )
        per = scorer.samples(placements, fading, keys)
    else:
        per = conditional_objective_samples(
            placements, env.path_loss_table_db, fading, keys, env.is_priority, env.radio
        )
    return (counts[:, None] * per).sum(axis=0) / counts.sum()


def _trajectories(paths: IntArray, graph: WaypointGraph) -> tuple[Trajectory, ...]:
    return tuple(
        Trajectory(
            uav=i,
            waypoint_indices=tuple(int(v) for v in paths[i]),
            positions_m=graph.points_m[paths[i]].copy(),
        )
        for i in range(paths.shape[0])
    )


def _graph_fields(prep: CondensedScenario) -> dict[str, Any]:
    """The Plan fields of a new condensation."""
    cond = prep.condensed
    return {
        "candidate_count": prep.grid.size,
        "waypoints_m": prep.graph.points_m,
        "waypoint_grid_indices": None
        if cond.grid_indices is None
        else tuple(int(i) for i in cond.grid_indices),
        "condensation_cost": cond.cost,
        "condensation_cost_name": cond.cost_name,
        "adjacency": prep.graph.adjacency,
    }


def _changes(
    previous: IntArray,
    previous_graph: WaypointGraph,
    new: IntArray,
    graph: WaypointGraph,
    start: IntArray,
) -> tuple[UavChange, ...]:
    """Per UAV, the slots where the new trajectory is somewhere else than the previous one (by
    position, so that it holds across a new condensation too)."""
    out = []
    for i in range(new.shape[0]):
        before = previous_graph.points_m[previous[i]]
        after = graph.points_m[new[i]]
        differ = np.flatnonzero(np.any(before != after, axis=1))
        out.append(
            UavChange(
                uav=i,
                start_waypoint=int(start[i]),
                previous=tuple(int(v) for v in previous[i]),
                new=tuple(int(v) for v in new[i]),
                first_changed_slot=int(differ[0]) if differ.size else None,
                changed_slots=int(differ.size),
            )
        )
    return tuple(out)


# ---------------------------------------------------------------------------- the periodic mode
@dataclass(frozen=True, slots=True)
class Flight:
    """Trajectories flown over a horizon against the scenario's moving users, and their outage.

    Attributes:
        paths: (N, H + 1) waypoint indices of the parent's graph, slots 0..H.
        evaluation: The outage of slots 1..H with each slot's users where they are then (docs/
            MODEL.md (M18)), on the seed's "evaluation" draws: every flight of the same plan,
            horizon and seed is scored on the same fading (paired comparisons).
        replans: The re-plans made along the way (slot of each: ``Replan.plan.lineage``).
        planning_time_s: Their planning time, summed.
    """

    paths: IntArray
    evaluation: Evaluation
    replans: tuple[Replan, ...] = ()
    planning_time_s: float = 0.0

    def trajectories(self, graph: WaypointGraph) -> tuple[Trajectory, ...]:
        return _trajectories(self.paths, graph)


def rolling_replan(
    parent: Plan,
    *,
    every_slots: int | None,
    horizon_slots: int | None = None,
    seed: int | None = None,
    warm_start: bool = True,
    switch_threshold_se: float = 2.0,
    engine: Engine = "fast",
) -> Flight:
    """Fly ``parent`` for ``horizon_slots`` slots, re-planning every ``every_slots`` slots.

    At slots N, 2N, ... below the horizon the plan being flown is re-planned (:func:`replan`) for
    the users where the scenario's mobility model has them then, from each UAV's waypoint then;
    the new plan is flown from there on. ``every_slots=None`` flies the parent alone (holding its
    last waypoint past its end). The flight is evaluated against the users moving slot by slot.

    Args:
        parent: The first plan (its scenario's ``mobility`` moves the users; static users do not).
        every_slots: Slots between re-plans (>= 1), or None for no re-planning.
        horizon_slots: Slots flown (default: the parent's T).
        seed: Seed of every re-plan and of the evaluation (default: the parent's).
        warm_start, switch_threshold_se, engine: as :func:`replan`'s.

    Raises:
        ConfigError: naming ``every_slots`` or ``horizon_slots``.
    """
    horizon = _horizon(parent, horizon_slots)
    if every_slots is not None and every_slots < 1:
        raise ConfigError("every_slots must be >= 1 (or None: no re-planning)", field="every_slots")
    seed = parent.seed if seed is None else seed
    n = len(parent.trajectories)
    flown = np.empty((n, horizon + 1), dtype=np.int64)
    current, begun = parent, 0  # the plan flown and the slot its slot 0 is flown at
    replans: list[Replan] = []
    marks = [] if every_slots is None else list(range(every_slots, horizon, every_slots))
    for s in [*marks, horizon]:
        flown[:, begun : s + 1] = _continuation(
            current, 0, _parent_waypoints(current, 0), s - begun
        )
        if s == horizon:
            break
        r = replan(
            current,
            from_slot=s - begun,
            seed=seed,
            warm_start=warm_start,
            switch_threshold_se=switch_threshold_se,
            engine=engine,
        )
        replans.append(r)
        current, begun = r.plan, s
    return Flight(
        paths=flown,
        evaluation=flight_evaluation(parent, flown, seed=seed),
        replans=tuple(replans),
        planning_time_s=sum(r.planning_time_s for r in replans),
    )


def flight_evaluation(parent: Plan, paths: IntArray, *, seed: int) -> Evaluation:
    """Outage of ``paths`` (N, H + 1) on the parent's graph against its scenario's users moving
    slot by slot (static users: the parent's), over the scenario's ``eval_rollouts``."""
    sc = parent.scenario
    table = _slot_tables(parent, paths.shape[1] - 1)
    return evaluate_paths(
        paths,
        table,
        parent.is_priority,
        sc.radio,
        rollouts=sc.learning.eval_rollouts,
        rng=generator(streams(seed)["evaluation"]),
    )


def slot_oracle(
    parent: Plan,
    *,
    horizon_slots: int | None = None,
    params: OracleParams | None = None,
    seed: int | None = None,
    engine: Engine = "fast",
) -> Flight:
    """The yardstick for moving users: at every slot the best placement on the parent's graph for
    that slot's users (:func:`~gcqap_mission.learning.evaluate.slot_oracle_paths`), as if the UAVs
    could be anywhere at once; evaluated like :func:`rolling_replan`'s flights (the same draws).

    ``params`` default: :data:`SLOT_ORACLE`, the oracle's search with fewer draws per slot (its
    full race on every slot costs ~2 s a slot at the letter's scale).
    """
    horizon = _horizon(parent, horizon_slots)
    seed = parent.seed if seed is None else seed
    sc = parent.scenario
    table = _slot_tables(parent, horizon)
    clock = time.perf_counter()
    paths = slot_oracle_paths(
        table,
        parent.is_priority,
        sc.radio,
        num_uavs=sc.num_uavs,
        params=SLOT_ORACLE if params is None else params,
        rng=generator(streams(seed)["oracle"]),
        engine=engine,
    )
    return Flight(
        paths=paths,
        evaluation=flight_evaluation(parent, paths, seed=seed),
        planning_time_s=time.perf_counter() - clock,
    )


def _slot_tables(parent: Plan, horizon: int) -> FloatArray:
    """(H + 1, M, K) loss tables of slots 0..H for the parent's scenario's users (moving or not)."""
    sc = parent.scenario
    table = moving_user_tables(sc, parent.waypoints_m, horizon)
    if table is not None:
        return table
    xy = np.broadcast_to(parent.user_xy_m, (horizon + 1, *parent.user_xy_m.shape))
    return slot_path_loss_tables(parent.waypoints_m, xy, altitude_m=sc.altitude_m, radio=sc.radio)


def _horizon(parent: Plan, horizon_slots: int | None) -> int:
    horizon = parent.scenario.learning.slots_per_episode if horizon_slots is None else horizon_slots
    if horizon < 1:
        raise ConfigError("horizon_slots must be >= 1", field="horizon_slots")
    return horizon


__all__ = [
    "SLOT_ORACLE",
    "WARM_EPSILON_START",
    "Flight",
    "Replan",
    "StartPosition",
    "UavChange",
    "flight_evaluation",
    "replan",
    "rolling_replan",
    "slot_oracle",
]
