"""What a plan job is, independent of HTTP: its request, its scenario, its size against the
service's limits, and its summary.

:class:`PlanRequest` is what :mod:`api.jobs` runs; the REST layer builds it from its body model.
:func:`check_limits` rejects a job whose size (users, UAVs, waypoints, episodes, candidate grid)
or estimated work is over the configured limit, before it is queued: a well-formed but extreme
scenario gets a 422 naming the field to change instead of taking the only worker for hours.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from api.exceptions import OverLimit
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import Scenario
from gcqap_mission.presets import DEFAULT_PRESET, preset_scenario

#: A segment of a pydantic error location that names a model or type of a union, not a field.
_MODEL_TAG = re.compile(r"^([A-Z][A-Za-z0-9]*|\w+\[.*\])$")


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanRequest:
    """One plan job: a preset with partial overrides, the scheme, the seed, the oracle."""

    preset: str = DEFAULT_PRESET
    overrides: Mapping[str, Any] = field(default_factory=dict)
    scheme: str = "qap"
    seed: int = 0
    oracle: bool = True

    def scenario(self) -> Scenario:
        """The full scenario; ConfigError names the field as the REST body spells it."""
        try:
            return preset_scenario(self.preset, self.overrides)
        except ConfigError as exc:
            if exc.field:  # pydantic names a union's member models: users.GeneratedUsers.count
                exc.field = ".".join(p for p in exc.field.split(".") if not _MODEL_TAG.match(p))
            if exc.field and exc.field != "preset" and not exc.field.startswith("scenario"):
                exc.field = f"scenario.{exc.field}"
            elif exc.field is None:
                exc.field = "scenario"
            raise


@dataclass(frozen=True, slots=True, kw_only=True)
class Limits:
    """Size limits of one plan job (defaults: ``api.config.Settings``)."""

    max_users: int = 2_000
    max_uavs: int = 16
    max_waypoints: int = 200
    max_episodes: int = 20_000
    max_candidates: int = 40_000
    max_work: float = 1e10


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
    runs = float(lp.episodes) * lp.slots_per_episode * lp.restarts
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


__all__ = ["Limits", "PlanRequest", "check_limits", "work_terms"]
