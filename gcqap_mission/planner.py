"""One entry point from a scenario to a plan: condense, build the graph, learn, roll out, measure.

The plan itself and its file format live in :mod:`gcqap_mission.plan_file` (re-exported here: the
planner is where a plan comes from); the condensation schemes in
:mod:`gcqap_mission.condensation.registry`.

``plan(scenario, scheme="qap", seed=0)`` is deterministic: the same scenario and seed give the same
:class:`Plan`, bit for bit (its JSON is byte-identical). Every random draw flows from ``seed``
through the named streams of :mod:`gcqap_mission.rng`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray, IntArray
from gcqap_mission.condensation.base import CandidateGrid, CondensedSet, CondenseInput
from gcqap_mission.condensation.graph import WaypointGraph, build_graph
from gcqap_mission.condensation.registry import (
    SCHEME_LABELS,
    SCHEMES,
    Scheme,
    make_condenser,
    scheme_spec,
)
from gcqap_mission.errors import ConfigError
from gcqap_mission.learning.env import WaypointEnv
from gcqap_mission.learning.evaluate import (
    Evaluation,
    SlotReplay,
    evaluate_paths,
    moving_user_tables,
    replay_paths,
    start_waypoints,
    static_oracle,
)
from gcqap_mission.learning.radio_record import RadioSetting, apply_setting
from gcqap_mission.learning.trainer import Engine, Progress
from gcqap_mission.model.radio import path_loss_db
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.plan_file import PLAN_FORMAT_VERSION, Plan, Trajectory, plans_equal
from gcqap_mission.rng import generator, spawn_generators, streams


@dataclass(frozen=True, slots=True)
class CondensedScenario:
    """A scenario after condensation (what :func:`condense` returns): the users, the candidate
    grid, the condensed set and the waypoint graph, every one deterministic given the seed."""

    user_xy_m: FloatArray
    is_priority: BoolArray
    grid: CandidateGrid
    condensed: CondensedSet
    graph: WaypointGraph


def condense(scenario: Scenario, *, scheme: Scheme = "qap", seed: int = 0) -> CondensedScenario:
    """Users, candidate grid, condensation and the waypoint graph, with every check."""
    scenario.check_altitude()
    if scenario.num_waypoints < scenario.num_uavs:
        raise ConfigError(
            f"{scenario.num_uavs} UAVs need at least {scenario.num_uavs} waypoints",
            field="num_waypoints",
        )
    rs = streams(seed)
    user_xy, is_pr = scenario.user_layout()
    grid = CandidateGrid.for_scenario(scenario)
    data = CondenseInput(grid=grid, user_xy_m=user_xy, is_priority=is_pr, scenario=scenario)
    condensed = make_condenser(scheme, scenario).condense(
        data, budget=scenario.num_waypoints, rng=generator(rs["condensation"])
    )
    # no edge whose straight leg meets a no-fly zone (docs/MODEL.md (M26))
    graph = build_graph(
        condensed.points_m, step_limit_m=scenario.step_limit_m, zones=scenario.local_zones()
    )
    return CondensedScenario(user_xy, is_pr, grid, condensed, graph)


def training_env(
    scenario: Scenario, prep: CondensedScenario, *, seed: int
) -> tuple[WaypointEnv, list[np.random.Generator]]:
    """The learning environment of a condensed scenario and each UAV's exploration generator,
    seeded from the plan seed's "training" and "exploration" streams."""
    rs = streams(seed)
    env = WaypointEnv(
        prep.graph,
        prep.user_xy_m,
        prep.is_priority,
        num_uavs=scenario.num_uavs,
        radio=scenario.radio,
        altitude_m=scenario.altitude_m,
        slots_per_episode=scenario.learning.slots_per_episode,
        reward=scenario.learning.reward,
        seed=rs["training"],
    )
    return env, spawn_generators(rs["exploration"], scenario.num_uavs)


def oracle_flown(
    scenario: Scenario,
    prep: CondensedScenario,
    env: WaypointEnv,
    start: IntArray,
    waypoints: tuple[int, ...],
    setting: RadioSetting,
    *,
    rng: np.random.Generator,
    engine: Engine,
) -> Evaluation:
    """The oracle's placement flown from the launch waypoints ``start`` (:func:`fly_to`) and
    held, at the oracle's radio ``setting``, evaluated like a plan (``rng``: its draws)."""
    from gcqap_mission.learning.radio_plan import fly_to  # numba loads when needed

    at = apply_setting(scenario, setting)
    slots = at.learning.slots_per_episode
    paths = fly_to(env, start, waypoints, slots)
    moving = moving_user_tables(at, prep.graph.points_m, slots)
    table = (
        path_loss_db(
            prep.graph.points_m, prep.user_xy_m, altitude_m=setting.altitude_m, params=at.radio
        )
        if moving is None
        else moving
    )
    return evaluate_paths(
        paths,
        table,
        prep.is_priority,
        at.radio,
        rollouts=at.learning.eval_rollouts,
        rng=rng,
        engine=engine,
    )


def plan(
    scenario: Scenario,
    *,
    scheme: Scheme = "qap",
    seed: int = 0,
    oracle: bool = True,
    progress: Progress | None = None,
    engine: Engine = "fast",
) -> Plan:
    """Plan trajectories for the scenario's fleet with one condensation scheme.

    Args:
        scenario: The scenario (every default from docs/MODEL.md).
        scheme: ``"kmeans"``, ``"snrp"`` or ``"qap"``.
        seed: Root of every random draw.
        oracle: Also compute the best static placement on the same graph.
        progress: Called with (episode, episodes) during training.
        engine: "fast" (numba kernels) or "reference" (the numpy specification) for training,
            evaluation and the oracle; how the plan is computed, never what it is.

    Raises:
        ConfigError: naming the parameter to change (budget, corridor, disconnected graph...).
    """
    if seed < 0:
        raise ConfigError("seed must be >= 0", field="seed")
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    prep = condense(scenario, scheme=scheme_spec(scheme).id, seed=seed)
    timings["condensation"] = prep.condensed.wall_time_s
    rs = streams(seed)
    decision = None
    if scenario.radio_plan is not None:
        from gcqap_mission.learning.radio_plan import decide_radio

        decision = decide_radio(
            prep.graph.points_m,
            prep.user_xy_m,
            prep.is_priority,
            scenario.radio,
            scenario.radio_plan,
            num_uavs=scenario.num_uavs,
            altitude_m=scenario.altitude_m,
            corridor_m=(scenario.min_alt_m, scenario.max_alt_m),
            rng=generator(rs["radio"]),
        )
        timings["radio_plan"] = decision.wall_time_s
        # from here on the scenario is the one the plan flies: its radio settings and altitude
        scenario = apply_setting(scenario, decision.setting)
    lp = scenario.learning
    env, exploration = training_env(scenario, prep, seed=seed)
    start = start_waypoints(prep.graph, scenario.launch_points())
    from gcqap_mission.learning.expected import learn_paths  # numba loads only when planning

    training, paths = learn_paths(
        env,
        lp,
        rng=generator(rs["training"]),
        exploration=exploration,
        start=start,
        progress=progress,
        engine=engine,
    )
    timings["training"] = training.wall_time_s
    if decision is not None and scenario.radio_plan is not None:
        from gcqap_mission.learning.radio_plan import choose_paths

        # fresh draws (a child of the radio stream): not those the placement was found on
        (rng_choice,) = spawn_generators(rs["radio"], 1)
        paths, flown = choose_paths(
            env, paths, start, decision, scenario.radio_plan, rng=rng_choice
        )
        decision = replace(decision, flown_to_placement=flown)
    t_eval = time.perf_counter()
    # moving users (scenario.mobility): each slot evaluated where the users are then (MODEL.md (M18))
    moving = moving_user_tables(scenario, prep.graph.points_m, lp.slots_per_episode)
    evaluation = evaluate_paths(
        paths,
        env.path_loss_table_db if moving is None else moving,
        prep.is_priority,
        scenario.radio,
        rollouts=lp.eval_rollouts,
        rng=generator(rs["evaluation"]),
        engine=engine,  # the same floats either way (tests/learning/test_fast_evaluate.py)
    )
    timings["evaluation"] = time.perf_counter() - t_eval
    oracle_result = None
    if oracle and decision is not None:
        from gcqap_mission.learning.radio_plan import joint_oracle

        oracle_result, oracle_setting = joint_oracle(
            scenario,
            prep.graph,
            prep.user_xy_m,
            prep.is_priority,
            decision,
            slots=lp.slots_per_episode,
            rollouts=lp.eval_rollouts,
            rng=generator(rs["oracle"]),
            engine=engine,
        )
        decision = replace(
            decision,
            oracle_setting=oracle_setting,
            oracle_flown=oracle_flown(
                scenario,
                prep,
                env,
                start,
                oracle_result.waypoints,
                oracle_setting,
                rng=generator(rs["evaluation"]),  # the plan's own evaluation draws: paired
                engine=engine,
            ),
        )
        timings["oracle"] = oracle_result.wall_time_s
    elif oracle:
        oracle_result = static_oracle(
            prep.graph,
            env.path_loss_table_db,
            prep.is_priority,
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
    trajectories = tuple(
        Trajectory(
            uav=i,
            waypoint_indices=tuple(int(v) for v in paths[i]),
            positions_m=prep.graph.points_m[paths[i]].copy(),
        )
        for i in range(scenario.num_uavs)
    )
    timings["total"] = time.perf_counter() - t0
    return Plan(
        scenario=scenario,
        scheme=scheme,
        seed=seed,
        candidate_count=prep.grid.size,
        waypoints_m=prep.graph.points_m,
        waypoint_grid_indices=None
        if prep.condensed.grid_indices is None
        else tuple(int(i) for i in prep.condensed.grid_indices),
        condensation_cost=prep.condensed.cost,
        condensation_cost_name=prep.condensed.cost_name,
        adjacency=prep.graph.adjacency,
        trajectories=trajectories,
        q_tables=training.q_tables,
        training_returns=training.episode_returns,
        evaluation=evaluation,
        oracle=oracle_result,
        timings_s=timings,
        user_xy_m=prep.user_xy_m,
        is_priority=prep.is_priority,
        radio_plan=decision,
        training_steps=training.steps,
    )


def slot_replay(p: Plan) -> SlotReplay:
    """A plan's trajectories slot by slot: each user's serving UAV and outage, and the outage per
    class, on the very draws of the plan's own evaluation (its seed's "evaluation" stream), with
    moving users where they are at each slot, so the slots average to ``p.evaluation``."""
    sc = p.scenario
    paths = np.array([t.waypoint_indices for t in p.trajectories], dtype=np.int64)
    table = moving_user_tables(sc, p.waypoints_m, paths.shape[1] - 1)  # moving users, per slot
    if table is None:
        table = path_loss_db(p.waypoints_m, p.user_xy_m, altitude_m=sc.altitude_m, params=sc.radio)
    return replay_paths(
        paths,
        table,
        p.is_priority,
        sc.radio,
        rollouts=sc.learning.eval_rollouts,
        rng=generator(streams(p.seed)["evaluation"]),
    )


__all__ = [
    "PLAN_FORMAT_VERSION",
    "SCHEMES",
    "SCHEME_LABELS",
    "Scheme",
    "Plan",
    "SlotReplay",
    "CondensedScenario",
    "Trajectory",
    "condense",
    "make_condenser",
    "oracle_flown",
    "plan",
    "plans_equal",
    "scheme_spec",
    "slot_replay",
    "training_env",
]
