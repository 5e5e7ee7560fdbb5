"""Request and response models of plans and re-plans, with ``to_domain()`` / ``from_domain()``.

A plan body names a preset and a partial scenario (the JSON of :class:`gcqap_mission.Scenario`);
:func:`gcqap_mission.presets.preset_scenario` merges and validates it, so the REST scenario can
never drift from the planner's parameters.
JSON has no NaN: a NaN (an outage class with no user) is sent as ``null``
(:func:`api.schemas.base.json_float`).
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from api.core.problems import ErrorOut
from api.db.plans import PlanRecord
from api.db.tables import PlanStatus
from api.schemas.base import RequestModel, json_float
from api.services.planning import PlanRequest, ReplanAsk
from gcqap_mission.learning.evaluate import Evaluation
from gcqap_mission.learning.radio_record import RadioDecision, RadioSetting
from gcqap_mission.model.scenario import User
from gcqap_mission.planner import SCHEME_LABELS, Plan, Scheme
from gcqap_mission.presets import DEFAULT_PRESET, PRESET_NAMES


# --- plans ---------------------------------------------------------------------------------------
class PlanIn(RequestModel):
    """``POST /v1/plans``: what to plan. Every field may be left out."""

    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        json_schema_extra={
            "examples": [
                {
                    "preset": "operational",
                    "scenario": {"num_uavs": 3, "users": {"count": 100}},
                    "scheme": "qap",
                    "seed": 0,
                    "oracle": True,
                }
            ]
        },
    )

    preset: Literal[PRESET_NAMES] = Field(  # type: ignore[valid-type]
        DEFAULT_PRESET, description="the named scenario the overrides are merged onto"
    )
    scenario: dict[str, Any] = Field(
        default_factory=dict,
        description="a partial scenario (the JSON of gcqap_mission.Scenario, any field left out), "
        "deep-merged onto the preset",
    )
    scheme: Scheme = "qap"
    seed: int = Field(0, ge=0, le=2**63 - 1)
    oracle: bool = Field(True, description="also compute the best static placement")

    def to_domain(self) -> PlanRequest:
        return PlanRequest(
            preset=self.preset,
            overrides=self.scenario,
            scheme=self.scheme,
            seed=self.seed,
            oracle=self.oracle,
        )


class UserIn(RequestModel):
    """A ground user where it is now (the scenario's local frame: metres east and north of the
    area's south-west corner)."""

    x_m: float = Field(allow_inf_nan=False)
    y_m: float = Field(allow_inf_nan=False)
    priority: bool = False

    def to_domain(self) -> User:
        return User(x_m=self.x_m, y_m=self.y_m, priority=self.priority)


class MobilityAtIn(RequestModel):
    """The users where the plan's own mobility model (``scenario.mobility``) has them at a slot
    of the plan."""

    from_mobility_at_slot: int = Field(ge=0, le=1_000_000)


class ReplanIn(RequestModel):
    """``POST /v1/plans/{id}/replan``: a new version of a done plan, warm-started from its
    Q-tables, for users who moved, from a slot on."""

    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        populate_by_name=True,
        json_schema_extra={
            "examples": [
                {"users": [{"x_m": 120.0, "y_m": 340.0, "priority": True}], "from": 4, "seed": 0},
                {"users": {"from_mobility_at_slot": 6}, "from": "now"},
            ]
        },
    )

    users: list[UserIn] | MobilityAtIn | None = Field(
        None,
        description="the users now, each with its priority (static from then on), or "
        "{from_mobility_at_slot: t}; left out: the plan's users at the re-plan slot",
    )
    from_: Literal["now"] | Annotated[int, Field(ge=0)] = Field(
        0,
        alias="from",
        description='the plan\'s slot the new version takes over at, or "now" for a plan being '
        "flown: its flight's current slot, each UAV starting from its live position",
    )
    seed: int | None = Field(None, ge=0, le=2**63 - 1, description="default: the plan's seed")
    warm_start: bool = Field(True, description="start from the plan's Q-tables (false: cold)")
    compare_cold: bool = Field(
        True, description="also plan cold, to report the planning time saved (warm start only)"
    )
    oracle: bool = Field(False, description="also compute the best static placement")

    def to_domain(self) -> ReplanAsk:
        users: tuple[User, ...] | None = None
        at_slot: int | None = None
        if isinstance(self.users, MobilityAtIn):
            at_slot = self.users.from_mobility_at_slot
        elif self.users is not None:
            users = tuple(u.to_domain() for u in self.users)
        return ReplanAsk(
            from_slot=self.from_,
            users=users,
            users_at_slot=at_slot,
            seed=self.seed,
            warm_start=self.warm_start,
            compare_cold=self.compare_cold,
            oracle=self.oracle,
            asked=self.model_dump(mode="json", by_alias=True, exclude_none=True),
        )

    # One message naming the body field, instead of one per member of the unions.
    @field_validator("from_", mode="before")
    @classmethod
    def _from(cls, value: Any) -> Any:
        if value == "now" or (type(value) is int and value >= 0):
            return value
        raise ValueError('"now" or a slot index >= 0')

    @field_validator("users", mode="before")
    @classmethod
    def _users(cls, value: Any) -> Any:
        if value is None:
            return None
        if isinstance(value, dict):
            try:
                return MobilityAtIn.model_validate(value)
            except ValidationError as exc:
                raise ValueError(_first_error(exc)) from None
        if not isinstance(value, list):
            raise ValueError("a list of users or {from_mobility_at_slot: t}")
        out = []
        for i, u in enumerate(value):
            try:
                out.append(UserIn.model_validate(u))
            except ValidationError as exc:
                raise ValueError(f"{i}.{_first_error(exc)}") from None
        return out


def _first_error(exc: ValidationError) -> str:
    first = exc.errors()[0]
    return f"{'.'.join(str(p) for p in first['loc'])}: {first['msg']}"


class UsersIn(RequestModel):
    """``POST /v1/plans/{id}/users``: where the users of the plan's lineage are now."""

    users: list[UserIn] = Field(min_length=1, max_length=100_000)

    def to_domain(self) -> list[User]:
        return [u.to_domain() for u in self.users]


class UsersOut(BaseModel):
    root_id: str = Field(description="the lineage (its first plan's id) the users are kept for")
    users: int
    posted: dt.datetime
    flights: list[str] = Field(description="flights of the lineage that will re-plan for them")


class UavChangeOut(BaseModel):
    """What a re-plan changed for one UAV, against the parent flown on (waypoint indices of the
    plan's graph, slot j of the new version being the parent's slot ``from_slot + j``)."""

    uav: int
    changed: bool
    first_changed_slot: int | None
    changed_slots: int
    start_waypoint: int
    previous: list[int]
    new: list[int]


class ColdOut(BaseModel):
    planning_time_s: float
    episodes: int
    restarts: int
    same_trajectories: bool = Field(description="the cold plan's trajectories equal the warm one's")
    objective: float | None


class ReplanResultOut(BaseModel):
    from_slot: int
    parent_version: int
    warm_start: bool
    kept_parent: bool = Field(description="the parent's continuation was kept (not beaten)")
    changed: bool
    episodes: int
    restarts: int
    objective: dict[str, float | None] = Field(
        description="expected objective (M10) of the parent's continuation (previous) and of the "
        "trained trajectories, and the paired standard error of their difference"
    )
    uavs: list[UavChangeOut]
    planning_time_s: float
    cold: ColdOut | None
    time_saved_s: float | None = Field(
        description="the cold plan's planning time less the warm one's (null: no cold plan made)"
    )


class ReplanOut(BaseModel):
    request: dict[str, Any] = Field(description="what was asked, and how it was resolved")
    result: ReplanResultOut | None = Field(description="null until the job is done")


class OutageOut(BaseModel):
    """Mean outage fraction per user class over the evaluation rollouts (null: no such user)."""

    priority: float | None
    non_priority: float | None
    network: float | None
    priority_std: float | None
    non_priority_std: float | None
    network_std: float | None

    @classmethod
    def from_domain(cls, e: Evaluation) -> OutageOut:
        return cls(
            priority=json_float(e.outage_priority),
            non_priority=json_float(e.outage_non_priority),
            network=json_float(e.outage_network),
            priority_std=json_float(e.outage_priority_std),
            non_priority_std=json_float(e.outage_non_priority_std),
            network_std=json_float(e.outage_network_std),
        )


class OracleOut(BaseModel):
    waypoints: list[int]
    outage: OutageOut
    tuples_scored: int
    exhaustive: bool


class RadioSettingOut(BaseModel):
    """One radio setting, read from the library's record field by field (one definition)."""

    model_config = ConfigDict(from_attributes=True)

    p0_dbm: float = Field(description="open-loop power control target P0 per block")
    alpha_ol: float = Field(description="open-loop compensation factor")
    block_assignment: str = Field(description="lowest, random or coordinated")
    priority_first: bool
    altitude_m: float = Field(description="the fleet's altitude above home")
    p0_priority_offset_db: float = Field(
        description="the priority users' UE-specific P0 offset (their target is P0 plus this)"
    )

    @classmethod
    def from_domain(cls, s: RadioSetting) -> RadioSettingOut:
        return cls.model_validate(s)


class RadioPlanOut(BaseModel):
    """The radio settings the planner decided with the placement (docs/MODEL.md section 2b)."""

    decided: list[str] = Field(description="power_control, block_plan, altitude: those decided")
    setting: RadioSettingOut = Field(description="what the plan flies with")
    given: RadioSettingOut = Field(description="the scenario's own values")
    objective: float | None = Field(description="mu_pr P_pr + mu_nr P_nr at the setting")
    objective_given: float | None = Field(description="the same at the scenario's own values")
    oracle_setting: RadioSettingOut | None = Field(description="the joint oracle's setting")
    oracle_flown: OutageOut | None = Field(
        None,
        description="the joint oracle's placement flown from the plan's launch points and held "
        "(at the oracle's setting, on the plan's evaluation draws): what a plan taking off there "
        "can reach with it; null without the oracle",
    )

    @classmethod
    def from_domain(cls, d: RadioDecision) -> RadioPlanOut:
        return cls(
            decided=list(d.decided),
            setting=RadioSettingOut.from_domain(d.setting),
            given=RadioSettingOut.from_domain(d.given),
            objective=json_float(d.objective),
            objective_given=json_float(d.objective_given),
            oracle_setting=None
            if d.oracle_setting is None
            else RadioSettingOut.from_domain(d.oracle_setting),
            oracle_flown=None if d.oracle_flown is None else OutageOut.from_domain(d.oracle_flown),
        )


class PlanSummaryOut(BaseModel):
    """What a researcher reads first: sizes, outage per class, the oracle, timings."""

    scheme: str
    scheme_label: str
    seed: int
    num_uavs: int
    num_users: int
    num_priority_users: int
    candidate_count: int
    waypoints: int
    graph_edges: int
    condensation_cost: float | None
    condensation_cost_name: str
    outage: OutageOut
    mean_rate_bps: float | None
    oracle: OracleOut | None
    timings_s: dict[str, float]
    radio_plan: RadioPlanOut | None = Field(
        None, description="the radio settings decided with the placement; null: all as given"
    )
    oracle_excess: float | None = Field(
        None, description="network outage above the oracle's, relative (0.05 = 5 %)"
    )
    above_oracle: bool = Field(
        False, description="the network outage lies more than 5 % (and 0.005) above the oracle's"
    )

    @classmethod
    def from_domain(cls, p: Plan) -> PlanSummaryOut:
        return cls(
            scheme=p.scheme,
            scheme_label=SCHEME_LABELS.get(p.scheme, p.scheme),
            seed=p.seed,
            num_uavs=p.scenario.num_uavs,
            num_users=len(p.is_priority),
            num_priority_users=int(p.is_priority.sum()),
            candidate_count=p.candidate_count,
            waypoints=len(p.waypoints_m),
            graph_edges=len(p.graph.edges()),
            condensation_cost=json_float(p.condensation_cost),
            condensation_cost_name=p.condensation_cost_name,
            outage=OutageOut.from_domain(p.evaluation),
            mean_rate_bps=json_float(p.evaluation.mean_rate_bps),
            oracle=None
            if p.oracle is None
            else OracleOut(
                waypoints=list(p.oracle.waypoints),
                outage=OutageOut.from_domain(p.oracle.evaluation),
                tuples_scored=p.oracle.tuples_scored,
                exhaustive=p.oracle.exhaustive,
            ),
            timings_s=dict(p.timings_s),
            radio_plan=None if p.radio_plan is None else RadioPlanOut.from_domain(p.radio_plan),
            oracle_excess=json_float(p.oracle_excess),
            above_oracle=p.above_oracle,
        )


class ProgressOut(BaseModel):
    episodes_done: int
    episodes: int


class PlanOut(BaseModel):
    """A plan job: its status, progress and, once done, its summary (or, once failed, why)."""

    id: str
    status: PlanStatus
    created: dt.datetime = Field(description="UTC, with its time zone")
    started: dt.datetime | None
    finished: dt.datetime | None
    preset: str | None
    scheme: str
    seed: int
    oracle: bool
    progress: ProgressOut
    submitted_by: str | None = Field(None, description="name of the key that submitted it")
    summary: PlanSummaryOut | None = None
    error: ErrorOut | None = None
    parent_id: str | None = Field(None, description="the plan this version re-plans")
    root_id: str = Field("", description="the lineage: the id of its first plan")
    version: int = Field(
        1,
        description="its number in the lineage: 1 for the first plan, then 2, 3, ... in the "
        "order the versions were made (the plan file's lineage.version counts generations)",
    )
    start_slot: int = Field(0, description="the first plan's slot this version's slot 0 is")
    replan: ReplanOut | None = None

    @classmethod
    def from_domain(cls, r: PlanRecord, live: tuple[int, int] | None = None) -> PlanOut:
        done, total = live if live is not None else (r.episodes_done, r.episodes_total)
        if r.status == "done":
            done = total
        error = None
        if r.error is not None:
            kind = r.error.split(":", 1)[0] if r.status == "failed" else r.status.capitalize()
            error = ErrorOut(error=kind, message=r.error, field=r.error_field)
        return cls(
            id=r.id,
            status=r.status,
            created=r.created,
            started=r.started,
            finished=r.finished,
            preset=r.preset,
            scheme=r.scheme,
            seed=r.seed,
            oracle=r.oracle,
            progress=ProgressOut(episodes_done=done, episodes=total),
            submitted_by=r.submitted_by,
            summary=None if r.summary is None else PlanSummaryOut.model_validate(r.summary),
            error=error,
            parent_id=r.parent_id,
            root_id=r.root_id,
            version=r.version,
            start_slot=r.start_slot,
            replan=None if r.replan is None else ReplanOut.model_validate(r.replan),
        )


def summarize(p: Plan) -> dict[str, Any]:
    """A done plan's stored summary (the job runner's ``summarize``)."""
    return PlanSummaryOut.from_domain(p).model_dump(mode="json")


__all__ = [
    "ColdOut",
    "MobilityAtIn",
    "OracleOut",
    "OutageOut",
    "PlanIn",
    "PlanOut",
    "PlanSummaryOut",
    "ProgressOut",
    "RadioPlanOut",
    "RadioSettingOut",
    "ReplanIn",
    "ReplanOut",
    "ReplanResultOut",
    "UavChangeOut",
    "UserIn",
    "UsersIn",
    "UsersOut",
    "summarize",
]
