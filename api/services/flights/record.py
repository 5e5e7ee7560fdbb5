"""The flight record: what a flight keeps (and stores) and the live state it follows.

:class:`FlightDoc` is the stored document (``flights.doc``): its start, the commands sent, each
vehicle's state, the switches of version and the periodic re-plans, and the flown-against-planned
result. It is written whole (``model_dump()``) each time it is saved. :class:`Flight`,
:class:`FlightVehicle`, :class:`Version` and :class:`Segment` are the live state behind it, held
only while the flight is followed.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from pydantic import BaseModel, Field, SerializerFunctionWrapHandler, model_serializer

from api.db.tables import FlightStatus
from api.services.flown import TrackPoint
from api.services.links import VehicleLink
from gcqap_mission.mission.convert import UavMission
from gcqap_mission.model.scenario import User
from gcqap_mission.planner import Plan

VehicleState = Literal[
    "starting", "flying", "paused", "rtl", "landing", "landed", "lost", "aborted"
]
Command = Literal["pause", "resume", "rtl", "land"]
SwapStatus = Literal["running", "done", "partial", "failed"]
SwapVehicleStatus = Literal["done", "failed", "skipped"]

COMMANDS: frozenset[str] = frozenset(get_args(Command))
#: The states a vehicle can switch version (and be re-planned for) in.
SWAPPABLE: tuple[VehicleState, ...] = ("flying", "paused")
#: A position older than this is stale: not ready to start, not a live start of a re-plan.
POSITION_MAX_AGE_S = 5.0

#: Describes a failure for the record (the error table's body, without HTTP).
DescribeError = Callable[[BaseException], dict[str, Any]]


def utc_now_text() -> str:
    """Now in UTC as the record writes times (ISO 8601, ``Z``)."""
    return dt.datetime.now(dt.UTC).isoformat().replace("+00:00", "Z")


# --- the stored document --------------------------------------------------------------------------
class ReadLimits(BaseModel):
    """What a vehicle reported it can fly (its parameters, read over MAVLink)."""

    autopilot: str | None
    max_speed_m_s: float | None
    max_accel_m_s2: float | None
    max_alt_m: float | None
    parameters: dict[str, float]


class Readiness(BaseModel):
    """One vehicle's readiness to start: the reasons it is not, and what could not be checked."""

    vehicle_id: str
    uav: int
    ready: bool
    reasons: list[str]
    warnings: list[str] = Field(default_factory=list)
    limits: ReadLimits | None = None


class StartReadiness(BaseModel):
    """What the start kept of a vehicle's readiness check."""

    vehicle_id: str
    warnings: list[str]
    limits: ReadLimits | None


class StartRecord(BaseModel):
    """The start: arm results, then (all armed) the MISSION_START results and spreads."""

    arm: dict[str, str]
    readiness: list[StartReadiness]
    mission_start: dict[str, str] | None = None
    send_spread_s: float | None = None
    start_spread_s: float | None = None
    started: str | None = None

    @model_serializer(mode="wrap")
    def _reached(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # an aborted start stops at the arm step: the later steps are absent, not null
        return {k: v for k, v in handler(self).items() if v is not None}


class AssignedVehicle(BaseModel):
    uav: int
    vehicle_id: str


class CommandOutcome(BaseModel):
    vehicle_id: str
    command: Command
    accepted: bool
    result: str  # MAV_RESULT name (accepted, denied, ...) or timeout


class CommandRecord(BaseModel):
    time: str
    command: Command
    results: list[CommandOutcome]


class ReachedItem(BaseModel):
    seq: int
    time: str


class LagRow(BaseModel):
    """One waypoint: planned and reached time after the flight's slot 0 [s]."""

    seq: int
    plan_id: str
    version: int
    planned_s: float
    reached_s: float | None
    lag_s: float | None


class SegmentReport(BaseModel):
    plan_id: str
    version: int
    start_slot: int
    item: int | None
    since_s: float | None


class VehicleReport(BaseModel):
    """A vehicle of the flight as the record shows it."""

    vehicle_id: str
    uav: int
    state: VehicleState
    current_item: int | None
    items: int
    slot: int | None
    slots: int
    reached: list[ReachedItem]
    schedule_lag: list[LagRow]
    max_lag_s: float | None
    mean_lag_s: float | None
    track_points: int
    t0_s: float | None
    plan_id: str
    version: int
    segments: list[SegmentReport]


class UploadSummary(BaseModel):
    accepted: bool
    plan_id: int
    duration_s: float
    transfer_s: float
    retries: int
    attempts: int


class SetCurrentRecord(BaseModel):
    """DO_SET_MISSION_CURRENT: acknowledged, and the item the vehicle then reported current."""

    item: int
    slot: int | None
    accepted: bool = False
    result: str = ""
    reported: int | None = None


class SwapVehicleRecord(BaseModel):
    swap_id: str
    vehicle_id: str
    uav: int
    status: SwapVehicleStatus = "skipped"
    accepted: bool = False
    slot: int | None = None
    item: int | None = None
    upload: UploadSummary | None = None
    set_current: SetCurrentRecord | None = None
    time: str | None = None
    reason: str | None = None
    error: dict[str, Any] | None = None


class SwapRecord(BaseModel):
    """One switch of plan version in flight."""

    id: str
    plan_id: str
    version: int
    start_slot: int
    by: str | None
    requested: str
    finished: str | None = None
    status: SwapStatus = "running"
    vehicles: list[SwapVehicleRecord] = Field(default_factory=list)


class ReplanRecord(BaseModel):
    """One periodic re-plan of a flight."""

    slot: int
    parent_id: str
    plan_id: str | None = None
    status: str = "planning"
    requested: str
    users: str = "plan"  # "plan" (the scenario's users) or when they were posted
    swap_id: str | None = None
    error: dict[str, Any] | str | None = None
    finished: str | None = None


class FlightDoc(BaseModel):
    """The stored document of a flight."""

    assignments: list[AssignedVehicle]
    start: StartRecord
    commands: list[CommandRecord] = Field(default_factory=list)
    vehicles: list[VehicleReport] = Field(default_factory=list)
    replan_every_slots: int | None
    current_plan_id: str
    current_version: int
    swaps: list[SwapRecord] = Field(default_factory=list)
    replans: list[ReplanRecord] = Field(default_factory=list)
    result: dict[str, Any] | None = None  # flown against planned (api.services.flown)


# --- the live state ---------------------------------------------------------------------------
@dataclass(slots=True, kw_only=True)
class Version:
    """A done plan of the flight's lineage: its slot 0 is the flight's slot ``start_slot``."""

    id: str
    root_id: str
    number: int
    start_slot: int
    plan: Plan
    missions: dict[int, UavMission]


@dataclass(slots=True)
class Segment:
    """One version flown by one vehicle, from the item it took over at."""

    version: Version
    reached_from: int  # index into link.state.reached of its first reached item
    since_s: float | None = None  # vehicle clock when it took over (None: the flight's start)
    item: int | None = None  # the item it took over at (None: from the start)


@dataclass(slots=True, kw_only=True)
class FlightVehicle:
    vehicle_id: str
    uav: int
    link: VehicleLink
    segments: list[Segment]
    state: VehicleState = "starting"
    track: list[TrackPoint] = field(default_factory=list)
    was_armed: bool = False
    stop: Callable[[], None] | None = None  # ends the track recording
    left_mission_s: float | None = None  # vehicle clock when it went to RTL or landing
    t0_s: float | None = None  # vehicle clock of the flight's slot 0 (first waypoint reached)
    slot: int | None = None  # the lineage slot last told (flight.slot events)

    @property
    def version(self) -> Version:
        return self.segments[-1].version

    @property
    def mission(self) -> UavMission:
        return self.version.missions[self.uav]


@dataclass(slots=True, kw_only=True)
class Flight:
    id: str
    plan_id: str
    plan: Plan
    vehicles: dict[str, FlightVehicle]
    doc: FlightDoc
    root_id: str
    current: Version  # the version last swapped in (the first plan at first)
    status: FlightStatus = "flying"
    task: asyncio.Task[None] | None = None
    replan_every_slots: int | None = None
    next_replan_slot: int = 0
    users_used_s: float = -math.inf  # monotonic time of the posted users last re-planned for
    swapping: bool = False
    replanning: bool = False


@dataclass(frozen=True, slots=True)
class PostedUsers:
    """Where a lineage's users were last posted to be."""

    users: tuple[User, ...]
    received_s: float  # monotonic
    posted: str  # UTC


__all__ = [
    "AssignedVehicle",
    "COMMANDS",
    "Command",
    "CommandOutcome",
    "CommandRecord",
    "DescribeError",
    "Flight",
    "FlightDoc",
    "FlightVehicle",
    "LagRow",
    "POSITION_MAX_AGE_S",
    "PostedUsers",
    "ReachedItem",
    "ReadLimits",
    "Readiness",
    "ReplanRecord",
    "SWAPPABLE",
    "Segment",
    "SegmentReport",
    "SetCurrentRecord",
    "StartReadiness",
    "StartRecord",
    "SwapRecord",
    "SwapStatus",
    "SwapVehicleRecord",
    "SwapVehicleStatus",
    "UploadSummary",
    "VehicleReport",
    "VehicleState",
    "Version",
    "utc_now_text",
]
