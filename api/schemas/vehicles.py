"""Request and response models of vehicles and mission uploads."""

from __future__ import annotations

import datetime as dt
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from api.db.fleet import UploadRecord, VehicleRecord
from api.db.tables import UploadStatus
from api.schemas.base import RequestModel
from api.services.links import VehicleLink


class VehicleIn(RequestModel):
    """``POST /v1/vehicles``: a vehicle to register (its URL's host must be on the allow-list)."""

    # The example names a documentation address (RFC 5737), which no vehicle holds and the
    # default allow-list refuses: tools send examples as they are, and 127.0.0.1:14540 is where
    # the simulators (ours, PX4's) listen by default, an operator's own vehicle among them.
    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        json_schema_extra={
            "examples": [
                {
                    "name": "uav-1",
                    "url": "udpout:192.0.2.10:14540",
                    "system_id": 1,
                    "signing": False,
                }
            ]
        },
    )

    name: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")
    url: str = Field(
        min_length=1,
        max_length=200,
        description="udpout:HOST:PORT (the vehicle listens) or udpin:HOST:PORT",
    )
    system_id: int = Field(1, ge=1, le=254)
    signing: bool = Field(False, description="sign the link with the service's GCQAP_SIGNING_KEY")


class PositionOut(BaseModel):
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    relative_alt_m: float
    ground_speed_m_s: float
    time: dt.datetime


class StatusTextOut(BaseModel):
    time: dt.datetime
    severity: int
    text: str


class MissionStateOut(BaseModel):
    current: int | None = Field(description="the item the vehicle flies to (MISSION_CURRENT.seq)")
    total: int | None = Field(
        description="items of the mission on the vehicle (MISSION_CURRENT.total; 0: it holds no "
        "mission, which MAVLink reports as UINT16_MAX)"
    )
    state: int | None = Field(description="MISSION_CURRENT.mission_state")
    reached: list[int] = Field(description="items reached (MISSION_ITEM_REACHED), in order")
    reported_ids: dict[str, int] | None = Field(
        description="the mission / fence / rally plan ids the vehicle reports (None: it reports "
        "none)"
    )


class HeldOut(BaseModel):
    """The plan the service last uploaded to the vehicle (plans are immutable: the upload id is
    the version)."""

    plan_id: str
    upload_id: str
    uav: int
    fence: bool
    rally: bool
    ids: dict[str, int]
    current_item: int | None = Field(
        None,
        description="switched in flight (POST /v1/flights/{id}/swap): the item its mission was "
        "entered at, flagged current (upload_id is then the switch's id)",
    )


class VehicleOut(BaseModel):
    id: str
    name: str
    url: str
    system_id: int
    signing: bool
    created: dt.datetime
    link: Literal["connecting", "up", "lost"]
    link_since: dt.datetime | None = Field(
        description="when the link entered its state (for connecting: when the service opened it)"
    )
    heartbeat_age_s: float | None
    last_heartbeat: dt.datetime | None
    armed: bool | None
    mode: str | None
    landed_state: str | None
    position: PositionOut | None
    mission: MissionStateOut
    statustext: list[StatusTextOut]
    holds: HeldOut | None
    in_sync: bool | None = Field(
        description="holds exactly the plan (id and upload) last uploaded to it; null: cannot "
        "tell now (link not up)"
    )
    in_sync_method: Literal["mission_ids", "download"] | None
    in_sync_reason: str | None

    @classmethod
    def build(cls, v: VehicleRecord, link: VehicleLink | None, sync: dict[str, Any]) -> VehicleOut:
        s = link.state if link is not None else None
        pos = None if s is None or s.position is None else s.position
        age = None if s is None else s.heartbeat_age_s()
        return cls(
            id=v.id,
            name=v.name,
            url=v.url,
            system_id=v.system_id,
            signing=v.signing,
            created=v.created,
            link="connecting" if s is None else s.link,
            link_since=None if s is None else s.link_since,
            heartbeat_age_s=None if age is None else round(age, 3),
            last_heartbeat=None if s is None else s.last_heartbeat,
            armed=None if s is None else s.armed,
            mode=None if s is None else s.mode,
            landed_state=None if s is None else s.landed_state,
            position=None
            if pos is None
            else PositionOut(
                lat_deg=pos.lat_deg,
                lon_deg=pos.lon_deg,
                alt_amsl_m=pos.alt_amsl_m,
                relative_alt_m=pos.relative_alt_m,
                ground_speed_m_s=pos.ground_speed_m_s,
                time=pos.time,
            ),
            mission=MissionStateOut(
                current=None if s is None else s.mission_seq,
                total=None if s is None else s.mission_total,
                state=None if s is None else s.mission_state,
                reached=[] if s is None else [seq for seq, _t, _b in s.reached],
                reported_ids=None if s is None else s.reported_ids,
            ),
            statustext=[]
            if s is None
            else [StatusTextOut(time=t, severity=sev, text=txt) for t, sev, txt in s.statustext],
            holds=None if v.held is None else HeldOut.model_validate(v.held),
            in_sync=sync["in_sync"],
            in_sync_method=sync["method"],
            in_sync_reason=sync["reason"],
        )


class AssignmentIn(RequestModel):
    uav: int = Field(ge=0, description="UAV index in the plan")
    vehicle_id: str = Field(min_length=1, max_length=32)


class UploadIn(RequestModel):
    """``POST /v1/plans/{id}/uploads``: which registered vehicle flies which UAV."""

    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        json_schema_extra={
            "examples": [
                {
                    "assignments": [{"uav": 0, "vehicle_id": "VEHICLE_ID"}],
                    "fence": True,
                    "rally": True,
                }
            ]
        },
    )

    assignments: list[AssignmentIn] = Field(min_length=1, max_length=64)
    fence: bool = True
    rally: bool = True


class UploadResultOut(BaseModel):
    mission_type: str
    accepted: bool
    items: int
    plan_id: int = Field(description="the vehicle's id of the new plan (0: it reports none)")
    duration_s: float
    retries: int
    attempts: int
    rounds: int = Field(
        1,
        description="transfer-and-read-back rounds: more than 1 when the vehicle accepted (or "
        "may have) but the read-back was not the plan sent (late duplicates of an earlier "
        "transfer mixed in, or a vehicle restarted with its old plan) and it was uploaded again",
    )
    error: dict[str, Any] | None


class UploadVehicleOut(BaseModel):
    vehicle_id: str
    uav: int
    status: Literal["pending", "uploading", "done", "failed"]
    step: str | None
    accepted: bool
    results: list[UploadResultOut]
    error: dict[str, Any] | None
    duration_s: float | None


class UploadOut(BaseModel):
    id: str
    plan_id: str
    status: UploadStatus
    created: dt.datetime
    finished: dt.datetime | None
    submitted_by: str | None
    accepted: bool | None
    duration_s: float | None
    fence: bool
    rally: bool
    vehicles: list[UploadVehicleOut]

    @classmethod
    def from_domain(cls, j: UploadRecord) -> UploadOut:
        d = j.doc
        return cls(
            id=j.id,
            plan_id=j.plan_id,
            status=j.status,
            created=j.created,
            finished=j.finished,
            submitted_by=j.submitted_by,
            accepted=d.get("accepted"),
            duration_s=d.get("duration_s"),
            fence=d["fence"],
            rally=d["rally"],
            vehicles=[UploadVehicleOut.model_validate(v) for v in d["vehicles"]],
        )


__all__ = [
    "AssignmentIn",
    "HeldOut",
    "MissionStateOut",
    "PositionOut",
    "StatusTextOut",
    "UploadIn",
    "UploadOut",
    "UploadResultOut",
    "UploadVehicleOut",
    "VehicleIn",
    "VehicleOut",
]
