"""What a plan job is, independent of HTTP: its request, its scenario, its size against the
service's limits, and its summary.

:class:`PlanRequest` is what :mod:`api.services.jobs` runs; the REST layer builds it from its
body model. :class:`ReplanRequest` is a re-plan job (a new version of a done plan, warm-started
from its Q-tables by :func:`gcqap_mission.replan.replan`), resolved from a :class:`ReplanAsk`
(what the client asked), and :func:`replan_result` its stored result.
:func:`check_limits` rejects a job whose size (users, UAVs, waypoints, episodes, candidate grid)
or estimated work is over the configured limit, before it is queued: a well-formed but extreme
scenario gets a 422 naming the field to change instead of taking the only worker for hours.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from api.core.config import Limits
from api.services.errors import OverLimit
from gcqap_mission.condensation.registry import Scheme
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import Scenario, User
from gcqap_mission.presets import DEFAULT_PRESET, preset_scenario
from gcqap_mission.replan import Replan, StartPosition

#: A segment of a pydantic error location that names a model or type of a union, not a field.


def _body_field(field: str | None) -> str:
    """A scenario field as the REST body spells it (``scenario.users.count``)."""
    if field is None:
        return "scenario"
    if field == "preset" or field.startswith("scenario"):
        return field
    return f"scenario.{field}"


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanRequest:
    """One plan job: a preset with partial overrides, the scheme, the seed, the oracle."""

    preset: str = DEFAULT_PRESET
    overrides: Mapping[str, Any] = field(default_factory=dict)
    scheme: Scheme = "qap"
    seed: int = 0
    oracle: bool = True

    def scenario(self) -> Scenario:
        """The full scenario; ConfigError names the field as the REST body spells it."""
        try:
            return preset_scenario(self.preset, self.overrides)
        except ConfigError as exc:
            raise exc.renamed(_body_field) from None


@dataclass(frozen=True, slots=True, kw_only=True)
class ReplanRequest:
    """A re-plan job: a new version of ``parent_id`` from its slot ``from_slot`` on.

    Attributes:
        parent_id: The done plan re-planned (the service's id).
        from_slot: The parent's slot the new version takes over at (its slot 0).
        users: Where the users are, static from now on (their own priority flags); None = the
            parent scenario's users at ``from_slot`` (its mobility model continued, static users
            staying where they are).
        start_positions: Per UAV its (x_m, y_m) (its live position, for a plan being flown) or
            a waypoint index of the parent's graph; None = where the parent has it at
            ``from_slot``.
        seed: Root of the new version's random draws (None: the parent's seed).
        warm_start: Start from the parent's Q-tables (False: a cold plan on the same graph).
        compare_cold: Also plan cold from the same start for the same users, to report the
            planning time saved (and whether the plans agree).
        oracle: Also compute the best static placement for the new users.
        asked: The request as the client put it (for the record).
    """

    parent_id: str
    from_slot: int
    users: tuple[User, ...] | None = None
    start_positions: tuple[StartPosition, ...] | None = None
    seed: int | None = None
    warm_start: bool = True
    compare_cold: bool = True
    oracle: bool = False
    asked: Mapping[str, Any] = field(default_factory=dict)

    def scenario(self, parent: Scenario) -> Scenario:
        """The parent's scenario with the new users (what the limits are checked on); a
        ConfigError names the body field (``users``)."""
        if self.users is None:
            return parent
        try:
            return parent.with_updates(users=[u.model_dump() for u in self.users], mobility=None)
        except ConfigError as exc:
            raise ConfigError(str(exc), field="users") from None

    def doc(self) -> dict[str, Any]:
        """The stored request: what was asked, and how it was resolved."""
        return {
            "asked": dict(self.asked),
            "from_slot": self.from_slot,
            "users": None if self.users is None else len(self.users),
            "start_positions": None
            if self.start_positions is None
            else [
                p if isinstance(p, int) else [round(p[0], 3), round(p[1], 3)]
                for p in self.start_positions
            ],
            "seed": self.seed,
            "warm_start": self.warm_start,
            "compare_cold": self.compare_cold,
            "oracle": self.oracle,
        }


@dataclass(frozen=True, slots=True, kw_only=True)
class ReplanAsk:
    """A re-plan as the client asks for it, before it is resolved against the plan (and, for
    ``"now"``, the flight flying it) into a :class:`ReplanRequest`.

    Attributes:
        from_slot: The parent's slot the new version takes over at, or ``"now"``: the current
            slot of the flight flying it, each UAV from its live position.
        users: Where the users are now (static from then on); None = the parent's users.
        users_at_slot: Instead of ``users``: where the plan's mobility model has them at this
            slot.
        seed, warm_start, compare_cold, oracle, asked: As in :class:`ReplanRequest`.
    """

    from_slot: int | Literal["now"] = 0
    users: tuple[User, ...] | None = None
    users_at_slot: int | None = None
    seed: int | None = None
    warm_start: bool = True
    compare_cold: bool = True
    oracle: bool = False
    asked: Mapping[str, Any] = field(default_factory=dict)


def mobility_users(scenario: Scenario, *, at_slot: int, from_slot: int) -> tuple[User, ...] | None:
    """The users where the scenario's mobility model has them at slot ``at_slot``, static from
    then on; None when that is the re-plan slot itself (the re-plan then continues the motion)."""
    if scenario.mobility is None:
        raise ConfigError(
            "the plan's scenario has no mobility model (scenario.mobility)",
            field="users.from_mobility_at_slot",
        )
    if at_slot == from_slot:
        return None
    xy = scenario.user_positions(at_slot, first_slot=at_slot)[0]
    _xy0, priority = scenario.user_layout()
    return tuple(
        User(x_m=float(x), y_m=float(y), priority=bool(p))
        for (x, y), p in zip(xy, priority, strict=True)
    )


def replan_result(made: Replan) -> dict[str, Any]:
    """A re-plan job's stored result: per UAV what changed against the parent's continuation,
    and the planning time saved against the cold plan of the same problem (when made)."""
    result: dict[str, Any] = {
        "from_slot": made.from_slot,
        "warm_start": made.warm_start,
        "kept_parent": made.kept_parent,
        "changed": made.changed,
        "episodes": made.episodes,
        "restarts": made.restarts,
        "objective": {
            "previous": _finite(made.objective_previous),
            "trained": _finite(made.objective_trained),
            "gain_se": _finite(made.objective_gain_se),
        },
        "uavs": [
            {
                "uav": c.uav,
                "changed": c.changed,
                "first_changed_slot": c.first_changed_slot,
                "changed_slots": c.changed_slots,
                "start_waypoint": c.start_waypoint,
                "previous": list(c.previous),
                "new": list(c.new),
            }
            for c in made.changes
        ],
        "planning_time_s": round(made.planning_time_s, 6),
        "cold": None,
        "time_saved_s": None,
    }
    cold_s = made.cold_planning_time_s
    if cold_s is not None:
        result["cold"] = {
            "planning_time_s": round(cold_s, 6),
            "episodes": made.cold_episodes,
            "restarts": made.cold_restarts,
            "same_trajectories": made.same_as_cold,
            "objective": _finite(made.cold_objective_trained),
        }
        result["time_saved_s"] = round(cold_s - made.planning_time_s, 6)
    return result


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), 9)


def work_terms(scenario: Scenario, *, oracle: bool) -> dict[str, float]:
    """Estimated work of a plan, in user-link evaluations, per field that drives it.

    Training and evaluation evaluate every (UAV, user) link each slot (training once per restart;
    the expected-reward learner also once per fading sample for each joint placement it meets,
    at most C(M, N)); condensation scores
    candidate sites against users at every annealing proposal; the oracle scores every tuple it
    searches against every user over its fading draws.
    """
    n, k = scenario.num_uavs, scenario.num_users
    lp = scenario.learning
    nx, ny = scenario.grid_shape()
    ann = scenario.annealing
    runs = float(lp.episodes) * lp.slots_per_episode * lp.runs(n)
    terms = {
        "scenario.learning.episodes": runs * n * k,
        "scenario.learning.eval_rollouts": float(lp.eval_rollouts) * lp.slots_per_episode * n * k,
        "scenario.grid_spacing_m": float(nx) * ny * k,
        "scenario.annealing.max_levels": float(ann.max_levels)
        * ann.proposals_per_level
        * scenario.num_waypoints
        * k,
    }
    if lp.reward_samples is not None:  # expected rewards, cached per joint placement
        m = scenario.num_waypoints
        placements = min(float(math.comb(m, n)) if m >= n else 1.0, runs)
        terms["scenario.learning.reward_samples"] = placements * lp.reward_samples * n * k
    if oracle:
        m = scenario.num_waypoints
        tuples = math.comb(m, n) if m >= n else 1
        searched = min(tuples, scenario.oracle.exhaustive_limit)
        if tuples > scenario.oracle.exhaustive_limit:  # local search: restarts x moves x sites
            searched = scenario.oracle.restarts * m * n * 10
        terms["scenario.oracle.exhaustive_limit"] = (
            float(searched) * scenario.oracle.fading_samples * n * k
        )
    return terms


def check_limits(scenario: Scenario, *, oracle: bool, limits: Limits) -> float:
    """Raise :class:`OverLimit` naming the field if the job is over a limit; returns its work."""
    nx, ny = scenario.grid_shape()
    sizes = (
        ("scenario.users", scenario.num_users, limits.max_users, "users"),
        ("scenario.num_uavs", scenario.num_uavs, limits.max_uavs, "UAVs"),
        ("scenario.num_waypoints", scenario.num_waypoints, limits.max_waypoints, "waypoints"),
        ("scenario.learning.episodes", scenario.learning.episodes, limits.max_episodes, "episodes"),
        ("scenario.grid_spacing_m", nx * ny, limits.max_candidates, "candidate grid points"),
    )
    for name, value, limit, what in sizes:
        if value > limit:
            raise OverLimit(
                f"{value} {what} asked, this service plans at most {limit}",
                field=name,
                limit=limit,
                value=value,
            )
    terms = work_terms(scenario, oracle=oracle)
    total = sum(terms.values())
    if total > limits.max_work:
        worst = max(terms, key=terms.__getitem__)
        raise OverLimit(
            f"the job's estimated work ({total:.3g} link evaluations) is over this service's "
            f"budget ({limits.max_work:.3g}); most of it comes from {worst}",
            field=worst,
            limit=limits.max_work,
            value=total,
        )
    return total


__all__ = [
    "PlanRequest",
    "ReplanAsk",
    "ReplanRequest",
    "check_limits",
    "mobility_users",
    "replan_result",
    "work_terms",
]
