"""A plan: everything a planning run produced, and its file format (``gcqap-plan`` JSON, version 2).

:func:`gcqap_mission.planner.plan` makes one, :func:`gcqap_mission.replan.replan` a new version of
one; :meth:`Plan.save` / :meth:`Plan.load` write and read it; the REST service stores and serves the
same JSON. Version 2 adds ``lineage`` (:class:`Lineage`: parent plan id, version number, the slot
it starts at); a version 1 file loads as an original plan (version 1, no parent). The Q-tables a
warm start needs are in every version (``q_tables``), written as exact decimal floats.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray
from gcqap_mission.condensation.graph import WaypointGraph
from gcqap_mission.errors import FormatError
from gcqap_mission.learning.evaluate import Evaluation, OracleResult
from gcqap_mission.learning.radio_record import RadioDecision
from gcqap_mission.model.scenario import Scenario, config_error_from

PLAN_FORMAT_VERSION = 2
ORACLE_TOLERANCE = 0.05  # a plan this far above its oracle's network outage says so
_READABLE_VERSIONS = (1, 2)


@dataclass(frozen=True, slots=True)
class Lineage:
    """Where a plan comes from: an original plan (``plan()``) or a re-plan of a parent.

    Attributes:
        parent_id: :attr:`Plan.plan_id` of the plan this one re-plans; None for an original plan.
        root_id: :attr:`Plan.plan_id` of the original plan of the lineage; None for that plan.
        version: 1 for an original plan, the parent's version + 1 for a re-plan.
        start_slot: the slot of the original plan's timeline at which this plan's slot 0 is flown
            (0 for an original plan; the parent's start_slot + the re-plan's from_slot).
        parent_slot: the parent's slot this plan replaces it from (None for an original plan).
    """

    parent_id: str | None = None
    root_id: str | None = None
    version: int = 1
    start_slot: int = 0
    parent_slot: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "parent_id": self.parent_id,
            "root_id": self.root_id,
            "version": self.version,
            "start_slot": self.start_slot,
            "parent_slot": self.parent_slot,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Lineage:
        parent_slot = data.get("parent_slot")
        parent_id, root_id = data.get("parent_id"), data.get("root_id")
        return cls(
            parent_id=None if parent_id is None else str(parent_id),
            root_id=None if root_id is None else str(root_id),
            version=int(data["version"]),
            start_slot=int(data["start_slot"]),
            parent_slot=None if parent_slot is None else int(parent_slot),
        )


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
    lineage: Lineage = field(default_factory=Lineage)
    # the radio settings the planner decided (docs/MODEL.md section 2b); None when the scenario
    # decides none (its ``radio_plan`` is None): the key is then left out of the file
    radio_plan: RadioDecision | None = None
    # learner steps (slots) trained for this plan, every run that ran counted (the expected-reward
    # learner's restarts end early at the bound: docs/MODEL.md section 4); None in files written
    # before it was recorded (the key is then left out)
    training_steps: int | None = None

    @property
    def oracle_excess(self) -> float:
        """How far the plan's network outage lies above its oracle's, relative (0.05 = 5 %);
        nan without an oracle. :attr:`above_oracle` flags a plan more than 5 % (and 0.005) above."""
        if self.oracle is None:
            return math.nan
        mine, best = self.evaluation.outage_network, self.oracle.evaluation.outage_network
        if best <= 0:
            return 0.0 if mine <= 0 else math.inf
        return (mine - best) / best

    @property
    def above_oracle(self) -> bool:
        """The plan's network outage is more than 5 % (and more than 0.005) above its oracle's."""
        if self.oracle is None:
            return False
        gap = self.evaluation.outage_network - self.oracle.evaluation.outage_network
        return gap > 0.005 and self.oracle_excess > ORACLE_TOLERANCE

    @property
    def plan_id(self) -> str:
        """The plan's content id: SHA-256 (hex) of its JSON without the record of what computing
        it cost (wall-clock timings, training steps).

        Equal for equal plans (:func:`plans_equal`), whichever machine or run made them; the
        lineage is part of the content, so a re-plan never has its parent's id.
        """
        text = json.dumps(_content(self.to_dict()), allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()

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
            "lineage": self.lineage.to_dict(),
            **({} if self.radio_plan is None else {"radio_plan": self.radio_plan.to_dict()}),
            **({} if self.training_steps is None else {"training_steps": self.training_steps}),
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
        if data.get("version") not in _READABLE_VERSIONS:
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
                # version 1 files have no lineage: original plans
                lineage=Lineage.from_dict(data["lineage"]) if "lineage" in data else Lineage(),
                radio_plan=None
                if data.get("radio_plan") is None
                else RadioDecision.from_dict(data["radio_plan"]),
                training_steps=None
                if data.get("training_steps") is None
                else int(data["training_steps"]),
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


def _content(d: dict[str, Any]) -> dict[str, Any]:
    """A plan's dict without the record of what computing it cost (in place): its wall-clock
    timings and the steps its learner trained (which restarts ran), so that a plan's id stays
    what it was in files written before the steps were recorded."""
    d.pop("timings_s")
    d.pop("training_steps", None)
    if d["oracle"]:
        d["oracle"].pop("wall_time_s")
    if d.get("radio_plan"):
        d["radio_plan"].pop("wall_time_s")
    return d


def plans_equal(a: Plan, b: Plan) -> bool:
    """Same plan, ignoring what computing it cost (wall-clock timings, training steps)."""
    return json.dumps(_content(a.to_dict())) == json.dumps(_content(b.to_dict()))


__all__ = [
    "ORACLE_TOLERANCE",
    "PLAN_FORMAT_VERSION",
    "Lineage",
    "Plan",
    "Trajectory",
    "plans_equal",
]
