"""Request and response models of flights: start, swap, commands, what was flown."""

from __future__ import annotations

import datetime as dt
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from api.db.fleet import FlightRecord
from api.db.tables import FlightStatus
from api.schemas.base import RequestModel
from api.schemas.vehicles import AssignmentIn


class FlightIn(RequestModel):
    """``POST /v1/flights``: fly a plan with registered vehicles that hold it."""

    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        json_schema_extra={
            "examples": [{"plan_id": "PLAN_ID", "assignments": [{"uav": 0, "vehicle_id": "ID"}]}]
        },
    )

    plan_id: str = Field(min_length=1, max_length=32)
    assignments: list[AssignmentIn] = Field(min_length=1, max_length=64)
    replan_every_slots: int | None = Field(
        None,
        ge=1,
        le=10_000,
        description="re-plan every N slots of the flight (from the users last posted to POST "
        "/v1/plans/{id}/users, else the scenario's mobility model) and switch to each new version",
    )


class SwapIn(RequestModel):
    """``POST /v1/flights/{id}/swap``: a done version of the flight's plan to take over now."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, json_schema_extra={"examples": [{"plan_id": "PLAN_ID"}]}
    )

    plan_id: str = Field(min_length=1, max_length=32)


class SetCurrentOut(BaseModel):
    item: int = Field(description="the item set current (DO_SET_MISSION_CURRENT) after the upload")
    slot: int | None
    accepted: bool
    result: str = Field(description="MAV_RESULT name (accepted, denied, ...) or timeout")
    reported: int | None = Field(
        None, description="the item the vehicle then reported current (MISSION_CURRENT)"
    )


class SwapVehicleOut(BaseModel):
    vehicle_id: str
    uav: int
    status: Literal["done", "failed", "skipped"]
    accepted: bool = Field(description="the vehicle holds and flies the new version")
    slot: int | None = Field(description="the flight's slot the vehicle was in")
    item: int | None = Field(description="the new mission's item it took over at (flagged current)")
    upload: dict[str, Any] | None
    set_current: SetCurrentOut | None
    time: dt.datetime | None
    reason: str | None
    error: dict[str, Any] | None


class SwapOut(BaseModel):
    """One switch of plan version in flight."""

    id: str
    plan_id: str
    version: int
    start_slot: int
    by: str | None
    requested: dt.datetime
    finished: dt.datetime | None
    status: Literal["running", "done", "partial", "failed"]
    vehicles: list[SwapVehicleOut]


class ReplanEntryOut(BaseModel):
    """One periodic re-plan of a flight."""

    slot: int = Field(description="the flight's slot it re-planned from")
    parent_id: str
    plan_id: str | None = Field(description="the new version (null until submitted)")
    status: str
    users: str = Field(description='"plan" (the scenario\'s users) or when they were posted')
    requested: dt.datetime
    finished: dt.datetime | None = None
    swap_id: str | None
    error: dict[str, Any] | str | None


class CommandIn(RequestModel):
    """``POST /v1/flights/{id}/commands``: one command to the whole flight or some vehicles."""

    command: Literal["pause", "resume", "rtl", "land"]
    vehicles: list[str] | None = Field(None, min_length=1, description="default: every vehicle")


class CommandResultOut(BaseModel):
    vehicle_id: str
    command: str
    accepted: bool
    result: str = Field(description="MAV_RESULT name (accepted, denied, ...) or timeout")


class LagOut(BaseModel):
    seq: int
    plan_id: str | None = Field(None, description="the version whose waypoint it is")
    version: int | None = None
    planned_s: float = Field(description="planned reach time after the first waypoint [s]")
    reached_s: float | None
    lag_s: float | None


class FlightVehicleOut(BaseModel):
    vehicle_id: str
    uav: int
    state: Literal["starting", "flying", "paused", "rtl", "landing", "landed", "lost", "aborted"]
    current_item: int | None
    items: int
    slot: int | None = Field(description="the plan's slot the vehicle is in (its clock)")
    slots: int
    reached: list[dict[str, Any]]
    schedule_lag: list[LagOut]
    max_lag_s: float | None
    mean_lag_s: float | None
    track_points: int
    t0_s: float | None = Field(description="vehicle clock when it reached its first waypoint")
    plan_id: str | None = Field(None, description="the version it flies")
    version: int | None = None
    segments: list[dict[str, Any]] = Field(
        default_factory=list,
        description="the versions it flew, in order: plan_id, version, start_slot, the item it "
        "took over at and the vehicle clock then (null for the first)",
    )


class FlightOut(BaseModel):
    """A flight: its start (arm and start results, spread), each vehicle's state, the commands
    sent, and ``result``: the outage at the flown positions beside the planned ones (and the
    plan's own prediction), the per-slot flown tracks."""

    id: str
    plan_id: str
    status: FlightStatus
    created: dt.datetime
    finished: dt.datetime | None
    submitted_by: str | None
    assignments: list[dict[str, Any]]
    start: dict[str, Any]
    vehicles: list[FlightVehicleOut]
    commands: list[dict[str, Any]]
    result: dict[str, Any] | None
    current_plan_id: str = Field(description="the version last switched to (plan_id at first)")
    current_version: int | None
    replan_every_slots: int | None
    swaps: list[SwapOut]
    replans: list[ReplanEntryOut]

    @classmethod
    def from_domain(cls, j: FlightRecord) -> FlightOut:
        d = j.doc
        return cls(
            id=j.id,
            plan_id=j.plan_id,
            status=j.status,
            created=j.created,
            finished=j.finished,
            submitted_by=j.submitted_by,
            assignments=d["assignments"],
            start=d["start"],
            vehicles=[FlightVehicleOut.model_validate(v) for v in d["vehicles"]],
            commands=d["commands"],
            result=d.get("result"),
            current_plan_id=d.get("current_plan_id", j.plan_id),
            current_version=d.get("current_version"),
            replan_every_slots=d.get("replan_every_slots"),
            swaps=[SwapOut.model_validate(w) for w in d.get("swaps", [])],
            replans=[ReplanEntryOut.model_validate(r) for r in d.get("replans", [])],
        )


__all__ = [
    "CommandIn",
    "CommandResultOut",
    "FlightIn",
    "FlightOut",
    "FlightVehicleOut",
    "LagOut",
    "ReplanEntryOut",
    "SetCurrentOut",
    "SwapIn",
    "SwapOut",
    "SwapVehicleOut",
]
