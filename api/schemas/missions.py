"""A plan's missions: every UAV's mission, fence and rally items."""

from __future__ import annotations

from pydantic import BaseModel

from api.schemas.base import json_float
from gcqap_mission.mission.convert import UavMission
from gcqap_mission.mission.items import MissionItem


class ItemOut(BaseModel):
    """One MISSION_ITEM_INT (x, y: degrees * 1e7 in global frames; z: metres above home)."""

    seq: int
    command: int
    frame: int
    param1: float | None
    param2: float | None
    param3: float | None
    param4: float | None
    x: int
    y: int
    z: float | None
    mission_type: int
    current: int
    autocontinue: int

    @classmethod
    def from_domain(cls, it: MissionItem) -> ItemOut:
        return cls(
            seq=it.seq,
            command=it.command,
            frame=it.frame,
            param1=json_float(it.param1),
            param2=json_float(it.param2),
            param3=json_float(it.param3),
            param4=json_float(it.param4),
            x=it.x,
            y=it.y,
            z=json_float(it.z),
            mission_type=it.mission_type,
            current=it.current,
            autocontinue=it.autocontinue,
        )


class UavMissionOut(BaseModel):
    uav: int
    home_lat_e7: int
    home_lon_e7: int
    home_amsl_m: float
    speed_m_s: float
    slot_s: float
    mission: list[ItemOut]
    fence: list[ItemOut]
    rally: list[ItemOut]

    @classmethod
    def from_domain(cls, m: UavMission) -> UavMissionOut:
        return cls(
            uav=m.uav,
            home_lat_e7=m.home_lat_e7,
            home_lon_e7=m.home_lon_e7,
            home_amsl_m=m.home_amsl_m,
            speed_m_s=m.speed_m_s,
            slot_s=m.slot_s,
            mission=[ItemOut.from_domain(i) for i in m.mission],
            fence=[ItemOut.from_domain(i) for i in m.fence],
            rally=[ItemOut.from_domain(i) for i in m.rally],
        )


class MissionsOut(BaseModel):
    """Every UAV's mission, fence and rally items; ``validated``: they passed the limits check."""

    plan_id: str
    validated: bool
    uavs: list[UavMissionOut]


__all__ = [
    "ItemOut",
    "MissionsOut",
    "UavMissionOut",
]
