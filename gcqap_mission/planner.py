"""One entry point from a scenario to a plan: condense, build the graph, learn, roll out, measure.

``plan(scenario, scheme="qap", seed=0)`` is deterministic: the same scenario and seed give the same
:class:`Plan`, bit for bit (its JSON is byte-identical). Every random draw flows from ``seed``
through the named streams of :mod:`gcqap_mission.rng`.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray
from gcqap_mission.condensation.base import CandidateGrid, CondensedSet, CondenseInput
from gcqap_mission.condensation.graph import WaypointGraph, build_graph
from gcqap_mission.condensation.registry import (
    SCHEME_LABELS,
    SCHEMES,
    Scheme,
    make_condenser,
    scheme_spec,
)
from gcqap_mission.errors import ConfigError, FormatError
from gcqap_mission.learning.env import WaypointEnv
from gcqap_mission.learning.evaluate import (
    Evaluation,
    OracleResult,
    evaluate_paths,
    greedy_rollout,
    start_waypoints,
    static_oracle,
)
from gcqap_mission.learning.trainer import Engine, Progress, train
from gcqap_mission.model.scenario import Scenario, config_error_from
from gcqap_mission.rng import generator, spawn_generators, streams

PLAN_FORMAT_VERSION = 1


@dataclass(frozen=True, slots=True)
class Trajectory:
    """One UAV's planned path: T + 1 waypoint indices (slot t held at ``positions_m[t]``)."""

    uav: int
    waypoint_indices: tuple[int, ...]
    positions_m: FloatArray  # (T + 1, 2)


@dataclass(frozen=True)
class Plan:
    """Everything a plan run produced; saves to and loads from JSON."""

    scenario: Scenario
    scheme: str
    seed: int
    candidate_count: int
    waypoints_m: FloatArray  # (M, 2)
    waypoint_grid_indices: tuple[int, ...] | None
    condensation_cost: float
    condensation_cost_name: str
    adjacency: BoolArray  # (M, M)
    trajectories: tuple[Trajectory, ...]
    q_tables: FloatArray  # (N, M, M)
    training_returns: FloatArray  # (E,)
    evaluation: Evaluation
    oracle: OracleResult | None
    timings_s: dict[str, float] = field(default_factory=dict)
    user_xy_m: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    is_priority: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def graph(self) -> WaypointGraph:
        return WaypointGraph(self.waypoints_m, self.adjacency, self.scenario.step_limit_m)

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "gcqap-plan",
            "version": PLAN_FORMAT_VERSION,
            "scheme": self.scheme,
            "seed": self.seed,
            "scenario": self.scenario.model_dump(mode="json"),
            "candidate_count": self.candidate_count,
            "waypoints_m": self.waypoints_m.tolist(),
            "waypoint_grid_indices": None
            if self.waypoint_grid_indices is None
            else list(self.waypoint_grid_indices),
            "condensation_cost": self.condensation_cost,
            "condensation_cost_name": self.condensation_cost_name,
            "edges": self.graph.edges(),
            "trajectories": [
                {
                    "uav": t.uav,
                    "waypoint_indices": list(t.waypoint_indices),
                    "positions_m": t.positions_m.tolist(),
                }
                for t in self.trajectories
            ],
            "q_tables": self.q_tables.tolist(),
            "training_returns": self.training_returns.tolist(),
            "evaluation": _eval_to_dict(self.evaluation),
            "oracle": None
            if self.oracle is None
            else {
                "waypoints": list(self.oracle.waypoints),
                "evaluation": _eval_to_dict(self.oracle.evaluation),
                "tuples_scored": self.oracle.tuples_scored,
                "exhaustive": self.oracle.exhaustive,
                "wall_time_s": self.oracle.wall_time_s,
                "objective": self.oracle.objective,
                "objective_se": self.oracle.objective_se,
                "runner_up_gap": self.oracle.runner_up_gap,
                "runner_up_gap_se": self.oracle.runner_up_gap_se,
                "candidates_raced": self.oracle.candidates_raced,
            },
            "timings_s": dict(self.timings_s),
            "users": {"xy_m": self.user_xy_m.tolist(), "priority": self.is_priority.tolist()},
        }

    def to_json(self, *, indent: int | None = None) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=True)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_json())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Plan:
        from pydantic import ValidationError

        if data.get("format") != "gcqap-plan":
            raise FormatError("not a gcqap plan file (missing format: gcqap-plan)")
        if data.get("version") != PLAN_FORMAT_VERSION:
            raise FormatError(f"unsupported plan version {data.get('version')!r}")
        try:
            scenario = Scenario.model_validate(_current_scenario(data.get("scenario")))
        except ValidationError as exc:
            raise FormatError(f"plan scenario is invalid: {config_error_from(exc)}") from None
        try:
            wps = np.array(data["waypoints_m"], dtype=np.float64).reshape(-1, 2)
            m = wps.shape[0]
            adj = np.eye(m, dtype=bool)
            for a, b in data["edges"]:
                adj[a, b] = adj[b, a] = True
            trajs = tuple(
                Trajectory(
                    uav=int(t["uav"]),
                    waypoint_indices=tuple(int(i) for i in t["waypoint_indices"]),
                    positions_m=np.array(t["positions_m"], dtype=np.float64).reshape(-1, 2),
                )
                for t in data["trajectories"]
            )
            oracle = data.get("oracle")
            gi = data.get("waypoint_grid_indices")
            return cls(
                scenario=scenario,
                scheme=str(data["scheme"]),
                seed=int(data["seed"]),
                candidate_count=int(data["candidate_count"]),
                waypoints_m=wps,
                waypoint_grid_indices=None if gi is None else tuple(int(i) for i in gi),
                condensation_cost=float(data["condensation_cost"]),
                condensation_cost_name=str(data["condensation_cost_name"]),
                adjacency=adj,
                trajectories=trajs,
                q_tables=np.array(data["q_tables"], dtype=np.float64).reshape(len(trajs), m, m),
                training_returns=np.array(data["training_returns"], dtype=np.float64),
                evaluation=Evaluation(**data["evaluation"]),
                oracle=None
                if oracle is None
                else OracleResult(
                    waypoints=tuple(int(i) for i in oracle["waypoints"]),
                    evaluation=Evaluation(**oracle["evaluation"]),
                    tuples_scored=int(oracle["tuples_scored"]),
                    exhaustive=bool(oracle["exhaustive"]),
                    wall_time_s=float(oracle["wall_time_s"]),
                    objective=float(oracle.get("objective", math.nan)),
                    objective_se=float(oracle.get("objective_se", math.nan)),
                    runner_up_gap=float(oracle.get("runner_up_gap", math.nan)),
                    runner_up_gap_se=float(oracle.get("runner_up_gap_se", math.nan)),
                    candidates_raced=int(oracle.get("candidates_raced", 0)),
                ),
                timings_s={str(k): float(v) for k, v in data.get("timings_s", {}).items()},
                user_xy_m=np.array(data["users"]["xy_m"], dtype=np.float64).reshape(-1, 2),
                is_priority=np.array(data["users"]["priority"], dtype=bool),
            )
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise FormatError(f"plan file is malformed: {exc!r}") from None

    @classmethod
    def from_json(cls, text: str | bytes) -> Plan:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FormatError(f"plan file is not JSON: {exc}") from None
        if not isinstance(data, dict):
            raise FormatError("plan file does not hold a JSON object")
        return cls.from_dict(data)

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise FormatError(f"cannot read {path}: {exc.strerror}") from None
        return cls.from_json(text)


def _current_scenario(data: object) -> object:
    """A stored plan's scenario in today's schema: files written before the engine became a
    keyword (``plan(engine=...)``) carry ``learning.engine``, which says how, not what."""
    if isinstance(data, dict) and isinstance(data.get("learning"), dict):
        learning = {k: v for k, v in data["learning"].items() if k != "engine"}
        return {**data, "learning": learning}
    return data


def _eval_to_dict(e: Evaluation) -> dict[str, Any]:
    return {f: getattr(e, f) for f in Evaluation.__dataclass_fields__}


@dataclass(frozen=True, slots=True)
class Prepared:
    """The deterministic world of a scenario: users, the condensed set and the graph."""

    user_xy_m: FloatArray
    is_priority: BoolArray
    grid: CandidateGrid
    condensed: CondensedSet
    graph: WaypointGraph


def condense(scenario: Scenario, *, scheme: Scheme = "qap", seed: int = 0) -> Prepared:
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
    graph = build_graph(condensed.points_m, step_limit_m=scenario.step_limit_m)
    return Prepared(user_xy, is_pr, grid, condensed, graph)


def training_env(
    scenario: Scenario, prep: Prepared, *, seed: int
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


def plan(
    scenario: Scenario,
    *,
    scheme: str = "qap",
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
    lp = scenario.learning
    env, exploration = training_env(scenario, prep, seed=seed)
    start = start_waypoints(prep.graph, scenario.launch_points())
    if lp.reward_samples is None:  # the letter's learner
        training = train(env, lp, exploration=exploration, progress=progress, engine=engine)
        timings["training"] = training.wall_time_s
        t_eval = time.perf_counter()
        paths = greedy_rollout(training.q_tables, prep.graph, start, lp.slots_per_episode)
    else:  # the expected-reward learner; its rollouts are part of its run selection
        if engine != "fast":
            raise ConfigError(
                "the expected-reward learner (learning.reward_samples) runs on the fast engine",
                field="engine",
            )
        from gcqap_mission.learning.expected import train_expected

        expected = train_expected(
            env, lp, rng=generator(rs["training"]), exploration=exploration, start=start,
            progress=progress,
        )  # fmt: skip
        training, paths = expected.training, expected.paths
        timings["training"] = training.wall_time_s
        t_eval = time.perf_counter()
    evaluation = evaluate_paths(
        paths,
        env.path_loss_table_db,
        prep.is_priority,
        scenario.radio,
        rollouts=lp.eval_rollouts,
        rng=generator(rs["evaluation"]),
        # numpy: 20 x 100 slots take ~40 ms, while compiling the evaluation kernel costs ~1.5 s
        # of every cold start (the results are the same, tests/learning/test_fast_evaluate.py).
        engine="reference",
    )
    timings["evaluation"] = time.perf_counter() - t_eval
    oracle_result = None
    if oracle:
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
    )


def plans_equal(a: Plan, b: Plan) -> bool:
    """Same plan, ignoring wall-clock timings."""
    da, db = a.to_dict(), b.to_dict()
    for d in (da, db):
        d.pop("timings_s")
        if d["oracle"]:
            d["oracle"].pop("wall_time_s")
    return json.dumps(da) == json.dumps(db)


__all__ = [
    "PLAN_FORMAT_VERSION",
    "SCHEMES",
    "SCHEME_LABELS",
    "Scheme",
    "Plan",
    "Prepared",
    "Trajectory",
    "condense",
    "make_condenser",
    "plan",
    "plans_equal",
    "training_env",
]
